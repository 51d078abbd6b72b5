//! Negotiated region ownership: which agent of a kind searches which tile of the responsible map.
//!
//! # What is negotiated
//!
//! The responsible map ([`ResponsibleMap`]) gives every tile to a *kind*. Among the agents of that
//! kind, each tile should have exactly one *owner*, and each agent a bounded bundle of tiles
//! that are worth a lot to it and close by. This module is pure and synchronous (no tokio, no
//! transport): the agent loop broadcasts [`Claims`] and feeds what it hears into an
//! [`Ownership`].
//!
//! # Claims are the shared state
//!
//! Every agent announces its **claims**: the tiles it means to search, each with its bid, stamped
//! with the tick it made them (the claim's version). Every agent keeps, in a [`ClaimTable`], the
//! latest claim set of each live agent of its kind, its own included, and reads the owner of a
//! tile off the table: the best claim on it, by bid, then lower agent id. The table is a
//! join-semilattice — per agent, the set with the greater `(tick, content)` wins — so merging is
//! idempotent, commutative and associative, and two agents that hold the same claim sets agree on
//! every owner whatever the order and the number of deliveries. This is the rule of the
//! asynchronous consensus-based bundle algorithm (ACBBA): claims are timestamped, stale ones lose,
//! and the winning bid decides between agents.
//!
//! A lost claim is **repaired by re-announcement**: each agent sends its whole claim set every
//! `ownership.bid_every` ticks, with a new tick even when nothing changed, and does not wait for
//! its bids to change. Because claims held rarely change (below), the set a peer still holds from
//! an earlier round usually names the same tiles, so one lost message changes nobody's view.
//!
//! # Bundles that do not churn
//!
//! At its round an agent prices the tiles of its kind ([`compute_bids`]) and builds its next
//! bundle ([`Ownership::rebid`]):
//!
//! - a tile it owns it keeps while its claim still beats every rival claim, and renews the claim
//!   with its new bid if that is lower, else with the old one: a claim's bid never rises;
//! - a tile another agent owns it takes only with a bid better by the margin
//!   ([`OwnershipParams::margin`]): a held claim is worth keeping unless another bid is clearly
//!   better, so agents that pass each other do not trade tiles back and forth;
//! - a free tile it takes with any positive bid.
//!
//! The bundle is the best of these by bid, tiles it holds counted `1 + margin` times their bid
//! (the same hysteresis within its own bundle), at most [`OwnershipParams::bundle`] tiles — or,
//! if 0, the tiles of its kind over the live agents of its kind, rounded up.
//!
//! # Conflicts, and how they end quickly
//!
//! Under loss an agent can take a tile it believes free while a peer holds it (it missed the
//! peer's claims), or outbid a peer that then misses the outbid. Three rules keep such a
//! conflict short, or stop it from starting:
//!
//! - the claims an agent computes take effect at the next tick, when peers hear of them;
//! - a **new claim stands** [`OwnershipParams::confirm`] ticks before its claimant counts the tile
//!   as owned (and its policy acts on it);
//! - an agent that hears a peer claim a tile it holds, with a worse bid, knows the peer missed
//!   its claims and **re-announces at once**, on each of the next [`DEFENCES`] ticks
//!   ([`Ownership::take_defence`]), not at its next round. Within the standing time the
//!   challenger usually hears it, sees the better claim and drops the tile.
//!
//! Why a claim's bid never rises: with delayed links each agent sees its own fresh bid and the
//! other's stale one. If two agents approaching a tile could each renew with a higher bid, each
//! would beat the other's older, lower bid in its own view, and both would own the tile for as
//! long as they approach. A bid that only falls cannot make that mistake: once the two have heard
//! each other's claims they agree on the winner.
//!
//! Claims are not relayed: a receiver takes a claim set only from the agent it names (the
//! transport authenticates the sender), so no member can speak for another.
//!
//! # Why it is deterministic
//!
//! Everything is a function of the claim sets held: bids are totally ordered (higher bid by
//! [`f32::total_cmp`], then lower agent id; non-finite and negative bids are invalid and ignored),
//! all state is in `BTreeMap`s and sorted vectors, and nothing depends on hash order, arrival
//! order or wall time.
//!
//! # What the time-to-live does
//!
//! A claim set lives as long as its agent is heard: a peer whose latest set is more than
//! [`OwnershipParams::ttl`] ticks old is dropped by [`Ownership::expire`], and its tiles become
//! free for the survivors. Sets already older than the TTL when they arrive are refused, so a
//! late delivery cannot resurrect a dead peer.
//!
//! # Team-level metrics
//!
//! [`conflicts`] (tiles claimed by two or more agents) and [`orphans`] (tiles with no live owner)
//! count the agents' announced owned tiles at one tick; [`metrics`] follows them over a run (how
//! long conflicts last, how often tiles change hands) and measures duplicated coverage.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::decompose::ResponsibleMap;
use crate::grid::Pos;

