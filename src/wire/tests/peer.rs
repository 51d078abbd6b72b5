//! The hand reader of peer messages, against the codec.

use super::*;
use crate::wire::digest::RECORD;
use crate::wire::peer::Reader;

/// The header at the front of `bytes`, read by hand.
fn read_header(bytes: &[u8]) -> Option<Header> {
    Reader::new(bytes).header().ok()
}

#[test]
fn round_trip() -> Result<(), Box<dyn std::error::Error>> {
    let m = msg();
    let b = encode(&m)?;
    assert_eq!(decode::<PeerMessage>(&b), Ok(m));
    Ok(())
}

/// A digest round-trips as its byte block; a block that is not whole pairs is malformed.
#[test]
fn digest_round_trips_and_partial_pairs_are_malformed() -> Result<(), Box<dyn std::error::Error>> {
    let mut m = msg();
    m.body = PeerBody::Digest(VersionVector::from_pairs(&[(0, 3), (2, u64::MAX), (u32::MAX, 0)]));
    let b = encode(&m)?;
    assert_eq!(decode::<PeerMessage>(&b), Ok(m.clone()));
    // Drop one byte from the block and fix up its length prefix (one byte: 36 → 35).
    let at = b.iter().rposition(|&x| x == 36).ok_or("length prefix")?;
    let mut cut = b.clone();
    cut[at] = 35;
    cut.pop();
    assert_eq!(decode::<PeerMessage>(&cut), Err(DropCause::Malformed));
    Ok(())
}

#[test]
fn truncated_trailing_and_garbage_bytes_are_malformed() -> Result<(), Box<dyn std::error::Error>> {
    let b = encode(&msg())?;
    for cut in [0, 1, b.len() / 2, b.len() - 1] {
        assert!(decode::<PeerMessage>(&b[..cut]).is_err(), "cut at {cut}");
    }
    let mut longer = b.clone();
    longer.push(0);
    assert_eq!(decode::<PeerMessage>(&longer), Err(DropCause::Malformed));
    assert_eq!(
        decode::<PeerMessage>(&vec![0u8; MAX_MESSAGE + 1]),
        Err(DropCause::Oversized)
    );
    // A length prefix claiming a huge vector must not allocate or panic.
    let huge = [0u8, 1, 3, 2, 0xfc, 0xff, 0xff, 0xff, 0x7f];
    assert!(decode::<PeerMessage>(&huge).is_err());
    Ok(())
}

proptest::proptest! {
    /// No byte string makes the decoder panic.
    #[test]
    fn decoding_random_bytes_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..512)) {
        let _ = decode::<PeerMessage>(&bytes);
        let _ = decode::<Action>(&bytes);
        let _ = decode::<Control>(&bytes);
    }
}

proptest::proptest! {
    /// The header reader accepts exactly what the codec decodes, with the same value.
    ///
    /// On encoded headers of any field values, on every truncation of them, and on them with
    /// any byte overwritten.
    #[test]
    fn header_reader_agrees_with_the_codec(
        version: u8,
        sender: u32,
        seq: u64,
        tick: u64,
        x: i32,
        y: i32,
        small in proptest::bool::ANY,
        at in 0usize..40,
        byte: u8,
    ) {
        let (seq, tick) = if small { (seq % 300, tick % 70_000) } else { (seq, tick) };
        let h = Header { version, sender, seq, tick, pos: Pos::new(x, y) };
        let codec = |b: &[u8]| {
            bincode::serde::borrow_decode_from_slice::<Header, _>(b, config()).ok().map(|(h, _)| h)
        };
        let mut bytes = encode(&h).map_err(fail)?;
        bytes.extend_from_slice(b"body");
        proptest::prop_assert_eq!(read_header(&bytes), Some(h));
        for n in 0..bytes.len() {
            proptest::prop_assert_eq!(read_header(&bytes[..n]), codec(&bytes[..n]), "truncated to {}", n);
        }
        let i = at % bytes.len();
        bytes[i] = byte;
        proptest::prop_assert_eq!(read_header(&bytes), codec(&bytes), "byte {} set to {}", i, byte);
    }
}

