//! Consensus on the common map: every observation counted exactly once, lost ones repaired.
//!
//! The common map is the fusion of every agent's observations. Each observation is named by
//! (agent, number); an agent's belief is a function of the *set* of observations it has fused,
//! and fusion adds fixed-point information exactly, so merging is a grow-only set union —
//! idempotent, commutative and associative (a CRDT). [`SeqSet`] is that set, stored as a
//! contiguous prefix per agent plus the runs of numbers seen above it; its prefixes form the version
//! vector that agents gossip in digests. [`History`] keeps an agent's own last observations (a
//! bounded window) and [`History::plan_repair`] answers a peer's digest by retransmitting what
//! the peer lacks, within a per-tick budget and without resending an observation that is still
//! in flight.
//!
//! Memory per agent is bounded: the history holds at most `history` observations (each at most
//! one footprint of readings), and a [`SeqSet`] holds, per peer, one prefix plus a run per
//! stretch of numbers received above a gap.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use std::sync::Arc;

use crate::sensor::Observation;

/// A set of (agent, number) pairs.
///
/// Per agent, it holds every number below a prefix, and runs of numbers above it.
///
/// Agents are team indices, small dense integers, so the per-agent parts sit in a vector indexed
/// by agent (memory grows with the largest agent inserted; a receiver only inserts agents its
/// validation accepted). An agent never inserted and one with nothing in the set are the same.
#[derive(Debug, Clone, Default)]
pub struct SeqSet {
    per: Vec<Numbers>,
}

/// One agent's numbers: all below `prefix`, and the runs above it.
///
/// Each run goes from its first number to one past its last (neither touching another run nor
/// `prefix`): the last run in `last`, the others in `ranges`, mapping each run's first number to
/// its end; and `u64::MAX`, the one number whose run could not end within a `u64`, as a flag of its
/// own (`top`), so that every bound fits a `u64` (numbers come from peers: any `u64` is possible).
/// Runs, not single numbers: a receiver that hears a sender only while in radio range holds a run
/// per stretch it heard, not every number. The form is canonical, so equal sets have equal parts.
/// The runs are a search tree, so that no order of a peer's numbers makes an insert cost more than
/// a logarithm of the runs; and the last run is kept out of the tree, so that the usual insert
/// after a gap (a sender heard in order again) extends it without reading a tree node, a cache miss
/// per delivered message in a large team. One agent's part is a cache line: a receiver's set holds
/// one per sender heard.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
#[repr(align(64))]
struct Numbers {
    prefix: u64,
    /// The runs above the prefix but the last, all ending before `last` starts.
    ranges: BTreeMap<u64, u64>,
    /// The last run above the prefix; `None` when there is no run (then `ranges` is empty).
    last: Option<(u64, u64)>,
    /// Whether `u64::MAX` is in the set (it is never in `prefix` or a run).
    top: bool,
}

impl Numbers {
    fn is_empty(&self) -> bool {
        self.prefix == 0 && self.last.is_none() && !self.top
    }

    fn contains(&self, n: u64) -> bool {
        if n == u64::MAX {
            return self.top;
        }
        if n < self.prefix {
            return true;
        }
        match self.last {
            Some((s, e)) if n >= s => n < e,
            Some(_) => self.ranges.range(..=n).next_back().is_some_and(|(_, &end)| n < end),
            None => false,
        }
    }

