//! The peer layout: fixed bytes for each body, round trips, and hostile input.

use std::sync::Arc;

use proptest::collection::vec;
use proptest::prelude::*;

use super::*;
use crate::ownership::Claims;

/// The header of the fixed messages, each field past its one-byte form.
const FIXED_HEADER: Header = Header {
    version: VERSION,
    sender: 300,
    seq: 70_000,
    tick: 1 << 33,
    pos: Pos::new(-3, 200),
};

/// The bytes of [`FIXED_HEADER`].
///
/// Version; sender 300 (a tag and 2 bytes); seq 70,000 (a tag and 4); tick 2³³ (a tag and 8);
/// x −3 and y 200, zigzagged to 5 and 400.
const HEADER_BYTES: [u8; 22] = [
    crate::wire::VERSION, // the protocol version
    251, 44, 1, //
    252, 112, 17, 1, 0, //
    253, 0, 0, 0, 0, 2, 0, 0, 0, //
    5, 251, 144, 1,
];

/// An observation of the fixed messages, with a NaN reading that has a payload.
fn fixed_observation(number: u64) -> Observation {
    Observation {
        agent: 300,
        kind: 1,
        number,
        tick: 251,
        measurement: Measurement {
            pos: Pos::new(-3, 200),
            rect: Rect {
                x0: -4,
                y0: 199,
                x1: -2,
                y1: 201,
            },
            readings: vec![0.5, -1.0, 0.25, f32::from_bits(0x7fc0_0001)],
            alarms: vec![0, 3, 70_000],
            cover: Vec::new(),
        },
    }
}

/// The bytes of [`fixed_observation`], given those of its number.
///
/// Agent, kind; the number; tick 251; pos; rect; a 16-byte block of readings; three alarms.
fn observation_bytes(number: &[u8]) -> Vec<u8> {
    let mut b = vec![251, 44, 1, 1];
    b.extend_from_slice(number);
    b.extend_from_slice(&[251, 251, 0, 5, 251, 144, 1]);
    b.extend_from_slice(&[7, 251, 142, 1, 3, 251, 146, 1]);
    b.extend_from_slice(&[16, 0, 0, 0, 63, 0, 0, 128, 191, 0, 0, 128, 62, 1, 0, 192, 127]);
    b.extend_from_slice(&[3, 0, 3, 252, 112, 17, 1, 0]);
    b
}

/// One message of each body kind, and its bytes.
///
/// The bytes are those bincode 2 wrote through serde up to wire version 4, so that sizes and
/// byte counts stay where they were.
fn fixed() -> Vec<(&'static str, PeerMessage, Vec<u8>)> {
    let with_header = |body: &[&[u8]]| {
        let mut b = HEADER_BYTES.to_vec();
        for part in body {
            b.extend_from_slice(part);
        }
        b
    };
    let at = |body| PeerMessage {
        header: FIXED_HEADER,
        body,
    };
    vec![
        (
            "observation",
            at(PeerBody::Observation(fixed_observation(7).into())),
            with_header(&[&[0], &observation_bytes(&[7])]),
        ),
        (
            "digest",
            at(PeerBody::Digest(VersionVector::from_pairs(&[(0, 3), (300, u64::MAX)]))),
            with_header(&[
                &[1, 24],
                &[0, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0],
                &[44, 1, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255],
            ]),
        ),
        (
            "repair",
            at(PeerBody::Repair(vec![
                fixed_observation(7).into(),
                fixed_observation(256).into(),
            ])),
            with_header(&[
                // The index: numbers 7 and 256; then the two observations.
                &[2, 2, 7, 251, 0, 1, 2],
                &observation_bytes(&[7]),
                &observation_bytes(&[251, 0, 1]),
            ]),
        ),
        (
            "claims",
            at(PeerBody::Claims(Claims {
                agent: 300,
                kind: 1,
                tick: 251,
                tiles: vec![(0, 0.5), (65_536, 2.0)],
            })),
            with_header(&[
                &[3, 251, 44, 1, 1, 251, 251, 0, 2],
                &[0, 0, 0, 0, 63],
                &[252, 0, 0, 1, 0, 0, 0, 0, 64],
            ]),
        ),
        (
            "summary",
            at(PeerBody::Summary {
                covers: 251,
                rows: [2, 70_000],
                prec: vec![0, 1, -1, i64::MAX],
                info: vec![-200, i64::MIN],
                evidence: vec![],
                decoy: vec![],
            }),
            with_header(&[
                &[4, 251, 251, 0, 2, 252, 112, 17, 1, 0],
                &[4, 0, 2, 1, 253, 254, 255, 255, 255, 255, 255, 255, 255],
                &[2, 251, 143, 1, 253, 255, 255, 255, 255, 255, 255, 255, 255],
                &[0],
            ]),
        ),
    ]
}

