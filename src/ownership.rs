//! Negotiated region ownership: which agent of a kind searches which tile of the responsible map.
//!
//! # What is negotiated
//!
//! The responsible map ([`ResponsibleMap`]) gives every tile to a *kind*. Among the agents of that
//! kind, each tile should have exactly one *owner*, and each agent a bounded bundle of tiles
//! that are worth a lot to it and close by. This module computes that assignment; it is pure and
//! synchronous (no tokio, no transport): the agent loop broadcasts [`BidVector`]s and feeds what
//! it hears into an [`Ownership`].
//!
//! # How: a market with shared bids
//!
//! 1. Every agent prices the tiles of its kind with [`compute_bids`]: a tile's value (the sum of
//!    the kind's gain rate over its cells) discounted by the travel time to it, and keeps its
//!    best [`OwnershipParams::max_bids`] tiles (bounded message size). It broadcasts that
//!    [`BidVector`], stamped with the tick.
//! 2. Every agent keeps the latest bid vector of every live peer of its kind ([`Ownership::observe`])
//!    and runs the same centralised auction locally on its own bids plus its peers'
//!    ([`Ownership::assign`]): the **sequential greedy** auction of [`sequential_greedy`] —
//!    repeatedly award the highest remaining bid whose tile is free and whose bidder's bundle is
//!    not full. This is the bundle-building phase of CBBA with the bids themselves as the shared
//!    state instead of winning bids: agents that hold the same bid vectors compute the same
//!    assignment, so with lossless sharing there are no conflicts at all. With lossy or delayed
//!    links the views differ for a while and so may the assignments; [`conflicts`] and
//!    [`orphans`] measure that, and the views re-converge as bid vectors get through.
//!
//! # Why it is deterministic
//!
//! The auction is a function of the *set* of bid vectors only. Bids are totally ordered: higher
//! bid first (by [`f32::total_cmp`]; non-finite and negative bids are invalid and ignored), then
//! lower agent id, then lower tile index, so there are no ties left to chance. All state is in
//! `BTreeMap`s, sorted vectors and plain tables (no `HashMap`); nothing depends on hash order,
//! arrival order or wall time.
//! [`Ownership::observe`] keeps, per peer, the vector with the greatest `(tick, content)`, a
//! join that does not depend on the order or multiplicity of deliveries.
//!
//! # What the time-to-live does
//!
//! A claim lives only as long as its bidder is heard: a peer whose latest bid vector is more than
//! [`OwnershipParams::ttl`] ticks old is dropped by [`Ownership::expire`], and the next
//! [`Ownership::assign`] re-auctions its tiles among the survivors. Messages that are already
//! older than the TTL when they arrive are refused, so a late delivery cannot resurrect a dead
//! peer.
//!
//! # Team-level metrics
//!
//! [`conflicts`] (tiles claimed by two or more agents) and [`orphans`] (tiles of a kind with no
//! live owner) are computed by the report from every agent's announced owned tiles.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::decompose::ResponsibleMap;
use crate::grid::Pos;

// ---------------------------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------------------------

/// Parameters of the ownership negotiation (a `[ownership]` table once wired into the scenario).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OwnershipParams {
    /// Most tiles an agent bids on per bid vector (its best ones), bounding the message size at
    /// 9 bytes per bid or fewer (bincode, varint tile index). A tile that nobody bids on stays
    /// unowned, so this should be at least the tiles of a kind over the agents of the kind.
    /// Default 64; 1..=4096.
    pub max_bids: usize,
    /// Bundle capacity: most tiles one agent may own. 0 = automatic, ceil(tiles bid on / agents
    /// bidding), which spreads the tiles evenly. Default 0; 0..=4096.
    pub bundle: usize,
    /// Time-to-live of a peer's claims, ticks: a peer whose latest bid vector is older than this
    /// is dropped and its tiles re-negotiated. Default 30; 1..=1,000,000.
    pub ttl: u64,
    /// Travel-time horizon, ticks: a tile this many ticks away bids half its value (see
    /// [`compute_bids`]). Default 50; >0..=1,000,000.
    pub horizon: f64,
}

impl Default for OwnershipParams {
    fn default() -> Self {
        Self {
            max_bids: 64,
            bundle: 0,
            ttl: 30,
            horizon: 50.0,
        }
    }
}

impl From<&crate::config::OwnershipConfig> for OwnershipParams {
    fn from(c: &crate::config::OwnershipConfig) -> Self {
        Self {
            max_bids: c.max_bids,
            bundle: c.bundle,
            ttl: c.ttl,
            horizon: c.horizon,
        }
    }
}

impl OwnershipParams {
    /// Check every field against its allowed range; errors name the key under `ownership.`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let err = |key: &str, allowed: &str, v: String| ConfigError {
            path: format!("ownership.{key}"),
            message: format!("{v} is out of range; allowed {allowed}"),
        };
        if !(1..=4096).contains(&self.max_bids) {
            return Err(err("max_bids", "1..=4096", self.max_bids.to_string()));
        }
        if self.bundle > 4096 {
            return Err(err("bundle", "0..=4096", self.bundle.to_string()));
        }
        if !(1..=1_000_000).contains(&self.ttl) {
            return Err(err("ttl", "1..=1000000", self.ttl.to_string()));
        }
        if !(self.horizon > 0.0 && self.horizon <= 1e6) {
            return Err(err("horizon", ">0..=1000000", self.horizon.to_string()));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Bids
// ---------------------------------------------------------------------------------------------

/// One agent's bids on the tiles of its kind, as broadcast.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BidVector {
    /// The bidder.
    pub agent: u32,
    /// The bidder's kind index (the team's kind order).
    pub kind: u16,
    /// Tick at which the bids were computed; newer vectors replace older ones.
    pub tick: u64,
    /// `(tile index, bid)` pairs sorted by tile index; the tile index is `ty * tiles_w + tx`.
    /// Bids are finite and ≥ 0 (others are ignored by the auction).
    pub bids: Vec<(u32, f32)>,
}