    fn insert(&mut self, n: u64) -> bool {
        if n == u64::MAX {
            return !std::mem::replace(&mut self.top, true);
        }
        // From here on `n + 1` cannot overflow.
        if n < self.prefix {
            return false;
        }
        let Some((s, e)) = self.last else {
            // No run above the prefix: in order (the usual case), or a first gap.
            if n == self.prefix {
                self.prefix += 1;
            } else {
                self.last = Some((n, n + 1));
            }
            return true;
        };
        if n >= s {
            if n < e {
                return false;
            }
            if n > e {
                // Past a gap: a new last run.
                self.ranges.insert(s, e);
                self.last = Some((n, n + 1));
            } else {
                // In order after a gap: the last run grows.
                self.last = Some((s, e + 1));
            }
            return true;
        }
        // Below the last run: into the tree, joining the runs it touches.
        let before = self.ranges.range(..=n).next_back().map(|(&s, &e)| (s, e));
        let (mut start, mut end) = (n, n + 1);
        match before {
            Some((_, e)) if n < e => return false,
            // Extends the run that ends right before it.
            Some((s, e)) if e == n => {
                self.ranges.remove(&s);
                start = s;
            }
            _ => {}
        }
        if end == s {
            // Joins the last run.
            self.last = Some((start, e));
        } else {
            // Joins the run that starts right after it.
            if let Some(e) = self.ranges.remove(&end) {
                end = e;
            }
            self.ranges.insert(start, end);
        }
        self.absorb();
        true
    }

    /// Move the runs that now touch the prefix into it.
    fn absorb(&mut self) {
        while let Some((&start, &end)) = self.ranges.first_key_value() {
            if start > self.prefix {
                return;
            }
            self.prefix = self.prefix.max(end);
            self.ranges.remove(&start);
        }
        if let Some((start, end)) = self.last {
            if start <= self.prefix {
                self.prefix = self.prefix.max(end);
                self.last = None;
            }
        }
    }

    /// The runs above the prefix, in order, `u64::MAX` as the run `[u64::MAX, 2⁶⁴)`.
    fn runs(&self) -> impl Iterator<Item = (u128, u128)> + '_ {
        self.ranges
            .iter()
            .map(|(&s, &e)| (s, e))
            .chain(self.last)
            .map(|(s, e)| (u128::from(s), u128::from(e)))
            .chain(self.top.then_some((u128::from(u64::MAX), 1 << 64)))
    }

    fn len(&self) -> u128 {
        u128::from(self.prefix) + self.runs().map(|(s, e)| e - s).sum::<u128>()
    }

    /// The prefix as a count of numbers from 0 (all 2⁶⁴ of them saturate to `u64::MAX`).
    fn prefix(&self) -> u64 {
        self.prefix
    }
}

impl PartialEq for SeqSet {
    fn eq(&self, other: &Self) -> bool {
        let n = self.per.len().max(other.per.len());
        let empty = Numbers::default();
        (0..n).all(|a| self.per.get(a).unwrap_or(&empty) == other.per.get(a).unwrap_or(&empty))
    }
}

impl Eq for SeqSet {}

impl SeqSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    fn numbers_mut(&mut self, agent: u32) -> &mut Numbers {
        let a = agent as usize;
        if a >= self.per.len() {
            self.per.resize_with(a + 1, Numbers::default);
        }
        &mut self.per[a]
    }

    /// Ask the memory system for `agent`'s slot without waiting for it.
    ///
    /// A later insert or lookup will read the slot: a large team's receivers each touch a slot per
    /// delivered message, and the slots of a tick's senders are far apart and out of cache. Only a
    /// hint.
    #[inline]
    pub(crate) fn prefetch(&self, agent: u32) {
        if let Some(n) = self.per.get(agent as usize) {
            crate::hint::prefetch(n);
        }
    }

    /// Insert; `true` if it was not there before.
    pub fn insert(&mut self, agent: u32, number: u64) -> bool {
        self.numbers_mut(agent).insert(number)
    }

    /// Whether (agent, number) is in the set.
    pub fn contains(&self, agent: u32, number: u64) -> bool {
        self.per.get(agent as usize).is_some_and(|n| n.contains(number))
    }

    /// How many of `agent`'s numbers, from 0, are all in the set.
    pub fn prefix(&self, agent: u32) -> u64 {
        self.per.get(agent as usize).map_or(0, Numbers::prefix)
    }

    /// The version vector: each agent's contiguous prefix (agents with a zero prefix left out).
    pub fn version_vector(&self) -> Vec<(u32, u64)> {
        self.per
            .iter()
            .enumerate()
            .filter(|(_, n)| n.prefix > 0)
            .map(|(a, n)| (a as u32, n.prefix()))
            .collect()
    }

    /// Number of (agent, number) pairs (saturating at `u64::MAX`).
    pub fn len(&self) -> u64 {
        u64::try_from(self.per.iter().map(Numbers::len).sum::<u128>()).unwrap_or(u64::MAX)
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.per.iter().all(Numbers::is_empty)
    }

    /// Add every number of `agent` below `prefix` (a summary covered them).
    pub fn insert_prefix(&mut self, agent: u32, prefix: u64) {
        let n = self.numbers_mut(agent);
        if prefix > n.prefix {
            n.prefix = prefix;
            n.absorb();
        }
    }

    /// Union with another set.
    pub fn merge(&mut self, other: &SeqSet) {
        for (a, n) in other.per.iter().enumerate() {
            let a = a as u32;
            for k in (0..u128::from(n.prefix)).chain(n.runs().flat_map(|(s, e)| s..e)) {
                // Every number held is a `u64`.
                self.insert(a, k as u64);
            }
        }
    }
}