/// Every `f32` a message holds, as bits (NaNs are not equal to themselves).
fn floats(m: &PeerMessage) -> Vec<u32> {
    let obs = |o: &Observation| o.measurement.readings.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
    match &m.body {
        PeerBody::Observation(o) => obs(o),
        PeerBody::Repair(all) => all.iter().flat_map(|o| obs(o)).collect(),
        PeerBody::Claims(b) => b.tiles.iter().map(|p| p.1.to_bits()).collect(),
        PeerBody::Digest(_) | PeerBody::Summary { .. } => Vec::new(),
    }
}

/// The message with every `f32` set to zero, so that the rest compares with `==`.
fn without_floats(m: &PeerMessage) -> PeerMessage {
    let zero = |o: &Observation| {
        let mut o = o.clone();
        o.measurement.readings.iter_mut().for_each(|r| *r = 0.0);
        Arc::new(o)
    };
    let body = match &m.body {
        PeerBody::Observation(o) => PeerBody::Observation(zero(o)),
        PeerBody::Repair(all) => PeerBody::Repair(all.iter().map(|o| zero(o)).collect()),
        PeerBody::Claims(b) => PeerBody::Claims(Claims {
            tiles: b.tiles.iter().map(|&(t, _)| (t, 0.0)).collect(),
            ..b.clone()
        }),
        other => other.clone(),
    };
    PeerMessage { header: m.header, body }
}

/// A message of each body kind encodes to its fixed bytes, and those bytes decode to it.
#[test]
fn each_body_encodes_to_its_fixed_bytes() -> Result<(), Box<dyn std::error::Error>> {
    for (name, m, bytes) in fixed() {
        assert_eq!(encode_peer(&m)?, bytes, "{name}");
        let back = decode_peer(&bytes).map_err(|c| format!("{name}: {c:?}"))?;
        assert_eq!(floats(&back), floats(&m), "{name}");
        assert_eq!(without_floats(&back), without_floats(&m), "{name}");
    }
    Ok(())
}

/// Values that take each varint width: one byte, the 2-, 4- and 8-byte forms.
fn u64s() -> impl Strategy<Value = u64> {
    prop_oneof![
        0u64..=250,
        251u64..=65_535,
        65_536u64..=u64::from(u32::MAX),
        any::<u64>()
    ]
}

fn u32s() -> impl Strategy<Value = u32> {
    prop_oneof![0u32..=250, 251u32..=65_535, any::<u32>()]
}

fn u16s() -> impl Strategy<Value = u16> {
    prop_oneof![0u16..=250, any::<u16>()]
}

fn i32s() -> impl Strategy<Value = i32> {
    prop_oneof![-125i32..=125, -40_000i32..40_000, any::<i32>()]
}

fn i64s() -> impl Strategy<Value = i64> {
    prop_oneof![-125i64..=125, any::<i32>().prop_map(i64::from), any::<i64>()]
}

/// Any `f32` bit pattern, NaNs with payloads included.
fn f32s() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

fn headers() -> impl Strategy<Value = Header> {
    (any::<u8>(), u32s(), u64s(), u64s(), i32s(), i32s()).prop_map(|(version, sender, seq, tick, x, y)| Header {
        version,
        sender,
        seq,
        tick,
        pos: Pos::new(x, y),
    })
}

fn observations() -> impl Strategy<Value = Observation> {
    (
        (u32s(), u16s(), u64s(), u64s()),
        proptest::array::uniform6(i32s()),
        vec(f32s(), 0..40),
        vec(u32s(), 0..12),
        proptest::prop_oneof![proptest::strategy::Just(Vec::new()), vec(u32s(), 1..6)],
    )
        .prop_map(|((agent, kind, number, tick), c, readings, alarms, cover)| Observation {
            agent,
            kind,
            number,
            tick,
            measurement: Measurement {
                pos: Pos::new(c[0], c[1]),
                rect: Rect {
                    x0: c[2],
                    y0: c[3],
                    x1: c[4],
                    y1: c[5],
                },
                readings,
                alarms,
                cover,
            },
        })
}

