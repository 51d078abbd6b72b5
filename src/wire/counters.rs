//! Why messages are dropped, and what each agent counts of its traffic.
//!
//! A [`DropCause`] names one reason a message was not taken in: the message was bad (a
//! rejection, [`DropCause::is_rejection`]) or the link model did not carry it. Each receiver
//! counts its drops by cause in [`DropCounts`], inside its [`MessageCounters`], which it reports
//! at the end of a run.

use serde::{Deserialize, Serialize};

/// Why a message was rejected or not delivered; every cause is counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, strum::IntoStaticStr)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum DropCause {
    /// Bytes that do not decode (garbage, truncated, trailing bytes).
    Malformed,
    /// More than [`MAX_MESSAGE`](super::MAX_MESSAGE) bytes.
    Oversized,
    /// Another protocol version.
    Version,
    /// A sender id outside the team, or the receiver's own id.
    UnknownSender,
    /// A sender id (or a relayed observation's agent) claimed by another member than its own.
    Forged,
    /// The kind or footprint does not match the sender's kind.
    KindMismatch,
    /// A cell or position outside the grid, or inconsistent lengths.
    OutOfRange,
    /// A NaN, infinite or absurd value.
    NonFinite,
    /// A tick in the future.
    FromFuture,
    /// An (agent, sequence) already received.
    Duplicate,
    /// Bernoulli loss of the link model.
    Loss,
    /// Gilbert–Elliott burst loss.
    Burst,
    /// Sender out of radio range.
    Range,
    /// Receiver's bandwidth for the tick exhausted.
    Bandwidth,
    /// Link cut by a partition fault.
    Partition,
    /// Bytes that did not verify as a member's: no key, a wrong one, altered, another topic's.
    Unauthenticated,
    /// A member's message again, or older than one taken in: a replay.
    Replayed,
    /// A member's messages the transport lost before this receiver drained them.
    ///
    /// They are found by the gap in the member's sequence numbers (iceoryx2 evicts the oldest
    /// message of a full queue).
    Evicted,
}

impl DropCause {
    /// Every cause, in order ([`DropCause::index`]).
    pub const ALL: [DropCause; 18] = [
        DropCause::Malformed,
        DropCause::Oversized,
        DropCause::Version,
        DropCause::UnknownSender,
        DropCause::Forged,
        DropCause::KindMismatch,
        DropCause::OutOfRange,
        DropCause::NonFinite,
        DropCause::FromFuture,
        DropCause::Duplicate,
        DropCause::Loss,
        DropCause::Burst,
        DropCause::Range,
        DropCause::Bandwidth,
        DropCause::Partition,
        DropCause::Unauthenticated,
        DropCause::Replayed,
        DropCause::Evicted,
    ];

    /// Its name, as `results.json` spells it (`"loss"`, `"unknown_sender"`, …).
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// The cause's place in [`DropCause::ALL`] (and in the order of causes).
    pub const fn index(self) -> usize {
        match self {
            DropCause::Malformed => 0,
            DropCause::Oversized => 1,
            DropCause::Version => 2,
            DropCause::UnknownSender => 3,
            DropCause::Forged => 4,
            DropCause::KindMismatch => 5,
            DropCause::OutOfRange => 6,
            DropCause::NonFinite => 7,
            DropCause::FromFuture => 8,
            DropCause::Duplicate => 9,
            DropCause::Loss => 10,
            DropCause::Burst => 11,
            DropCause::Range => 12,
            DropCause::Bandwidth => 13,
            DropCause::Partition => 14,
            DropCause::Unauthenticated => 15,
            DropCause::Replayed => 16,
            DropCause::Evicted => 17,
        }
    }

    /// Whether the cause means the message itself was bad, not that the link model dropped it.
    pub fn is_rejection(self) -> bool {
        !matches!(
            self,
            DropCause::Loss
                | DropCause::Burst
                | DropCause::Range
                | DropCause::Bandwidth
                | DropCause::Partition
                | DropCause::Duplicate
                | DropCause::Evicted
        )
    }
}

