//! Messages and their bounded encoding — the one place the codec lives.
//!
//! Three families travel in a run: [`PeerMessage`] (agent to agents: observations, and the
//! consensus messages that build on them), [`Control`] (world to one agent: its measurement, or
//! stop) and [`Action`] (agent to world: its move and marks, on request a map snapshot, and a final
//! report). Every message carries [`VERSION`]; [`encode`] refuses to produce more than
//! [`MAX_MESSAGE`] bytes and [`decode`] refuses to read more, rejects trailing bytes, and never
//! panics on hostile input. Semantic validation (known sender, cells in range, finite values)
//! happens in [`validate_peer`], with the context only the receiver has.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::config::Scenario;
use crate::grid::{Move, Pos, Rect};
use crate::policy::Learned;
use crate::sensor::{Measurement, Observation};

/// Bytes of a message's start that hold its header, read apart from the whole by receivers
/// that decide on the header alone (a sender out of radio range).
pub const HEAD: usize = 40;

/// Protocol version; a message of another version is dropped.
pub const VERSION: u8 = 4;

/// Largest encoded message, bytes. An observation of the largest footprint (radius 64) fits.
pub const MAX_MESSAGE: usize = 96 * 1024;

/// Why a message was rejected or not delivered. Every cause is counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropCause {
    /// Bytes that do not decode (garbage, truncated, trailing bytes).
    Malformed,
    /// More than [`MAX_MESSAGE`] bytes.
    Oversized,
    /// Another protocol version.
    Version,
    /// A sender id outside the team, or the receiver's own id.
    UnknownSender,
    /// A sender id claimed from another publisher than the one that id was first seen from.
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
}

impl DropCause {
    /// Every cause, in order ([`DropCause::index`]).
    pub const ALL: [DropCause; 15] = [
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
    ];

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
        }
    }

    /// Causes that mean the message itself was bad (as opposed to the link model dropping it).
    pub fn is_rejection(self) -> bool {
        !matches!(
            self,
            DropCause::Loss
                | DropCause::Burst
                | DropCause::Range
                | DropCause::Bandwidth
                | DropCause::Partition
                | DropCause::Duplicate
        )
    }
}

/// The header every peer message carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Must equal [`VERSION`].
    pub version: u8,
    /// The sending agent's id.
    pub sender: u32,
    /// Per-sender sequence number, from 0, one per message.
    pub seq: u64,
    /// Tick at which it was sent.
    pub tick: u64,
    /// The sender's position when it sent (for the range model).
    pub pos: Pos,
}

/// What a peer message carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PeerBody {
    /// A fresh observation. Shared, not copied, by the receivers of one parse ([`Parsed`]) and
    /// by the sender's history.
    Observation(std::sync::Arc<Observation>),
    /// The sender's version vector: for each origin agent, how many of its observations (all
    /// numbers from 0) the sender has fused. Sorted by agent, no duplicates.
    Digest(VersionVector),
    /// The sender's own observations, retransmitted because a digest showed them missing. On
    /// the wire it opens with their numbers (`repair_index`), so that a receiver that has them
    /// all reads no further.
    Repair(#[serde(with = "repair_index")] Vec<std::sync::Arc<Observation>>),
    /// The sender's bids for region ownership.
    Bids(crate::ownership::BidVector),
    /// A conservative summary of the sender's own observations `0..covers` (those that fell out
    /// of its history), rows `rows[0]..rows[1]` of its fixed-point accumulators.
    Summary {
        /// One past the last observation number covered.
        covers: u64,
        /// First row and one past the last.
        rows: [u32; 2],
        /// Precision, fixed point, row-major over the rows.
        prec: Vec<i64>,
        /// Information, fixed point.
        info: Vec<i64>,
        /// Target log-likelihood evidence, fixed point.
        evidence: Vec<i64>,
    },
}

/// A repair's wire form: the numbers of its observations, then the observations.
///
/// A repair answers one peer's gap, but every receiver in range takes it in, and most have every
/// observation it carries already (two in three repairs, in a 1,000-agent range-limited run):
/// with the numbers first, such a receiver stops after a few bytes instead of walking the
/// whole message ([`receive_peer`]). A repair whose numbers are not its observations' numbers,
/// in order, does not decode.
mod repair_index {
    use serde::{de::Error as _, Deserialize, Deserializer, Serialize, Serializer};

    use crate::sensor::Observation;
    use std::sync::Arc;

    pub fn serialize<S: Serializer>(obs: &[Arc<Observation>], s: S) -> Result<S::Ok, S::Error> {
        let numbers: Vec<u64> = obs.iter().map(|o| o.number).collect();
        (numbers, obs).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Arc<Observation>>, D::Error> {
        let (numbers, obs) = <(Vec<u64>, Vec<Arc<Observation>>)>::deserialize(d)?;
        if !super::index_matches(&numbers, obs.iter().map(|o| o.number)) {
            return Err(D::Error::custom("a repair's numbers are not its observations'"));
        }
        Ok(obs)
    }
}

/// Whether a repair's index lists exactly these observation numbers, in order.
fn index_matches(index: &[u64], numbers: impl ExactSizeIterator<Item = u64>) -> bool {
    index.len() == numbers.len() && index.iter().copied().eq(numbers)
}

/// A version vector as it travels: one `(agent, prefix)` record per origin agent, sorted by
/// agent, each record 12 little-endian bytes (`u32` agent, `u64` prefix), on the wire one byte
/// block.
///
/// It stays in that form once received. Every agent receives every peer's digest, a record per
/// team member, and reads one record of it, its own: decoding the whole vector into pairs made
/// digests a twentieth of a 256-agent all-to-all run. [`validate_peer`] checks the order, so
/// [`VersionVector::get`] may search.
#[derive(Clone, PartialEq, Eq, Default)]
pub struct VersionVector {
    bytes: Vec<u8>,
}

/// Bytes per [`VersionVector`] record.
const RECORD: usize = 12;

impl VersionVector {
    /// The vector of these `(agent, prefix)` pairs (sorted by agent, for a valid digest).
    pub fn from_pairs(pairs: &[(u32, u64)]) -> Self {
        let mut bytes = Vec::with_capacity(pairs.len() * RECORD);
        for &(a, p) in pairs {
            bytes.extend_from_slice(&a.to_le_bytes());
            bytes.extend_from_slice(&p.to_le_bytes());
        }
        Self { bytes }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.bytes.len() / RECORD
    }