fn bodies() -> impl Strategy<Value = PeerBody> {
    prop_oneof![
        observations().prop_map(|o| PeerBody::Observation(o.into())),
        vec((u32s(), u64s()), 0..20).prop_map(|p| PeerBody::Digest(VersionVector::from_pairs(&p))),
        vec(observations(), 0..4).prop_map(|v| PeerBody::Repair(v.into_iter().map(Arc::new).collect())),
        (u32s(), u16s(), u64s(), vec((u32s(), f32s()), 0..20)).prop_map(|(agent, kind, tick, tiles)| PeerBody::Claims(
            Claims {
                agent,
                kind,
                tick,
                tiles
            }
        )),
        (
            u64s(),
            u32s(),
            u32s(),
            vec(i64s(), 0..20),
            vec(i64s(), 0..20),
            vec(i64s(), 0..20),
            vec(i64s(), 0..20)
        )
            .prop_map(|(covers, r0, r1, prec, info, evidence, decoy)| PeerBody::Summary {
                covers,
                rows: [r0, r1],
                prec,
                info,
                evidence,
                decoy,
            }),
    ]
}

fn messages() -> impl Strategy<Value = PeerMessage> {
    (headers(), bodies()).prop_map(|(header, body)| PeerMessage { header, body })
}

proptest! {
    /// A message decodes from its encoding to itself.
    ///
    /// Every field is the same, every `f32` to its bits, and it re-encodes to the same bytes.
    #[test]
    fn decoding_an_encoding_gives_the_message(m in messages()) {
        let bytes = encode_peer(&m).map_err(fail)?;
        let back = decode_peer(&bytes).map_err(|c| fail(format!("{c:?}")))?;
        prop_assert_eq!(floats(&back), floats(&m));
        prop_assert_eq!(without_floats(&back), without_floats(&m));
        prop_assert_eq!(encode_peer(&back).map_err(fail)?, bytes);
    }

    /// Every truncation of a message, and the message with bytes appended, is malformed.
    ///
    /// A byte overwritten or replaced by a wide varint gives a message or a malformed one,
    /// never a panic; and whatever decodes re-encodes to a message that decodes to the same.
    #[test]
    fn truncated_lengthened_and_overwritten_messages_are_malformed_or_decode(
        m in messages(),
        tail in vec(any::<u8>(), 1..4),
        at in any::<proptest::sample::Index>(),
        byte in prop_oneof![any::<u8>(), 250u8..=255],
    ) {
        let bytes = encode_peer(&m).map_err(fail)?;
        for n in 0..bytes.len() {
            prop_assert_eq!(decode_peer(&bytes[..n]).err(), Some(DropCause::Malformed), "cut at {}", n);
        }
        let mut longer = bytes.clone();
        longer.extend_from_slice(&tail);
        prop_assert_eq!(decode_peer(&longer).err(), Some(DropCause::Malformed));
        let i = at.index(bytes.len());
        let mut changed = bytes.clone();
        changed[i] = byte;
        let mut wide = bytes.clone();
        wide.splice(i..=i, [253, 0, 0, 1, 0, 0, 0, 0, 0]);
        for b in [changed, wide] {
            match decode_peer(&b) {
                Ok(m) => {
                    let again = encode_peer(&m).map_err(fail)?;
                    let back = decode_peer(&again).map_err(|c| fail(format!("{c:?}")))?;
                    prop_assert_eq!(without_floats(&back), without_floats(&m));
                }
                Err(c) => prop_assert_eq!(c, DropCause::Malformed),
            }
        }
    }

    /// No byte string makes a decoder panic.
    ///
    /// Nor does the peer decoder answer anything but a message or malformed bytes.
    #[test]
    fn decoding_random_bytes_never_panics(
        bytes in vec(any::<u8>(), 0..512),
        head in (u32s(), u64s(), 0u32..6),
    ) {
        let s = Scenario::default_with(&[]).map_err(fail)?;
        // Bare bytes, and the same after a header and a body variant.
        let (sender, seq, variant) = head;
        let mut headed = header_bytes(Header { sender, seq, ..header(1) }).map_err(fail)?;
        headed.push(variant as u8);
        headed.extend_from_slice(&bytes);
        for b in [&bytes, &headed] {
            prop_assert!(!matches!(decode_peer(b), Err(c) if c != DropCause::Malformed));
            let _ = receive_peer(b, &s, 0, 3, &|_, _| false);
            let _ = receive_peer(b, &s, 0, 3, &|_, _| true);
            let _ = peek_header(&b[..b.len().min(HEAD)], b, &s, 0, 3);
            let _ = decode::<Action>(b);
            let _ = decode::<Control>(b);
        }
    }
}

