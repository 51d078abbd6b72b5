//! Greedy information gain: go where the agent's own kind gains information fastest.
//!
//! Whenever its maps are refreshed (or it reaches its goal), the agent scores every cell by its
//! kind's gain rate, discounted by travel time, boosted where its kind is responsible (and in
//! tiles it owns), and damped near peers' last known positions and in tiles a peer of its kind
//! owns, so that the team spreads out; it then heads for the best cell. Cells it has just covered are damped until the next refresh.

use super::{Policy, View};
use crate::grid::Move;
use crate::grid::{Pos, Rect};
use crate::rng::Rng;

/// Travel-time discount: a cell `τ` ticks away is worth half as much.
const TAU_TICKS: f32 = 8.0;
/// Boost for cells of the agent's own responsibility.
const OWN_KIND_BOOST: f32 = 2.0;
/// Boost for cells in tiles the agent owns.
const OWN_TILE_BOOST: f32 = 4.0;
/// Damping in tiles a peer of its kind owns: that peer will search them.
const PEER_TILE: f32 = 0.25;
/// Damping near a peer of the same kind, and of another kind.
const PEER_SAME: f32 = 0.2;
const PEER_OTHER: f32 = 0.7;

/// The greedy policy's state.
#[derive(Debug, Clone, Default)]
pub struct Greedy {
    goal: Option<Pos>,
    /// Cells covered since the last refresh, as a damping mask.
    visited: Option<Visited>,
    discount: Vec<f32>,
    /// Per goal pick: each column's travel discount, and one row's scores.
    column_discount: Vec<f32>,
    scores: Vec<f32>,
}

/// A set of cells as one bit each, row-major: a large team keeps one per agent.
#[derive(Debug, Clone)]
struct Visited {
    width: usize,
    height: usize,
    bits: Vec<u64>,
}

impl Visited {
    fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            bits: vec![0; (width * height).div_ceil(64)],
        }
    }

    fn clear(&mut self) {
        self.bits.fill(0);
    }

    fn insert(&mut self, c: Pos) {
        let i = c.y as usize * self.width + c.x as usize;
        self.bits[i / 64] |= 1 << (i % 64);
    }

    fn contains(&self, i: usize) -> bool {
        self.bits[i / 64] >> (i % 64) & 1 == 1
    }
}

