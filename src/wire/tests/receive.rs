//! Taking peer messages in: the outcome of decoding and then validating.
//!
//! The same outcome, but for what a receiver would throw away.

use super::*;
use crate::wire::peer::Reader;
use crate::wire::validate::validate_header;

proptest::proptest! {
    /// Taking a message in gives what decoding and then validating give.
    ///
    /// The same drop cause, or the same message, but for a digest, which keeps only the
    /// receiver's record. On digests sorted or not, with agents in the team or past it, the
    /// receiver's record in them or not, headers valid or not (version, sender, tick); on
    /// their truncations and overwritten bytes; and on an observation.
    #[test]
    fn receiving_equals_decoding_then_validating(
        agents in proptest::collection::vec(0u32..6, 0..7),
        sorted: bool,
        prefixes in proptest::collection::vec(proptest::num::u64::ANY, 7),
        sender in 0u32..5,
        version_ok in proptest::bool::weighted(0.8),
        tick in 0u64..4,
        me in 0u32..4,
        observation in proptest::bool::weighted(0.2),
        at in 0usize..200,
        byte: u8,
    ) {
        let s = Scenario::default_with(&[]).map_err(fail)?;
        let now = 2;
        let mut agents = agents;
        if sorted {
            agents.sort();
            agents.dedup();
        }
        let pairs: Vec<(u32, u64)> = agents.iter().zip(&prefixes).map(|(&a, &p)| (a, p)).collect();
        let header = Header {
            version: if version_ok { VERSION } else { VERSION + 1 },
            sender,
            seq: 3,
            tick,
            pos: Pos::new(5, 6),
        };
        let body = if observation {
            let kind = s.agents[sender as usize % s.team_size()].kind;
            let rect = Rect::around(Pos::new(5, 6), s.kinds[kind].sensor.radius as i32, 64, 64);
            PeerBody::Observation(Observation {
                agent: sender,
                kind: kind as u16,
                number: 0,
                tick,
                measurement: Measurement { pos: Pos::new(5, 6), rect, readings: vec![0.25; rect.area()], alarms: vec![], cover: vec![] },
            }.into())
        } else {
            PeerBody::Digest(VersionVector::from_pairs(&pairs))
        };
        let bytes = encode_peer(&PeerMessage { header, body }).map_err(fail)?;
        let mut changed = bytes.clone();
        let i = at % changed.len();
        changed[i] = byte;
        let cases = [bytes.clone(), bytes[..bytes.len() / 2].to_vec(), bytes[..bytes.len() - 1].to_vec(), changed];
        for b in &cases {
            let plain = decode_peer(b).and_then(|m| validate_peer(&m, &s, me, now).map(|()| m));
            match (take_in(b, &s, me, now, &|_, _| false), plain) {
                (Ok(got), Ok(want)) => {
                    proptest::prop_assert_eq!(got.header, want.header);
                    match (&got.body, &want.body) {
                        (PeerBody::Digest(g), PeerBody::Digest(w)) => {
                            proptest::prop_assert_eq!(g.len(), usize::from(w.get(me).is_some()));
                            proptest::prop_assert_eq!(g.get(me), w.get(me));
                        }
                        (g, w) => proptest::prop_assert_eq!(g, w),
                    }
                }
                (got, want) => proptest::prop_assert_eq!(got.err(), want.err()),
            }
        }
    }
}

/// One observation of a repair for the property below.
///
/// Its agent (the sender or not), its number, and what may be wrong with it (nothing, a
/// reading, its alarms, its footprint, its tick).
fn repair_observation(s: &Scenario, sender: u32, (other, number, flaw, at): (bool, u64, u8, usize)) -> Observation {
    let agent = if other {
        (sender + 1) % s.team_size() as u32
    } else {
        sender
    };
    let kind = s.agents[agent as usize].kind;
    let pos = Pos::new(5 + number as i32, 6);
    let mut rect = Rect::around(pos, s.kinds[kind].sensor.radius as i32, 64, 64);
    let mut readings = vec![0.25; rect.area()];
    let mut alarms = vec![1, 3];
    let mut tick = 1;
    match flaw {
        1 => {
            let i = at % readings.len();
            readings[i] = f32::NAN;
        }
        2 => alarms = vec![3, 3],
        3 => alarms = vec![1, rect.area() as u32],
        4 => rect.x1 = i32::MAX,
        5 => rect.x0 = i32::MIN,
        6 => tick = 9,
        7 => {
            readings.pop();
        }
        _ => {}
    }
    Observation {
        agent,
        kind: kind as u16,
        number,
        tick,
        measurement: Measurement {
            pos,
            rect,
            readings,
            alarms,
            cover: Vec::new(),
        },
    }
}