/// The index of tile `t` in a tile grid `tiles_w` columns wide: `t.y * tiles_w + t.x`.
pub fn tile_index(t: Pos, tiles_w: usize) -> u32 {
    (t.y as usize * tiles_w + t.x as usize) as u32
}

/// The tile at `index` in a tile grid `tiles_w` (≥ 1) columns wide; inverse of [`tile_index`].
pub fn tile_pos(index: u32, tiles_w: usize) -> Pos {
    let w = tiles_w.max(1);
    Pos::new((index as usize % w) as i32, (index as usize / w) as i32)
}

/// Indices of the tiles that `map` gives to `kind`, ascending.
pub fn tiles_of_kind(map: &ResponsibleMap, kind: usize) -> Vec<u32> {
    let tw = map.tiles.width();
    (0..map.tiles.len())
        .filter(|&i| usize::from(map.tiles.as_slice()[i]) == kind)
        .map(|i| tile_index(map.tiles.pos_of(i), tw))
        .collect()
}

/// The bids of agent `agent` of kind `kind`, standing at `pos` and moving `speed` cells per tick.
///
/// For every tile that `map.tiles` gives to `kind`:
///
/// - value `v` = sum of `map.rates[kind]` over the tile's cells (nats per tick), clamped to ≥ 0;
/// - travel `t` = Chebyshev distance from `pos` to the tile's centre cell / `speed`, ticks
///   (a speed of 0 counts as 1);
/// - **bid = v / (1 + t / horizon)** with `horizon` = [`OwnershipParams::horizon`].
///
/// The hyperbolic discount is chosen over `v − λ·t` because it is never negative (no clamping,
/// which would create artificial ties at 0), is scale-free (the ratio of two bids depends only on
/// values and travel times, not on the units of the gain rate, so one `horizon` suits every
/// kind) and keeps nearer tiles strictly ahead of farther tiles of equal, positive value.
///
/// Only the best [`OwnershipParams::max_bids`] tiles are kept (ties by lower tile index); the
/// result is sorted by tile index. An unknown `kind` gives an empty vector.
pub fn compute_bids(
    agent: u32,
    kind: usize,
    pos: Pos,
    speed: u32,
    map: &ResponsibleMap,
    params: &OwnershipParams,
    tick: u64,
) -> BidVector {
    let mut bids = Vec::new();
    if let Some(rate) = map.rate(kind) {
        let tw = map.tiles.width();
        let speed = f64::from(speed.max(1));
        let horizon = params.horizon.max(f64::MIN_POSITIVE);
        for i in 0..map.tiles.len() {
            if usize::from(map.tiles.as_slice()[i]) != kind {
                continue;
            }
            let t = map.tiles.pos_of(i);
            let rect = map.tile_rect(t);
            if rect.is_empty() {
                continue;
            }
            let value: f64 = rect
                .cells()
                .map(|c| f64::from(rate.get(c).copied().unwrap_or(0.0)))
                .sum();
            let value = if value.is_finite() { value.max(0.0) } else { 0.0 };
            let centre = Pos::new((rect.x0 + rect.x1 - 1) / 2, (rect.y0 + rect.y1 - 1) / 2);
            let travel = f64::from(pos.chebyshev(centre)) / speed;
            let bid = (value / (1.0 + travel / horizon)).min(f64::from(f32::MAX)) as f32;
            bids.push((tile_index(t, tw), bid));
        }
    }
    let keep = params.max_bids.max(1);
    if bids.len() > keep {
        bids.sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        bids.truncate(keep);
        bids.sort_unstable_by_key(|b| b.0);
    }
    BidVector {
        agent,
        kind: kind as u16,
        tick,
        bids,
    }
}

// ---------------------------------------------------------------------------------------------
// The auction
// ---------------------------------------------------------------------------------------------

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
fn valid_bid(b: f32) -> bool {
    b.is_finite() && b >= 0.0
}

/// The bundle capacity for an auction over `bids`: `bundle` if non-zero, otherwise
/// ceil(distinct tiles with a valid bid / agents with a valid bid).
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
    /// Slots for the tiles in the low halves of `keys`, whose largest tile index is `max`;
    /// returns them and the number of distinct tiles.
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

/// The sequential greedy auction, the centralised reference: repeatedly award the highest
/// remaining bid `(agent, tile)` whose tile is unassigned and whose agent owns fewer than
/// `capacity` tiles, until no such bid remains. A `capacity` of 0 assigns nothing.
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
struct Scratch {
    /// Every vector's keys, one range per vector.
    keys: Vec<u64>,
    /// Each vector's range of `keys`.
    streams: Vec<Stream>,
}

/// Sort key of a valid bid within one vector: ascending order = descending bid (by
/// [`f32::total_cmp`]), then ascending tile index. For finite bids ≥ 0, with −0 folded into +0, the
/// IEEE bit pattern is monotonic in the value, so ordering the bits is ordering by `total_cmp`.
fn key(bid: f32, tile: u32) -> u64 {
    let bits = if bid == 0.0 { 0 } else { bid.to_bits() };
    (u64::from(!bits) << 32) | u64::from(tile)
}

/// One vector's keys in the scratch buffer, consumed in ascending order by sorting them lazily,
/// a chunk at a time: `keys[start..pos]` are consumed, `keys[pos..sorted]` are sorted and
/// `keys[sorted..end]`, all greater, are not sorted yet.
#[derive(Debug, Clone, Copy)]
struct Stream {
    pos: usize,
    sorted: usize,
    end: usize,
    /// Size of the next chunk; doubles with each refill, so selection costs O(len) in all.
    chunk: usize,
    agent: u32,
}

