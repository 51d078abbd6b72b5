//! The auction: the sequential greedy award of tiles from a set of bid vectors.
//!
//! [`sequential_greedy`] repeatedly awards the highest remaining bid whose tile is free and whose
//! bidder's bundle is not full; bids are totally ordered (bid, then agent id, then tile), so the
//! assignment is a function of the set of bid vectors only.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::BidVector;

/// An assignment of tiles to owners.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Assignment {
    /// Owner of each assigned tile: tile index → agent id.
    pub owner: BTreeMap<u32, u32>,
}

impl Assignment {
    /// The owner of tile `tile`, if any.
    pub fn owner_of(&self, tile: u32) -> Option<u32> {
        self.owner.get(&tile).copied()
    }

    /// The tiles owned by `agent`, ascending.
    pub fn tiles_of(&self, agent: u32) -> Vec<u32> {
        self.owner
            .iter()
            .filter(|(_, &a)| a == agent)
            .map(|(&t, _)| t)
            .collect()
    }

    /// Every owner's bundle (tiles ascending), by agent id.
    pub fn bundles(&self) -> BTreeMap<u32, Vec<u32>> {
        let mut out: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for (&t, &a) in &self.owner {
            out.entry(a).or_default().push(t);
        }
        out
    }

    /// The bundles as `(agent, tiles)` claims, the input of [`conflicts`] and [`orphans`].
    pub fn claims(&self) -> Vec<(u32, Vec<u32>)> {
        self.bundles().into_iter().collect()
    }

    /// Number of assigned tiles.
    pub fn len(&self) -> usize {
        self.owner.len()
    }

    /// Whether no tile is assigned.
    pub fn is_empty(&self) -> bool {
        self.owner.is_empty()
    }
}

/// Whether a bid takes part in the auction: finite and ≥ 0.
pub(super) fn valid_bid(b: f32) -> bool {
    b.is_finite() && b >= 0.0
}

/// The bundle capacity for an auction over `bids`.
///
/// It is `bundle` if non-zero, otherwise ceil(distinct tiles with a valid bid / agents with a valid
/// bid).
///
/// The automatic capacity is computed from the bids alone, not from anyone's map, so that agents
/// holding the same bid vectors agree on it even when their responsible maps differ.
pub fn bundle_capacity(bids: &[BidVector], bundle: usize) -> usize {
    if bundle > 0 {
        return bundle;
    }
    let valid = |v: &&BidVector| v.bids.iter().any(|b| valid_bid(b.1));
    let agents: BTreeSet<u32> = bids.iter().filter(valid).map(|v| v.agent).collect();
    let tiles: BTreeSet<u32> = bids
        .iter()
        .flat_map(|v| v.bids.iter().filter(|b| valid_bid(b.1)).map(|b| b.0))
        .collect();
    auto_capacity(agents.len(), tiles.len())
}

fn auto_capacity(agents: usize, tiles: usize) -> usize {
    if agents == 0 {
        0
    } else {
        tiles.div_ceil(agents)
    }
}

/// The distinct tiles of an auction, each with a slot in the sweep's `taken` table.
enum Slots {
    /// `slot[tile]`, for tile indices small enough for a table; `u32::MAX` = no bid.
    Dense(Vec<u32>),
    /// The sorted distinct tiles; a tile's slot is its position.
    Sparse(Vec<u32>),
}

impl Slots {
    /// Slots for the tiles in the low halves of `keys`, whose largest tile index is `max`.
    ///
    /// Returns them and the number of distinct tiles.
    fn new(keys: &[u64], max: u32) -> (Slots, usize) {
        if (max as usize) < 4 * keys.len() + 4096 {
            let mut slot = vec![u32::MAX; max as usize + 1];
            let mut n = 0;
            for &k in keys {
                let s = &mut slot[k as u32 as usize];
                if *s == u32::MAX {
                    *s = n;
                    n += 1;
                }
            }
            (Slots::Dense(slot), n as usize)
        } else {
            let mut ids: Vec<u32> = keys.iter().map(|&k| k as u32).collect();
            ids.sort_unstable();
            ids.dedup();
            let n = ids.len();
            (Slots::Sparse(ids), n)
        }
    }

    /// The slot of `tile`, which has a bid.
    fn of(&self, tile: u32) -> usize {
        match self {
            Slots::Dense(slot) => slot[tile as usize] as usize,
            Slots::Sparse(ids) => ids.binary_search(&tile).unwrap_or(0),
        }
    }
}

/// The sequential greedy auction, the centralised reference.
///
/// Repeatedly award the highest remaining bid `(agent, tile)` whose tile is unassigned and whose
/// agent owns fewer than `capacity` tiles, until no such bid remains. A `capacity` of 0 assigns
/// nothing.
///
/// Ties: higher bid (by [`f32::total_cmp`]), then lower agent id, then lower tile index. Bids that
/// are not finite or are negative are ignored. Each agent should appear in one vector (vectors of
/// the same agent share its bundle); the `kind` and `tick` fields are not looked at — filtering by
/// kind and freshness is the caller's job.
///
/// # Cost
///
/// No O(agents·tiles²) rescans, and no full sort either. Each vector's valid bids become `u64`
/// keys `(!bid bits, tile index)`, whose ascending order is (higher bid, lower tile), sorted
/// lazily per vector: the best chunk (about twice the capacity) is selected in O(len) and sorted,
/// and further chunks, doubling, only if the agent runs through it. A small heap over the
/// vectors' current best keys, ordered by (bid, agent, tile), yields the bids in exactly the
/// global tie-break order; an award is made when the tile is free, a full agent leaves the heap
/// with its remaining bids never sorted, and the auction stops once every tile is taken. This
/// equals the repeated-maximum definition because a bid passed over (tile taken, agent full) can
/// never become eligible again. Cost O(B + P·log B) for B bids of which P are examined, P
/// typically a small fraction of B (about 2k of 16k for 16 agents × 1024 tiles with the
/// automatic capacity, which takes well under a millisecond).
pub fn sequential_greedy(bids: &[BidVector], capacity: usize) -> Assignment {
    if capacity == 0 {
        return Assignment::default();
    }
    greedy(bids.iter(), capacity, &mut Scratch::default())
}

