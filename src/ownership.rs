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

mod auction;

pub use auction::{bundle_capacity, sequential_greedy, Assignment};
use auction::{greedy, Scratch};

// ---------------------------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------------------------

/// Parameters of the ownership negotiation (a `[ownership]` table once wired into the scenario).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OwnershipParams {
    /// Most tiles an agent bids on per bid vector (its best ones).
    ///
    /// This bounds the message size at 9 bytes per bid or fewer (bincode, varint tile index). A
    /// tile that nobody bids on stays unowned, so this should be at least the tiles of a kind over
    /// the agents of the kind. Default 64; 1..=4096.
    pub max_bids: usize,
    /// Bundle capacity: most tiles one agent may own.
    ///
    /// 0 = automatic, ceil(tiles bid on / agents bidding), which spreads the tiles evenly.
    /// Default 0; 0..=4096.
    pub bundle: usize,
    /// Time-to-live of a peer's claims, ticks.
    ///
    /// A peer whose latest bid vector is older than this is dropped and its tiles re-negotiated.
    /// Default 30; 1..=1,000,000.
    pub ttl: u64,
    /// Travel-time horizon, ticks: a tile this many ticks away bids half its value.
    ///
    /// See [`compute_bids`]. Default 50; >0..=1,000,000.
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
    ///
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

    /// Compute this agent's bids on `map`, adopt them and remember the tile-grid width.
    ///
    /// The bids are computed by [`compute_bids`] and adopted by [`Ownership::set_own`]; the width
    /// is for [`Ownership::owned`]. Returns the vector to broadcast.
    pub fn bid(&mut self, pos: Pos, speed: u32, map: &ResponsibleMap, tick: u64) -> &BidVector {
        self.tiles_w = map.tiles.width();
        let v = compute_bids(self.me, self.kind, pos, speed, map, &self.params, tick);
        self.own.insert(v)
    }

    /// Set the tile-grid width (columns) used to turn tile indices into positions.
    ///
    /// [`Ownership::owned`] uses it; [`Ownership::bid`] sets it from the map.
    pub fn set_tiles_width(&mut self, tiles_w: usize) {
        self.tiles_w = tiles_w;
    }

    /// Adopt `bids` as this agent's own bids (its `agent` field is set to [`Ownership::me`]).
    ///
    /// Own bids never expire.
    pub fn set_own(&mut self, mut bids: BidVector) {
        bids.agent = self.me;
        self.own = Some(bids);
    }

    /// This agent's own bids, if set.
    pub fn own_bids(&self) -> Option<&BidVector> {
        self.own.as_ref()
    }

    /// Take in a peer's bid vector heard at tick `now`.
    ///
    /// Returns whether it was stored.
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

    /// Drop the peers whose bids have expired at `now`.
    ///
    /// A peer expires when its latest bid vector is more than [`OwnershipParams::ttl`] ticks older
    /// than `now`. Returns their ids, ascending. Their tiles are re-auctioned by the next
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

    /// Recompute the assignment by [`sequential_greedy`].
    ///
    /// It runs over the own bids and the live peers' latest bids, with capacity
    /// [`OwnershipParams::bundle`] or, if 0, the automatic [`bundle_capacity`]. O(B + P·log B) for
    /// B bids of which P are examined (see [`sequential_greedy`]); reuses its buffers.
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

    /// Coordinates (tile grid) of the tiles this agent owns under the latest assignment.
    ///
    /// In tile index order. Empty while the tile-grid width is unknown (neither [`Ownership::bid`]
    /// nor [`Ownership::set_tiles_width`] called).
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

/// Number of tiles claimed by two or more distinct agents.
///
/// `claims` holds each agent's announced owned tiles.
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
mod tests;
