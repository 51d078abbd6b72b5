//! The mailbox: hostile and out-of-reach messages, and summaries the receiver has.

use std::sync::Arc;

use super::{observation, setup, setup_with};
use crate::agent::Agent;
use crate::consensus::SeqSet;
use crate::grid::{Pos, Rect};
use crate::rng::{self, Purpose};
use crate::sensor::{Measurement, Sensor};
use crate::transport::Memo;
use crate::wire::{self, DropCause, Header, PeerBody, PeerMessage};

/// Garbage, truncated, forged, replayed and out-of-range messages are dropped and counted by
/// cause, and the belief is exactly what it would be without them.
#[test]
fn hostile_messages_are_dropped_counted_and_never_touch_the_belief() {
    let (s, w, p) = setup();
    let mut a = Agent::new(s.clone(), 0, &p).expect("agent");
    let mut control = Agent::new(s.clone(), 0, &p).expect("agent");
    let good = observation(&s, &w, 1, 0, 0);
    let good_bytes = wire::encode(&good).expect("encode");
    for ag in [&mut a, &mut control] {
        ag.mailbox.receive(7, &good_bytes, 1);
    }
    // The hostile ones go to `a` only.
    a.mailbox.receive(9, b"\x00\xffnot a message", 1);
    a.mailbox.receive(7, &good_bytes[..good_bytes.len() / 2], 1);
    let mut forged = observation(&s, &w, 2, 0, 0);
    a.mailbox.receive(7, &wire::encode(&forged).expect("encode"), 1); // id 2 from id 1's origin? no: first sight of 2
    forged.header.seq = 1;
    a.mailbox.receive(99, &wire::encode(&forged).expect("encode"), 1); // id 2 from another origin
    let mut unknown = observation(&s, &w, 1, 1, 0);
    unknown.header.sender = 42;
    a.mailbox.receive(7, &wire::encode(&unknown).expect("encode"), 1);
    let mut nan = observation(&s, &w, 1, 2, 0);
    let PeerBody::Observation(o) = &mut nan.body else {
        panic!("an observation")
    };
    Arc::make_mut(o).measurement.readings[0] = f32::NAN;
    a.mailbox.receive(7, &wire::encode(&nan).expect("encode"), 1);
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
    a.mailbox.receive(7, &wire::encode(&outside).expect("encode"), 1);
    a.mailbox.receive(7, &good_bytes, 1); // replay
    let mut future = observation(&s, &w, 1, 4, 9);
    future.header.tick = 9;
    a.mailbox.receive(7, &wire::encode(&future).expect("encode"), 1);

    let c = &a.mailbox.counters;
    let count = |k| *c.dropped.get(&k).unwrap_or(&0);
    assert_eq!(count(DropCause::Malformed), 2);
    assert_eq!(count(DropCause::Forged), 1);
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

/// With a finite range, a message out of range by more than one move of the receiver is
/// dropped on its header (its body is never decoded: a garbage body counts as out of
/// range, not as malformed); one just beyond the range is still judged at delivery, from
/// where the receiver then is.
#[test]
fn out_of_reach_messages_are_dropped_on_their_header() {
    let (s, w, p) = setup_with(&["world.width=48", "world.height=48", "comms.range=10"]);
    let mut a = Agent::new(s.clone(), 0, &p).expect("agent");
    let speed = f64::from(s.kind_of(0).speed);
    let here = Pos::new(5, 5);
    a.mailbox.at(here);
    let at = |x: i32, seq: u64| {
        let mut m = observation(&s, &w, 1, seq, 0);
        m.header.pos = Pos::new(x, 5);
        m
    };
    // Far: 40 cells away. Its body is cut off: only the header is read.
    let far = wire::encode(&at(45, 0)).expect("encode");
    a.mailbox.receive(7, &far[..24], 1);
    // Just beyond the range but within one move: kept until delivery.
    let near_x = 5 + 10 + speed as i32;
    assert!(f64::from(near_x - 5) <= 10.0 + speed * std::f64::consts::SQRT_2);
    a.mailbox.receive(7, &wire::encode(&at(near_x, 1)).expect("encode"), 1);
    // In range.
    a.mailbox.receive(7, &wire::encode(&at(8, 2)).expect("encode"), 1);
    let c = &a.mailbox.counters;
    assert_eq!(c.dropped.get(&DropCause::Range), Some(&1));
    assert_eq!(c.dropped.get(&DropCause::Malformed), None);
    // Delivered from where the receiver is: the near one is out of range from (5, 5) ...
    let inbox = a.mailbox.deliver(1, here);
    assert_eq!(inbox.iter().map(|m| m.header.seq).collect::<Vec<_>>(), vec![2]);
    assert_eq!(a.mailbox.counters.dropped.get(&DropCause::Range), Some(&2));
    // ... but in range from a receiver that moved towards it.
    let mut b2 = Agent::new(s.clone(), 0, &p).expect("agent");
    b2.mailbox.at(here);
    b2.mailbox.receive(7, &wire::encode(&at(near_x, 1)).expect("encode"), 1);
    let inbox = b2.mailbox.deliver(1, Pos::new(5 + speed as i32, 5));
    assert_eq!(inbox.len(), 1);
}

/// A summary of observations the receiver has all fused is delivered with its rows left
/// out, and absorbing it changes nothing; a summary covering one more observation keeps its
/// rows, and absorbing them makes the belief more precise. A malformed summary is dropped
/// as before, whatever the receiver has.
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
        },
    };
    let mut fused = SeqSet::new();
    fused.insert_prefix(1, 5);
    let rows_of = |m: &PeerMessage| match &m.body {
        PeerBody::Summary { prec, .. } => prec.len(),
        _ => usize::MAX,
    };
    for (covers, kept) in [(5, false), (3, false), (6, true)] {
        let mut a = Agent::new(s.clone(), 0, &p).expect("agent");
        let bytes = wire::encode(&summary(0, covers, h)).expect("encode");
        let head = &bytes[..bytes.len().min(crate::transport::HEAD)];
        a.mailbox.receive_headed(7, head, &bytes, &Memo::new(), 1, Some(&fused));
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
        };
        a.step(1, &m, &inbox);
        assert_eq!(a.belief().field_hash() != before, kept, "covers {covers}: absorbed");
    }
    // Malformed: rows that do not match the row range. Dropped, even though it is "known".
    let mut a = Agent::new(s.clone(), 0, &p).expect("agent");
    let bytes = wire::encode(&summary(1, 5, h - 1)).expect("encode");
    let head = &bytes[..bytes.len().min(crate::transport::HEAD)];
    a.mailbox.receive_headed(7, head, &bytes, &Memo::new(), 1, Some(&fused));
    assert!(a.mailbox.deliver(1, Pos::new(3, 3)).is_empty());
    assert_eq!(a.mailbox.counters.dropped_total(), 1);
}