pub mod metrics;
mod params;
mod table;

pub use metrics::{conflicts, orphans};
pub use params::OwnershipParams;
pub use table::{better, ClaimTable};

/// Re-announcements an agent makes, one per tick, after a peer challenged a tile it holds.
pub const DEFENCES: u8 = 2;

// ---------------------------------------------------------------------------------------------
// Claims and bids
// ---------------------------------------------------------------------------------------------

/// One agent's claims on tiles of its kind, as broadcast: its bundle with its bids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claims {
    /// The claimant.
    pub agent: u32,
    /// The claimant's kind index (the team's kind order).
    pub kind: u16,
    /// Tick at which the claims were made: the version; newer sets replace older ones.
    pub tick: u64,
    /// `(tile index, bid)` pairs sorted by tile index; the tile index is `ty * tiles_w + tx`.
    ///
    /// Bids are finite and ≥ 0 (others are ignored).
    pub tiles: Vec<(u32, f32)>,
}

/// Whether a bid takes part: finite and ≥ 0.
pub fn valid_bid(b: f32) -> bool {
    b.is_finite() && b >= 0.0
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
/// values and travel times, not on the units of the gain rate, so one `horizon` and one `margin`
/// suit every kind) and keeps nearer tiles strictly ahead of farther tiles of equal, positive
/// value.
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
) -> Claims {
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
            // Row by row over slices: a rebid sums every tile of its kind.
            let (x0, x1) = (rect.x0.max(0) as usize, (rect.x1.max(0) as usize).min(rate.width()));
            let value: f64 = (rect.y0.max(0) as usize..(rect.y1.max(0) as usize).min(rate.height()))
                .map(|y| rate.row(y).get(x0..x1).map_or(0.0, |r| f64::from(r.iter().sum::<f32>())))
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
    Claims {
        agent,
        kind: kind as u16,
        tick,
        tiles: bids,
    }
}

// ---------------------------------------------------------------------------------------------
// One agent's state
// ---------------------------------------------------------------------------------------------

/// One agent's negotiation state: the claim sets it holds (its own among them) and their owners.
#[derive(Debug, Clone)]
pub struct Ownership {
    me: u32,
    kind: usize,
    params: OwnershipParams,
    /// The other agents of its kind in the team, ascending.
    roster: Vec<u32>,
    table: ClaimTable,
    /// Peers it has heard from at least once.
    heard: BTreeSet<u32>,
    /// The best claim on every tile in its view, indexed by tile: (agent, bid).
    owners: Vec<Option<(u32, f32)>>,
    /// The best claim of another agent, per tile (a rebid's working table).
    rivals: Vec<Option<(u32, f32)>>,
    /// Whether the table changed since `owners` was computed.
    stale: bool,
    tiles_w: usize,
    /// Re-announcements still due because a peer claimed a tile this agent holds with a worse
    /// bid: that peer has not heard this agent's claims.
    defend: u8,
    /// Per own claimed tile, the tick it entered its claims (consecutive sets).
    since: BTreeMap<u32, u64>,
    /// The tick of the last [`Ownership::refresh`].
    now: u64,
}