/// An agent's own recent observations, for retransmission.
#[derive(Debug, Clone, Default)]
pub struct History {
    capacity: usize,
    /// Observations numbered `first..first + len`, with the tick each was last sent.
    entries: VecDeque<(Arc<Observation>, u64)>,
    first: u64,
    /// Numbers peers asked for, not yet retransmitted.
    wanted: BTreeSet<u64>,
}

impl History {
    /// A history of at most `capacity` observations.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            ..Default::default()
        }
    }

    /// Record an own observation (numbers must be consecutive from 0), sent at `tick`.
    ///
    /// Returns the observation that fell out of the window, if one did.
    pub fn push(&mut self, obs: Arc<Observation>, tick: u64) -> Option<Arc<Observation>> {
        if self.capacity == 0 {
            self.first = obs.number + 1;
            return Some(obs);
        }
        debug_assert_eq!(obs.number, self.first + self.entries.len() as u64);
        self.entries.push_back((obs, tick));
        if self.entries.len() > self.capacity {
            self.first += 1;
            return self.entries.pop_front().map(|(o, _)| o);
        }
        None
    }

    /// Number of the oldest observation still held.
    pub fn first(&self) -> u64 {
        self.first
    }

    /// One past the newest observation.
    pub fn end(&self) -> u64 {
        self.first + self.entries.len() as u64
    }

    /// Want the next `budget` of our observations that a peer holding `0..prefix` lacks.
    ///
    /// The peer holds our observations `0..prefix` (and maybe some above). Returns how many
    /// requested numbers fell out of the history (lost for good).
    pub fn request(&mut self, prefix: u64, budget: usize) -> u64 {
        let end = self.end();
        let from = prefix.max(self.first);
        let lost = self.first.saturating_sub(prefix);
        for n in from..end.min(from + budget as u64) {
            self.wanted.insert(n);
        }
        lost
    }

    /// The observations to retransmit at `tick`.
    ///
    /// These are the wanted ones not sent within `resend_after` ticks, at most `budget`, oldest
    /// first.
    pub fn plan_repair(&mut self, tick: u64, budget: usize, resend_after: u64) -> Vec<Arc<Observation>> {
        let mut out = Vec::new();
        let wanted = std::mem::take(&mut self.wanted);
        for n in wanted {
            if n < self.first || n >= self.end() {
                continue;
            }
            if out.len() >= budget {
                self.wanted.insert(n);
                continue;
            }
            let (obs, sent) = &mut self.entries[(n - self.first) as usize];
            if tick >= *sent + resend_after {
                *sent = tick;
                out.push(obs.clone());
            }
        }
        out
    }
}

#[cfg(test)]
mod tests;
