//! The linear value function: `q = w·φ` over 13 hand-made features of a move.
//!
//! [`HandFeatures::features`] computes, for each of the nine moves (at the kind's speed) from the
//! agent's own [`View`] only: its kind's gain rate at the destination, ahead along the direction
//! and in the direction's sector of the grid; the predicted variance ahead; how much of the
//! destination footprint lies where its kind is responsible and in tiles it owns; its target
//! belief there; closeness to peers' last known positions, to the border and to its own recent
//! trail; whether the move would leave the grid. [`LinearSarsa`] learns `w` by SARSA(λ) with
//! eligibility traces. Without a model the weights start from [`PRIOR`], the hand prior: the
//! starting point a learned network must beat.

use std::collections::{BTreeSet, VecDeque};

use crate::config::TraceKind;
use crate::grid::{Grid, Move, Pos, Rect};
use crate::model::FEATURES;
use crate::policy::View;

use super::TRAIL;

/// The feature vector of one candidate move, in [`crate::model::FEATURE_NAMES`] order.
pub type Features = [f64; FEATURES];

/// Index of each feature.
mod f {
    pub const BIAS: usize = 0;
    pub const RATE_DEST: usize = 1;
    pub const RATE_AHEAD: usize = 2;
    pub const RATE_SECTOR: usize = 3;
    pub const VAR_AHEAD: usize = 4;
    pub const OWN_REGION: usize = 5;
    pub const OWNED_TILES: usize = 6;
    pub const TARGET: usize = 7;
    pub const PEER_SAME: usize = 8;
    pub const PEER_OTHER: usize = 9;
    pub const BORDER: usize = 10;
    pub const BUMP: usize = 11;
    pub const TRAIL: usize = 12;
}

/// The hand-written starting weights when no model is given.
///
/// Go where the own kind gains information fast and targets are likely, stay in its own region,
/// avoid peers, the border and its own trail.
pub const PRIOR: Features = [0.0, 1.0, 1.0, 2.0, 0.3, 0.5, 0.5, 2.0, -0.5, -0.2, -0.2, -1.0, -1.0];

/// Look-ahead samples along a move's direction, each one speed further than the last.
const AHEAD: i32 = 4;
/// Sector features discount a cell `τ` ticks of travel away to half its weight.
const SECTOR_TAU_TICKS: f64 = 8.0;
/// tan(22.5°): the half-width of a direction's octant.
const TAN_22_5: f64 = 0.414_213_562_373_095;

/// Linear SARSA(λ): `q(φ) = w·φ`, eligibility traces, one update per transition.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSarsa {
    /// The weights.
    pub w: Vec<f64>,
    /// The eligibility trace, one entry per weight.
    pub e: Vec<f64>,
    /// α, step size.
    pub alpha: f64,
    /// γ, discount.
    pub gamma: f64,
    /// λ, trace decay.
    pub lambda: f64,
    /// How traces take in a feature vector.
    pub trace: TraceKind,
}

impl LinearSarsa {
    /// A learner starting from `w`, traces zero.
    pub fn new(w: Vec<f64>, alpha: f64, gamma: f64, lambda: f64, trace: TraceKind) -> Self {
        let e = vec![0.0; w.len()];
        Self {
            w,
            e,
            alpha,
            gamma,
            lambda,
            trace,
        }
    }

    /// The value `w·φ`.
    pub fn value(&self, phi: &[f64]) -> f64 {
        debug_assert_eq!(phi.len(), self.w.len());
        self.w.iter().zip(phi).map(|(w, x)| w * x).sum()
    }

    /// Learn from one transition and return its TD error δ.
    ///
    /// The transition goes from the move with features `phi`, reward `r`, to the next chosen move
    /// with features `next` (`None` at the end of an episode). Decays the trace by γλ and takes
    /// in `phi`, computes `δ = r + γ·w·next − w·phi` and moves `w` by `α·δ·e`.
    pub fn update(&mut self, phi: &[f64], r: f64, next: Option<&[f64]>) -> f64 {
        self.update_held(phi, r, next, 1)
    }