/// Per-agent message counters, reported at the end of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MessageCounters {
    /// Peer messages this agent published.
    pub sent: u64,
    /// Bytes it published.
    pub sent_bytes: u64,
    /// Peer messages delivered to it (after the link model).
    pub delivered: u64,
    /// Bytes delivered to it.
    pub delivered_bytes: u64,
    /// Peer observations it fused (each at most once).
    pub fused: u64,
    /// Bytes of repair traffic it sent (digests, retransmissions and summaries).
    pub repair_bytes: u64,
    /// Bytes of ownership traffic it sent (claim sets).
    pub ownership_bytes: u64,
    /// Messages dropped at this receiver, by cause.
    pub dropped: DropCounts,
}

/// Drops counted by cause, one counter per cause in an array.
///
/// A receiver in a large team with a finite radio range counts most of the messages it sees as
/// dropped, so a drop costs one add. Serialised as a map from cause to count without the zeros,
/// in the order of causes (the form of a `BTreeMap<DropCause, u64>`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DropCounts([u64; DropCause::ALL.len()]);

impl DropCounts {
    /// Count `n` drops of `cause`.
    #[inline]
    pub fn add(&mut self, cause: DropCause, n: u64) {
        let c = &mut self.0[cause.index()];
        *c = c.saturating_add(n);
    }

    /// The count of `cause`, `None` if there was none (as a map without zeros answers).
    pub fn get(&self, cause: &DropCause) -> Option<&u64> {
        Some(&self.0[cause.index()]).filter(|&&n| n > 0)
    }

    /// The count of `cause`, zero included.
    #[inline]
    pub fn count(&self, cause: DropCause) -> u64 {
        self.0[cause.index()]
    }

    /// The causes with a drop, in order, with their counts.
    pub fn iter(&self) -> impl Iterator<Item = (DropCause, u64)> + '_ {
        DropCause::ALL.into_iter().zip(self.0).filter(|&(_, n)| n > 0)
    }

    /// All drops (saturating: the counts may come from a peer).
    pub fn total(&self) -> u64 {
        self.0.iter().fold(0, |s, &n| s.saturating_add(n))
    }

    /// The counts as a map from cause to count, without the zeros.
    pub fn to_map(&self) -> std::collections::BTreeMap<DropCause, u64> {
        self.iter().collect()
    }
}

impl Serialize for DropCounts {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(self.iter().count()))?;
        for (cause, n) in self.iter() {
            map.serialize_entry(&cause, &n)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for DropCounts {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let map = std::collections::BTreeMap::<DropCause, u64>::deserialize(d)?;
        let mut counts = DropCounts::default();
        for (cause, n) in map {
            counts.add(cause, n);
        }
        Ok(counts)
    }
}

impl MessageCounters {
    /// Count one drop.
    #[inline]
    pub fn drop_one(&mut self, cause: DropCause) {
        self.dropped.add(cause, 1);
    }

    /// Total drops.
    pub fn dropped_total(&self) -> u64 {
        self.dropped.total()
    }

    /// Add another agent's counters, saturating: an agent's report is bytes from outside the
    /// world, and a count near `u64::MAX` must not overflow the sum.
    pub fn add(&mut self, o: &MessageCounters) {
        for (s, n) in [
            (&mut self.sent, o.sent),
            (&mut self.sent_bytes, o.sent_bytes),
            (&mut self.delivered, o.delivered),
            (&mut self.delivered_bytes, o.delivered_bytes),
            (&mut self.fused, o.fused),
            (&mut self.repair_bytes, o.repair_bytes),
            (&mut self.ownership_bytes, o.ownership_bytes),
        ] {
            *s = s.saturating_add(n);
        }
        for (k, v) in o.dropped.iter() {
            self.dropped.add(k, v);
        }
    }
}
