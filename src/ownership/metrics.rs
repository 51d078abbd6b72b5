//! What ownership is for, measured over a run: conflicts, hand-overs and duplicated coverage.
//!
//! The world side of a run (the lockstep loop) feeds these trackers tick by tick from what the
//! agents announce and where their footprints fall; no agent reads them.
//!
//! - [`ClaimTracker`]: per tick the tiles that two or more live agents of one kind each believe
//!   they own (a *conflict*), how many ticks each conflict lasts, and how often a tile changes
//!   hands (its sole owner becomes another agent).
//! - [`DuplicateTracker`]: the fraction of footprint area an agent spends on cells that another
//!   agent of its kind covered at an earlier tick — the duplicated work ownership should cut.

use std::collections::{BTreeMap, BTreeSet};

use crate::grid::{Grid, Rect};

/// One tick's ownership counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickClaims {
    /// Tiles claimed by two or more live agents of one kind.
    pub conflicts: usize,
    /// Tiles whose sole owner became another agent at this tick.
    pub handovers: usize,
}

/// A run's ownership figures.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClaimStats {
    /// Mean conflicting tiles per tick.
    pub conflicts_mean: f64,
    /// Ticks with at least one conflict.
    pub ticks_with_conflicts: usize,
    /// Conflicts seen (a tile's run of consecutive conflicting ticks is one).
    pub conflicts_seen: usize,
    /// How long conflicts lasted, ticks: median; `None` without conflicts.
    ///
    /// A conflict still open at the last tick counts with the ticks it lasted so far.
    pub conflict_life_median: Option<f64>,
    /// The same, 90th percentile.
    pub conflict_life_p90: Option<f64>,
    /// Hand-overs: a tile's sole owner became another agent.
    pub handovers: u64,
    /// Tiles that had a sole owner at some tick.
    pub tiles_owned: usize,
}

impl ClaimStats {
    /// Hand-overs per tile that was ever owned; 0 without owned tiles.
    pub fn handovers_per_tile(&self) -> f64 {
        if self.tiles_owned == 0 {
            0.0
        } else {
            self.handovers as f64 / self.tiles_owned as f64
        }
    }
}

/// Follows the agents' announced tiles tick by tick.
///
/// Flat tables over (kind, tile), stamped by tick, so that a tick of 1,000 agents' claims costs
/// one pass over them. Tiles outside the grid (which no honest agent announces) are ignored.
#[derive(Debug, Clone)]
pub struct ClaimTracker {
    tiles: usize,
    /// Per (kind, tile): the tick + 1 at which it was last claimed, its first claimant then,
    /// and whether a second agent claimed it too.
    stamp: Vec<u64>,
    first: Vec<u32>,
    multi: Vec<bool>,
    /// Per (kind, tile): the last sole owner.
    owner: Vec<Option<u32>>,
    /// Open conflicts: (kind, tile) index and first tick.
    open: Vec<(usize, u64)>,
    touched: Vec<usize>,
    lives: Vec<u64>,
    handovers: u64,
    conflict_ticks: u64,
    ticks_with_conflicts: usize,
    ticks: u64,
}

impl ClaimTracker {
    /// A tracker for `kinds` kinds on a grid of `tiles` tiles.
    pub fn new(kinds: usize, tiles: usize) -> Self {
        let n = kinds * tiles;
        Self {
            tiles,
            stamp: vec![0; n],
            first: vec![0; n],
            multi: vec![false; n],
            owner: vec![None; n],
            open: Vec::new(),
            touched: Vec::new(),
            lives: Vec::new(),
            handovers: 0,
            conflict_ticks: 0,
            ticks_with_conflicts: 0,
            ticks: 0,
        }
    }

