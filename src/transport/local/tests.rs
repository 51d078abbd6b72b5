//! The in-process log: delivery, overflow and trimming.
//!
//! It also covers what [`LocalEndpoint::drain_segments`] hands beside the bytes.

use super::*;

/// A member no other endpoint of the test process speaks for.
fn member() -> Member {
    static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    Member::Agent(NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
}

fn sizing() -> Sizing {
    Sizing {
        agents: 4,
        max_message: 64,
        per_publisher_backlog: 4,
    }
}

/// `(origin, bytes)` of each message `drain` hands over.
fn drain_all<S: Slots>(e: &mut LocalEndpoint<S>) -> Vec<(Origin, Vec<u8>)> {
    let mut got = Vec::new();
    e.drain(&mut |m| got.push((m.origin, m.bytes.to_vec()))).expect("drain");
    got
}

/// The `u32` a test message carries.
fn number(bytes: &[u8]) -> u32 {
    u32::from_le_bytes(bytes.try_into().unwrap_or_default())
}

/// Places that note a value, to see who shares them.
struct Noted;

impl Slots for Noted {
    type Message = OnceLock<usize>;
    type Segment = OnceLock<usize>;
}

#[test]
fn own_messages_are_not_delivered() -> Result<(), Box<dyn std::error::Error>> {
    let net = LocalNetwork::new(sizing());
    let mut a = net.endpoint(member(), Some(Topic::Peers), Some(Topic::Peers))?;
    let mut b = net.endpoint(member(), Some(Topic::Peers), Some(Topic::Peers))?;
    a.publish(b"from a")?;
    assert!(drain_all(&mut a).is_empty());
    assert_eq!(drain_all(&mut b), vec![(a.origin(), b"from a".to_vec())]);
    Ok(())
}

/// Every subscriber of a message is handed the same place with it.
///
/// What the first leaves there, the next finds. Likewise, every subscriber that reads a segment
/// whole is handed the same place with the segment.
#[test]
fn subscribers_of_a_message_share_its_slot() -> Result<(), Box<dyn std::error::Error>> {
    let net = LocalNetwork::<Noted>::with_slots(Sizing {
        per_publisher_backlog: 2 * SEGMENT,
        ..sizing()
    });
    let mut p = net.endpoint(member(), Some(Topic::Peers), None)?;
    let mut a = net.endpoint(member(), None, Some(Topic::Peers))?;
    let mut b = net.endpoint(member(), None, Some(Topic::Peers))?;
    p.publish(b"one")?;
    p.publish(b"two")?;
    a.drain_segments(|d| {
        if let Drained::One(e) = d {
            e.slot.get_or_init(|| e.bytes.len() * 10);
        }
    })?;
    let mut seen = Vec::new();
    b.drain_segments(|d| {
        if let Drained::One(e) = d {
            seen.push((e.bytes.to_vec(), e.slot.get().copied()));
        }
    })?;
    assert_eq!(seen, vec![(b"one".to_vec(), Some(30)), (b"two".to_vec(), Some(30))]);
    // A whole segment (the rest of segment 0 is read one by one).
    for i in 0..(2 * SEGMENT) as u32 {
        p.publish(&i.to_le_bytes())?;
    }
    let mut made = 0;
    a.drain_segments(|d| {
        if let Drained::Segment(s) = d {
            s.slot().get_or_init(|| s.len() + 1);
            made += 1;
        }
    })?;
    let mut found = Vec::new();
    b.drain_segments(|d| {
        if let Drained::Segment(s) = d {
            found.push(s.slot().get().copied());
        }
    })?;
    assert_eq!((made, found), (1, vec![Some(SEGMENT + 1)]));
    Ok(())
}

proptest::proptest! {
    /// A drain by segments hands over what a drain one by one does.
    ///
    /// It does so in the same order and with the same counts, backlog overflow included, each
    /// message with its start; and it hands whole segments when nothing in them is held back.
    #[test]
    fn drains_by_segments_hand_over_what_drains_one_by_one_do(
        steps in proptest::collection::vec((0usize..4, 0usize..80, proptest::bool::ANY), 1..40),
    ) {
        let net = LocalNetwork::new(Sizing {
            agents: 4,
            max_message: 64,
            per_publisher_backlog: 40,
        });
        let mut eps = Vec::new();
        for _ in 0..4 {
            eps.push(net.endpoint(member(), Some(Topic::Peers), Some(Topic::Peers)).expect("endpoint"));
        }
        // Endpoints 0 and 1 publish alike and receive alike: 0 by segments, 1 one by one.
        let mut n = 0u32;
        for (who, count, drain) in steps {
            for _ in 0..count {
                eps[who].publish(&n.to_le_bytes()).expect("publish");
                n += 1;
            }
            if drain {
                let mut by_segment = Vec::new();
                let skip = eps[1].origin();
                let mut take = |e: Entry<'_, ()>| {
                    assert_eq!(e.head, &e.bytes[..e.bytes.len().min(HEAD)]);
                    by_segment.push((e.origin, e.bytes.to_vec()));
                };
                // The receiver by segments skips its own messages, as the one by one skips
                // the other's: both then see the other two endpoints' and each other's.
                let a = eps[0].drain_segments(|d| match d {
                    Drained::One(e) => take(e),
                    Drained::Segment(s) => {
                        assert_eq!(s.len(), SEGMENT);
                        s.entries().filter(|e| e.origin != s.own()).for_each(&mut take);
                    }
                }).expect("drain");
                let one_by_one = drain_all(&mut eps[1]);
                proptest::prop_assert_eq!(a, by_segment.len());
                let strip = |v: Vec<(Origin, Vec<u8>)>, not: Origin| -> Vec<(Origin, Vec<u8>)> {
                    v.into_iter().filter(|m| m.0 != not).collect()
                };
                proptest::prop_assert_eq!(strip(by_segment, skip), strip(one_by_one, eps[0].origin()));
            }
        }
    }
}