/// A varint whose tag is wider than its type is malformed.
///
/// So are the reserved tags 254 and 255, and an unknown body variant; a longer form than
/// needed is taken.
#[test]
fn varint_tags_must_fit_their_type() -> Result<(), Box<dyn std::error::Error>> {
    let (_, m, bytes) = fixed().swap_remove(0);
    assert!(decode_peer(&bytes).is_ok());
    let h = HEADER_BYTES.len();
    // The sender (a `u32`) at byte 1, in 2 bytes: the 8-byte form is refused, the 4-byte one
    // taken; so is a 4-byte sender of 5.
    let sender = |form: &[u8]| [&bytes[..1], form, &bytes[4..]].concat();
    assert_eq!(
        decode_peer(&sender(&[253, 44, 1, 0, 0, 0, 0, 0, 0])).err(),
        Some(DropCause::Malformed)
    );
    let wider = decode_peer(&sender(&[252, 44, 1, 0, 0])).map_err(|c| format!("{c:?}"))?;
    assert_eq!(wider.header, m.header);
    let five = decode_peer(&sender(&[252, 5, 0, 0, 0])).map_err(|c| format!("{c:?}"))?;
    assert_eq!(five.header.sender, 5);
    // The observation's kind (a `u16`, one byte at h + 4): a 2-byte form taken, a 4-byte one
    // refused.
    let kind = |form: &[u8]| [&bytes[..h + 4], form, &bytes[h + 5..]].concat();
    assert!(decode_peer(&kind(&[251, 1, 0])).is_ok());
    assert_eq!(decode_peer(&kind(&[252, 1, 0, 0, 0])).err(), Some(DropCause::Malformed));
    for tag in [254, 255] {
        assert_eq!(decode_peer(&sender(&[tag, 44, 1])).err(), Some(DropCause::Malformed));
    }
    for variant in [5, 250] {
        let mut b = bytes.clone();
        b[h] = variant;
        assert_eq!(decode_peer(&b).err(), Some(DropCause::Malformed), "variant {variant}");
    }
    Ok(())
}

/// A length whose items cannot fit in the bytes left is malformed.
///
/// It is refused before anything is allocated for it; only a message of more than
/// [`MAX_MESSAGE`] bytes is oversized.
#[test]
fn lengths_past_the_bytes_left_are_malformed() -> Result<(), Box<dyn std::error::Error>> {
    let start = header_bytes(header(1))?;
    let with = |body: &[u8]| [&start[..], body].concat();
    // A digest block of 2⁴⁰ bytes, readings of 2²⁴ bytes, 2⁶⁰ alarms, a repair of a million
    // observations, and two bids (5 bytes each at the least) in 7 bytes.
    let huge = [
        with(&[1, 253, 0, 0, 0, 0, 0, 1, 0, 0]),
        with(&[0, 1, 0, 1, 1, 2, 2, 0, 0, 2, 2, 252, 0, 0, 0, 1]),
        with(&[0, 1, 0, 1, 1, 2, 2, 0, 0, 2, 2, 0, 253, 0, 0, 0, 0, 0, 0, 0, 16]),
        with(&[2, 0, 252, 64, 66, 15, 0]),
        with(&[3, 1, 0, 1, 2, 7, 7, 7, 7, 7, 7, 7]),
    ];
    for (i, b) in huge.iter().enumerate() {
        assert_eq!(decode_peer(b).err(), Some(DropCause::Malformed), "case {i}");
        let s = Scenario::default_with(&[])?;
        assert_eq!(
            receive_peer(b, &s, 0, 3, &|_, _| true).err(),
            Some(DropCause::Malformed),
            "case {i}"
        );
    }
    assert_eq!(decode_peer(&vec![0u8; MAX_MESSAGE + 1]), Err(DropCause::Oversized));
    // A length prefix claiming a huge vector must not allocate or panic.
    assert!(decode_peer(&[0u8, 1, 3, 2, 0xfc, 0xff, 0xff, 0xff, 0x7f]).is_err());
    Ok(())
}

