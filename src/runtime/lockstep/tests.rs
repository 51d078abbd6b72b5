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