    /// Whether it has no record.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The records in order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, u64)> + '_ {
        self.bytes.chunks_exact(RECORD).map(record)
    }

    /// The prefix recorded for `agent`, if any. Searches, so the records must be sorted by agent
    /// (as [`validate_peer`] checks).
    pub fn get(&self, agent: u32) -> Option<u64> {
        search(&self.bytes, agent)
    }
}

/// The prefix of `agent` in a block of records sorted by agent.
fn search(records: &[u8], agent: u32) -> Option<u64> {
    let (mut lo, mut hi) = (0, records.len() / RECORD);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        let (a, p) = record(&records[mid * RECORD..(mid + 1) * RECORD]);
        match a.cmp(&agent) {
            std::cmp::Ordering::Less => lo = mid + 1,
            std::cmp::Ordering::Greater => hi = mid,
            std::cmp::Ordering::Equal => return Some(p),
        }
    }
    None
}

/// Whether a block of version-vector records names only agents below `n`, in strictly
/// increasing order.
fn records_valid(records: &[u8], n: u32) -> bool {
    records_check(records, n, 0).0
}

/// [`records_valid`], and `agent`'s prefix if a record names it (what [`search`] finds, when the
/// records are valid), in one pass. Folded without a branch per record: every receiver checks
/// every digest, and the binary search after the check waited on a cache miss at each of its
/// steps, where the check's pass reads the records in order.
fn records_check(records: &[u8], n: u32, agent: u32) -> (bool, Option<u64>) {
    let mut ok = true;
    let mut last = -1i64;
    let mut at = usize::MAX;
    for (i, c) in records.chunks_exact(RECORD).enumerate() {
        let a = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        ok &= (a < n) & (i64::from(a) > last);
        last = i64::from(a);
        at = if a == agent { i } else { at };
    }
    let prefix = records.get(at.saturating_mul(RECORD)..).map(|r| record(r).1);
    (ok, prefix)
}

fn record(b: &[u8]) -> (u32, u64) {
    let a = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let p = u64::from_le_bytes([b[4], b[5], b[6], b[7], b[8], b[9], b[10], b[11]]);
    (a, p)
}

impl std::fmt::Debug for VersionVector {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl Serialize for VersionVector {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(&self.bytes)
    }
}

impl<'de> Deserialize<'de> for VersionVector {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Records;
        impl<'de> serde::de::Visitor<'de> for Records {
            type Value = VersionVector;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "a block of {RECORD}-byte version-vector records")
            }
            fn visit_bytes<E: serde::de::Error>(self, b: &[u8]) -> Result<VersionVector, E> {
                if !b.len().is_multiple_of(RECORD) {
                    return Err(E::invalid_length(b.len(), &self));
                }
                Ok(VersionVector { bytes: b.to_vec() })
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<VersionVector, A::Error> {
                let mut b = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
                while let Some(x) = seq.next_element::<u8>()? {
                    b.push(x);
                }
                self.visit_bytes(&b)
            }
        }
        d.deserialize_bytes(Records)
    }
}

/// Most observations one repair message may carry.
pub const MAX_REPAIR: usize = 64;

/// A message from one agent to the others.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeerMessage {
    /// The header.
    pub header: Header,
    /// The body.
    pub body: PeerBody,
}

/// World to agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Rows `rows[0]..rows[1]` of the a-priori map (with `prior = "given"`), before tick 0.
    Prior {
        /// Protocol version.
        version: u8,
        /// First row and one past the last.
        rows: [u32; 2],
        /// Prior mean, row-major over the rows.
        #[serde(with = "crate::le_block")]
        mean: Vec<f32>,
        /// Prior variance, row-major over the rows.
        #[serde(with = "crate::le_block")]
        var: Vec<f32>,
    },
    /// Tick `tick`: here is your measurement; act.
    Measure {
        /// Protocol version.
        version: u8,
        /// The tick.
        tick: u64,
        /// The measurement at the agent's position.
        measurement: Measurement,
        /// Whether to send the predicted map (as [`Action::MapRows`]) before the action.
        snapshot: bool,
    },
    /// The run is over: send the final report and exit.
    Stop {
        /// Protocol version.
        version: u8,
    },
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
    /// Bytes of repair traffic it sent (digests and retransmissions).
    pub repair_bytes: u64,
    /// Messages dropped at this receiver, by cause.
    pub dropped: DropCounts,
}

/// Drops counted by cause, one counter per cause in an array: a receiver in a large team with a
/// finite radio range counts most of the messages it sees as dropped, each with one add.
/// Serialised as a map from cause to count without the zeros, in the order of causes (the form
/// of a `BTreeMap<DropCause, u64>`).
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

    /// The causes with a drop, in order, with their counts.
    pub fn iter(&self) -> impl Iterator<Item = (DropCause, u64)> + '_ {
        DropCause::ALL.into_iter().zip(self.0).filter(|&(_, n)| n > 0)
    }

    /// All drops.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// As a map from cause to count, without the zeros.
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

    /// Add another agent's counters.
    pub fn add(&mut self, o: &MessageCounters) {
        self.sent += o.sent;
        self.sent_bytes += o.sent_bytes;
        self.delivered += o.delivered;
        self.delivered_bytes += o.delivered_bytes;
        self.fused += o.fused;
        self.repair_bytes += o.repair_bytes;
        for (k, v) in o.dropped.iter() {
            self.dropped.add(k, v);
        }
    }
}

/// An agent's final report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalReport {
    /// Hash of the agent's whole final belief.
    pub belief_hash: u64,
    /// Hash of its field accumulators only ([`crate::belief::Belief::field_hash`]).
    pub field_hash: u64,
    /// Observations it has fused.
    pub observations_fused: u64,
    /// Its message counters.
    pub messages: MessageCounters,
    /// What a learning policy learned (the TD policy's weights); `None` for other policies.
    pub learned: Option<Learned>,
}

