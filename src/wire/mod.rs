//! Messages, their bounded encodings and their validation: everything that travels.
//!
//! Three families travel in a run: [`PeerMessage`] (agent to agents: observations, and the
//! consensus messages that build on them), [`Control`] (world to one agent: its measurement, or
//! stop) and [`Action`] (agent to world: its move and marks, on request a map snapshot, and a
//! final report). Every message carries [`VERSION`], and none is written or read past
//! [`MAX_MESSAGE`] bytes.
//!
//! Peer messages are the hot ones, read by every receiver each tick, so their layout is this
//! crate's own (`peer.rs` documents it field by field): [`encode_peer`] and [`decode_peer`] are
//! its one encoder and its one decoder. The cold messages (control, actions) go through bincode:
//! [`encode`] and [`decode`].
//!
//! Who checks what: decoding checks the bytes (bounded, whole, never a panic on hostile input);
//! [`validate_peer`] then checks what they say against what only the receiver knows (a known
//! sender, cells in range, finite values). A receiver does both at once with [`receive_peer`],
//! or, when the transport shares one parse of a message among its receivers, with
//! [`Parsed::new`] once and [`accept`] for each, after [`peek_header`] has dropped what the link
//! does not carry.
//!
//! # Layout
//!
//! - `messages.rs`: the message types.
//! - `digest.rs`: [`VersionVector`], a digest's records kept in their wire form.
//! - `counters.rs`: [`DropCause`], [`DropCounts`] and [`MessageCounters`].
//! - `peer.rs`: the peer message's layout, its encoder and its decoder.
//! - `validate.rs`: the checks of a decoded peer message against its receiver.
//! - `parse.rs`: how a receiver takes a peer message in: header, shared parse, checks.

mod counters;
mod digest;
mod messages;
mod parse;
mod peer;
mod validate;

#[cfg(test)]
mod tests;

use serde::{de::DeserializeOwned, Serialize};

pub use counters::{DropCause, DropCounts, MessageCounters};
pub use digest::VersionVector;
pub use messages::{Action, Control, FinalReport, Header, PeerBody, PeerMessage, PeersSent, MAX_REPAIR};
pub use parse::{accept, peek_header, receive_peer, versioned_header, Parsed};
pub use peer::{decode_peer, encode_peer, HEAD};
pub use validate::{validate_control, validate_observation, validate_peer, MAX_READING};

/// Protocol version; a message of another version is dropped.
pub const VERSION: u8 = 5;

/// Largest encoded message, bytes.
///
/// An observation of the largest footprint (radius 64) fits.
pub const MAX_MESSAGE: usize = 96 * 1024;

/// Errors of encoding a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Encoding would exceed [`MAX_MESSAGE`].
    #[error("message would exceed {MAX_MESSAGE} bytes")]
    TooLarge,
    /// Encoding failed.
    #[error("encode: {0}")]
    Encode(String),
}

/// Rows of a `width`-wide map that fit in one message carrying `bytes_per_cell` per cell.
pub fn rows_per_chunk(width: usize, bytes_per_cell: usize) -> usize {
    ((MAX_MESSAGE - 256) / (width.max(1) * bytes_per_cell.max(1))).max(1)
}

/// The bincode configuration of the cold messages: standard, limited to [`MAX_MESSAGE`].
fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_MESSAGE>()
}

/// Encode a cold message ([`Control`], [`Action`]) with bincode, bounded by [`MAX_MESSAGE`].
///
/// Peer messages have their own encoder, [`encode_peer`].
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, WireError> {
    let bytes = bincode::serde::encode_to_vec(msg, config()).map_err(|e| WireError::Encode(e.to_string()))?;
    if bytes.len() > MAX_MESSAGE {
        return Err(WireError::TooLarge);
    }
    Ok(bytes)
}

/// Decode a cold message from untrusted bytes: bounded, whole (no trailing bytes), never panics.
///
/// Peer messages have their own decoder, [`decode_peer`].
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, DropCause> {
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    // Borrowing decode: byte blocks (map rows) are read in place, not copied first.
    match bincode::serde::borrow_decode_from_slice::<T, _>(bytes, config()) {
        Ok((v, used)) if used == bytes.len() => Ok(v),
        Ok(_) => Err(DropCause::Malformed),
        Err(bincode::error::DecodeError::LimitExceeded) => Err(DropCause::Oversized),
        Err(_) => Err(DropCause::Malformed),
    }
}