/// Reusable buffers of the auction.
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    /// Every vector's keys, one range per vector.
    keys: Vec<u64>,
    /// Each vector's range of `keys`.
    streams: Vec<Stream>,
}

/// Sort key of a valid bid within one vector.
///
/// Ascending key order is descending bid (by [`f32::total_cmp`]), then ascending tile index. For
/// finite bids ≥ 0, with −0 folded into +0, the IEEE bit pattern is monotonic in the value, so
/// ordering the bits is ordering by `total_cmp`.
pub(super) fn key(bid: f32, tile: u32) -> u64 {
    let bits = if bid == 0.0 { 0 } else { bid.to_bits() };
    (u64::from(!bits) << 32) | u64::from(tile)
}

/// One vector's keys in the scratch buffer, consumed in ascending order.
///
/// They are sorted lazily, a chunk at a time: `keys[start..pos]` are consumed, `keys[pos..sorted]`
/// are sorted and `keys[sorted..end]`, all greater, are not sorted yet.
#[derive(Debug, Clone, Copy)]
pub(super) struct Stream {
    pub(super) pos: usize,
    pub(super) sorted: usize,
    pub(super) end: usize,
    /// Size of the next chunk; doubles with each refill, so selection costs O(len) in all.
    pub(super) chunk: usize,
    pub(super) agent: u32,
}

impl Stream {
    /// The smallest unconsumed key, sorting the next chunk if needed.
    pub(super) fn peek(&mut self, keys: &mut [u64]) -> Option<u64> {
        if self.pos == self.sorted {
            if self.sorted == self.end {
                return None;
            }
            let rest = &mut keys[self.sorted..self.end];
            let c = self.chunk.min(rest.len());
            if c < rest.len() {
                rest.select_nth_unstable(c);
            }
            rest[..c].sort_unstable();
            self.sorted += c;
            self.chunk *= 2;
        }
        Some(keys[self.pos])
    }
}

/// The auction over `vectors` with bundle capacity `bundle`.
///
/// A `bundle` of 0 means the automatic capacity ([`bundle_capacity`]).
pub(super) fn greedy<'a>(
    vectors: impl Iterator<Item = &'a BidVector>,
    bundle: usize,
    scratch: &mut Scratch,
) -> Assignment {
    use std::cmp::Reverse;
    let Scratch { keys, streams } = scratch;
    keys.clear();
    streams.clear();
    let mut max_tile = 0;
    for v in vectors {
        let start = keys.len();
        for &(t, b) in &v.bids {
            if valid_bid(b) {
                keys.push(key(b, t));
                max_tile = max_tile.max(t);
            }
        }
        if keys.len() > start {
            streams.push(Stream {
                pos: start,
                sorted: start,
                end: keys.len(),
                chunk: 0,
                agent: v.agent,
            });
        }
    }
    let mut agents: Vec<u32> = streams.iter().map(|s| s.agent).collect();
    agents.sort_unstable();
    agents.dedup();
    let (slots, n_tiles) = Slots::new(keys, max_tile);
    let capacity = if bundle > 0 {
        bundle
    } else {
        auto_capacity(agents.len(), n_tiles)
    };
    if capacity == 0 || n_tiles == 0 {
        return Assignment::default();
    }
    // An agent usually examines a little more than its capacity: the first chunk.
    let first = 2 * capacity.min(n_tiles) + 8;
    streams.iter_mut().for_each(|s| s.chunk = first);
    // A vector's best key with its agent's rank, packed so that ascending order is the global
    // tie-break order: bid part (32 bits) | agent rank | tile | vector.
    let rank: Vec<u128> = streams
        .iter()
        .map(|s| agents.binary_search(&s.agent).unwrap_or(0) as u128)
        .collect();
    let head = |s: usize, k: u64| {
        Reverse((u128::from(k >> 32) << 96) | (rank[s] << 64) | (u128::from(k as u32) << 32) | s as u128)
    };
    let mut heap = std::collections::BinaryHeap::with_capacity(streams.len());
    for (s, st) in streams.iter_mut().enumerate() {
        if let Some(k) = st.peek(keys) {
            heap.push(head(s, k));
        }
    }
    let mut taken = vec![false; n_tiles];
    let mut load = vec![0usize; agents.len()];
    let mut won: Vec<(u32, u32)> = Vec::with_capacity(n_tiles);
    while let Some(Reverse(h)) = heap.pop() {
        let (s, tile) = (h as u32 as usize, (h >> 32) as u32);
        let a = rank[s] as usize;
        if load[a] >= capacity {
            continue; // the agent filled up through another of its vectors
        }
        let slot = slots.of(tile);
        if !taken[slot] {
            taken[slot] = true;
            load[a] += 1;
            won.push((tile, streams[s].agent));
            if won.len() == n_tiles {
                break;
            }
        }
        let st = &mut streams[s];
        st.pos += 1;
        if load[a] < capacity {
            if let Some(k) = st.peek(keys) {
                heap.push(head(s, k));
            }
        }
    }
    won.sort_unstable();
    Assignment {
        owner: won.into_iter().collect(),
    }
}

// ---------------------------------------------------------------------------------------------
// One agent's negotiation state