/// Agent to world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// The agent is connected and listening.
    Hello {
        /// Protocol version.
        version: u8,
        /// The agent.
        agent: u32,
    },
    /// Rows of the agent's maps: a snapshot for the report when asked, and its final maps.
    MapRows {
        /// Protocol version.
        version: u8,
        /// The agent.
        agent: u32,
        /// The tick of the snapshot.
        tick: u64,
        /// First row and one past the last.
        rows: [u32; 2],
        /// Predicted mean, row-major over the rows.
        #[serde(with = "crate::le_block")]
        mean: Vec<f32>,
        /// Predicted variance (final maps only; empty otherwise).
        #[serde(with = "crate::le_block")]
        var: Vec<f32>,
        /// Responsible kind per cell (final maps only; empty otherwise).
        #[serde(with = "crate::le_block")]
        responsible: Vec<u8>,
        /// Precision added by readings, raw (final maps only; empty otherwise).
        #[serde(with = "crate::le_block")]
        precision: Vec<f32>,
    },
    /// The agent's decision for `tick`.
    Act {
        /// Protocol version.
        version: u8,
        /// The acting agent.
        agent: u32,
        /// The tick acted on.
        tick: u64,
        /// The move.
        mv: Move,
        /// Cells it newly confirmed as targets.
        marks: Vec<Pos>,
        /// Its cumulative peer messages sent, delivered to it, and dropped at it, and the bytes
        /// of repair traffic (digests and retransmissions) it sent.
        counters: [u64; 4],
        /// Hash of its field belief's accumulators, with snapshots.
        field_hash: Option<u64>,
        /// Tiles it owns (row-major tile indices), with ownership negotiation on.
        owned: Vec<u32>,
    },
    /// The agent's report after [`Control::Stop`].
    Final {
        /// Protocol version.
        version: u8,
        /// The reporting agent.
        agent: u32,
        /// The report.
        report: Box<FinalReport>,
    },
}

/// Errors of the codec.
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

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_MESSAGE>()
}

/// Encode a message, bounded by [`MAX_MESSAGE`].
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, WireError> {
    let bytes = bincode::serde::encode_to_vec(msg, config()).map_err(|e| WireError::Encode(e.to_string()))?;
    if bytes.len() > MAX_MESSAGE {
        return Err(WireError::TooLarge);
    }
    Ok(bytes)
}

/// Decode a message from untrusted bytes: bounded, whole (no trailing bytes), never panics.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, DropCause> {
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    // Borrowing decode: byte blocks (footprint readings) are read in place, not copied first.
    match bincode::serde::borrow_decode_from_slice::<T, _>(bytes, config()) {
        Ok((v, used)) if used == bytes.len() => Ok(v),
        Ok(_) => Err(DropCause::Malformed),
        Err(bincode::error::DecodeError::LimitExceeded) => Err(DropCause::Oversized),
        Err(_) => Err(DropCause::Malformed),
    }
}

/// Largest absolute reading accepted: readings are the field (in [0, 1]) plus noise.
pub const MAX_READING: f32 = 1.0e3;

/// Decode only the header at the front of a peer message (the body is not looked at) and
/// check it as [`validate_peer`] does: enough to drop a message the link will not carry
/// without paying for its body.
///
/// `head` is a prefix of `bytes` (a transport's copy of the message's start, see
/// [`crate::transport::Endpoint::drain_heads`]): the header is read from it, and from `bytes`
/// only when it does not fit in `head`, so the result is the same for any prefix.
pub fn peek_header(head: &[u8], bytes: &[u8], scenario: &Scenario, me: u32, tick: u64) -> Result<Header, DropCause> {
    let h = header_of(head, bytes)?;
    validate_header(&h, scenario, me, tick)?;
    Ok(h)
}

/// The header [`peek_header`] reads, if it is of this protocol's version: what it decides
/// about the message apart from its checks of the sender, tick and position.
pub fn versioned_header(head: &[u8], bytes: &[u8]) -> Option<Header> {
    header_of(head, bytes).ok().filter(|h| h.version == VERSION)
}

/// [`peek_header`] but for its checks against the receiver.
fn header_of(head: &[u8], bytes: &[u8]) -> Result<Header, DropCause> {
    debug_assert!(bytes.starts_with(head));
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    read_header(head)
        .or_else(|| {
            if head.len() < bytes.len() {
                read_header(bytes)
            } else {
                None
            }
        })
        .ok_or(DropCause::Malformed)
}

/// The [`Header`] at the front of `bytes`, read by hand in the codec's layout (bincode's standard
/// configuration: a `u8` as one byte, unsigned integers as varints — below 251 one byte, else a
/// tag 251/252/253 and 2/4/8 little-endian bytes, the 8-byte form only for a `u64` — and signed
/// ones zigzagged first). It accepts
/// exactly the headers the codec would decode (a test checks both on valid, truncated and
/// corrupted headers); a large team with a finite radio range peeks at every message it
/// receives, and the generic decoder was a tenth of a 1,000-agent run's profile.
#[inline(always)]
fn read_header(bytes: &[u8]) -> Option<Header> {
    Reader::new(bytes).header().ok()
}

/// Decode a peer message from untrusted bytes: [`decode`]`::<PeerMessage>`, with the same result
/// for every input, and faster for observations.
///
/// Every agent decodes every peer's observation each tick. An observation's body, a digest's
/// (one byte block) and a repair's (a list of observations) are read by hand, in the codec's
/// layout and with its limit accounting (see `Reader`); any other body, and any header the
/// hand reader refuses, goes to the codec. A property test checks both paths
/// against the codec on valid, truncated, overwritten and lengthened messages.
pub fn decode_peer(bytes: &[u8]) -> Result<PeerMessage, DropCause> {
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    let mut r = Reader::new(bytes);
    let Ok(header) = r.header() else {
        return decode(bytes);
    };
    let body = match r.u32() {
        Ok(0) => PeerBody::Observation(r.observation()?.into()),
        Ok(1) => PeerBody::Digest(r.version_vector()?),
        Ok(2) => {
            let index = r.repair_index()?;
            let n = r.len()?;
            let mut obs: Vec<std::sync::Arc<Observation>> = Vec::with_capacity(n.min(MAX_REPAIR + 1));
            for _ in 0..n {
                obs.push(r.observation()?.into());
            }
            if !index_matches(&index, obs.iter().map(|o| o.number)) {
                return Err(DropCause::Malformed);
            }
            PeerBody::Repair(obs)
        }
        _ => return decode(bytes),
    };
    if !r.rest.is_empty() {
        return Err(DropCause::Malformed);
    }
    Ok(PeerMessage { header, body })
}