proptest::proptest! {
    /// Taking a repair in leaves out only the sender's own observations the receiver has.
    ///
    /// It gives what decoding and then validating give, the same drop cause first, but
    /// without those observations; and a repair whose index lists only those is an empty one
    /// once its header checks out. On
    /// repairs of any length (none and past the limit too), with observations of the sender
    /// or another agent, known or not, sound or with a bad reading, bad alarms, a hostile
    /// footprint or a future tick; on their truncations and overwritten bytes.
    #[test]
    fn receiving_a_repair_leaves_out_only_what_the_receiver_has(
        items in proptest::collection::vec(
            (proptest::bool::weighted(0.1), 0u64..6, proptest::prop_oneof![6 => proptest::strategy::Just(0u8), 4 => 1u8..8], 0usize..300),
            0..5,
        ),
        too_many: bool,
        known_mask: u8,
        sender in 0u32..4,
        at in 0usize..4000,
        byte: u8,
    ) {
        let s = Scenario::default_with(&[]).map_err(fail)?;
        let (me, now) = (sender ^ 1, 2);
        let mut obs: Vec<Observation> = items.iter().map(|&i| repair_observation(&s, sender, i)).collect();
        if too_many {
            let first = obs.first().cloned();
            obs.extend(first.into_iter().cycle().take(MAX_REPAIR));
        }
        let header = Header { version: VERSION, sender, seq: 3, tick: 1, pos: Pos::new(5, 6) };
        let known = |a: u32, n: u64| (known_mask >> ((n + u64::from(a)) % 8)) & 1 == 1;
        let bytes = encode_peer(&PeerMessage { header, body: PeerBody::Repair(obs.into_iter().map(Into::into).collect()) }).map_err(fail)?;
        let mut changed = bytes.clone();
        let i = at % changed.len();
        changed[i] = byte;
        let cases = [bytes.clone(), bytes[..bytes.len() / 2].to_vec(), bytes[..bytes.len() - 1].to_vec(), changed];
        for b in &cases {
            // The index, read on its own: a receiver that has every observation it lists checks
            // the header and reads no further.
            let mut r = Reader::new(b);
            if let (Ok(h), Ok(2), Ok(index)) = (r.header(), r.variant(), r.repair_index()) {
                if (1..=MAX_REPAIR).contains(&index.len()) && index.iter().all(|&n| known(h.sender, n)) {
                    let want = validate_header(&h, &s, me, now).map(|()| PeerMessage { header: h, body: PeerBody::Repair(Vec::new()) });
                    proptest::prop_assert_eq!(take_in(b, &s, me, now, &known), want);
                    continue;
                }
            }
            let plain = decode_peer(b).and_then(|m| validate_peer(&m, &s, me, now).map(|()| m));
            match (take_in(b, &s, me, now, &known), plain) {
                (Ok(got), Ok(mut want)) => {
                    if let PeerBody::Repair(obs) = &mut want.body {
                        obs.retain(|o| !(o.agent == want.header.sender && known(o.agent, o.number)));
                    }
                    proptest::prop_assert_eq!(got, want);
                }
                (got, want) => proptest::prop_assert_eq!(got.err(), want.err()),
            }
        }
    }
}