/// The size limit is on the message's bytes alone.
///
/// One that fits decodes however many items it holds (and validation judges them), and
/// [`encode_peer`] refuses one that does not fit.
#[test]
fn the_limit_is_the_message_bytes() -> Result<(), Box<dyn std::error::Error>> {
    let s = Scenario::default_with(&[])?;
    let kind = s.agents[1].kind;
    let pos = Pos::new(20, 20);
    let rect = Rect::around(pos, s.kinds[kind].sensor.radius as i32, 64, 64);
    let observation = |alarms: Vec<u32>| PeerMessage {
        header: Header { tick: 2, ..header(1) },
        body: PeerBody::Observation(
            Observation {
                agent: 1,
                kind: kind as u16,
                number: 0,
                tick: 2,
                measurement: Measurement {
                    pos,
                    rect,
                    readings: vec![0.25; rect.area()],
                    alarms,
                    cover: Vec::new(),
                },
            }
            .into(),
        ),
    };
    let sound = encode_peer(&observation(vec![1, 3]))?;
    assert!(receive_peer(&sound, &s, 0, 3, &|_, _| false).is_ok());
    // Thirty thousand one-byte alarms, not increasing.
    let many = observation(vec![7; 30_000]);
    let bytes = encode_peer(&many)?;
    assert!(bytes.len() < MAX_MESSAGE);
    assert_eq!(decode_peer(&bytes).map(|d| d == many), Ok(true));
    assert_eq!(
        receive_peer(&bytes, &s, 0, 3, &|_, _| false).err(),
        Some(DropCause::OutOfRange)
    );
    // A digest that fills the message exactly (header 6 bytes, variant 1, length 5), naming
    // agents past the team; one more record does not fit.
    let digest = |records: u32| PeerMessage {
        header: header(1),
        body: PeerBody::Digest(VersionVector::from_pairs(
            &(0..records).map(|a| (a, 1)).collect::<Vec<_>>(),
        )),
    };
    let fit = ((MAX_MESSAGE - 12) / 12) as u32;
    let full = digest(fit);
    let bytes = encode_peer(&full)?;
    assert_eq!(bytes.len(), MAX_MESSAGE);
    assert_eq!(decode_peer(&bytes).map(|d| d == full), Ok(true));
    assert_eq!(
        receive_peer(&bytes, &s, 0, 3, &|_, _| false).err(),
        Some(DropCause::OutOfRange)
    );
    assert_eq!(encode_peer(&digest(fit + 1)), Err(WireError::TooLarge));
    Ok(())
}

/// A digest block of partial records, or readings of partial `f32`s, is malformed.
#[test]
fn partial_records_and_readings_are_malformed() -> Result<(), Box<dyn std::error::Error>> {
    let mut m = msg();
    m.body = PeerBody::Digest(VersionVector::from_pairs(&[(0, 3), (2, u64::MAX), (u32::MAX, 0)]));
    let b = encode_peer(&m)?;
    assert_eq!(decode_peer(&b), Ok(m.clone()));
    // Drop one byte from the block and fix up its length prefix (one byte: 36 → 35).
    let at = b.len() - 37;
    assert_eq!(b[at], 36);
    let mut cut = b.clone();
    cut[at] = 35;
    cut.pop();
    assert_eq!(decode_peer(&cut), Err(DropCause::Malformed));
    // The same with msg()'s readings: 64 bytes, then two alarms (3 bytes).
    let b = encode_peer(&msg())?;
    let at = b.len() - 3 - 64 - 1;
    assert_eq!(b[at], 64);
    let mut cut = b.clone();
    cut[at] = 63;
    cut.remove(at + 1);
    assert_eq!(decode_peer(&cut), Err(DropCause::Malformed));
    Ok(())
}
