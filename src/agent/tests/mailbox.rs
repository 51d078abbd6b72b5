//! Tests of the mailbox.
//!
//! They cover hostile and out-of-reach messages, summaries the receiver has, and blocks taken in
//! through their index as one by one.

use std::cell::Cell;
use std::sync::{Arc, OnceLock};

use super::{incoming, observation, observation_at, setup, setup_with};
use crate::agent::mailbox::Batch;
use crate::agent::{Agent, Mailbox, PeerSlots, SharedParse};
use crate::config::Scenario;
use crate::consensus::SeqSet;
use crate::grid::{Pos, Rect};
use crate::reach::{BlockIndex, BLOCK};
use crate::rng::{self, Purpose};
use crate::sensor::{Measurement, Sensor};
use crate::transport::local::Entry;
use crate::transport::{Member, Origin};
use crate::wire::{self, DropCause, Header, PeerBody, PeerMessage};
use crate::world::World;

/// Garbage, truncated, forged, replayed and out-of-range messages are dropped and counted.
///
/// They are counted by cause, and the belief is exactly what it would be without them.
#[test]
fn hostile_messages_are_dropped_counted_and_never_touch_the_belief() {
    let (s, w, p) = setup();
    let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
    let mut control = Agent::new(s.clone(), 0, &p, None).expect("agent");
    let good = observation(&s, &w, 1, 0, 0);
    let good_bytes = wire::encode_peer(&good).expect("encode");
    for ag in [&mut a, &mut control] {
        ag.mailbox.receive(incoming(origin_of(1), &good_bytes), 1, None);
    }
    // The hostile ones go to `a` only.
    a.mailbox
        .receive(incoming(origin_of(3), b"\x00\xffnot a message"), 1, None);
    a.mailbox
        .receive(incoming(origin_of(1), &good_bytes[..good_bytes.len() / 2]), 1, None);
    let mut forged = observation(&s, &w, 2, 0, 0);
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&forged).expect("encode")),
        1,
        None,
    ); // id 2 from id 1
    forged.header.seq = 1;
    a.mailbox.receive(
        incoming(origin_of(3), &wire::encode_peer(&forged).expect("encode")),
        1,
        None,
    ); // id 2 from id 3
    let mut unknown = observation(&s, &w, 1, 1, 0);
    unknown.header.sender = 42;
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&unknown).expect("encode")),
        1,
        None,
    );
    let mut nan = observation(&s, &w, 1, 2, 0);
    let PeerBody::Observation(o) = &mut nan.body else {
        panic!("an observation")
    };
    Arc::make_mut(o).measurement.readings[0] = f32::NAN;
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&nan).expect("encode")),
        1,
        None,
    );
    let mut outside = observation(&s, &w, 1, 3, 0);
    let PeerBody::Observation(o) = &mut outside.body else {
        panic!("an observation")
    };
    Arc::make_mut(o).measurement.rect = Rect {
        x0: 20,
        y0: 20,
        x1: 40,
        y1: 40,
    };
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&outside).expect("encode")),
        1,
        None,
    );
    a.mailbox.receive(incoming(origin_of(1), &good_bytes), 1, None); // replay
    let mut future = observation(&s, &w, 1, 4, 9);
    future.header.tick = 9;
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&future).expect("encode")),
        1,
        None,
    );

    let c = &a.mailbox.counters;
    let count = |k| *c.dropped.get(&k).unwrap_or(&0);
    assert_eq!(count(DropCause::Malformed), 2);
    assert_eq!(count(DropCause::Forged), 2);
    assert_eq!(count(DropCause::UnknownSender), 1);
    assert_eq!(count(DropCause::NonFinite), 1);
    assert_eq!(count(DropCause::KindMismatch), 1);
    assert_eq!(count(DropCause::FromFuture), 1);

    let m = Sensor::new(&s.kinds[0].sensor).measure(&w, Pos::new(3, 3), &mut rng::stream(2, Purpose::Test, 0, 0, 0));
    let inbox_a = a.mailbox.deliver(1, m.pos);
    let inbox_c = control.mailbox.deliver(1, m.pos);
    assert_eq!(*a.mailbox.counters.dropped.get(&DropCause::Duplicate).unwrap_or(&0), 1);
    // `a` also got agent 2's single genuine-looking first message; drop it for the comparison.
    let inbox_a: Vec<PeerMessage> = inbox_a.into_iter().filter(|m| m.header.sender == 1).collect();
    assert_eq!(inbox_a, inbox_c);
    a.step(1, &m, &inbox_a);
    control.step(1, &m, &inbox_c);
    assert_eq!(a.belief().hash(), control.belief().hash());
}