/// A peer message as a receiver takes it in: [`decode_peer`] and then [`validate_peer`], with
/// the same outcome for every input (the same drop cause first), except that
///
/// * a digest keeps only the receiver's own record, the one it reads;
/// * a repair leaves out the sender's own observations the receiver already has (`known(agent,
///   number)`), which fusing would skip. They are still checked as [`validate_observation`]
///   checks them; an observation of another agent than the sender is always kept, so a forged
///   repair still shows;
/// * a repair whose index (`repair_index`) lists only observations the receiver has of its
///   sender, at most [`MAX_REPAIR`] of them, is an empty repair once its header checks out: the
///   rest of it is not read, so a flaw there goes unseen by that receiver (and never reaches
///   its belief); a receiver that lacks one of them reads and checks it all.
///
/// It is [`accept`] of the message's [`Parsed`] form.
pub fn receive_peer(
    bytes: &[u8],
    scenario: &Scenario,
    me: u32,
    tick: u64,
    known: &dyn Fn(u32, u64) -> bool,
) -> Result<PeerMessage, DropCause> {
    let head = &bytes[..bytes.len().min(HEAD)];
    accept(&Parsed::new(head, bytes), bytes, scenario, me, tick, known)
}

/// What a receiver reads of a peer message from its bytes alone, before anything of its own
/// (who it is, its tick, what it has fused) comes in: so it is the same for every receiver of
/// the same bytes, and receivers of one copy may share it.
///
/// The local transport hands every subscriber of a message the same place to keep it
/// ([`crate::transport::Memo`]): a message that the peers in range all take in (about 220 of
/// them, in a 1,000-agent team with a finite range) is then parsed once instead of by each, and
/// each receiver only checks it against itself ([`accept`]). The agents make it only once a
/// message has passed its header's checks and the range (most receivers drop a message on its
/// header, read from the transport's copy of its start), so its header and its body's shape are
/// read by the first receiver in range, and its body when that receiver first needs it.
pub struct Parsed {
    /// The header, as [`peek_header`] reads it, before its checks against the receiver.
    header: Result<Header, DropCause>,
    shape: Shape,
    body: std::sync::OnceLock<Result<Body, DropCause>>,
}

/// How a message's body is read, from its header and variant read off the whole message.
enum Shape {
    /// A digest, read by hand.
    Digest,
    /// A repair, read by hand, and its index (or why the index does not read).
    Repair(Result<Vec<u64>, DropCause>),
    /// Anything else, and any message whose header the hand reader refuses: [`decode_peer`].
    Other,
}

/// A message's body, read and checked as far as the bytes alone allow.
enum Body {
    /// A digest's header, records, and whether they are valid for the team.
    Digest {
        header: Header,
        records: Vec<u8>,
        valid: bool,
    },
    /// A repair's header and observations, each with what its validation needs.
    Repair {
        header: Header,
        obs: Vec<(std::sync::Arc<Observation>, ObsFacts)>,
    },
    /// Any other message, what an observation's validation needs, and a summary's verdict
    /// past its header (its checks depend on nothing of the receiver's).
    Other {
        msg: PeerMessage,
        facts: Option<ObsFacts>,
        summary: Option<Result<(), DropCause>>,
    },
}

impl Parsed {
    /// Read the header of the message `bytes`, whose first bytes are `head` (see
    /// [`peek_header`]), and how its body reads.
    pub fn new(head: &[u8], bytes: &[u8]) -> Self {
        let header = header_of(head, bytes);
        let mut shape = Shape::Other;
        if bytes.len() <= MAX_MESSAGE {
            let mut r = Reader::new(bytes);
            if r.header().is_ok() {
                match r.u32() {
                    Ok(1) => shape = Shape::Digest,
                    Ok(2) => shape = Shape::Repair(r.repair_index()),
                    _ => {}
                }
            }
        }
        Parsed {
            header,
            shape,
            body: std::sync::OnceLock::new(),
        }
    }

    fn body(&self, bytes: &[u8], scenario: &Scenario) -> &Result<Body, DropCause> {
        self.body.get_or_init(|| read_body(&self.shape, bytes, scenario))
    }
}

/// The body of `bytes`, read as `shape` says. The order of checks is [`decode_peer`]'s and then
/// [`validate_peer`]'s, but for what depends on the receiver ([`accept`] checks that).
fn read_body(shape: &Shape, bytes: &[u8], scenario: &Scenario) -> Result<Body, DropCause> {
    let mut r = Reader::new(bytes);
    match shape {
        Shape::Digest => {
            let header = r.header()?;
            r.u32()?;
            let records = r.version_vector_block()?;
            if !r.rest.is_empty() {
                return Err(DropCause::Malformed);
            }
            Ok(Body::Digest {
                header,
                records: records.to_vec(),
                valid: records_valid(records, scenario.team_size() as u32),
            })
        }
        Shape::Repair(index) => {
            let header = r.header()?;
            r.u32()?;
            let index_read = r.repair_index()?;
            debug_assert_eq!(index.as_ref().ok(), Some(&index_read));
            let n = r.len()?;
            let mut obs = Vec::with_capacity(n.min(MAX_REPAIR + 1));
            for _ in 0..n {
                let o = r.observation()?;
                let f = ObsFacts::of(&o);
                obs.push((std::sync::Arc::new(o), f));
            }
            if !index_matches(&index_read, obs.iter().map(|(o, _)| o.number)) || !r.rest.is_empty() {
                return Err(DropCause::Malformed);
            }
            Ok(Body::Repair { header, obs })
        }
        Shape::Other => {
            let msg = decode_peer(bytes)?;
            let facts = match &msg.body {
                PeerBody::Observation(o) => Some(ObsFacts::of(o)),
                _ => None,
            };
            // A summary's checks past its header depend on nothing of the receiver's (not on its
            // tick either), so they are made once, for a sender in the team; for another, the
            // header's checks fail first.
            let summary = (matches!(msg.body, PeerBody::Summary { .. })
                && msg.header.sender < scenario.team_size() as u32)
                .then(|| validate_body(&msg, scenario, 0));
            Ok(Body::Other { msg, facts, summary })
        }
    }
}