/// A summary's verdict, made once for all its receivers, comes after each one's header checks.
///
/// A sound one is taken in, one with a negative precision is non-finite, and one from outside
/// the team, or from the receiver itself, is an unknown sender whatever its rows hold.
#[test]
fn a_summary_is_checked_after_its_header_for_every_receiver() -> Result<(), Box<dyn std::error::Error>> {
    let s = Scenario::default_with(&[])?;
    let w = s.config.world.width;
    let summary = |sender: u32, first: i64| {
        let header = Header {
            version: VERSION,
            sender,
            seq: 3,
            tick: 1,
            pos: Pos::new(5, 6),
        };
        let mut prec = vec![1i64; 2 * w];
        prec[0] = first;
        encode_peer(&PeerMessage {
            header,
            body: PeerBody::Summary {
                covers: 4,
                rows: [2, 4],
                prec,
                info: vec![0; 2 * w],
                evidence: vec![0; 2 * w],
                decoy: vec![0; 2 * w],
            },
        })
    };
    let none = |_: u32, _: u64| false;
    assert!(matches!(
        take_in(&summary(1, 1)?, &s, 0, 2, &none).map(|m| m.body),
        Ok(PeerBody::Summary { covers: 4, .. })
    ));
    assert_eq!(
        take_in(&summary(1, -1)?, &s, 0, 2, &none).err(),
        Some(DropCause::NonFinite)
    );
    // Decoy evidence comes exactly when the world has decoys.
    let plain = Scenario::default_with(&["world.decoys=0".to_string()])?;
    assert_eq!(take_in(&summary(1, 1)?, &plain, 0, 2, &none).err(), Some(DropCause::OutOfRange));
    for (sender, bad) in [(42, 1), (42, -1), (0, -1)] {
        assert_eq!(
            take_in(&summary(sender, bad)?, &s, 0, 2, &none).err(),
            Some(DropCause::UnknownSender),
            "sender {sender}"
        );
    }
    Ok(())
}

/// A repair's index must list its observations' numbers in order.
///
/// One that lists others does not decode. A receiver that has every observation the index
/// lists reads no further, so the same repair is an empty one for it.
#[test]
fn a_repair_index_must_match_its_observations() -> Result<(), Box<dyn std::error::Error>> {
    let s = Scenario::default_with(&[])?;
    let (sender, me, now) = (0u32, 1u32, 2u64);
    let obs: Vec<std::sync::Arc<Observation>> = (0..3)
        .map(|n| repair_observation(&s, sender, (false, n, 0, 0)).into())
        .collect();
    let header = Header {
        version: VERSION,
        sender,
        seq: 3,
        tick: 1,
        pos: Pos::new(5, 6),
    };
    let bytes = encode_peer(&PeerMessage {
        header,
        body: PeerBody::Repair(obs.clone()),
    })?;
    let none = |_: u32, _: u64| false;
    assert_eq!(
        take_in(&bytes, &s, me, now, &none).map_err(|c| format!("{c:?}"))?,
        PeerMessage {
            header,
            body: PeerBody::Repair(obs)
        }
    );
    // The index is the header, the variant, then the count and the numbers 0, 1, 2 (a byte
    // each).
    let prefix = [header_bytes(header)?, vec![2, 3, 0, 1, 2]].concat();
    assert!(bytes.starts_with(&prefix));
    let mut forged = bytes.clone();
    forged[prefix.len() - 1] = 5;
    assert_eq!(decode_peer(&forged).err(), Some(DropCause::Malformed));
    assert_eq!(take_in(&forged, &s, me, now, &none).err(), Some(DropCause::Malformed));
    let all = |_: u32, _: u64| true;
    assert_eq!(
        take_in(&forged, &s, me, now, &all).map_err(|c| format!("{c:?}"))?,
        PeerMessage {
            header,
            body: PeerBody::Repair(Vec::new())
        }
    );
    Ok(())
}