    /// [`LinearSarsa::update`] for a move held `ticks` ticks: `r` is the segment's reward
    /// discounted to its start, the next value is discounted by `γ^ticks` and the trace decays by
    /// `(γλ)^ticks`.
    pub fn update_held(&mut self, phi: &[f64], r: f64, next: Option<&[f64]>, ticks: u32) -> f64 {
        let (mut discount, mut decay) = (1.0, 1.0);
        for _ in 0..ticks.max(1) {
            discount *= self.gamma;
            decay *= self.gamma * self.lambda;
        }
        for (e, &x) in self.e.iter_mut().zip(phi) {
            *e = match self.trace {
                TraceKind::Accumulating => decay * *e + x,
                TraceKind::Replacing => (decay * *e).max(x),
            };
        }
        let delta = r + next.map_or(0.0, |n| discount * self.value(n)) - self.value(phi);
        for (w, e) in self.w.iter_mut().zip(&self.e) {
            *w += self.alpha * delta * e;
        }
        delta
    }
}

/// Per-refresh normalisers: the largest gain rate and predicted variance on the grid.
#[derive(Debug, Clone, Copy)]
struct Scale {
    rate: f64,
    var: f64,
}

/// The hand features' state: the per-refresh normalisers.
#[derive(Debug, Clone, Default)]
pub struct HandFeatures {
    scale: Option<Scale>,
}

impl HandFeatures {
    /// Forget the normalisers: the maps were refreshed on a tick the features were not computed.
    pub fn invalidate(&mut self) {
        self.scale = None;
    }

    /// The features of all nine moves ([`Move::ALL`] order) from the agent's view.
    pub fn features(&mut self, view: &View<'_>, trail: &VecDeque<Pos>) -> [Features; 9] {
        let (w, h) = (view.width, view.height);
        let empty;
        let rate = match view.responsible.rate(view.kind) {
            Some(r) if r.width() == w && r.height() == h => r,
            _ => {
                empty = Grid::filled(w, h, 0.0f32);
                &empty
            }
        };
        if view.refreshed || self.scale.is_none() {
            let positive = |v: f32| if v.is_finite() && v > 0.0 { f64::from(v) } else { 0.0 };
            let r = rate.as_slice().iter().fold(0.0f64, |m, &v| m.max(positive(v)));
            let v = view
                .predicted
                .var
                .as_slice()
                .iter()
                .fold(0.0f64, |m, &v| m.max(positive(v)));
            self.scale = Some(Scale {
                rate: if r > 0.0 { r } else { 1.0 },
                var: if v > 0.0 { v } else { 1.0 },
            });
        }
        let scale = self.scale.unwrap_or(Scale { rate: 1.0, var: 1.0 });
        let rate_at = |c: Pos| (f64::from(rate[c]) / scale.rate).clamp(0.0, 1.0);
        let var_at = |c: Pos| (f64::from(view.predicted.var[c]) / scale.var).clamp(0.0, 1.0);
        let sectors = sector_rates(view, rate, scale.rate);
        let owned: BTreeSet<Pos> = view.owned_tiles.iter().copied().collect();
        let r = view.radius.max(0);
        let speed = view.speed.max(1) as i32;
        let stride = if r > 4 { 2 } else { 1 };
        let clamp = |x: i32, y: i32| Pos::new(x.clamp(0, w as i32 - 1), y.clamp(0, h as i32 - 1));
        let mut out = [[0.0; FEATURES]; 9];
        for (i, mv) in Move::ALL.iter().enumerate() {
            let (dx, dy) = (i32::from(mv.dx.signum()), i32::from(mv.dy.signum()));
            let phi = &mut out[i];
            let dest = mv.apply(view.pos, view.speed, w, h);
            phi[f::BIAS] = 1.0;
            phi[f::RATE_DEST] = rate_at(dest);
            let (mut ra, mut va) = (0.0, 0.0);
            for k in 1..=AHEAD {
                let c = clamp(dest.x + dx * speed * k, dest.y + dy * speed * k);
                ra += rate_at(c);
                va += var_at(c);
            }
            phi[f::RATE_AHEAD] = ra / f64::from(AHEAD);
            phi[f::VAR_AHEAD] = (var_at(dest) + va) / f64::from(AHEAD + 1);
            phi[f::RATE_SECTOR] = sector_of(dx, dy).map_or(0.0, |s| sectors[s]);
            let rect = Rect::around(dest, r, w, h);
            let (mut n, mut own, mut mine) = (0usize, 0usize, 0usize);
            for y in (rect.y0..rect.y1).step_by(stride) {
                for x in (rect.x0..rect.x1).step_by(stride) {
                    let c = Pos::new(x, y);
                    n += 1;
                    own += usize::from(view.responsible.kind_at(c) == view.kind);
                    mine += usize::from(!owned.is_empty() && owned.contains(&view.responsible.tile_of(c)));
                }
            }
            let n = n.max(1) as f64;
            phi[f::OWN_REGION] = own as f64 / n;
            phi[f::OWNED_TILES] = mine as f64 / n;
            let mut best = 0.0f64;
            for c in rect.cells() {
                if !view.belief.is_confirmed(c) {
                    best = best.max(view.belief.target_probability(c));
                }
            }
            phi[f::TARGET] = best.clamp(0.0, 1.0);
            let near = 2.0 * f64::from(r.max(1)) + 1.0;
            let (mut same, mut other) = (0.0f64, 0.0f64);
            for p in view.peers.values() {
                let closeness = (-f64::from(p.pos.chebyshev(dest)) / near).exp();
                if p.kind == view.kind {
                    same = same.max(closeness);
                } else {
                    other = other.max(closeness);
                }
            }
            phi[f::PEER_SAME] = same;
            phi[f::PEER_OTHER] = other;
            let edge = dest.x.min(dest.y).min(w as i32 - 1 - dest.x).min(h as i32 - 1 - dest.y);
            let margin = r + 1;
            phi[f::BORDER] = 1.0 - f64::from(edge.clamp(0, margin)) / f64::from(margin);
            phi[f::BUMP] = if mv.leaves_grid(view.pos, view.speed, w, h) {
                1.0
            } else {
                0.0
            };
            let close = r.max(1);
            let visited = trail.iter().filter(|p| p.chebyshev(dest) <= close).count();
            phi[f::TRAIL] = visited as f64 / TRAIL as f64;
        }
        out
    }
}