    /// Take in tick `tick`'s announced tiles: `(kind, agent, tiles)` of every live agent.
    pub fn record<'a>(&mut self, tick: u64, claims: impl IntoIterator<Item = (usize, u32, &'a [u32])>) -> TickClaims {
        let now_stamp = tick + 1;
        self.touched.clear();
        for (kind, agent, tiles) in claims {
            for &t in tiles {
                let i = kind * self.tiles + t as usize;
                if t as usize >= self.tiles || i >= self.stamp.len() {
                    continue;
                }
                if self.stamp[i] != now_stamp {
                    self.stamp[i] = now_stamp;
                    self.first[i] = agent;
                    self.multi[i] = false;
                    self.touched.push(i);
                } else if self.first[i] != agent {
                    self.multi[i] = true;
                }
            }
        }
        let mut now = TickClaims::default();
        let conflicting = |i: usize| self.stamp[i] == now_stamp && self.multi[i];
        // Conflicts that ended at this tick.
        let mut still = Vec::with_capacity(self.open.len());
        for &(i, start) in &self.open {
            if conflicting(i) {
                still.push((i, start));
            } else {
                self.lives.push(tick - start);
            }
        }
        for &i in &self.touched {
            if self.multi[i] {
                now.conflicts += 1;
                if !still.iter().any(|o| o.0 == i) {
                    still.push((i, tick));
                }
            } else {
                let a = self.first[i];
                if self.owner[i].replace(a).is_some_and(|before| before != a) {
                    now.handovers += 1;
                }
            }
        }
        self.open = still;
        self.handovers += now.handovers as u64;
        self.conflict_ticks += now.conflicts as u64;
        self.ticks_with_conflicts += usize::from(now.conflicts > 0);
        self.ticks += 1;
        now
    }

    /// The run's figures; `end` is the tick after the last one recorded.
    pub fn finish(&self, end: u64) -> ClaimStats {
        let mut lives: Vec<f64> = self.lives.iter().map(|&l| l as f64).collect();
        lives.extend(self.open.iter().map(|&(_, s)| end.saturating_sub(s) as f64));
        lives.sort_by(f64::total_cmp);
        ClaimStats {
            conflicts_mean: if self.ticks == 0 {
                0.0
            } else {
                self.conflict_ticks as f64 / self.ticks as f64
            },
            ticks_with_conflicts: self.ticks_with_conflicts,
            conflicts_seen: lives.len(),
            conflict_life_median: crate::stats::percentile_of_sorted(&lives, 0.5),
            conflict_life_p90: crate::stats::percentile_of_sorted(&lives, 0.9),
            handovers: self.handovers,
            tiles_owned: self.owner.iter().filter(|o| o.is_some()).count(),
        }
    }
}

/// Cell code: nobody covered it.
const NOBODY: u32 = 0;
/// Cell code: two or more agents covered it.
const MANY: u32 = u32::MAX;

/// Counts footprint area spent on cells another agent of the same kind covered earlier.
#[derive(Debug, Clone)]
pub struct DuplicateTracker {
    /// Per kind, per cell: [`NOBODY`], agent id + 1 (the only agent of the kind that covered it),
    /// or [`MANY`].
    by: Vec<Grid<u32>>,
    /// This tick's looks, applied at [`DuplicateTracker::end_tick`].
    pending: Vec<(usize, u32, Rect)>,
    tick_area: u64,
    tick_duplicated: u64,
    area: u64,
    duplicated: u64,
}

impl DuplicateTracker {
    /// A tracker for `kinds` kinds on a `w × h` grid.
    pub fn new(kinds: usize, w: usize, h: usize) -> Self {
        Self {
            by: (0..kinds).map(|_| Grid::filled(w, h, NOBODY)).collect(),
            pending: Vec::new(),
            tick_area: 0,
            tick_duplicated: 0,
            area: 0,
            duplicated: 0,
        }
    }

    /// Agent `agent` of kind `kind` looked at `rect` this tick.
    pub fn look(&mut self, kind: usize, agent: u32, rect: Rect) {
        let Some(grid) = self.by.get(kind) else {
            return;
        };
        let me = agent.saturating_add(1);
        let mut dup = 0u64;
        for c in rect.cells() {
            if let Some(&code) = grid.get(c) {
                dup += u64::from(code != NOBODY && code != me);
            }
        }
        self.tick_area += rect.area() as u64;
        self.tick_duplicated += dup;
        self.pending.push((kind, me, rect));
    }

    /// Close the tick: this tick's looks count as covered from the next tick on.
    ///
    /// Returns the fraction of this tick's footprint area that was duplicated (0 without looks).
    pub fn end_tick(&mut self) -> f64 {
        for (kind, me, rect) in self.pending.drain(..) {
            let grid = &mut self.by[kind];
            for c in rect.cells() {
                if grid.get(c).is_some() {
                    let code = &mut grid[c];
                    *code = match *code {
                        NOBODY => me,
                        x if x == me => me,
                        _ => MANY,
                    };
                }
            }
        }
        let f = fraction(self.tick_duplicated, self.tick_area);
        self.area += self.tick_area;
        self.duplicated += self.tick_duplicated;
        self.tick_area = 0;
        self.tick_duplicated = 0;
        f
    }

    /// Duplicated fraction of all footprint area so far (0 without looks).
    pub fn fraction(&self) -> f64 {
        fraction(self.duplicated, self.area)
    }
}

fn fraction(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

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