/// With a finite range, a message far out of range is dropped on its header.
///
/// Far means out of range by more than one move of the receiver. Its body is never decoded: a
/// garbage body counts as out of range, not as malformed. One just beyond the range is still judged
/// at delivery, from where the receiver then is.
#[test]
fn out_of_reach_messages_are_dropped_on_their_header() {
    let (s, w, p) = setup_with(&["world.width=48", "world.height=48", "comms.range=10"]);
    let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
    let speed = f64::from(s.kind_of(0).speed);
    let here = Pos::new(5, 5);
    a.mailbox.at(here);
    let at = |x: i32, seq: u64| {
        let mut m = observation(&s, &w, 1, seq, 0);
        m.header.pos = Pos::new(x, 5);
        m
    };
    // Far: 40 cells away. Its body is cut off: only the header is read.
    let far = wire::encode_peer(&at(45, 0)).expect("encode");
    a.mailbox.receive(incoming(origin_of(1), &far[..24]), 1, None);
    // Just beyond the range but within one move: kept until delivery.
    let near_x = 5 + 10 + speed as i32;
    assert!(f64::from(near_x - 5) <= 10.0 + speed * std::f64::consts::SQRT_2);
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&at(near_x, 1)).expect("encode")),
        1,
        None,
    );
    // In range.
    a.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&at(8, 2)).expect("encode")),
        1,
        None,
    );
    let c = &a.mailbox.counters;
    assert_eq!(c.dropped.get(&DropCause::Range), Some(&1));
    assert_eq!(c.dropped.get(&DropCause::Malformed), None);
    // Delivered from where the receiver is: the near one is out of range from (5, 5) ...
    let inbox = a.mailbox.deliver(1, here);
    assert_eq!(inbox.iter().map(|m| m.header.seq).collect::<Vec<_>>(), vec![2]);
    assert_eq!(a.mailbox.counters.dropped.get(&DropCause::Range), Some(&2));
    // ... but in range from a receiver that moved towards it.
    let mut b2 = Agent::new(s.clone(), 0, &p, None).expect("agent");
    b2.mailbox.at(here);
    b2.mailbox.receive(
        incoming(origin_of(1), &wire::encode_peer(&at(near_x, 1)).expect("encode")),
        1,
        None,
    );
    let inbox = b2.mailbox.deliver(1, Pos::new(5 + speed as i32, 5));
    assert_eq!(inbox.len(), 1);
}

/// A summary of observations the receiver has all fused is delivered with its rows left out.
///
/// Absorbing it changes nothing; a summary covering one more observation keeps its rows, and
/// absorbing them makes the belief more precise. A malformed summary is dropped as before, whatever
/// the receiver has.
#[test]
fn a_summary_the_receiver_has_is_delivered_without_its_rows() {
    let (s, _, p) = setup();
    let (w, h) = (s.config.world.width, s.config.world.height);
    let summary = |seq: u64, covers: u64, rows: usize| PeerMessage {
        header: Header {
            version: wire::VERSION,
            sender: 1,
            seq,
            tick: 0,
            pos: Pos::new(3, 3),
        },
        body: PeerBody::Summary {
            covers,
            rows: [0, h as u32],
            prec: vec![1 << 20; rows * w],
            info: vec![1 << 18; rows * w],
            evidence: vec![0; rows * w],
            decoy: vec![0; rows * w],
        },
    };
    let mut fused = SeqSet::new();
    fused.insert_prefix(1, 5);
    let rows_of = |m: &PeerMessage| match &m.body {
        PeerBody::Summary { prec, .. } => prec.len(),
        _ => usize::MAX,
    };
    for (covers, kept) in [(5, false), (3, false), (6, true)] {
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let bytes = wire::encode_peer(&summary(0, covers, h)).expect("encode");
        a.mailbox.receive(incoming(origin_of(1), &bytes), 1, Some(&fused));
        let inbox = a.mailbox.deliver(1, Pos::new(3, 3));
        assert_eq!(inbox.len(), 1, "covers {covers}: delivered");
        assert_eq!(rows_of(&inbox[0]), if kept { w * h } else { 0 }, "covers {covers}");
        let before = a.belief().field_hash();
        let m = Measurement {
            pos: Pos::new(3, 3),
            rect: Rect {
                x0: 3,
                y0: 3,
                x1: 3,
                y1: 3,
            },
            readings: Vec::new(),
            alarms: Vec::new(),
            cover: Vec::new(),
        };
        a.step(1, &m, &inbox);
        assert_eq!(a.belief().field_hash() != before, kept, "covers {covers}: absorbed");
    }
    // Malformed: rows that do not match the row range. Dropped, even though it is "known".
    let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
    let bytes = wire::encode_peer(&summary(1, 5, h - 1)).expect("encode");
    a.mailbox.receive(incoming(origin_of(1), &bytes), 1, Some(&fused));
    assert!(a.mailbox.deliver(1, Pos::new(3, 3)).is_empty());
    assert_eq!(a.mailbox.counters.dropped_total(), 1);
}