/// A reading that is NaN, infinite or beyond ±`MAX_READING` makes its observation non-finite.
///
/// That holds wherever it sits; `±MAX_READING` itself is accepted.
#[test]
fn readings_must_be_finite_and_bounded() -> Result<(), Box<dyn std::error::Error>> {
    let s = Scenario::default_with(&[])?;
    let agent = 1u32;
    let kind = s.agents[agent as usize].kind;
    let (w, h) = (s.config.world.width, s.config.world.height);
    let pos = Pos::new(20, 20);
    let rect = Rect::around(pos, s.kinds[kind].sensor.radius as i32, w, h);
    let obs = |readings: Vec<f32>| Observation {
        agent,
        kind: kind as u16,
        number: 0,
        tick: 0,
        measurement: Measurement {
            pos,
            rect,
            readings,
            alarms: vec![],
            cover: Vec::new(),
        },
    };
    let n = rect.area();
    assert_eq!(validate_observation(&obs(vec![0.5; n]), &s, 1), Ok(()));
    for at in [0, n / 2, n - 1] {
        for bad in [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            MAX_READING * 1.001,
            -MAX_READING * 1.001,
        ] {
            let mut r = vec![0.5; n];
            r[at] = bad;
            assert_eq!(
                validate_observation(&obs(r), &s, 1),
                Err(DropCause::NonFinite),
                "{bad} at {at}"
            );
        }
        let mut r = vec![0.5; n];
        r[at] = -MAX_READING;
        assert_eq!(validate_observation(&obs(r), &s, 1), Ok(()));
    }
    Ok(())
}

/// Cover runs are taken only where the agents learn the canopy from readings, and only whole
/// runs inside the footprint; an observation with them round-trips, alone or in a repair.
#[test]
fn cover_runs_are_taken_only_where_the_canopy_is_learnt() -> Result<(), Box<dyn std::error::Error>> {
    let learnt = Scenario::default_with(&["world.canopy.known=false".to_string()])?;
    let known = Scenario::default_with(&[])?;
    let kind = learnt.agents[1].kind;
    let rect = Rect::around(Pos::new(5, 6), learnt.kinds[kind].sensor.radius as i32, 64, 64);
    let area = rect.area() as u32;
    let msg = |cover: Vec<u32>, repair: bool| {
        let o = std::sync::Arc::new(Observation {
            agent: 1,
            kind: kind as u16,
            number: 0,
            tick: 1,
            measurement: Measurement { pos: Pos::new(5, 6), rect, readings: vec![0.25; rect.area()], alarms: vec![2], cover },
        });
        let header = Header { version: VERSION, sender: 1, seq: 3, tick: 1, pos: Pos::new(5, 6) };
        let body = if repair { PeerBody::Repair(vec![o]) } else { PeerBody::Observation(o) };
        PeerMessage { header, body }
    };
    let none = |_: u32, _: u64| false;
    for repair in [false, true] {
        let sound = msg(vec![0, 3, 10, area], repair);
        let bytes = encode_peer(&sound)?;
        assert_eq!(decode_peer(&bytes).as_ref(), Ok(&sound));
        assert_eq!(take_in(&bytes, &learnt, 0, 2, &none).map(|m| m.body), Ok(sound.body.clone()));
        assert_eq!(take_in(&bytes, &known, 0, 2, &none).err(), Some(DropCause::OutOfRange), "repair {repair}");
        for bad in [vec![0, 3, 10], vec![3, 3], vec![4, 2], vec![0, area + 1]] {
            let bytes = encode_peer(&msg(bad.clone(), repair))?;
            assert_eq!(take_in(&bytes, &learnt, 0, 2, &none).err(), Some(DropCause::OutOfRange), "{bad:?}");
        }
    }
    // Without cover runs an observation keeps variant 0, and with them it is variant 6.
    let variant = |m: &PeerMessage| -> Result<u32, DropCause> {
        let bytes = encode_peer(m).map_err(|_| DropCause::Malformed)?;
        let mut r = Reader::new(&bytes);
        r.header()?;
        r.variant()
    };
    assert_eq!(variant(&msg(vec![], false)), Ok(0));
    assert_eq!(variant(&msg(vec![0, 3], false)), Ok(6));
    assert_eq!(variant(&msg(vec![0, 3], true)), Ok(7));
    Ok(())
}
