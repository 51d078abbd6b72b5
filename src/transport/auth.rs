//! Message authentication between the processes of one run.
//!
//! Its parts are a per-run key, and frames sealed with a keyed BLAKE3 MAC.
//!
//! The launcher draws a [`RunKey`] from the operating system (the one use of OS randomness in
//! the crate: the key decides no result, only who may speak) and hands it to each child through
//! the child's standard input, a pipe only the two ends hold: never on the command line or in the
//! environment, where any local process can read it.
//!
//! A frame is the message's bytes followed by a trailer:
//!
//! - the sender's [`Member`] origin, `u32` little-endian (agent id, or [`WORLD_ID`]);
//! - the sender's sequence number on the topic, `u64` little-endian, from 1 with no gap;
//! - the tag: BLAKE3 keyed by the topic's key over everything before it, 32 bytes.
//!
//! The topic's key is derived from the run key and the topic's service name, so a frame sealed
//! for one topic (a control message) does not verify on another (the actions). The bytes stay
//! at the frame's start, where decoders read them in place. A receiver keeps, per member, the
//! highest sequence number it took in: a frame at or below it is a replay, a jump past the next
//! one means the transport lost frames in between (iceoryx2 evicts the oldest message of a full
//! queue), and both are counted.

use super::{Member, Origin, TransportError};

/// Bytes the trailer adds to every message.
pub const TRAILER: usize = 4 + 8 + TAG;
/// Bytes of the tag.
const TAG: usize = blake3::OUT_LEN;
/// The member id of the world in a trailer.
pub const WORLD_ID: u32 = u32::MAX;

/// A run's secret: 32 bytes every member holds and no one else.
#[derive(Clone, PartialEq, Eq)]
pub struct RunKey([u8; 32]);

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKey(..)")
    }
}

impl RunKey {
    /// Bytes of a key.
    pub const LEN: usize = 32;

    /// A fresh key from the operating system's random source.
    pub fn generate() -> Result<Self, TransportError> {
        let mut k = [0u8; 32];
        getrandom::fill(&mut k).map_err(|e| TransportError::backend("drawing the run key", e))?;
        Ok(RunKey(k))
    }

    /// The key with these bytes (as read from the launcher).
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        RunKey(bytes)
    }

    /// The key's bytes, to hand to a child.
    pub fn as_bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// The key of one topic, named by its service name.
    pub fn topic(&self, service: &str) -> TopicKey {
        let mut h = blake3::Hasher::new_keyed(&self.0);
        h.update(b"hetsearch topic key\0");
        h.update(service.as_bytes());
        TopicKey(*h.finalize().as_bytes())
    }
}

/// The key frames on one topic are sealed with.
#[derive(Clone)]
pub struct TopicKey([u8; 32]);

impl std::fmt::Debug for TopicKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TopicKey(..)")
    }
}

/// The member id written in a trailer.
pub fn member_id(m: Member) -> u32 {
    match m {
        Member::World => WORLD_ID,
        Member::Agent(i) => i,
    }
}

impl TopicKey {
    /// Write the frame of `bytes` from `member` with sequence number `seq` into `out`.
    ///
    /// `out` must be `bytes.len() + TRAILER` long.
    pub fn seal_into(&self, bytes: &[u8], member: Member, seq: u64, out: &mut [u8]) {
        let n = bytes.len();
        out[..n].copy_from_slice(bytes);
        out[n..n + 4].copy_from_slice(&member_id(member).to_le_bytes());
        out[n + 4..n + 12].copy_from_slice(&seq.to_le_bytes());
        let tag = blake3::keyed_hash(&self.0, &out[..n + 12]);
        out[n + 12..].copy_from_slice(tag.as_bytes());
    }

    /// The frame of `bytes`, as a new vector.
    pub fn seal(&self, bytes: &[u8], member: Member, seq: u64) -> Vec<u8> {
        let mut out = vec![0; bytes.len() + TRAILER];
        self.seal_into(bytes, member, seq, &mut out);
        out
    }