/// [`receive_peer`] of a message already [`Parsed`] (perhaps by another receiver of the same
/// bytes): the checks against this receiver — who it is (`me`), its `tick`, and what it has
/// (`known`) — and its own copy of what it keeps.
pub fn accept(
    parsed: &Parsed,
    bytes: &[u8],
    scenario: &Scenario,
    me: u32,
    tick: u64,
    known: &dyn Fn(u32, u64) -> bool,
) -> Result<PeerMessage, DropCause> {
    if let Shape::Repair(index) = &parsed.shape {
        let index = index.as_ref().map_err(|&c| c)?;
        if let Ok(header) = parsed.header {
            if (1..=MAX_REPAIR).contains(&index.len()) && index.iter().all(|&number| known(header.sender, number)) {
                // Nothing in it the receiver lacks: the rest is not read.
                validate_header(&header, scenario, me, tick)?;
                return Ok(PeerMessage {
                    header,
                    body: PeerBody::Repair(Vec::new()),
                });
            }
        }
    }
    match parsed.body(bytes, scenario).as_ref().map_err(|&c| c)? {
        Body::Digest { header, records, valid } => {
            validate_header(header, scenario, me, tick)?;
            if !valid {
                return Err(DropCause::OutOfRange);
            }
            let own: Vec<(u32, u64)> = search(records, me).map(|p| (me, p)).into_iter().collect();
            Ok(PeerMessage {
                header: *header,
                body: PeerBody::Digest(VersionVector::from_pairs(&own)),
            })
        }
        Body::Repair { header, obs } => {
            validate_header(header, scenario, me, tick)?;
            if obs.is_empty() || obs.len() > MAX_REPAIR {
                return Err(DropCause::OutOfRange);
            }
            obs.iter().try_for_each(|(_, f)| validate_facts(f, scenario, tick))?;
            // Decided on the facts, which lie side by side, rather than on the shared
            // observations, each a cache miss of its own.
            let kept = obs
                .iter()
                .filter(|(_, f)| !(f.agent == header.sender && known(f.agent, f.number)))
                .map(|(o, _)| o.clone())
                .collect();
            Ok(PeerMessage {
                header: *header,
                body: PeerBody::Repair(kept),
            })
        }
        Body::Other { msg, facts, summary } => {
            match (facts, summary) {
                (Some(f), _) => {
                    validate_header(&msg.header, scenario, me, tick)?;
                    validate_facts(f, scenario, tick)?;
                }
                (None, Some(verdict)) => {
                    validate_header(&msg.header, scenario, me, tick)?;
                    (*verdict)?;
                }
                (None, None) => validate_peer(msg, scenario, me, tick)?,
            }
            Ok(msg.clone())
        }
    }
}

/// A reader of the codec's layout (bincode's standard configuration: a `u8` as one byte,
/// unsigned integers as varints — below 251 one byte, else a tag 251/252/253 and 2/4/8
/// little-endian bytes, a tag too wide for the type refused — signed ones zigzagged first, an
/// `f32` as 4 bytes, a sequence or byte block as its `u64` length and then its items).
///
/// It keeps the codec's limit accounting too: before each primitive the codec claims the
/// primitive's in-memory size (not the bytes it reads; a byte block claims its length), and a
/// claim past [`MAX_MESSAGE`] in all is [`DropCause::Oversized`], while running out of bytes or a
/// bad tag is [`DropCause::Malformed`].
struct Reader<'a> {
    rest: &'a [u8],
    claimed: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self {
            rest: bytes,
            claimed: 0,
        }
    }

    fn claim(&mut self, n: usize) -> Result<(), DropCause> {
        self.claimed = self.claimed.checked_add(n).ok_or(DropCause::Oversized)?;
        if self.claimed > MAX_MESSAGE {
            return Err(DropCause::Oversized);
        }
        Ok(())
    }

    #[inline]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], DropCause> {
        let (head, rest) = self.rest.split_first_chunk::<N>().ok_or(DropCause::Malformed)?;
        self.rest = rest;
        Ok(*head)
    }

    /// A varint whose widest form for the type is `max_tag` (251: 2 bytes, 252: 4, 253: 8).
    #[inline]
    fn varint(&mut self, max_tag: u8) -> Result<u64, DropCause> {
        let [tag] = self.take::<1>()?;
        match tag {
            0..=250 => Ok(u64::from(tag)),
            251 if max_tag >= 251 => self.take::<2>().map(|b| u64::from(u16::from_le_bytes(b))),
            252 if max_tag >= 252 => self.take::<4>().map(|b| u64::from(u32::from_le_bytes(b))),
            253 if max_tag >= 253 => self.take::<8>().map(u64::from_le_bytes),
            _ => Err(DropCause::Malformed),
        }
    }

    fn u16(&mut self) -> Result<u16, DropCause> {
        self.claim(2)?;
        Ok(self.varint(251)? as u16)
    }

    fn u32(&mut self) -> Result<u32, DropCause> {
        self.claim(4)?;
        Ok(self.varint(252)? as u32)
    }

    fn u64(&mut self) -> Result<u64, DropCause> {
        self.claim(8)?;
        self.varint(253)
    }

    fn i32(&mut self) -> Result<i32, DropCause> {
        self.claim(4)?;
        Ok(unzigzag(self.varint(252)? as u32))
    }

    /// A length, as the codec reads one (a `usize`).
    fn len(&mut self) -> Result<usize, DropCause> {
        self.claim(std::mem::size_of::<usize>())?;
        usize::try_from(self.varint(253)?).map_err(|_| DropCause::Malformed)
    }

    fn pos(&mut self) -> Result<Pos, DropCause> {
        Ok(Pos::new(self.i32()?, self.i32()?))
    }

    /// The header, which a reader reads first. Its fields claim 29 bytes in all (a `u8`, a
    /// `u32`, two `u64`s, two `i32`s), which a fresh reader's limit always has room for: they
    /// are claimed at once, which gives the outcome of claiming them one by one, and the
    /// varints are read without a claim each (every receiver reads every message's header).
    #[inline(always)]
    fn header(&mut self) -> Result<Header, DropCause> {
        debug_assert_eq!(self.claimed, 0, "the header is read first");
        self.claim(29)?;
        let [version] = self.take::<1>()?;
        Ok(Header {
            version,
            sender: self.varint(252)? as u32,
            seq: self.varint(253)?,
            tick: self.varint(253)?,
            pos: Pos::new(unzigzag(self.varint(252)? as u32), unzigzag(self.varint(252)? as u32)),
        })
    }

    /// A byte block: its length, claimed, then its bytes.
    fn block(&mut self) -> Result<&'a [u8], DropCause> {
        let n = self.len()?;
        self.claim(n)?;
        if n > self.rest.len() {
            return Err(DropCause::Malformed);
        }
        let (block, rest) = self.rest.split_at(n);
        self.rest = rest;
        Ok(block)
    }

    /// A version vector's block of whole records.
    fn version_vector_block(&mut self) -> Result<&'a [u8], DropCause> {
        let block = self.block()?;
        if !block.len().is_multiple_of(RECORD) {
            return Err(DropCause::Malformed);
        }
        Ok(block)
    }

    fn version_vector(&mut self) -> Result<VersionVector, DropCause> {
        Ok(VersionVector {
            bytes: self.version_vector_block()?.to_vec(),
        })
    }

    fn observation(&mut self) -> Result<Observation, DropCause> {
        let head = self.observation_head()?;
        self.observation_rest(head)
    }

    /// An observation's fields up to its readings, which it leaves as their byte block.
    fn observation_head(&mut self) -> Result<ObsHead<'a>, DropCause> {
        let agent = self.u32()?;
        let kind = self.u16()?;
        let number = self.u64()?;
        let tick = self.u64()?;
        let pos = self.pos()?;
        let rect = Rect {
            x0: self.i32()?,
            y0: self.i32()?,
            x1: self.i32()?,
            y1: self.i32()?,
        };
        // The readings: one byte block (`le_block`) of whole `f32`s.
        let readings = self.block()?;
        if readings.len() % 4 != 0 {
            return Err(DropCause::Malformed);
        }
        Ok(ObsHead {
            agent,
            kind,
            number,
            tick,
            pos,
            rect,
            readings,
        })
    }

    /// The rest of an observation whose head is read: its readings copied out, its alarms.
    fn observation_rest(&mut self, h: ObsHead<'a>) -> Result<Observation, DropCause> {
        let readings = <f32 as crate::le_block::LeItem>::get_all(h.readings);
        // The alarms: a sequence of `u32`, each claimed as it is read.
        let n = self.len()?;
        let mut alarms = Vec::with_capacity(n.min(self.rest.len()));
        for _ in 0..n {
            alarms.push(self.u32()?);
        }
        Ok(Observation {
            agent: h.agent,
            kind: h.kind,
            number: h.number,
            tick: h.tick,
            measurement: Measurement {
                pos: h.pos,
                rect: h.rect,
                readings,
                alarms,
            },
        })
    }

    /// A repair's index: the numbers of its observations ([`repair_index`]), each claimed as it
    /// is read.
    fn repair_index(&mut self) -> Result<Vec<u64>, DropCause> {
        let n = self.len()?;
        let mut index = Vec::with_capacity(n.min(MAX_REPAIR + 1).min(self.rest.len()));
        for _ in 0..n {
            index.push(self.u64()?);
        }
        Ok(index)
    }
}