impl Stream {
    /// The smallest unconsumed key, sorting the next chunk if needed.
    fn peek(&mut self, keys: &mut [u64]) -> Option<u64> {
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

/// The auction over `vectors` with bundle capacity `bundle`, or the automatic capacity
/// ([`bundle_capacity`]) if `bundle` is 0.
fn greedy<'a>(vectors: impl Iterator<Item = &'a BidVector>, bundle: usize, scratch: &mut Scratch) -> Assignment {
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
// ---------------------------------------------------------------------------------------------

/// One agent's negotiation state: its own bids, its live peers' latest bids, the assignment.
#[derive(Debug, Clone)]
pub struct Ownership {
    me: u32,
    kind: usize,
    params: OwnershipParams,
    own: Option<BidVector>,
    peers: BTreeMap<u32, BidVector>,
    assignment: Assignment,
    tiles_w: usize,
    scratch: Scratch,
}

impl Ownership {
    /// The state of agent `me` of kind index `kind`, knowing no bids yet.
    pub fn new(me: u32, kind: usize, params: OwnershipParams) -> Self {
        Self {
            me,
            kind,
            params,
            own: None,
            peers: BTreeMap::new(),
            assignment: Assignment::default(),
            tiles_w: 0,
            scratch: Scratch::default(),
        }
    }

    /// This agent's id.
    pub fn me(&self) -> u32 {
        self.me
    }

    /// This agent's kind index.
    pub fn kind(&self) -> usize {
        self.kind
    }

    /// The parameters.
    pub fn params(&self) -> &OwnershipParams {
        &self.params
    }

    /// Compute this agent's bids on `map` ([`compute_bids`]), adopt them ([`Ownership::set_own`])
    /// and remember the tile-grid width for [`Ownership::owned`]. Returns the vector to broadcast.
    pub fn bid(&mut self, pos: Pos, speed: u32, map: &ResponsibleMap, tick: u64) -> &BidVector {
        self.tiles_w = map.tiles.width();
        let v = compute_bids(self.me, self.kind, pos, speed, map, &self.params, tick);
        self.own.insert(v)
    }

    /// Set the tile-grid width (columns) used to turn tile indices into positions in
    /// [`Ownership::owned`]; [`Ownership::bid`] sets it from the map.
    pub fn set_tiles_width(&mut self, tiles_w: usize) {
        self.tiles_w = tiles_w;
    }

    /// Adopt `bids` as this agent's own bids (its `agent` field is set to [`Ownership::me`]).
    /// Own bids never expire.
    pub fn set_own(&mut self, mut bids: BidVector) {
        bids.agent = self.me;
        self.own = Some(bids);
    }

    /// This agent's own bids, if set.
    pub fn own_bids(&self) -> Option<&BidVector> {
        self.own.as_ref()
    }

    /// Take in a peer's bid vector heard at tick `now`. Returns whether it was stored.
    ///
    /// Ignored: vectors of another kind, echoes of this agent's own id, vectors already older
    /// than the TTL at `now` (so a late delivery cannot resurrect an expired peer), and vectors
    /// not newer than the one held. Between two vectors of the same tick the one with the greater
    /// content is kept, so the outcome does not depend on the order of deliveries.
    pub fn observe(&mut self, bids: &BidVector, now: u64) -> bool {
        if usize::from(bids.kind) != self.kind || bids.agent == self.me {
            return false;
        }
        if now.saturating_sub(bids.tick) > self.params.ttl {
            return false;
        }
        match self.peers.get(&bids.agent) {
            Some(held) if !newer(bids, held) => false,
            _ => {
                self.peers.insert(bids.agent, bids.clone());
                true
            }
        }
    }

    /// Drop the peers whose latest bid vector is more than [`OwnershipParams::ttl`] ticks older
    /// than `now`; returns their ids, ascending. Their tiles are re-auctioned by the next
    /// [`Ownership::assign`].
    pub fn expire(&mut self, now: u64) -> Vec<u32> {
        let ttl = self.params.ttl;
        let dead: Vec<u32> = self
            .peers
            .iter()
            .filter(|(_, v)| now.saturating_sub(v.tick) > ttl)
            .map(|(&a, _)| a)
            .collect();
        for a in &dead {
            self.peers.remove(a);
        }
        dead
    }

    /// Recompute the assignment by [`sequential_greedy`] over the own bids and the live peers'
    /// latest bids, with capacity [`OwnershipParams::bundle`] or, if 0, the automatic
    /// [`bundle_capacity`]. O(B + P·log B) for B bids of which P are examined (see
    /// [`sequential_greedy`]); reuses its buffers.
    pub fn assign(&mut self) -> &Assignment {
        let vectors = self.own.iter().chain(self.peers.values());
        self.assignment = greedy(vectors, self.params.bundle, &mut self.scratch);
        &self.assignment
    }

    /// The latest assignment (as of the last [`Ownership::assign`]).
    pub fn assignment(&self) -> &Assignment {
        &self.assignment
    }

    /// Indices of the tiles this agent owns under the latest assignment, ascending.
    pub fn owned_tiles(&self) -> Vec<u32> {
        self.assignment.tiles_of(self.me)
    }

    /// Coordinates (tile grid) of the tiles this agent owns under the latest assignment, in tile
    /// index order. Empty while the tile-grid width is unknown (neither [`Ownership::bid`] nor
    /// [`Ownership::set_tiles_width`] called).
    pub fn owned(&self) -> Vec<Pos> {
        if self.tiles_w == 0 {
            return Vec::new();
        }
        self.owned_tiles()
            .into_iter()
            .map(|t| tile_pos(t, self.tiles_w))
            .collect()
    }

    /// Ids of the peers whose bids are held (not expired), ascending; excludes this agent.
    pub fn live_peers(&self) -> Vec<u32> {
        self.peers.keys().copied().collect()
    }
}

/// Whether `a` supersedes `b`: a later tick, or the same tick and greater content.
fn newer(a: &BidVector, b: &BidVector) -> bool {
    a.tick.cmp(&b.tick).then_with(|| content_cmp(a, b)).is_gt()
}

/// A total order on bid lists: lexicographic by `(tile, bid)`, bids by [`f32::total_cmp`].
fn content_cmp(a: &BidVector, b: &BidVector) -> std::cmp::Ordering {
    for (x, y) in a.bids.iter().zip(&b.bids) {
        let o = x.0.cmp(&y.0).then(x.1.total_cmp(&y.1));
        if o.is_ne() {
            return o;
        }
    }
    a.bids.len().cmp(&b.bids.len())
}

// ---------------------------------------------------------------------------------------------
// Team-level metrics
// ---------------------------------------------------------------------------------------------

/// Number of tiles claimed by two or more distinct agents. `claims` holds each agent's announced
/// owned tiles.
pub fn conflicts(claims: &[(u32, Vec<u32>)]) -> usize {
    let mut owners: BTreeMap<u32, BTreeSet<u32>> = BTreeMap::new();
    for (a, tiles) in claims {
        for &t in tiles {
            owners.entry(t).or_default().insert(*a);
        }
    }
    owners.values().filter(|s| s.len() >= 2).count()
}

/// Number of distinct tiles of `tiles_of_kind` that no agent in `live` claims.
pub fn orphans(tiles_of_kind: &[u32], claims: &[(u32, Vec<u32>)], live: &BTreeSet<u32>) -> usize {
    let owned: BTreeSet<u32> = claims
        .iter()
        .filter(|(a, _)| live.contains(a))
        .flat_map(|(_, tiles)| tiles.iter().copied())
        .collect();
    let wanted: BTreeSet<u32> = tiles_of_kind.iter().copied().collect();
    wanted.difference(&owned).count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use proptest::prelude::*;

    fn bv(agent: u32, kind: u16, tick: u64, bids: &[(u32, f32)]) -> BidVector {
        BidVector {
            agent,
            kind,
            tick,
            bids: bids.to_vec(),
        }
    }

    fn params(bundle: usize, ttl: u64) -> OwnershipParams {
        OwnershipParams {
            bundle,
            ttl,
            ..OwnershipParams::default()
        }
    }

    /// The literal definition: rescan every remaining eligible bid for the maximum, award, repeat.
    fn naive_greedy(bids: &[BidVector], capacity: usize) -> Assignment {
        let mut owner = BTreeMap::new();
        let mut load: BTreeMap<u32, usize> = BTreeMap::new();
        loop {
            let mut best: Option<(f32, u32, u32)> = None;
            for v in bids {
                if load.get(&v.agent).copied().unwrap_or(0) >= capacity {
                    continue;
                }
                for &(t, b) in &v.bids {
                    if !valid_bid(b) || owner.contains_key(&t) {
                        continue;
                    }
                    let better = match best {
                        None => true,
                        Some((bb, ba, bt)) => b.total_cmp(&bb).then(ba.cmp(&v.agent)).then(bt.cmp(&t)).is_gt(),
                    };
                    if better {
                        best = Some((b, v.agent, t));
                    }
                }
            }
            match best {
                None => break,
                Some((_, a, t)) => {
                    owner.insert(t, a);
                    *load.entry(a).or_default() += 1;
                }
            }
        }
        Assignment { owner }
    }

    fn bid_value() -> impl Strategy<Value = f32> {
        // Small integers force ties; the continuous range the general case.
        prop_oneof![(0u8..4).prop_map(f32::from), 0.0f32..100.0]
    }

    /// 2–12 agents with distinct, non-dense ids, each bidding on a random subset of 1–64 tiles.
    fn bid_sets() -> impl Strategy<Value = Vec<BidVector>> {
        (prop::collection::btree_set(0u32..1000, 2..=12), 1u32..=64).prop_flat_map(|(agents, ntiles)| {
            let agents: Vec<u32> = agents.into_iter().collect();
            let n = agents.len();
            prop::collection::vec(
                prop::collection::btree_map(0..ntiles, bid_value(), 0..=ntiles as usize),
                n,
            )
            .prop_map(move |maps| {
                agents
                    .iter()
                    .zip(maps)
                    .map(|(&a, m)| BidVector {
                        agent: a,
                        kind: 0,
                        tick: 1,
                        bids: m.into_iter().collect(),
                    })
                    .collect()
            })
        })
    }

    /// A `tw × th` tile grid of `tile`-cell tiles with kinds `kinds(tx, ty)` and every kind's
    /// rate `rate(x, y)`.
    fn map(
        tw: usize,
        th: usize,
        tile: usize,
        nk: usize,
        kinds: impl Fn(usize, usize) -> u8,
        rate: impl Fn(usize, usize) -> f32,
    ) -> ResponsibleMap {
        let tiles = Grid::from_fn(tw, th, &kinds);
        ResponsibleMap {
            cells: Grid::from_fn(tw * tile, th * tile, |x, y| kinds(x / tile, y / tile)),
            tiles,
            tile,
            rates: (0..nk).map(|_| Grid::from_fn(tw * tile, th * tile, &rate)).collect(),
        }
    }

    // --- the auction ---------------------------------------------------------------------------

    #[test]
    fn greedy_hand_computed_three_agents_four_tiles() {
        let bids = vec![
            bv(0, 0, 1, &[(0, 10.0), (1, 9.0), (2, 8.0), (3, 1.0)]),
            bv(1, 0, 1, &[(0, 10.0), (1, 3.0), (2, 2.0), (3, 5.0)]),
            bv(2, 0, 1, &[(0, 1.0), (1, 1.0), (2, 7.0), (3, 4.0)]),
        ];
        assert_eq!(bundle_capacity(&bids, 0), 2); // ceil(4 / 3)
                                                  // (10, a0, t0) wins the tie with (10, a1, t0); (9, a0, t1) fills a0; (8, a0, t2) is
                                                  // skipped (a0 full); (7, a2, t2); (5, a1, t3) beats (4, a2, t3).
        let a = sequential_greedy(&bids, 2);
        let want: BTreeMap<u32, u32> = [(0, 0), (1, 0), (2, 2), (3, 1)].into_iter().collect();
        assert_eq!(a.owner, want);
        assert_eq!(a.tiles_of(0), vec![0, 1]);
        assert_eq!(a.owner_of(3), Some(1));
        assert_eq!(a.claims(), vec![(0, vec![0, 1]), (1, vec![3]), (2, vec![2])]);
        // Capacity 1: a0 takes t0, a2 takes t2, a1 takes t3; everyone is then full, so t1 stays
        // unassigned.
        let a1 = sequential_greedy(&bids, 1);
        let want1: BTreeMap<u32, u32> = [(0, 0), (2, 2), (3, 1)].into_iter().collect();
        assert_eq!(a1.owner, want1);
    }

    #[test]
    fn greedy_ties_go_to_lower_agent_id_then_lower_tile() {
        // Vectors deliberately out of agent order.
        let bids = vec![
            bv(9, 0, 1, &[(4, 5.0)]),
            bv(3, 0, 1, &[(4, 5.0)]),
            bv(7, 0, 1, &[(4, 5.0)]),
        ];
        assert_eq!(sequential_greedy(&bids, 1).owner_of(4), Some(3));
        // One agent, two equal bids, room for one: the lower tile index.
        let one = vec![bv(1, 0, 1, &[(2, 1.0), (6, 1.0)])];
        assert_eq!(sequential_greedy(&one, 1).tiles_of(1), vec![2]);
        // A higher bid beats a lower id.
        let higher = vec![bv(0, 0, 1, &[(0, 1.0)]), bv(5, 0, 1, &[(0, 1.5)])];
        assert_eq!(sequential_greedy(&higher, 1).owner_of(0), Some(5));
    }

    #[test]
    fn invalid_bids_are_ignored() {
        let bids = vec![
            bv(0, 0, 1, &[(0, f32::NAN), (1, -1.0), (2, f32::INFINITY)]),
            bv(1, 0, 1, &[(0, 0.5), (1, 0.0), (2, -0.0)]),
        ];
        let a = sequential_greedy(&bids, 4);
        assert_eq!(a.tiles_of(0), Vec::<u32>::new());
        assert_eq!(a.tiles_of(1), vec![0, 1, 2]);
        assert_eq!(bundle_capacity(&bids, 0), 3); // one valid bidder, three tiles
    }

    #[test]
    fn capacity_zero_or_no_bids_assigns_nothing() {
        let bids = vec![bv(0, 0, 1, &[(0, 1.0)])];
        assert!(sequential_greedy(&bids, 0).is_empty());
        assert!(sequential_greedy(&[], 3).is_empty());
        assert_eq!(bundle_capacity(&[], 0), 0);
        assert_eq!(bundle_capacity(&bids, 5), 5);
    }

    #[test]
    fn sort_key_order_is_total_cmp_order() {
        let vals = [0.0f32, -0.0, 1e-40, 1e-3, 0.5, 1.0, 2.0, 1e30, f32::MAX];
        let norm = |v: f32| if v == 0.0 { 0.0 } else { v }; // −0 and +0 are the same bid
        for &x in &vals {
            for &y in &vals {
                // Ascending key order is descending bid order.
                assert_eq!(key(x, 0).cmp(&key(y, 0)), norm(y).total_cmp(&norm(x)), "{x} vs {y}");
            }
        }
        assert!(key(1.0, 3) < key(1.0, 4), "then lower tile");
        assert!(key(2.0, u32::MAX) < key(1.0, 0), "bid first");
    }

    #[test]
    fn stream_yields_keys_in_ascending_order() {
        let mut keys: Vec<u64> = (0..257u64)
            .map(|i| i.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 50)
            .collect();
        let mut want = keys.clone();
        want.sort_unstable();
        let mut st = Stream {
            pos: 0,
            sorted: 0,
            end: keys.len(),
            chunk: 3,
            agent: 0,
        };
        let mut got = Vec::new();
        while let Some(k) = st.peek(&mut keys) {
            got.push(k);
            st.pos += 1;
        }
        assert_eq!(got, want);
    }

    #[test]
    fn an_agent_split_over_two_vectors_shares_one_bundle() {
        let bids = vec![
            bv(1, 0, 1, &[(0, 5.0)]),
            bv(2, 0, 1, &[(0, 1.0), (1, 1.0)]),
            bv(1, 0, 1, &[(1, 4.0)]),
        ];
        let a = sequential_greedy(&bids, 1);
        assert_eq!(a, naive_greedy(&bids, 1));
        assert_eq!((a.owner_of(0), a.owner_of(1)), (Some(1), Some(2)));
    }

    proptest! {
        #[test]
        fn greedy_matches_naive_reference(bids in bid_sets(), cap in 1usize..6) {
            let naive = naive_greedy(&bids, cap);
            prop_assert_eq!(&sequential_greedy(&bids, cap), &naive);
            // Also with the automatic capacity, and with the buffers reused.
            let mut scratch = Scratch::default();
            let auto = bundle_capacity(&bids, 0);
            prop_assert_eq!(&greedy(bids.iter(), 0, &mut scratch), &naive_greedy(&bids, auto));
            prop_assert_eq!(&greedy(bids.iter(), cap, &mut scratch), &naive);
            // Tile indices too large for the dense slot table take the sparse path.
            let mut sparse = bids.clone();
            for v in &mut sparse {
                v.bids.iter_mut().for_each(|b| b.0 = b.0 * 100_003 + 7);
            }
            let spread = |a: &Assignment| Assignment {
                owner: a.owner.iter().map(|(&t, &o)| (t * 100_003 + 7, o)).collect(),
            };
            prop_assert_eq!(sequential_greedy(&sparse, cap), spread(&naive));
        }

        #[test]
        fn greedy_respects_capacity(bids in bid_sets(), cap in 1usize..6) {
            let a = sequential_greedy(&bids, cap);
            for (agent, tiles) in a.bundles() {
                prop_assert!(tiles.len() <= cap, "agent {} owns {} > {}", agent, tiles.len(), cap);
            }
            // Every award is to a bidder of that tile.
            for (&t, &agent) in &a.owner {
                let v = bids.iter().find(|v| v.agent == agent).unwrap();
                prop_assert!(v.bids.iter().any(|b| b.0 == t));
            }
        }

        #[test]
        fn greedy_assigns_every_bid_tile_when_capacity_suffices(
            bids in bid_sets(),
            n in 1usize..12,
            ntiles in 1u32..64,
            seed in any::<u64>(),
        ) {
            // Sparse bids, capacity ≥ the number of tiles: every tile with a bid is assigned.
            let bid_tiles: BTreeSet<u32> = bids.iter().flat_map(|v| v.bids.iter().map(|b| b.0)).collect();
            let a = sequential_greedy(&bids, bid_tiles.len().max(1));
            prop_assert_eq!(a.owner.keys().copied().collect::<BTreeSet<_>>(), bid_tiles);
            // Everyone bids on every tile and total capacity ≥ tiles (the automatic capacity):
            // every tile is assigned.
            let full: Vec<BidVector> = (0..n as u32)
                .map(|a| BidVector {
                    agent: a,
                    kind: 0,
                    tick: 0,
                    bids: (0..ntiles).map(|t| (t, ((seed ^ u64::from(a * 64 + t)).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as f32)).collect(),
                })
                .collect();
            let cap = bundle_capacity(&full, 0);
            prop_assert!(cap * n >= ntiles as usize);
            prop_assert_eq!(sequential_greedy(&full, cap).len(), ntiles as usize);
        }

        #[test]
        fn lossless_sharing_every_agent_matches_central_greedy(bids in bid_sets(), bundle in 0usize..4) {
            let p = params(bundle, 30);
            let central = sequential_greedy(&bids, bundle_capacity(&bids, bundle));
            let mut claims = Vec::new();
            for mine in &bids {
                let mut o = Ownership::new(mine.agent, 0, p.clone());
                o.set_own(mine.clone());
                for peer in &bids {
                    o.observe(peer, 1);
                }
                prop_assert_eq!(o.live_peers().len(), bids.len() - 1);
                prop_assert_eq!(o.assign(), &central);
                claims.push((mine.agent, o.owned_tiles()));
            }
            prop_assert_eq!(conflicts(&claims), 0);
            let live: BTreeSet<u32> = bids.iter().map(|v| v.agent).collect();
            let assigned: Vec<u32> = central.owner.keys().copied().collect();
            prop_assert_eq!(orphans(&assigned, &claims, &live), 0);
            let union: usize = claims.iter().map(|c| c.1.len()).sum();
            prop_assert_eq!(union, central.len());
        }

        #[test]
        fn same_inputs_in_any_observation_order_give_the_same_assignment(
            (bids, order_a, order_b) in bid_sets().prop_flat_map(|bids| {
                // Every peer's vector is delivered three times (an older one, the current one, a
                // same-tick rival with other content) among duplicates, in two random orders.
                let mut deliveries = Vec::new();
                for v in &bids[1..] {
                    let mut old = v.clone();
                    old.tick = 0;
                    old.bids.push((999, 50.0));
                    let mut rival = v.clone();
                    rival.bids.retain(|b| b.0 % 2 == 0);
                    deliveries.extend([old, v.clone(), rival, v.clone()]);
                }
                let a = Just(deliveries.clone()).prop_shuffle();
                let b = Just(deliveries).prop_shuffle();
                (Just(bids), a, b)
            }),
        ) {
            let run = |order: &[BidVector]| {
                let mut o = Ownership::new(bids[0].agent, 0, params(0, 30));
                o.set_own(bids[0].clone());
                for v in order {
                    o.observe(v, 1);
                }
                o.assign().clone()
            };
            prop_assert_eq!(run(&order_a), run(&order_b));
        }
    }

    // --- negotiation state ---------------------------------------------------------------------

    #[test]
    fn silent_peer_expires_and_its_tiles_go_to_survivors() {
        let mut o = Ownership::new(1, 0, params(0, 10));
        o.set_tiles_width(2);
        o.set_own(bv(1, 0, 0, &[(0, 9.0), (1, 8.0), (2, 1.0), (3, 1.0)]));
        o.observe(&bv(2, 0, 0, &[(0, 1.0), (1, 1.0), (2, 2.0), (3, 2.0)]), 0);
        o.observe(&bv(3, 0, 0, &[(2, 9.0), (3, 9.0)]), 0);
        let before = o.assign().clone();
        assert_eq!(before.tiles_of(3), vec![2, 3]);
        assert_eq!(before.tiles_of(1), vec![0, 1]);
        assert_eq!(o.owned(), vec![Pos::new(0, 0), Pos::new(1, 0)]);

        // Peer 2 keeps talking, peer 3 falls silent.
        o.set_own(bv(1, 0, 15, &[(0, 9.0), (1, 8.0), (2, 1.0), (3, 1.0)]));
        assert!(o.observe(&bv(2, 0, 15, &[(0, 1.0), (1, 1.0), (2, 2.0), (3, 2.0)]), 15));
        assert_eq!(o.expire(15), vec![3]);
        assert_eq!(o.live_peers(), vec![2]);
        let after = o.assign().clone();
        assert_eq!(after.tiles_of(3), Vec::<u32>::new());
        assert_eq!(after.tiles_of(2), vec![2, 3]);
        assert_eq!(after.tiles_of(1), vec![0, 1]);
        let live: BTreeSet<u32> = [1, 2].into_iter().collect();
        assert_eq!(orphans(&[0, 1, 2, 3], &after.claims(), &live), 0);
    }

    #[test]
    fn peer_heard_within_ttl_is_kept() {
        let mut o = Ownership::new(1, 0, params(0, 10));
        o.set_own(bv(1, 0, 5, &[(0, 1.0)]));
        assert!(o.observe(&bv(2, 0, 5, &[(1, 1.0)]), 5));
        assert_eq!(o.expire(15), Vec::<u32>::new()); // age 10 = ttl: kept
        assert_eq!(o.live_peers(), vec![2]);
        assert_eq!(o.assign().owner_of(1), Some(2));
        assert_eq!(o.expire(16), vec![2]); // age 11 > ttl: dropped
        assert!(o.live_peers().is_empty());
        assert_eq!(o.assign().owner_of(1), None);
        // A late delivery of that old vector does not resurrect the peer.
        assert!(!o.observe(&bv(2, 0, 5, &[(1, 1.0)]), 16));
        assert!(o.live_peers().is_empty());
    }

    #[test]
    fn observe_keeps_only_newer_vectors() {
        let mut o = Ownership::new(1, 0, params(0, 100));
        assert!(o.observe(&bv(2, 0, 7, &[(0, 1.0)]), 7));
        assert!(!o.observe(&bv(2, 0, 3, &[(0, 9.0)]), 8)); // older
        assert!(!o.observe(&bv(2, 0, 7, &[(0, 1.0)]), 8)); // duplicate
        assert_eq!(o.assign().owner_of(0), Some(2));
        assert!(o.observe(&bv(2, 0, 8, &[(1, 1.0)]), 8)); // newer replaces: tile 0 is given up
        assert_eq!(o.assign().owner_of(0), None);
        assert_eq!(o.assign().owner_of(1), Some(2));
        assert!(!o.observe(&bv(1, 0, 9, &[(5, 1.0)]), 9)); // own id echoed
    }

    #[test]
    fn bids_of_another_kind_are_ignored() {
        let mut o = Ownership::new(1, 0, params(0, 30));
        o.set_own(bv(1, 0, 1, &[(0, 1.0), (1, 1.0)]));
        assert!(!o.observe(&bv(2, 1, 1, &[(0, 100.0), (1, 100.0)]), 1));
        assert!(o.live_peers().is_empty());
        let a = o.assign();
        assert_eq!(a.tiles_of(1), vec![0, 1]);
        assert_eq!(a.tiles_of(2), Vec::<u32>::new());
    }

    // --- bids ----------------------------------------------------------------------------------

    #[test]
    fn compute_bids_only_on_tiles_of_the_agents_kind() {
        // 4 × 3 tiles of 2 × 2 cells, kinds in a checkerboard.
        let m = map(4, 3, 2, 2, |x, y| ((x + y) % 2) as u8, |_, _| 1.0);
        for kind in 0..2 {
            let v = compute_bids(7, kind, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 3);
            assert_eq!((v.agent, v.kind, v.tick), (7, kind as u16, 3));
            let tiles: Vec<u32> = v.bids.iter().map(|b| b.0).collect();
            assert_eq!(tiles, tiles_of_kind(&m, kind));
            assert_eq!(tiles.len(), 6);
            for t in tiles {
                assert_eq!(m.tile_kind(tile_pos(t, 4)), kind);
            }
            assert!(v.bids.iter().all(|b| valid_bid(b.1)));
        }
        assert!(
            compute_bids(7, 5, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 3)
                .bids
                .is_empty()
        );
    }

    #[test]
    fn compute_bids_prefers_the_nearer_tile_of_equal_value() {
        let m = map(4, 1, 2, 1, |_, _| 0, |_, _| 1.0);
        let p = OwnershipParams {
            horizon: 2.0,
            ..OwnershipParams::default()
        };
        let v = compute_bids(0, 0, Pos::new(0, 0), 1, &m, &p, 0);
        // Value 4 (four cells at rate 1); tile 1's centre cell (2, 0) is 2 ticks away at speed 1:
        // 4 / (1 + 2 / 2) = 2.
        assert_eq!(v.bids[0], (0, 4.0));
        assert_eq!(v.bids[1], (1, 2.0));
        for w in v.bids.windows(2) {
            assert!(w[0].1 > w[1].1, "{:?}", v.bids);
        }
        // Faster agents discount distance less.
        let fast = compute_bids(0, 0, Pos::new(0, 0), 2, &m, &p, 0);
        assert!(fast.bids[3].1 > v.bids[3].1);
        // From the far end the order reverses.
        let far = compute_bids(0, 0, Pos::new(7, 0), 1, &m, &p, 0);
        assert!(far.bids[3].1 > far.bids[0].1);
    }

    #[test]
    fn compute_bids_keeps_at_most_max_bids_best_first() {
        let m = map(8, 8, 2, 1, |_, _| 0, |x, _| x as f32);
        let p = OwnershipParams {
            max_bids: 5,
            ..OwnershipParams::default()
        };
        let v = compute_bids(0, 0, Pos::new(15, 0), 1, &m, &p, 0);
        assert_eq!(v.bids.len(), 5);
        assert!(v.bids.windows(2).all(|w| w[0].0 < w[1].0), "sorted by tile index");
        let all = compute_bids(0, 0, Pos::new(15, 0), 1, &m, &OwnershipParams::default(), 0);
        assert_eq!(all.bids.len(), 64);
        let mut best = all.bids.clone();
        best.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut top: Vec<(u32, f32)> = best[..5].to_vec();
        top.sort_by_key(|b| b.0);
        assert_eq!(v.bids, top);
    }

    #[test]
    fn ownership_bid_feeds_the_assignment() {
        let m = map(2, 2, 4, 1, |_, _| 0, |_, _| 1.0);
        let mut o = Ownership::new(3, 0, OwnershipParams::default());
        let v = o.bid(Pos::new(7, 7), 1, &m, 4).clone();
        assert_eq!(v.bids.len(), 4);
        o.observe(
            &compute_bids(4, 0, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 4),
            4,
        );
        o.assign();
        // Capacity ceil(4 / 2) = 2, tile centres (1, 1), (5, 1), (1, 5), (5, 5), value 16 each.
        // Agent 4 at (0, 0) wins tile 0 (distance 1), agent 3 at (7, 7) tile 3 (distance 2);
        // agent 4 bids 16 / 1.1 on tiles 1 and 2 against agent 3's 16 / 1.12, takes tile 1 and
        // is full; agent 3 gets tile 2.
        assert_eq!(o.owned(), vec![Pos::new(0, 1), Pos::new(1, 1)]);
        assert_eq!(o.assignment().tiles_of(4), vec![0, 1]);
    }

    // --- metrics, parameters, encoding ---------------------------------------------------------

    #[test]
    fn conflicts_and_orphans_count_tiles() {
        let claims = vec![(1, vec![0, 1, 2]), (2, vec![2, 3]), (3, vec![3, 2]), (4, vec![5])];
        assert_eq!(conflicts(&claims), 2); // tiles 2 and 3
        assert_eq!(conflicts(&[(1, vec![0, 0]), (1, vec![0])]), 0); // one agent twice is no conflict
        let live: BTreeSet<u32> = [1, 2].into_iter().collect();
        // Tiles 0..=6; live owners cover 0, 1, 2, 3; 4 nobody, 5 a dead agent, 6 nobody.
        assert_eq!(orphans(&[0, 1, 2, 3, 4, 5, 6, 6], &claims, &live), 3);
    }

    #[test]
    fn params_defaults_validation_and_serde() {
        let p: OwnershipParams = toml::from_str("").unwrap();
        assert_eq!(p, OwnershipParams::default());
        assert!(p.validate().is_ok());
        assert!(toml::from_str::<OwnershipParams>("tll = 3").is_err());
        let bad = OwnershipParams { ttl: 0, ..p.clone() };
        assert_eq!(bad.validate().unwrap_err().path, "ownership.ttl");
        let bad = OwnershipParams {
            horizon: f64::NAN,
            ..p.clone()
        };
        assert_eq!(bad.validate().unwrap_err().path, "ownership.horizon");
        let bad = OwnershipParams { max_bids: 0, ..p };
        assert_eq!(bad.validate().unwrap_err().path, "ownership.max_bids");
    }

    #[test]
    fn bid_vector_round_trips() {
        let v = bv(3, 1, 42, &[(0, 0.5), (7, 3.25)]);
        let json = serde_json::to_string(&v).unwrap();
        assert_eq!(serde_json::from_str::<BidVector>(&json).unwrap(), v);
        let cfg = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&v, cfg).unwrap();
        let (back, _): (BidVector, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
        assert_eq!(back, v);
    }

    /// Timing check, meaningful in release: `cargo test --release --lib ownership -- --ignored`.
    #[test]
    #[ignore]
    fn assign_16_agents_1024_tiles_is_cheap() {
        let hash = |a: u32, t: u32| ((u64::from(a * 1024 + t)).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as f32;
        let m = map(32, 32, 4, 1, |_, _| 0, |x, y| 1.0 + ((x * 7 + y * 13) % 5) as f32);
        let p = OwnershipParams {
            max_bids: 1024,
            ..OwnershipParams::default()
        };
        type Case<'a> = (&'a str, Box<dyn Fn(u32) -> BidVector + 'a>);
        let cases: [Case; 3] = [
            (
                "independent random bids",
                Box::new(|a| BidVector {
                    agent: a,
                    kind: 0,
                    tick: 1,
                    bids: (0..1024u32).map(|t| (t, hash(a, t))).collect(),
                }),
            ),
            (
                "identical bids (everyone wants the same tiles)",
                Box::new(|a| BidVector {
                    agent: a,
                    kind: 0,
                    tick: 1,
                    bids: (0..1024u32).map(|t| (t, hash(0, t))).collect(),
                }),
            ),
            (
                "compute_bids, agents on a 4 x 4 lattice",
                Box::new(|a| {
                    let pos = Pos::new((a % 4 * 32 + 16) as i32, (a / 4 * 32 + 16) as i32);
                    compute_bids(a, 0, pos, 1, &m, &p, 1)
                }),
            ),
        ];
        for (name, vec_of) in &cases {
            let mut o = Ownership::new(0, 0, p.clone());
            o.set_own(vec_of(0));
            for a in 1..16 {
                o.observe(&vec_of(a), 1);
            }
            assert_eq!(o.assign().len(), 1024);
            // The fastest of many runs, to see through other load on the machine.
            let per = (0..200)
                .map(|_| {
                    let t0 = std::time::Instant::now();
                    std::hint::black_box(o.assign());
                    t0.elapsed()
                })
                .min()
                .unwrap();
            eprintln!("assign, 16 agents x 1024 tiles, {name}: {per:?} (fastest of 200)");
            if !cfg!(debug_assertions) {
                assert!(per < std::time::Duration::from_millis(1), "{per:?}");
            }
        }
    }
}