thread_local! {
    /// Per-cell weights of a goal pick, one buffer per thread.
    ///
    /// They are rebuilt from scratch at every pick, so one buffer serves every agent the thread
    /// runs.
    static WEIGHTS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl Greedy {
    fn pick_goal(&mut self, view: &View<'_>) -> Option<Pos> {
        WEIGHTS.with_borrow_mut(|weights| self.pick_goal_with(view, weights))
    }

    fn pick_goal_with(&mut self, view: &View<'_>, weights: &mut Vec<f32>) -> Option<Pos> {
        goal(self, view, weights)
    }
}

crate::avx2_dispatch! {
    /// [`Greedy::pick_goal_with`], compiled for AVX2 too: a pass over the whole grid.
    fn goal(g: &mut Greedy, view: &View<'_>, weights: &mut Vec<f32>) -> Option<Pos> {
        let (w, h) = (view.width, view.height);
        let rate = view.responsible.rate(view.kind)?;
        // Large grids: score every other cell; the goal only needs to be roughly right. Weights
        // are kept for the scored cells only, each multiplied in the same order as for all.
        let stride = if w * h > 128 * 128 { 2 } else { 1 };
        let (ws, hs) = (w.div_ceil(stride), h.div_ceil(stride));
        // The scored cells of a rect: the multiples of the stride in it.
        let scored = |r: Rect| {
            let first = |a: i32| (a.max(0) as usize).div_ceil(stride) * stride;
            let (x0, y0) = (first(r.x0), first(r.y0));
            let (x1, y1) = (r.x1.max(0) as usize, r.y1.max(0) as usize);
            (y0..y1)
                .step_by(stride)
                .flat_map(move |y| (x0..x1).step_by(stride).map(move |x| (x, y)))
        };
        weights.clear();
        weights.resize(ws * hs, 1.0);
        for p in view.peers.values() {
            let damp = if p.kind == view.kind { PEER_SAME } else { PEER_OTHER };
            for (x, y) in scored(Rect::around(p.pos, view.radius.max(1), w, h)) {
                weights[(y / stride) * ws + x / stride] *= damp;
            }
        }
        if let Some(v) = &g.visited {
            for (y, row) in weights.chunks_exact_mut(ws).enumerate() {
                let base = y * stride * w;
                for (x, wt) in row.iter_mut().enumerate() {
                    if v.contains(base + x * stride) {
                        *wt *= 0.1;
                    }
                }
            }
        }
        for (tiles, factor) in [(view.owned_tiles, OWN_TILE_BOOST), (view.peer_tiles, PEER_TILE)] {
            for t in tiles {
                for (x, y) in scored(view.responsible.tile_rect(*t)) {
                    weights[(y / stride) * ws + x / stride] *= factor;
                }
            }
        }
        let speed = view.speed.max(1) as f32;
        // The travel discount by Chebyshev distance, tabulated once per pick.
        g.discount.clear();
        g.discount
            .extend((0..=w.max(h)).map(|d| 1.0 / (1.0 + d as f32 / speed / TAU_TICKS)));
        let kind = view.kind as u8;
        let cells = view.responsible.cells.as_slice();
        let rate = rate.as_slice();
        // The discount is non-increasing in the distance, so the discount of the Chebyshev
        // distance max(|dx|, |dy|) is the smaller of the two axes' discounts: one table lookup
        // per row and per column instead of per cell, and a row loop of plain arithmetic.
        let px = view.pos.x;
        g.column_discount.clear();
        g.column_discount.extend(
            (0..w)
                .step_by(stride)
                .map(|x| g.discount[(x as i32 - px).unsigned_abs() as usize]),
        );
        let mut best: Option<(f32, Pos)> = None;
        for (y, wrow) in (0..h).step_by(stride).zip(weights.chunks_exact(ws)) {
            let row_discount = g.discount[(y as i32 - view.pos.y).unsigned_abs() as usize];
            let base = y * w;
            g.scores.clear();
            g.scores.extend(
                (0..w)
                    .step_by(stride)
                    .zip(&g.column_discount)
                    .zip(wrow)
                    .map(|((x, &cd), &wt)| {
                        let i = base + x;
                        let boost = if cells[i] == kind { OWN_KIND_BOOST } else { 1.0 };
                        rate[i] * wt * boost * row_discount.min(cd)
                    }),
            );
            for (j, &s) in g.scores.iter().enumerate() {
                if best.is_none_or(|(b, _)| s > b) {
                    best = Some((s, Pos::new((j * stride) as i32, y as i32)));
                }
            }
        }
        best.map(|(_, c)| c)
    }
}

impl Policy for Greedy {
    fn select(&mut self, view: &View<'_>, _rng: &mut Rng) -> Move {
        let (w, h) = (view.width, view.height);
        match self.visited.as_mut() {
            Some(v) if v.width == w && v.height == h => {
                if view.refreshed {
                    v.clear();
                }
            }
            _ => self.visited = Some(Visited::new(w, h)),
        }
        if let Some(v) = self.visited.as_mut() {
            for c in Rect::around(view.pos, view.radius, w, h).cells() {
                v.insert(c);
            }
        }
        let reached = self
            .goal
            .is_none_or(|g| g.chebyshev(view.pos) < view.speed.max(1) as i32);
        if view.refreshed || reached {
            self.goal = self.pick_goal(view);
        }
        match self.goal {
            Some(g) => Move::toward(view.pos, g),
            None => Move::STAY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The bit set holds exactly the cells inserted since it was last cleared.
        ///
        /// On grids of any shape: the last word only partly used or not.
        #[test]
        fn visited_is_the_set_of_inserted_cells(
            w in 1usize..80,
            h in 1usize..20,
            rounds in proptest::collection::vec(proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0), 0..40), 1..4),
        ) {
            let mut v = Visited::new(w, h);
            for round in rounds {
                v.clear();
                let mut model = std::collections::BTreeSet::new();
                for (fx, fy) in round {
                    let c = Pos::new((fx * w as f64) as i32, (fy * h as f64) as i32);
                    v.insert(c);
                    model.insert(c.y as usize * w + c.x as usize);
                }
                for i in 0..w * h {
                    proptest::prop_assert_eq!(v.contains(i), model.contains(&i), "cell {}", i);
                }
            }
        }
    }
}