/// The octant of direction `(dx, dy)`, 0..8 counter-clockwise from +x; `None` for staying.
fn sector_of(dx: i32, dy: i32) -> Option<usize> {
    Move::ALL[1..]
        .iter()
        .position(|m| i32::from(m.dx) == dx && i32::from(m.dy) == dy)
}

/// Per direction, the travel-discounted mean gain rate of the cells in its wedge, over `max`.
///
/// The directions are the 8 moves after stay; a direction's wedge is its octant and the two
/// neighbouring ones (135°).
fn sector_rates(view: &View<'_>, rate: &Grid<f32>, max: f64) -> [f64; 8] {
    let (w, h) = (view.width, view.height);
    let stride = if w * h > 64 * 64 { 2 } else { 1 };
    let speed = f64::from(view.speed.max(1));
    let mut sum = [0.0f64; 8];
    let mut weight = [0.0f64; 8];
    for y in (0..h).step_by(stride) {
        for x in (0..w).step_by(stride) {
            let (dx, dy) = (x as i32 - view.pos.x, y as i32 - view.pos.y);
            if dx == 0 && dy == 0 {
                continue;
            }
            let (fx, fy) = (f64::from(dx), f64::from(dy));
            let ox = if fx.abs() <= TAN_22_5 * fy.abs() {
                0
            } else {
                dx.signum()
            };
            let oy = if fy.abs() <= TAN_22_5 * fx.abs() {
                0
            } else {
                dy.signum()
            };
            let Some(s) = sector_of(ox, oy) else { continue };
            let d = f64::from(dx.abs().max(dy.abs()));
            let wt = 1.0 / (1.0 + d / (speed * SECTOR_TAU_TICKS));
            let v = f64::from(rate[Pos::new(x as i32, y as i32)]);
            let v = if v.is_finite() { v.max(0.0) } else { 0.0 };
            sum[s] += wt * v;
            weight[s] += wt;
        }
    }
    let mut out = [0.0; 8];
    for (s, o) in out.iter_mut().enumerate() {
        let (l, r) = ((s + 7) % 8, (s + 1) % 8);
        let wsum = weight[l] + weight[s] + weight[r];
        if wsum > 0.0 {
            *o = ((sum[l] + sum[s] + sum[r]) / wsum / max).clamp(0.0, 1.0);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TraceKind;

    fn close(a: &[f64], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-12, "{a:?} != {b:?}");
        }
    }

    /// Two SARSA(λ) steps with accumulating traces match a hand computation.
    ///
    /// α = 0.5, γ = 0.9, λ = 0.5, w = [0, 0].
    /// Step 1: φ = [1, 0], r = 1, φ' = [0, 1]: e = [1, 0]; δ = 1 + 0.9·0 − 0 = 1;
    ///   w = [0.5, 0].
    /// Step 2: φ = [0, 1], r = 0, φ' = [1, 1]: e = 0.45·[1, 0] + [0, 1] = [0.45, 1];
    ///   δ = 0 + 0.9·(0.5 + 0) − 0 = 0.45; w = [0.5 + 0.5·0.45·0.45, 0.5·0.45·1] = [0.60125, 0.225].
    #[test]
    fn sarsa_lambda_matches_a_hand_computed_update_with_trace_decay() {
        let mut s = LinearSarsa::new(vec![0.0, 0.0], 0.5, 0.9, 0.5, TraceKind::Accumulating);
        let d1 = s.update(&[1.0, 0.0], 1.0, Some(&[0.0, 1.0]));
        assert_eq!(d1, 1.0);
        close(&s.w, &[0.5, 0.0]);
        close(&s.e, &[1.0, 0.0]);
        let d2 = s.update(&[0.0, 1.0], 0.0, Some(&[1.0, 1.0]));
        assert!((d2 - 0.45).abs() < 1e-12);
        close(&s.e, &[0.45, 1.0]);
        close(&s.w, &[0.60125, 0.225]);
    }

    /// Replacing traces cap a revisited feature at 1; a terminal step bootstraps nothing.
    ///
    /// α = 0.1, γ = 0.5, λ = 1, w = [1]. Step 1: φ = [1], r = 0, φ' = [1]: e = [1];
    /// δ = 0.5 − 1 = −0.5; w = 0.95. Step 2 (terminal): e = max(0.5, 1) = 1 (accumulating: 1.5);
    /// δ = 2 − 0.95 = 1.05; w = 0.95 + 0.105 = 1.055.
    #[test]
    fn replacing_traces_cap_and_terminal_steps_do_not_bootstrap() {
        let mut s = LinearSarsa::new(vec![1.0], 0.1, 0.5, 1.0, TraceKind::Replacing);
        s.update(&[1.0], 0.0, Some(&[1.0]));
        close(&s.w, &[0.95]);
        let d = s.update(&[1.0], 2.0, None);
        assert!((d - 1.05).abs() < 1e-12);
        close(&s.e, &[1.0]);
        close(&s.w, &[1.055]);
        let mut a = LinearSarsa::new(vec![1.0], 0.1, 0.5, 1.0, TraceKind::Accumulating);
        a.update(&[1.0], 0.0, Some(&[1.0]));
        a.update(&[1.0], 2.0, None);
        close(&a.e, &[1.5]);
        close(&a.w, &[0.95 + 0.1 * 1.05 * 1.5]);
    }

    #[test]
    fn sectors_cover_every_direction_once() {
        let mut seen = [false; 8];
        for m in &Move::ALL[1..] {
            let s = sector_of(i32::from(m.dx), i32::from(m.dy)).expect("a sector");
            assert!(!seen[s]);
            seen[s] = true;
        }
        assert_eq!(sector_of(0, 0), None);
    }
}