/// The `i32` a zigzag-encoded `u32` stands for (the codec's signed varints).
#[inline(always)]
fn unzigzag(z: u32) -> i32 {
    ((z >> 1) as i32) ^ -((z & 1) as i32)
}

/// An observation's fields up to its readings, and the readings' byte block.
struct ObsHead<'a> {
    agent: u32,
    kind: u16,
    number: u64,
    tick: u64,
    pos: Pos,
    rect: Rect,
    readings: &'a [u8],
}

/// The header checks of [`validate_peer`].
fn validate_header(h: &Header, scenario: &Scenario, me: u32, tick: u64) -> Result<(), DropCause> {
    if h.version != VERSION {
        return Err(DropCause::Version);
    }
    let n = scenario.team_size() as u32;
    if h.sender >= n || h.sender == me {
        return Err(DropCause::UnknownSender);
    }
    if h.tick > tick {
        return Err(DropCause::FromFuture);
    }
    let (w, hgt) = (scenario.config.world.width, scenario.config.world.height);
    let in_grid = |p: Pos| p.x >= 0 && p.y >= 0 && (p.x as usize) < w && (p.y as usize) < hgt;
    if !in_grid(h.pos) {
        return Err(DropCause::OutOfRange);
    }
    Ok(())
}

/// Check a decoded peer message against what the receiver knows: the team, the kinds, the grid.
/// `me` is the receiver's id; `tick` its current tick.
pub fn validate_peer(msg: &PeerMessage, scenario: &Scenario, me: u32, tick: u64) -> Result<(), DropCause> {
    validate_header(&msg.header, scenario, me, tick)?;
    validate_body(msg, scenario, tick)
}

/// [`validate_peer`] past the header, of a message whose header names a sender in the team.
fn validate_body(msg: &PeerMessage, scenario: &Scenario, tick: u64) -> Result<(), DropCause> {
    let h = &msg.header;
    let n = scenario.team_size() as u32;
    let (w, hgt) = (scenario.config.world.width, scenario.config.world.height);
    match &msg.body {
        PeerBody::Observation(o) => validate_observation(o, scenario, tick),
        PeerBody::Digest(v) => records_valid(&v.bytes, n).then_some(()).ok_or(DropCause::OutOfRange),
        PeerBody::Repair(obs) => {
            if obs.is_empty() || obs.len() > MAX_REPAIR {
                return Err(DropCause::OutOfRange);
            }
            obs.iter().try_for_each(|o| validate_observation(o, scenario, tick))
        }
        PeerBody::Summary {
            covers,
            rows,
            prec,
            info,
            evidence,
        } => {
            let (y0, y1) = (rows[0] as usize, rows[1] as usize);
            let cells = y1.saturating_sub(y0) * w;
            if y0 >= y1 || y1 > hgt || prec.len() != cells || info.len() != cells || evidence.len() != cells {
                return Err(DropCause::OutOfRange);
            }
            // No cell can hold more precision than `covers` readings at the most precise centre.
            let kind = &scenario.kinds[scenario.agents[h.sender as usize].kind].sensor;
            let max = (*covers as f64 + 1.0) * crate::belief::FIELD_SCALE / (kind.noise * kind.noise);
            if prec.iter().any(|&p| p < 0 || p as f64 > max) {
                return Err(DropCause::NonFinite);
            }
            Ok(())
        }
        PeerBody::Bids(b) => {
            if b.agent != h.sender {
                return Err(DropCause::Forged);
            }
            if usize::from(b.kind) != scenario.agents[h.sender as usize].kind {
                return Err(DropCause::KindMismatch);
            }
            if b.tick > tick {
                return Err(DropCause::FromFuture);
            }
            let t = scenario.config.decompose.tile;
            let tiles = (w.div_ceil(t) * hgt.div_ceil(t)) as u32;
            let mut last: Option<u32> = None;
            for &(i, v) in &b.bids {
                if i >= tiles || last.is_some_and(|l| i <= l) || b.bids.len() > 4096 {
                    return Err(DropCause::OutOfRange);
                }
                if !v.is_finite() || v < 0.0 {
                    return Err(DropCause::NonFinite);
                }
                last = Some(i);
            }
            Ok(())
        }
    }
}