/// A block of messages, noting which of them were looked at.
struct TestBlock {
    entries: Vec<(Origin, Vec<u8>, SharedParse)>,
    index: OnceLock<BlockIndex>,
    looked_at: Cell<u128>,
}

/// A [`TestBlock`] as the receiver of origin `own` is handed it.
struct Handed<'b> {
    block: &'b TestBlock,
    own: Origin,
}

impl Batch for Handed<'_> {
    fn len(&self) -> usize {
        self.block.entries.len()
    }

    fn get(&self, i: usize) -> Option<Entry<'_, PeerSlots>> {
        let (origin, bytes, parse) = self.block.entries.get(i)?;
        self.block.looked_at.set(self.block.looked_at.get() | 1 << i);
        Some(Entry {
            origin: *origin,
            head: &bytes[..bytes.len().min(wire::HEAD)],
            bytes,
            slot: parse,
        })
    }

    fn own(&self) -> Origin {
        self.own
    }

    fn index(&self) -> &OnceLock<BlockIndex> {
        &self.block.index
    }
}

/// A 64×64 run of 4 + 4 agents with radio range `range`, optionally a partition.
fn scenario(range: u32, cut: bool) -> (Arc<Scenario>, World) {
    let range = format!("comms.range={range}");
    let mut sets = vec![
        "world.width=64",
        "world.height=64",
        "team[0].count=4",
        "team[1].count=4",
        &range,
    ];
    if cut {
        sets.push(r#"faults=[{ kind = "partition", groups = [[0, 1, 2], [3, 4, 5]], from = 4, to = 6 }]"#);
    }
    let (s, w, _) = setup_with(&sets);
    (s, w)
}

/// The bytes of an observation by `sender` (of the team's kinds, cycling) with this header.
fn observation_bytes(s: &Scenario, w: &World, sender: u32, seq: u64, tick: u64, pos: Pos) -> Vec<u8> {
    wire::encode_peer(&observation_at(s, w, sender, seq, tick, pos)).expect("encode")
}

/// The origin the transport gives agent `i`'s messages.
fn origin_of(i: u32) -> Origin {
    Member::Agent(i).origin()
}

/// One message of a test block: `(what, sender, x, y, tick before now + 2, seq, origin)`.
type Pick = (u8, u32, i32, i32, u64, u64, u64);

fn block(s: &Scenario, w: &World, picks: &[Pick], now: u64, own: u32) -> TestBlock {
    let entries = picks
        .iter()
        .map(|&(what, sender, x, y, back, seq, o)| {
            let tick = (now + 1).saturating_sub(back);
            let good = observation_bytes(s, w, sender, seq, tick, Pos::new(x, y));
            let (origin, bytes) = match what {
                // Honest, from the sender's origin.
                0..=4 => (origin_of(sender), good),
                // From another member's origin: forged.
                5 => (origin_of(o as u32 % 10), good),
                // Garbage, truncated, and another protocol version.
                6 => (origin_of(sender), o.to_le_bytes().to_vec()),
                7 => (origin_of(sender), good[..good.len() / 2].to_vec()),
                8 => {
                    let mut b = good;
                    b[0] = b[0].wrapping_add(1);
                    (origin_of(sender), b)
                }
                // The receiver's own (never handed to it), or in its name by another.
                _ => (
                    origin_of(if o % 2 == 0 { own } else { sender }),
                    observation_bytes(s, w, own, seq, tick, Pos::new(x, y)),
                ),
            };
            (origin, bytes, SharedParse::new())
        })
        .collect();
    TestBlock {
        entries,
        index: OnceLock::new(),
        looked_at: Cell::new(0),
    }
}

/// Receive `block` one message at a time, as a transport handing it message by message would.
fn one_by_one(m: &mut Mailbox, block: &TestBlock, skip: Origin, now: u64) {
    for (origin, bytes, _) in &block.entries {
        if *origin != skip {
            m.receive(incoming(*origin, bytes), now, None);
        }
    }
}

proptest::proptest! {
    /// A block taken in through its index leaves a mailbox as its messages one by one do.
    ///
    /// A mailbox that takes in a block through its index ends in the state of one that took in its
    /// messages one by one: the same drops by cause, early or not, and the same messages delivered,
    /// whether it made the index or found it made by another receiver.
    #[test]
    fn a_block_received_through_its_index_is_received_as_one_by_one(
        picks in proptest::collection::vec(
            (0u8..10, 0u32..10, -3i32..68, -3i32..68, 0u64..4, 0u64..3, 0u64..40),
            0..=BLOCK,
        ),
        receivers in proptest::collection::vec((0u32..8, 0i32..64, 0i32..64), 1..4),
        range in proptest::prop_oneof![proptest::strategy::Just(0u32), 1u32..24],
        cut in proptest::bool::ANY,
    ) {
        let (s, w) = scenario(range, cut);
        let now = 5;
        for &(me, x, y) in &receivers {
            let b = block(&s, &w, &picks, now, me);
            // Another receiver makes the index first, in half the cases.
            if x % 2 == 0 {
                let mut other = Mailbox::new(s.clone(), (me + 1) % 8);
                other.at(Pos::new(y, x));
                other.receive_batch(&Handed { block: &b, own: origin_of((me + 1) % 8) }, now, None);
            }
            let (pos, skip) = (Pos::new(x, y), origin_of(me));
            let (mut by_index, mut single) = (Mailbox::new(s.clone(), me), Mailbox::new(s.clone(), me));
            by_index.at(pos);
            single.at(pos);
            by_index.receive_batch(&Handed { block: &b, own: skip }, now, None);
            one_by_one(&mut single, &b, skip, now);
            proptest::prop_assert_eq!(&by_index.counters, &single.counters);
            for t in [now, now + 1, now + 3] {
                let (got, want) = (by_index.deliver(t, pos), single.deliver(t, pos));
                proptest::prop_assert_eq!(got, want);
                proptest::prop_assert_eq!(&by_index.counters, &single.counters);
            }
            by_index.count_early(u64::MAX);
            single.count_early(u64::MAX);
            proptest::prop_assert_eq!(&by_index.counters, &single.counters);
        }
    }
}

/// A receiver looks at none of a block's messages from beyond its reach, and counts them all.
///
/// Those of past ticks are counted at once, those of its own tick once it is past.
#[test]
fn messages_beyond_reach_are_counted_without_being_looked_at() {
    let (s, w) = scenario(8, false);
    let now = 5;
    // 100 messages from the far corner, at ticks 4 and 5, and 8 from next to the receiver.
    let mut picks: Vec<Pick> = (0..100)
        .map(|i| (0, 1 + i % 7, 60, 60, 1 + i as u64 % 2, i as u64, 0))
        .collect();
    picks.extend((0..8).map(|i| (0, 1 + i % 7, 3, 4, 2, 200 + i as u64, 0)));
    let b = block(&s, &w, &picks, now, 0);
    let mut first = Mailbox::new(s.clone(), 7);
    first.at(Pos::new(60, 60));
    first.receive_batch(
        &Handed {
            block: &b,
            own: origin_of(7),
        },
        now,
        None,
    );
    b.looked_at.set(0);
    let mut m = Mailbox::new(s.clone(), 0);
    m.at(Pos::new(2, 2));
    m.receive_batch(
        &Handed {
            block: &b,
            own: origin_of(0),
        },
        now,
        None,
    );
    assert_eq!(
        b.looked_at.get(),
        ((1u128 << 8) - 1) << 100,
        "only the 8 near ones are looked at"
    );
    assert_eq!(m.counters.dropped.get(&DropCause::Range), Some(&50));
    m.count_early(now + 1);
    assert_eq!(m.counters.dropped.get(&DropCause::Range), Some(&100));
}

/// What the world counts a peer published is waited for until it is heard or given up on; a
/// peer given up on is not waited for again until a message from it comes in.
#[test]
fn peer_counts_are_met_by_messages_heard_or_given_up_and_silence_is_waited_for_once() {
    let (s, w, _) = setup();
    let mut m = Mailbox::new(s.clone(), 0);
    let n = s.team_size();
    let mut sent = vec![0; n];
    assert!(m.heard_all(&sent), "nothing published: nothing to wait for");
    // Its own count is never waited for.
    sent[0] = 5;
    assert!(m.heard_all(&sent));
    sent[1] = 2;
    m.receive(incoming(origin_of(1), &observation_bytes(&s, &w, 1, 0, 0, Pos::new(5, 5))), 1, None);
    assert!(!m.heard_all(&sent), "one of agent 1's two messages is in");
    m.receive(incoming(origin_of(1), &observation_bytes(&s, &w, 1, 1, 0, Pos::new(5, 5))), 1, None);
    assert!(m.heard_all(&sent), "both are");
    // Agent 1 is cut off: three more counted, none comes.
    sent[1] = 5;
    assert!(!m.heard_all(&sent));
    assert_eq!(m.give_up(&sent), 3);
    sent[1] = 6;
    assert!(m.heard_all(&sent), "silent since it was given up on: not waited for");
    // Heard again: waited for again, the given-up messages counted as come.
    m.receive(incoming(origin_of(1), &observation_bytes(&s, &w, 1, 2, 1, Pos::new(5, 5))), 2, None);
    assert!(m.heard_all(&sent), "2 heard + 3 given up + 1 heard = 6");
    sent[1] = 7;
    assert!(!m.heard_all(&sent));
}