/// A drain by segments hands each full segment it reads whole as one, once the subscriber keeps up.
///
/// A lagging one that has more of a publisher than its backlog gets them one by one, only the
/// newest of that publisher.
#[test]
fn full_segments_are_handed_whole_unless_the_backlog_overflows() -> Result<(), Box<dyn std::error::Error>> {
    let net = LocalNetwork::new(Sizing {
        agents: 4,
        max_message: 64,
        per_publisher_backlog: 400,
    });
    let mut p = net.endpoint(member(), Some(Topic::Peers), None)?;
    let mut s = net.endpoint(member(), None, Some(Topic::Peers))?;
    // Segment 0 in part, segments 1 and 2 whole, segment 3 in part.
    for i in 0..(SEGMENT / 2) as u32 {
        p.publish(&i.to_le_bytes())?;
    }
    drain_all(&mut s);
    for i in 0..(SEGMENT * 3) as u32 {
        p.publish(&i.to_le_bytes())?;
    }
    let (mut ones, mut whole) = (0, 0);
    let handed = s.drain_segments(|d| match d {
        Drained::One(_) => ones += 1,
        Drained::Segment(seg) => whole += seg.len(),
    })?;
    assert_eq!((handed, ones, whole), (SEGMENT * 3, SEGMENT, SEGMENT * 2));
    // 500 of one publisher against a backlog of 400: one by one, the newest 400.
    for i in 0..500u32 {
        p.publish(&i.to_le_bytes())?;
    }
    let mut got = Vec::new();
    s.drain_segments(|d| match d {
        Drained::One(e) => got.push(number(e.bytes)),
        Drained::Segment(_) => panic!("a whole segment despite the overflow"),
    })?;
    assert_eq!(got, (100..500).collect::<Vec<u32>>());
    Ok(())
}

#[test]
fn overflow_drops_oldest_per_publisher() -> Result<(), Box<dyn std::error::Error>> {
    let net = LocalNetwork::new(sizing());
    let mut p = net.endpoint(member(), Some(Topic::Actions), None)?;
    let mut q = net.endpoint(member(), Some(Topic::Actions), None)?;
    let mut s = net.endpoint(member(), None, Some(Topic::Actions))?;
    for i in 0..10u8 {
        p.publish(&[i])?;
    }
    q.publish(&[100])?;
    let got: Vec<(Origin, u8)> = drain_all(&mut s).into_iter().map(|(o, m)| (o, m[0])).collect();
    let from_p: Vec<u8> = got.iter().filter(|(o, _)| *o == p.origin()).map(|x| x.1).collect();
    assert_eq!(from_p, vec![6, 7, 8, 9]);
    assert!(got.contains(&(q.origin(), 100)));
    Ok(())
}

#[test]
fn dropped_subscriber_is_removed() -> Result<(), Box<dyn std::error::Error>> {
    let net = LocalNetwork::new(sizing());
    let mut p = net.endpoint(member(), Some(Topic::Control(1)), None)?;
    let s = net.endpoint(member(), None, Some(Topic::Control(1)))?;
    assert_eq!(lock(&net.topic(Topic::Control(1)).log).cursors.len(), 1);
    drop(s);
    assert_eq!(lock(&net.topic(Topic::Control(1)).log).cursors.len(), 0);
    p.publish(b"nobody listens")?;
    Ok(())
}

/// Messages spanning many segments arrive complete and in order.
///
/// Segments every cursor passed are freed, and a subscriber lagging past the cap still gets the
/// newest messages.
#[test]
fn log_spans_segments_and_is_trimmed() -> Result<(), Box<dyn std::error::Error>> {
    let net = LocalNetwork::new(Sizing {
        agents: 2,
        max_message: 64,
        per_publisher_backlog: 100,
    });
    let mut p = net.endpoint(member(), Some(Topic::Peers), None)?;
    let mut fast = net.endpoint(member(), None, Some(Topic::Peers))?;
    let mut slow = net.endpoint(member(), None, Some(Topic::Peers))?;
    let mut got = Vec::new();
    let numbers = |e: &mut LocalEndpoint| drain_all(e).into_iter().map(|(_, m)| number(&m)).collect::<Vec<_>>();
    for i in 0..10 * SEGMENT as u32 {
        p.publish(&i.to_le_bytes())?;
        if i % 7 == 0 {
            got.extend(numbers(&mut fast));
        }
    }
    got.extend(numbers(&mut fast));
    assert_eq!(got, (0..10 * SEGMENT as u32).collect::<Vec<_>>());
    // The cap is 200 messages (backlog × agents): the slow subscriber pins at most that.
    let held = lock(&net.topic(Topic::Peers).log).segments.len();
    assert!(held * SEGMENT <= 200 + 2 * SEGMENT, "{held} segments held");
    // The newest `backlog` of the one publisher, in order.
    assert_eq!(
        numbers(&mut slow),
        (10 * SEGMENT as u32 - 100..10 * SEGMENT as u32).collect::<Vec<_>>()
    );
    drop(slow);
    for i in 0..2 * SEGMENT as u32 {
        p.publish(&i.to_le_bytes())?;
    }
    drain_all(&mut fast);
    p.publish(b"next")?;
    assert!(lock(&net.topic(Topic::Peers).log).segments.len() <= 2);
    Ok(())
}