proptest::proptest! {
    /// The peer reader gives what the codec gives, value or drop cause.
    ///
    /// On encoded observations, digests and repairs of any field values, on their
    /// truncations, on them with a byte overwritten (tags and length prefixes included) or
    /// with bytes appended. Long alarm lists, a long readings block and a message-filling digest go past the
    /// codec's limit accounting, and a length prefix is overwritten with an 8-byte length.
    #[test]
    fn peer_reader_agrees_with_the_codec(
        sender: u32,
        seq: u64,
        agent: u32,
        kind: u16,
        number: u64,
        x: i32,
        rect in proptest::array::uniform4(-300i32..300),
        readings in proptest::collection::vec(proptest::num::f32::ANY, 0..40),
        alarms in proptest::collection::vec(proptest::num::u32::ANY, 0..12),
        long in 0usize..4,
        body_kind in 0usize..3,
        at in 0usize..400,
        byte in proptest::prop_oneof![proptest::num::u8::ANY, 250u8..=255],
        tail in proptest::collection::vec(proptest::num::u8::ANY, 1..4),
    ) {
        let fail = |e: WireError| proptest::test_runner::TestCaseError::fail(e.to_string());
        // A long list of one-byte alarms: within the byte limit, past the claimed-bytes one
        // (4 claimed per alarm) for the largest.
        let alarms = match long {
            1 => vec![7; 9_000],
            2 => vec![7; 30_000],
            3 => Vec::new(),
            _ => alarms,
        };
        // Readings that fill the message, with one-byte fields around them: within the byte
        // limit, and past the claimed one (87 bytes are claimed before the block).
        let readings = if long == 3 { vec![0.5; 24_555] } else { readings };
        let (sender, seq, agent, kind, number, x, rect) =
            if long >= 2 { (1, 2, 3, 1, 4, 5, [1, 2, 3, 4]) } else { (sender, seq, agent, kind, number, x, rect) };
        let header = Header { version: VERSION, sender, seq, tick: seq % 1000, pos: Pos::new(x, x / 3) };
        // The message-filling readings (`long == 3`) leave no room for a repair's others.
        let body_kind = if long == 3 { 0 } else { body_kind };
        let obs = |number: u64, readings: Vec<f32>, alarms: Vec<u32>| Observation {
            agent,
            kind,
            number,
            tick: number % 5000,
            measurement: Measurement {
                pos: Pos::new(x, -x),
                rect: Rect { x0: rect[0], y0: rect[1], x1: rect[2], y1: rect[3] },
                readings,
                alarms,
            },
        };
        let body = match body_kind {
            0 => PeerBody::Observation(obs(number, readings, alarms).into()),
            // A digest of two records, of forty, or filling the message: its bytes within
            // the limit, its claims past it (the header claims more than its varints take).
            1 => {
                let records = match long {
                    0 => 2,
                    1 => 40,
                    _ => (MAX_MESSAGE - 16) / RECORD,
                };
                let pairs: Vec<(u32, u64)> = (0..records as u32).map(|a| (a, number ^ u64::from(a))).collect();
                PeerBody::Digest(VersionVector::from_pairs(&pairs))
            }
            // A repair: the observation (its limit cases too) between two small ones.
            _ => PeerBody::Repair(vec![
                obs(number / 2, vec![0.25; 3], vec![1]).into(),
                obs(number, readings, alarms).into(),
                obs(number ^ 1, Vec::new(), Vec::new()).into(),
            ]),
        };
        let bytes = encode(&PeerMessage { header, body }).map_err(fail)?;
        // Same value (compared as bytes: NaN readings are not equal to themselves) or cause.
        let same = |b: &[u8]| -> Result<bool, proptest::test_runner::TestCaseError> {
            Ok(match (decode_peer(b), decode::<PeerMessage>(b)) {
                (Ok(x), Ok(y)) => encode(&x).map_err(fail)? == encode(&y).map_err(fail)?,
                (x, y) => x.is_err() && x.err() == y.err(),
            })
        };
        proptest::prop_assert!(same(&bytes)?, "as encoded");
        if long < 2 {
            proptest::prop_assert!(decode_peer(&bytes).is_ok());
        } else {
            proptest::prop_assert_eq!(decode_peer(&bytes).err(), Some(DropCause::Oversized));
        }
        if body_kind == 1 && long == 0 {
            // A digest block one byte short of whole records (its one-byte length, 24, is
            // just before the block at the end).
            let mut short = bytes[..bytes.len() - 1].to_vec();
            let at = short.len() - 2 * RECORD;
            proptest::prop_assert_eq!(short[at], 2 * RECORD as u8);
            short[at] -= 1;
            proptest::prop_assert!(same(&short)?, "digest of a partial record");
            proptest::prop_assert_eq!(decode_peer(&short).err(), Some(DropCause::Malformed));
        }
        for n in (0..bytes.len()).step_by(1 + bytes.len() / 64) {
            proptest::prop_assert!(same(&bytes[..n])?, "truncated to {}", n);
        }
        let mut longer = bytes.clone();
        longer.extend_from_slice(&tail);
        proptest::prop_assert!(same(&longer)?, "lengthened");
        let mut changed = bytes.clone();
        let i = at % changed.len();
        changed[i] = byte;
        proptest::prop_assert!(same(&changed)?, "byte {} set to {}", i, byte);
        // Any byte made a tag for an 8-byte length, followed by a large one.
        let mut wide = bytes.clone();
        wide.splice(i..=i, [253, 0, 0, 1, 0, 0, 0, 0, 0]);
        proptest::prop_assert!(same(&wide)?, "byte {} made an 8-byte length", i);
    }
}
