//! Tests of the wire module, one file per part, and the helpers they share.

mod counters;
mod digest;
mod peer;
mod receive;

use super::*;
use crate::config::Scenario;
use crate::grid::{Pos, Rect};
use crate::sensor::{Measurement, Observation};

/// A proptest failure carrying an error's message.
fn fail(e: impl std::fmt::Display) -> proptest::test_runner::TestCaseError {
    proptest::test_runner::TestCaseError::fail(e.to_string())
}

/// A header from agent `sender` at tick 1 and position (5, 6), of this protocol's version.
fn header(sender: u32) -> Header {
    Header {
        version: VERSION,
        sender,
        seq: 3,
        tick: 1,
        pos: Pos::new(5, 6),
    }
}

/// The bytes of a header alone.
fn header_bytes(h: Header) -> Result<Vec<u8>, WireError> {
    // An empty digest ends in its variant and its block's length, a byte each.
    let mut b = encode_peer(&PeerMessage {
        header: h,
        body: PeerBody::Digest(VersionVector::default()),
    })?;
    b.truncate(b.len() - 2);
    Ok(b)
}

/// An observation message of agent 1, valid in the default scenario at tick 2 or later.
fn msg() -> PeerMessage {
    PeerMessage {
        header: Header {
            version: VERSION,
            sender: 1,
            seq: 3,
            tick: 2,
            pos: Pos::new(3, 3),
        },
        body: PeerBody::Observation(
            Observation {
                agent: 1,
                kind: 0,
                number: 3,
                tick: 2,
                measurement: Measurement {
                    pos: Pos::new(3, 3),
                    rect: Rect {
                        x0: 0,
                        y0: 0,
                        x1: 4,
                        y1: 4,
                    },
                    readings: vec![0.5; 16],
                    alarms: vec![1, 5],
                    cover: Vec::new(),
                },
            }
            .into(),
        ),
    }
}

/// [`receive_peer`], checked against [`accept`] of a [`Parsed`] another receiver took in first.
///
/// The other receiver has another id and tick, and knows every observation, or none: a
/// message's parsed form serves every receiver as if it were its own.
fn take_in(
    b: &[u8],
    s: &Scenario,
    me: u32,
    now: u64,
    known: &dyn Fn(u32, u64) -> bool,
) -> Result<PeerMessage, DropCause> {
    let got = receive_peer(b, s, me, now, known);
    let head = &b[..b.len().min(HEAD)];
    for other_knows in [false, true] {
        let shared = Parsed::new(head, b);
        let _ = accept(&shared, b, s, me ^ 1, now + 1, &|_, _| other_knows);
        assert_eq!(
            accept(&shared, b, s, me, now, known),
            got,
            "shared after a receiver knowing {other_knows}"
        );
    }
    got
}