    /// The message, sender and sequence number of a frame whose tag verifies.
    ///
    /// `None` for any other bytes. The tag is compared in constant time.
    pub fn open<'a>(&self, frame: &'a [u8]) -> Option<Opened<'a>> {
        let n = frame.len().checked_sub(TRAILER)?;
        let (signed, tag) = frame.split_at(n + 12);
        let tag: [u8; TAG] = tag.try_into().ok()?;
        if blake3::keyed_hash(&self.0, signed) != blake3::Hash::from_bytes(tag) {
            return None;
        }
        let id = u32::from_le_bytes(signed[n..n + 4].try_into().ok()?);
        let seq = u64::from_le_bytes(signed[n + 4..n + 12].try_into().ok()?);
        Some(Opened {
            bytes: &frame[..n],
            origin: if id == WORLD_ID {
                Member::World.origin()
            } else {
                Member::Agent(id).origin()
            },
            seq,
        })
    }
}

/// A verified frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Opened<'a> {
    /// The message's bytes.
    pub bytes: &'a [u8],
    /// The member that sealed it.
    pub origin: Origin,
    /// Its sequence number on the topic.
    pub seq: u64,
}

/// What a receiver has seen of each member's sequence numbers on one topic.
#[derive(Debug, Default, Clone)]
pub struct Sequences {
    /// Highest sequence number taken in, per origin (sorted; a run has few members).
    last: std::collections::BTreeMap<Origin, u64>,
}

/// What [`Sequences::admit`] says of a verified frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// In order; `missed` frames of this member before it never arrived.
    Fresh {
        /// Frames skipped since the last one taken in.
        missed: u64,
    },
    /// At or below the last sequence number taken in: a replay.
    Replayed,
}

impl Sequences {
    /// Take in `seq` from `origin`.
    pub fn admit(&mut self, origin: Origin, seq: u64) -> Admit {
        let last = self.last.entry(origin).or_insert(0);
        if seq <= *last {
            return Admit::Replayed;
        }
        let missed = seq - *last - 1;
        *last = seq;
        Admit::Fresh { missed }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(b: u8) -> RunKey {
        RunKey::from_bytes([b; 32])
    }

    #[test]
    fn a_sealed_frame_opens_with_its_sender_and_sequence() {
        let k = key(1).topic("hetsearch/r/peers");
        let f = k.seal(b"hello", Member::Agent(3), 7);
        assert_eq!(f.len(), 5 + TRAILER);
        let o = k.open(&f).expect("verifies");
        assert_eq!(
            (o.bytes, o.origin, o.seq),
            (&b"hello"[..], Member::Agent(3).origin(), 7)
        );
        let w = k.seal(b"", Member::World, 1);
        assert_eq!(k.open(&w).map(|o| o.origin), Some(Member::World.origin()));
    }

    #[test]
    fn any_change_to_a_frame_fails_it() {
        let k = key(1).topic("hetsearch/r/peers");
        let f = k.seal(b"hello", Member::Agent(3), 7);
        for i in 0..f.len() {
            let mut g = f.clone();
            g[i] ^= 0x01;
            assert!(k.open(&g).is_none(), "flipped byte {i} verified");
        }
        assert!(k.open(&f[..f.len() - 1]).is_none());
        assert!(k.open(&[]).is_none());
        assert!(k.open(&[0; TRAILER]).is_none());
    }

    #[test]
    fn another_key_or_topic_fails_it() {
        let f = key(1).topic("hetsearch/r/control/0").seal(b"stop", Member::World, 1);
        assert!(key(2).topic("hetsearch/r/control/0").open(&f).is_none());
        assert!(key(1).topic("hetsearch/r/control/1").open(&f).is_none());
        assert!(key(1).topic("hetsearch/r/actions").open(&f).is_none());
    }

    #[test]
    fn sequences_find_replays_and_gaps() {
        let mut s = Sequences::default();
        assert_eq!(s.admit(5, 1), Admit::Fresh { missed: 0 });
        assert_eq!(s.admit(5, 2), Admit::Fresh { missed: 0 });
        assert_eq!(s.admit(5, 2), Admit::Replayed);
        assert_eq!(s.admit(5, 1), Admit::Replayed);
        assert_eq!(s.admit(5, 6), Admit::Fresh { missed: 3 });
        assert_eq!(s.admit(9, 3), Admit::Fresh { missed: 2 });
    }

    #[test]
    fn a_key_never_prints() {
        assert_eq!(format!("{:?}", key(7)), "RunKey(..)");
    }
}
