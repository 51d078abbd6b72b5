//! The claim table: the latest claim set of every agent, merged as a join-semilattice.
//!
//! [`ClaimTable::join`] keeps, per agent, the set with the greater `(tick, content)`; content is
//! compared by a total order on `(tile, bid)` lists, so two sets of one tick are never tied unless
//! equal. [`ClaimTable::owners`] reads the best claim on every tile off the table by [`better`].
//! Both are functions of the set of claim sets only — not of their order or multiplicity.

use std::cmp::Ordering;
use std::collections::BTreeMap;

use super::{valid_bid, Claims};

/// Whether claim `a` = (agent, bid) beats claim `b`: a higher bid, or an equal bid and a lower id.
///
/// Bids compare by [`f32::total_cmp`]; callers pass valid bids only.
pub fn better(a: (u32, f32), b: (u32, f32)) -> bool {
    a.1.total_cmp(&b.1).then_with(|| b.0.cmp(&a.0)).is_gt()
}

/// The latest claim set of every agent held, by agent id.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClaimTable {
    sets: BTreeMap<u32, Claims>,
}

impl ClaimTable {
    /// Merge one claim set: keep it if it supersedes the set held for its agent.
    ///
    /// Returns whether the table changed.
    pub fn join(&mut self, claims: &Claims) -> bool {
        match self.sets.get(&claims.agent) {
            Some(held) if !newer(claims, held) => false,
            _ => {
                self.sets.insert(claims.agent, claims.clone());
                true
            }
        }
    }

    /// Merge another table: the join of the two.
    pub fn merge(&mut self, other: &ClaimTable) {
        for c in other.sets.values() {
            self.join(c);
        }
    }

    /// The set held for `agent`.
    pub fn get(&self, agent: u32) -> Option<&Claims> {
        self.sets.get(&agent)
    }

    /// The agents whose sets are held, ascending.
    pub fn agents(&self) -> impl Iterator<Item = u32> + '_ {
        self.sets.keys().copied()
    }

    /// The sets held, by agent id.
    pub fn sets(&self) -> impl Iterator<Item = &Claims> {
        self.sets.values()
    }

    /// Drop the sets whose tick `stale` says is too old, except `keep`'s; returns their agents.
    pub fn expire(&mut self, keep: u32, stale: impl Fn(u64) -> bool) -> Vec<u32> {
        let dead: Vec<u32> = self
            .sets
            .iter()
            .filter(|(&a, c)| a != keep && stale(c.tick))
            .map(|(&a, _)| a)
            .collect();
        for a in &dead {
            self.sets.remove(a);
        }
        dead
    }

    /// The best valid claim on every claimed tile: tile → (agent, bid).
    pub fn owners(&self) -> BTreeMap<u32, (u32, f32)> {
        self.best(|_| true)
    }

    /// The same, ignoring `agent`'s claims: the rivals it faces.
    pub fn owners_except(&self, agent: u32) -> BTreeMap<u32, (u32, f32)> {
        self.best(|a| a != agent)
    }

    fn best(&self, count: impl Fn(u32) -> bool) -> BTreeMap<u32, (u32, f32)> {
        let mut dense = Vec::new();
        self.best_into(count, &mut dense);
        dense
            .iter()
            .enumerate()
            .filter_map(|(t, o)| o.map(|o| (t as u32, o)))
            .collect()
    }

    /// [`ClaimTable::owners`] as a table indexed by tile (`None`: unclaimed), into `out`.
    ///
    /// `out` grows to the highest claimed tile index + 1. The agent's step uses this form: a
    /// team's table holds every tile of a kind, and a plain table is rebuilt in microseconds.
    pub fn owners_into(&self, out: &mut Vec<Option<(u32, f32)>>) {
        self.best_into(|_| true, out);
    }

    /// [`ClaimTable::owners_except`] in the form of [`ClaimTable::owners_into`].
    pub fn owners_except_into(&self, agent: u32, out: &mut Vec<Option<(u32, f32)>>) {
        self.best_into(|a| a != agent, out);
    }

    fn best_into(&self, count: impl Fn(u32) -> bool, out: &mut Vec<Option<(u32, f32)>>) {
        out.clear();
        for c in self.sets.values().filter(|c| count(c.agent)) {
            for &(t, b) in c.tiles.iter().filter(|x| valid_bid(x.1)) {
                let t = t as usize;
                if t >= out.len() {
                    out.resize(t + 1, None);
                }
                let claim = (c.agent, b);
                match &mut out[t] {
                    Some(o) if !better(claim, *o) => {}
                    slot => *slot = Some(claim),
                }
            }
        }
    }
}

/// Whether `a` supersedes `b`: a later tick, or the same tick and greater content.
fn newer(a: &Claims, b: &Claims) -> bool {
    a.tick.cmp(&b.tick).then_with(|| content_cmp(a, b)).is_gt()
}

/// A total order on claim lists: lexicographic by `(tile, bid)`, bids by [`f32::total_cmp`].
fn content_cmp(a: &Claims, b: &Claims) -> Ordering {
    for (x, y) in a.tiles.iter().zip(&b.tiles) {
        let o = x.0.cmp(&y.0).then(x.1.total_cmp(&y.1));
        if o.is_ne() {
            return o;
        }
    }
    a.tiles.len().cmp(&b.tiles.len()).then(a.kind.cmp(&b.kind))
}