impl Ownership {
    /// The state of agent `me` of kind index `kind`; `roster` lists the team's agents of its kind.
    ///
    /// `roster` may include `me`; it is the launcher's roster (the scenario), not who was heard.
    pub fn new(me: u32, kind: usize, params: OwnershipParams, roster: &[u32]) -> Self {
        Self {
            me,
            kind,
            params,
            roster: roster.iter().copied().filter(|&a| a != me).collect(),
            table: ClaimTable::default(),
            heard: BTreeSet::new(),
            owners: Vec::new(),
            rivals: Vec::new(),
            stale: false,
            tiles_w: 0,
            defend: 0,
            since: BTreeMap::new(),
            now: 0,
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

    /// The claim sets held, its own included.
    pub fn table(&self) -> &ClaimTable {
        &self.table
    }

    /// Take in a peer's claim set heard at tick `now`; returns whether it was stored.
    ///
    /// Ignored: sets of another kind, of an agent not in the roster, echoes of this agent's own
    /// id, sets already older than the TTL at `now` (so a late delivery cannot resurrect an
    /// expired peer), and sets not newer than the one held (see [`ClaimTable::join`]).
    pub fn observe(&mut self, claims: &Claims, now: u64) -> bool {
        if usize::from(claims.kind) != self.kind
            || claims.agent == self.me
            || self.roster.binary_search(&claims.agent).is_err()
        {
            return false;
        }
        if now.saturating_sub(claims.tick) > self.params.ttl {
            return false;
        }
        self.heard.insert(claims.agent);
        let me = self.me;
        let latency = self.params.latency;
        let challenged = claims.tiles.iter().any(|&(t, b)| {
            valid_bid(b)
                && self.owner_of(t).is_some_and(|o| o.0 == me && better(o, (claims.agent, b)))
                && self.since.get(&t).is_some_and(|&s| claims.tick >= s.saturating_add(latency))
        });
        if challenged {
            self.defend = DEFENCES;
        }
        let changed = self.table.join(claims);
        self.stale |= changed;
        changed
    }

    /// Whether its claims should go out again now, out of turn.
    ///
    /// A peer that claims a tile this agent holds, with a worse bid, has missed this agent's
    /// claims: they are re-announced at each of the next [`DEFENCES`] ticks instead of waiting
    /// for the next round, so the challenger drops the tile before it counts it as owned.
    pub fn take_defence(&mut self) -> bool {
        if self.defend == 0 {
            return false;
        }
        self.defend -= 1;
        true
    }

    /// Forget pending re-announcements (a round's announcement carries the claims anyway).
    pub fn clear_defence(&mut self) {
        self.defend = 0;
    }

    /// Drop the peers whose claims have expired at `now`; returns their ids, ascending.
    ///
    /// A peer expires when its latest set is more than [`OwnershipParams::ttl`] ticks older than
    /// `now`. Its tiles are free at the next [`Ownership::refresh`]. Own claims never expire.
    pub fn expire(&mut self, now: u64) -> Vec<u32> {
        let ttl = self.params.ttl;
        let dead = self.table.expire(self.me, |tick| now.saturating_sub(tick) > ttl);
        self.stale |= !dead.is_empty();
        dead
    }

    /// Agents of its kind it counts as live at `now`: itself, the peers whose claims it holds,
    /// and, within the first TTL of the run, the peers not heard from yet.
    pub fn live_agents(&self, now: u64) -> usize {
        let held = self.roster.iter().filter(|a| self.table.get(**a).is_some()).count();
        let unheard = if now <= self.params.ttl {
            self.roster.iter().filter(|a| !self.heard.contains(a)).count()
        } else {
            0
        };
        1 + held + unheard
    }

    /// The claims it makes at `tick`, standing at `pos` and moving `speed` cells per tick.
    ///
    /// Bids come from [`compute_bids`] on its own responsible map; the bundle is chosen with the
    /// hysteresis of the module docs against the owners in its current view. The result is not
    /// adopted: pass it to [`Ownership::adopt`] (the agent does so one tick later).
    pub fn rebid(&mut self, pos: Pos, speed: u32, map: &ResponsibleMap, tick: u64) -> Claims {
        self.tiles_w = map.tiles.width();
        self.refresh(tick);
        let bids = compute_bids(self.me, self.kind, pos, speed, map, &self.params, tick);
        let capacity = if self.params.bundle > 0 {
            self.params.bundle
        } else {
            let tiles = map
                .tiles
                .as_slice()
                .iter()
                .filter(|&&k| usize::from(k) == self.kind)
                .count();
            tiles.div_ceil(self.live_agents(tick))
        };
        let mut rivals = std::mem::take(&mut self.rivals);
        self.table.owners_except_into(self.me, &mut rivals);
        let keep = 1.0 + self.params.margin as f32;
        let mut ranked: Vec<(f32, u32, f32)> = bids
            .tiles
            .iter()
            .filter(|(_, b)| valid_bid(*b) && *b > 0.0)
            .filter_map(|&(t, b)| {
                let held = self.owner_of(t).filter(|o| o.0 == self.me).map(|o| o.1);
                // A renewed claim may lower its bid, never raise it: see the module docs.
                let claim = held.map_or(b, |h| h.min(b));
                let winnable = match rivals.get(t as usize).copied().flatten() {
                    None => true,
                    Some(r) if held.is_some() => better((self.me, claim), r),
                    Some((_, rb)) => b > rb * keep,
                };
                winnable.then_some((if held.is_some() { b * keep } else { b }, t, claim))
            })
            .collect();
        ranked.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        ranked.truncate(capacity);
        let mut tiles: Vec<(u32, f32)> = ranked.into_iter().map(|(_, t, b)| (t, b)).collect();
        tiles.sort_unstable_by_key(|c| c.0);
        self.rivals = rivals;
        Claims {
            agent: self.me,
            kind: self.kind as u16,
            tick,
            tiles,
        }
    }

    /// Adopt `claims` as its own claim set at tick `now` (its `agent` field is set to
    /// [`Ownership::me`]).
    pub fn adopt(&mut self, mut claims: Claims, now: u64) {
        claims.agent = self.me;
        claims.kind = self.kind as u16;
        let before = std::mem::take(&mut self.since);
        self.since = claims
            .tiles
            .iter()
            .map(|&(t, _)| (t, before.get(&t).copied().unwrap_or(now)))
            .collect();
        self.stale |= self.table.join(&claims);
    }

    /// Its own claim set, if it made one.
    pub fn own_claims(&self) -> Option<&Claims> {
        self.table.get(self.me)
    }

    /// Set the tile-grid width (columns) used to turn tile indices into positions.
    ///
    /// [`Ownership::rebid`] sets it from the map.
    pub fn set_tiles_width(&mut self, tiles_w: usize) {
        self.tiles_w = tiles_w;
    }

    /// Recompute the owners of the tiles from the claim sets held, at tick `now`.
    pub fn refresh(&mut self, now: u64) {
        if self.stale {
            self.table.owners_into(&mut self.owners);
            self.stale = false;
        }
        self.now = now;
    }

    /// The best claim on tile `t` in its view, as of the last [`Ownership::refresh`].
    pub fn owner_of(&self, t: u32) -> Option<(u32, f32)> {
        self.owners.get(t as usize).copied().flatten()
    }

    /// Whether one of its claims has not yet stood [`OwnershipParams::confirm`] ticks at `now`, or
    /// does so first at `now`: then [`Ownership::refresh`] is due at `now`, so that the tile counts
    /// as owned from the tick it settles.
    pub fn unsettled(&self, now: u64) -> bool {
        self.since.values().any(|&s| now <= s.saturating_add(self.params.confirm))
    }

    /// Whether it owns tile `t`: its claim is the best it knows of, and has stood for
    /// [`OwnershipParams::confirm`] ticks, long enough for a peer that holds the tile to object.
    fn owns(&self, t: u32) -> bool {
        self.owner_of(t).is_some_and(|o| o.0 == self.me)
            && self
                .since
                .get(&t)
                .is_some_and(|&s| self.now >= s.saturating_add(self.params.confirm))
    }

    /// Indices of the tiles this agent owns in its view, ascending.
    pub fn owned_tiles(&self) -> Vec<u32> {
        self.since.keys().copied().filter(|&t| self.owns(t)).collect()
    }

    /// Coordinates (tile grid) of the tiles this agent owns, in tile index order.
    ///
    /// Empty while the tile-grid width is unknown.
    pub fn owned(&self) -> Vec<Pos> {
        if self.tiles_w == 0 {
            return Vec::new();
        }
        self.owned_tiles().into_iter().map(|t| tile_pos(t, self.tiles_w)).collect()
    }

    /// Coordinates (tile grid) of the tiles a peer of its kind has the best claim on.
    pub fn peer_owned(&self) -> Vec<Pos> {
        if self.tiles_w == 0 {
            return Vec::new();
        }
        self.owners
            .iter()
            .enumerate()
            .filter(|(_, o)| o.is_some_and(|o| o.0 != self.me))
            .map(|(t, _)| tile_pos(t as u32, self.tiles_w))
            .collect()
    }

    /// Ids of the peers whose claims are held (not expired), ascending; excludes this agent.
    pub fn live_peers(&self) -> Vec<u32> {
        self.table.agents().filter(|&a| a != self.me).collect()
    }
}

#[cfg(test)]
mod tests;