/// Check one observation (fresh, or relayed by another agent).
pub fn validate_observation(o: &Observation, scenario: &Scenario, tick: u64) -> Result<(), DropCause> {
    validate_facts(&ObsFacts::of(o), scenario, tick)
}

/// What [`validate_observation`] checks of an observation: its fields, how many readings it has
/// and whether they are all in bounds, and its alarms' order.
/// A receiver gets these from a whole observation or from its bytes alone.
struct ObsFacts {
    agent: u32,
    kind: u16,
    number: u64,
    tick: u64,
    pos: Pos,
    rect: Rect,
    readings: usize,
    readings_in_bounds: bool,
    alarms: Alarms,
}

impl ObsFacts {
    fn of(o: &Observation) -> Self {
        let m = &o.measurement;
        let mut alarms = Alarms::new();
        for &a in &m.alarms {
            alarms.add(a);
        }
        ObsFacts {
            agent: o.agent,
            kind: o.kind,
            number: o.number,
            tick: o.tick,
            pos: m.pos,
            rect: m.rect,
            readings: m.readings.len(),
            readings_in_bounds: readings_in_bounds(m.readings.iter().copied()),
            alarms,
        }
    }
}

/// Whether every reading is at most [`MAX_READING`] in size. `|z| ≤ MAX_READING` is false for
/// NaN and ±∞ too; folded without short-circuit, the check vectorises (every agent checks every
/// peer's footprint).
#[inline]
fn readings_in_bounds(z: impl Iterator<Item = f32>) -> bool {
    z.fold(true, |ok, z| ok & (z.abs() <= MAX_READING))
}

/// Whether alarm cells, added in turn, are strictly increasing, and the last one: they are all
/// within a footprint exactly when they increase and the last is below its area. (The area is
/// computed only once the footprint is known to be sane: a hostile rectangle's would overflow.)
struct Alarms {
    last: Option<u32>,
    increasing: bool,
}

impl Alarms {
    fn new() -> Self {
        Alarms {
            last: None,
            increasing: true,
        }
    }

    fn add(&mut self, a: u32) {
        self.increasing &= self.last.is_none_or(|l| a > l);
        self.last = Some(a);
    }

    fn within(&self, area: usize) -> bool {
        self.increasing && self.last.is_none_or(|a| (a as usize) < area)
    }
}

