//! Tests of the world's admission of actions.

use super::*;

/// The world takes an action only from the agent it names.
///
/// Another member's action (a forged act, hello or final) and undecodable bytes are refused and
/// counted.
#[test]
fn an_action_is_taken_only_from_the_agent_it_names() {
    let hello = |agent| {
        wire::encode(&Action::Hello {
            version: wire::VERSION,
            agent,
        })
        .expect("encode")
    };
    let from = |agent: u32, bytes: &[u8]| {
        let mut refused = DropCounts::default();
        let got = admit(
            Message {
                origin: Member::Agent(agent).origin(),
                bytes,
            },
            &mut refused,
        );
        (got.is_some(), refused.to_map())
    };
    assert_eq!(from(2, &hello(2)), (true, BTreeMap::new()));
    assert_eq!(from(1, &hello(2)), (false, BTreeMap::from([(DropCause::Forged, 1)])));
    let world = admit(
        Message {
            origin: Member::World.origin(),
            bytes: &hello(0),
        },
        &mut DropCounts::default(),
    );
    assert!(world.is_none(), "not even the world speaks for an agent");
    assert_eq!(from(2, b"junk"), (false, BTreeMap::from([(DropCause::Malformed, 1)])));
}

/// An act whose drops by cause do not add up to its drop count is refused as malformed; one
/// whose counts are near `u64::MAX` is taken, and the world's sums of them saturate.
#[test]
fn an_act_whose_drop_counts_disagree_is_refused() {
    let act = |counters: [u64; 4], dropped: DropCounts| {
        let bytes = wire::encode(&Action::Act {
            version: wire::VERSION,
            agent: 0,
            tick: 3,
            mv: Move::STAY,
            marks: Vec::new(),
            counters,
            dropped,
            field_hash: None,
            owned: Vec::new(),
        })
        .expect("encode");
        let mut refused = DropCounts::default();
        let got = admit(
            Message {
                origin: Member::Agent(0).origin(),
                bytes: &bytes,
            },
            &mut refused,
        );
        (got.is_some(), refused.to_map())
    };
    let mut two_lost = DropCounts::default();
    two_lost.add(DropCause::Loss, 2);
    assert_eq!(act([5, 3, 2, 0], two_lost.clone()), (true, BTreeMap::new()));
    assert_eq!(
        act([5, 3, 7, 0], two_lost),
        (false, BTreeMap::from([(DropCause::Malformed, 1)]))
    );
    let mut huge = DropCounts::default();
    huge.add(DropCause::Loss, u64::MAX);
    assert_eq!(act([u64::MAX; 4], huge), (true, BTreeMap::new()));
    assert_eq!(column(&[[u64::MAX; 4], [u64::MAX; 4]], 2), u64::MAX);
    assert_eq!(column(&[[1, 2, 3, 4], [10, 20, 30, 40]], 1), 22);
}
