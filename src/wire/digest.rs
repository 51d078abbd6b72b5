//! The version vector a digest carries, kept in its wire form.
//!
//! A [`VersionVector`] is one `(agent, prefix)` record per origin agent, sorted by agent, each
//! record [`RECORD`] little-endian bytes: it travels as one byte block and stays that block once
//! received. The functions here read such blocks: one agent's prefix ([`search`]), and whether
//! a block is valid for a team ([`records_valid`], [`records_check`]).

/// Bytes per [`VersionVector`] record: a `u32` agent, then a `u64` prefix.
pub(super) const RECORD: usize = 12;

/// A version vector as it travels, one 12-byte record per origin agent, sorted by agent.
///
/// For each origin agent it says how many of that agent's observations (all numbers from 0)
/// the sender has fused. It stays in its wire form once received: every agent receives every
/// peer's digest, a record per team member, and reads one record of it, its own, so decoding
/// the whole vector into pairs would be work thrown away. [`validate_peer`](super::validate_peer)
/// checks the order, so [`VersionVector::get`] may search.
#[derive(Clone, PartialEq, Eq, Default)]
pub struct VersionVector {
    bytes: Vec<u8>,
}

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

    /// The vector whose records are these bytes, a whole number of records.
    pub(super) fn from_records(bytes: Vec<u8>) -> Self {
        debug_assert!(bytes.len().is_multiple_of(RECORD));
        Self { bytes }
    }

    /// The records as their bytes, as they travel.
    pub(super) fn records(&self) -> &[u8] {
        &self.bytes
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

    /// The prefix recorded for `agent`, if any.
    ///
    /// It searches, so the records must be sorted by agent (as
    /// [`validate_peer`](super::validate_peer) checks).
    pub fn get(&self, agent: u32) -> Option<u64> {
        search(&self.bytes, agent)
    }
}

impl std::fmt::Debug for VersionVector {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

/// The prefix of `agent` in a block of records sorted by agent.
pub(super) fn search(records: &[u8], agent: u32) -> Option<u64> {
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

/// Whether a block of records names only agents below `n`, in strictly increasing order.
pub(super) fn records_valid(records: &[u8], n: u32) -> bool {
    records_check(records, n, 0).0
}

/// [`records_valid`], and `agent`'s prefix if a record names it, in one pass.
///
/// The prefix is what [`search`] finds when the records are valid. It is folded without a
/// branch per record: every receiver checks every digest, and a binary search after the check
/// would wait on a cache miss at each of its steps, where the check's pass reads the records in
/// order.
pub(super) fn records_check(records: &[u8], n: u32, agent: u32) -> (bool, Option<u64>) {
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

/// The `(agent, prefix)` of the record at the start of `b`.
fn record(b: &[u8]) -> (u32, u64) {
    let a = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let p = u64::from_le_bytes([b[4], b[5], b[6], b[7], b[8], b[9], b[10], b[11]]);
    (a, p)
}