fn validate_facts(f: &ObsFacts, scenario: &Scenario, tick: u64) -> Result<(), DropCause> {
    let n = scenario.team_size() as u32;
    if f.agent >= n {
        return Err(DropCause::UnknownSender);
    }
    if f.tick > tick {
        return Err(DropCause::FromFuture);
    }
    let kind = scenario.agents[f.agent as usize].kind;
    if usize::from(f.kind) != kind {
        return Err(DropCause::KindMismatch);
    }
    let (w, hgt) = (scenario.config.world.width, scenario.config.world.height);
    let p = f.pos;
    if !(p.x >= 0 && p.y >= 0 && (p.x as usize) < w && (p.y as usize) < hgt) {
        return Err(DropCause::OutOfRange);
    }
    let radius = scenario.kinds[kind].sensor.radius as i32;
    if f.rect != Rect::around(p, radius, w, hgt) {
        return Err(DropCause::KindMismatch);
    }
    if f.readings != f.rect.area() {
        return Err(DropCause::OutOfRange);
    }
    if !f.readings_in_bounds {
        return Err(DropCause::NonFinite);
    }
    if !f.alarms.within(f.readings) {
        return Err(DropCause::OutOfRange);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`receive_peer`], checked against [`accept`] of a [`Parsed`] that another receiver (with
    /// another id and tick, and knowing every observation, or none) took in first: a message's
    /// parsed form serves every receiver as if it were its own.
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

    /// A learned-weights report is usable only when bounded and finite.
    #[test]
    fn learned_reports_must_be_bounded_and_finite() {
        let ok = Learned {
            weights: vec![0.5; 13],
            reward: 1.0,
            updates: 3,
        };
        assert!(ok.is_valid());
        let long = Learned {
            weights: vec![0.0; crate::policy::MAX_WEIGHTS + 1],
            ..ok.clone()
        };
        assert!(!long.is_valid());
        let nan = Learned {
            weights: vec![f64::NAN],
            ..ok.clone()
        };
        assert!(!nan.is_valid());
        let inf = Learned {
            reward: f64::INFINITY,
            ..ok
        };
        assert!(!inf.is_valid());
    }

    #[test]
    fn causes_are_listed_once_in_order() {
        for (i, c) in DropCause::ALL.iter().enumerate() {
            assert_eq!(c.index(), i, "{c:?}");
        }
        assert!(DropCause::ALL.windows(2).all(|w| w[0] < w[1]));
    }

    fn fail(e: impl std::fmt::Display) -> proptest::test_runner::TestCaseError {
        proptest::test_runner::TestCaseError::fail(e.to_string())
    }

    proptest::proptest! {
        /// Drop counts read, add and serialise (JSON and the codec) as the map of causes to
        /// non-zero counts they stand for.
        #[test]
        fn drop_counts_behave_as_a_map_of_causes(adds in proptest::collection::vec((0usize..15, 0u64..1000), 0..40)) {
            let mut counts = DropCounts::default();
            let mut map = std::collections::BTreeMap::<DropCause, u64>::new();
            for &(i, n) in &adds {
                let c = DropCause::ALL[i];
                counts.add(c, n);
                if n > 0 {
                    *map.entry(c).or_insert(0) += n;
                }
            }
            proptest::prop_assert_eq!(counts.to_map(), map.clone());
            proptest::prop_assert_eq!(counts.total(), map.values().sum::<u64>());
            for c in DropCause::ALL {
                proptest::prop_assert_eq!(counts.get(&c), map.get(&c));
            }
            let json = serde_json::to_string(&counts).map_err(fail)?;
            proptest::prop_assert_eq!(&json, &serde_json::to_string(&map).map_err(fail)?);
            let back: DropCounts = serde_json::from_str(&json).map_err(fail)?;
            proptest::prop_assert_eq!(&back, &counts);
            let bytes = bincode::serde::encode_to_vec(&counts, config()).map_err(fail)?;
            proptest::prop_assert_eq!(&bytes, &bincode::serde::encode_to_vec(&map, config()).map_err(fail)?);
            let (back, _): (DropCounts, usize) = bincode::serde::decode_from_slice(&bytes, config()).map_err(fail)?;
            proptest::prop_assert_eq!(back, counts);
        }
    }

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
                    },
                }
                .into(),
            ),
        }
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
        /// The hand-written header reader accepts exactly what the codec decodes, with the same
        /// value: on encoded headers of any field values, on every truncation of them, and on
        /// them with any byte overwritten.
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
        /// The peer reader gives what the codec gives, value or drop cause, on encoded
        /// observations, digests and repairs of any field values, on their truncations, on them
        /// with a byte overwritten (tags and length prefixes included) or with bytes appended.
        /// Long alarm lists, a long readings block and a message-filling digest go past the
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

    proptest::proptest! {
        /// A version vector keeps its pairs in order, and its search finds what a scan of a
        /// sorted vector finds, present or absent.
        #[test]
        fn version_vector_search_equals_a_scan(
            agents in proptest::collection::btree_set(0u32..600, 0..80),
            prefixes in proptest::collection::vec(proptest::num::u64::ANY, 80),
            probe in 0u32..620,
        ) {
            let pairs: Vec<(u32, u64)> = agents.iter().zip(&prefixes).map(|(&a, &p)| (a, p)).collect();
            let v = VersionVector::from_pairs(&pairs);
            proptest::prop_assert_eq!(v.iter().collect::<Vec<_>>(), pairs.clone());
            proptest::prop_assert_eq!(v.len(), pairs.len());
            for a in pairs.iter().map(|p| p.0).chain([probe]) {
                proptest::prop_assert_eq!(v.get(a), pairs.iter().find(|p| p.0 == a).map(|p| p.1));
            }
        }
    }

    proptest::proptest! {
        /// The branch-free record check accepts exactly the digests whose agents are in the team
        /// and strictly increasing.
        #[test]
        fn digest_records_are_valid_exactly_when_in_the_team_and_increasing(
            agents in proptest::collection::vec(0u32..8, 0..8),
            n in 0u32..8,
        ) {
            let pairs: Vec<(u32, u64)> = agents.iter().enumerate().map(|(i, &a)| (a, 10 + i as u64)).collect();
            let plain = agents.iter().all(|&a| a < n) && agents.windows(2).all(|w| w[0] < w[1]);
            let bytes = VersionVector::from_pairs(&pairs).bytes;
            proptest::prop_assert_eq!(records_valid(&bytes, n), plain);
            // One pass finds what the search finds, whenever the records are valid.
            for agent in 0..9 {
                let (valid, prefix) = records_check(&bytes, n, agent);
                proptest::prop_assert_eq!(valid, plain);
                if valid {
                    proptest::prop_assert_eq!(prefix, search(&bytes, agent));
                }
            }
        }
    }

    proptest::proptest! {
        /// Taking a message in gives what decoding and then validating give: the same drop
        /// cause, or the same message, but for a digest, which keeps only the receiver's
        /// record. On digests sorted or not, with agents in the team or past it, the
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
                    measurement: Measurement { pos: Pos::new(5, 6), rect, readings: vec![0.25; rect.area()], alarms: vec![] },
                }.into())
            } else {
                PeerBody::Digest(VersionVector::from_pairs(&pairs))
            };
            let bytes = encode(&PeerMessage { header, body }).map_err(fail)?;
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

    /// One observation of a repair for the property below: its agent (the sender or not), its
    /// number, and what may be wrong with it (nothing, a reading, its alarms, its footprint, its
    /// tick).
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
            },
        }
    }

    proptest::proptest! {
        /// Taking a repair in gives what decoding and then validating give, the same drop cause
        /// first, but without the sender's own observations the receiver already has; and a
        /// repair whose index lists only those is an empty one once its header checks out. On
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
            let bytes = encode(&PeerMessage { header, body: PeerBody::Repair(obs.into_iter().map(Into::into).collect()) }).map_err(fail)?;
            let mut changed = bytes.clone();
            let i = at % changed.len();
            changed[i] = byte;
            let cases = [bytes.clone(), bytes[..bytes.len() / 2].to_vec(), bytes[..bytes.len() - 1].to_vec(), changed];
            for b in &cases {
                // The index, read by the codec: a receiver that has every observation it lists
                // checks the header and reads no further.
                if let Ok(((h, 2, index), _)) = bincode::serde::borrow_decode_from_slice::<(Header, u32, Vec<u64>), _>(b, config()) {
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

    /// A summary is checked past its header once for all its receivers, so its verdict must
    /// still come after each receiver's checks of the header: a sound one is taken in, one
    /// with a negative precision is non-finite, and one from outside the team, or from the
    /// receiver itself, is an unknown sender whatever its rows hold.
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
            encode(&PeerMessage {
                header,
                body: PeerBody::Summary {
                    covers: 4,
                    rows: [2, 4],
                    prec,
                    info: vec![0; 2 * w],
                    evidence: vec![0; 2 * w],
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
        for (sender, bad) in [(42, 1), (42, -1), (0, -1)] {
            assert_eq!(
                take_in(&summary(sender, bad)?, &s, 0, 2, &none).err(),
                Some(DropCause::UnknownSender),
                "sender {sender}"
            );
        }
        Ok(())
    }

    /// A repair's index must list its observations' numbers in order: one that lists others
    /// does not decode, by the codec or by hand. A receiver that has every observation the
    /// index lists reads no further, so the same repair is an empty one for it.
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
        let bytes = encode(&PeerMessage {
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
        // The index is the header, the variant, then the numbers 0, 1, 2 (a byte each).
        let prefix = bincode::serde::encode_to_vec((header, 2u32, vec![0u64, 1, 2]), config())?;
        assert!(bytes.starts_with(&prefix));
        let mut forged = bytes.clone();
        forged[prefix.len() - 1] = 5;
        assert_eq!(decode::<PeerMessage>(&forged).err(), Some(DropCause::Malformed));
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

    /// A footprint reading that is NaN, infinite or beyond ±`MAX_READING` drops the observation
    /// as non-finite, wherever it sits; `±MAX_READING` itself is accepted.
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
}
