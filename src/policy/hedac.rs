//! HEDAC: heat-equation-driven area coverage.
//!
//! After Ivić, Crnković & Mezić, "Ergodicity-based cooperative multiagent area coverage via a
//! potential field" (IEEE Transactions on Cybernetics 47(8), 2017).
//!
//! The agent's target density `m` (its own belief, see [`TargetDensity`]) sums to 1. The coverage
//! density `c` accumulates, for every trajectory sample the agent knows of — its own position each
//! tick and each peer's last known position once per new report tick — that agent's sensor
//! footprint (Gaussian weights of its kind's spread over its window, normalised to sum 1 on the
//! grid); its time average `c̄ = c / samples` is again a distribution. What is still uncovered is
//! the source `s = max(0, m − c̄)`, whose total is the *uncovered mass* ([`Hedac::uncovered_mass`]):
//! it falls as the trajectories' coverage approaches the target, and is 0 exactly when it matches.
//!
//! The source drives a potential through the screened Poisson (stationary heat) equation
//! `(α − Δ)u = s` with zero-flux borders: `u` is a smoothed, long-range view of the uncovered
//! mass, `1/√α` cells across, and the agent climbs `∇u`, snapped to the nearest of the 8 moves at
//! its kind's speed. Covered ground stops being a source, so its potential sinks and agents are
//! pushed on toward uncovered mass, and away from each other's recent coverage.
//!
//! **Cost.** The potential is solved on a coarse grid — square blocks of `b` cells, `b` the least
//! that makes the longer side at most `resolution` — by a few lexicographic Gauss–Seidel sweeps
//! per tick, warm-started from the last tick's potential (the equation is relaxed in pseudo-time,
//! as a heat equation would be); the first tick runs enough sweeps to spread heat over `1/√α`
//! cells. Per tick: one footprint deposit per new sample, one pass for the source and
//! `iterations` sweeps over the coarse grid. The target is re-binned when the maps refresh.

use std::collections::BTreeMap;

use super::coverage::{heading_move, target_density};
use super::{Policy, View};
use crate::config::{HedacConfig, Scenario, TargetDensity};
use crate::grid::Move;
use crate::grid::{Pos, Rect};
use crate::rng::Rng;

/// Most Gauss–Seidel sweeps of the first (cold) solve.
const COLD_SWEEPS_MAX: u32 = 500;

/// A kind's sensor footprint, as HEDAC deposits it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Half-width of the window, cells.
    pub radius: u32,
    /// Std of the Gaussian weights, cells (> 0).
    pub spread: f64,
}

/// Normalised-later Gaussian weights over a footprint's window, row-major.
#[derive(Debug, Clone)]
struct Kernel {
    radius: i32,
    weights: Vec<f64>,
    total: f64,
}

impl Kernel {
    fn new(f: Footprint) -> Self {
        let r = f.radius as i32;
        let s2 = 2.0 * f.spread.max(1e-3).powi(2);
        let weights: Vec<f64> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (-f64::from(dx * dx + dy * dy) / s2).exp()))
            .collect();
        let total = weights.iter().sum();
        Kernel {
            radius: r,
            weights,
            total,
        }
    }
}

/// The HEDAC policy's state: target and coverage on the coarse grid, and the potential.
#[derive(Debug, Clone)]
pub struct Hedac {
    width: usize,
    height: usize,
    /// Block edge of the coarse grid, cells, and the coarse grid's shape.
    block: usize,
    cw: usize,
    ch: usize,
    iterations: u32,
    cold_sweeps: u32,
    target: TargetDensity,
    own_kind: usize,
    kernels: Vec<Kernel>,
    /// Target mass per coarse cell (sums to 1).
    mass: Vec<f64>,
    /// Summed normalised footprints per coarse cell.
    cover: Vec<f64>,
    samples: u64,
    source: Vec<f64>,
    /// `1/(neighbours + α·b²)` per coarse cell: the Gauss–Seidel diagonal, borders included.
    inv_diag: Vec<f64>,
    /// The potential on the coarse grid, padded by one ghost cell on every side.
    ///
    /// Ghosts stay 0 and `inv_diag` counts only real neighbours, which makes the borders
    /// zero-flux.
    potential: Vec<f64>,
    peers_seen: BTreeMap<u32, u64>,
    has_target: bool,
    warm: bool,
    density: Vec<f64>,
    last: Move,
}

impl Hedac {
    /// A HEDAC policy on a `width × height` grid for an agent of kind `own_kind`.
    ///
    /// `footprints` are those of every kind of the team, indexed like the kinds.
    pub fn new(cfg: &HedacConfig, width: usize, height: usize, own_kind: usize, footprints: &[Footprint]) -> Self {
        let side = width.max(height).max(1);
        let block = side.div_ceil(cfg.resolution.max(1)).max(1);
        let (cw, ch) = (width.div_ceil(block).max(1), height.div_ceil(block).max(1));
        let alpha = if cfg.alpha.is_finite() && cfg.alpha > 0.0 {
            cfg.alpha
        } else {
            HedacConfig::default().alpha
        };
        let alpha_b2 = alpha * (block * block) as f64;
        // Heat spreads about √sweeps coarse cells: cover the screening length 1/√α twice over.
        let reach = 1.0 / alpha_b2;
        let iterations = cfg.iterations.max(1);
        let cold_sweeps = ((4.0 * reach).ceil() as u32).clamp(iterations, COLD_SWEEPS_MAX.max(iterations));
        let n = cw * ch;
        let inv_diag = (0..n)
            .map(|i| {
                let (x, y) = (i % cw, i / cw);
                let nb = usize::from(x > 0) + usize::from(x + 1 < cw) + usize::from(y > 0) + usize::from(y + 1 < ch);
                1.0 / (nb as f64 + alpha_b2)
            })
            .collect();
        Self {
            width,
            height,
            block,
            cw,
            ch,
            iterations,
            cold_sweeps,
            target: cfg.target,
            own_kind,
            kernels: footprints.iter().map(|&f| Kernel::new(f)).collect(),
            mass: vec![0.0; n],
            cover: vec![0.0; n],
            samples: 0,
            source: vec![0.0; n],
            inv_diag,
            potential: vec![0.0; (cw + 2) * (ch + 2)],
            peers_seen: BTreeMap::new(),
            has_target: false,
            warm: false,
            density: Vec::new(),
            last: Move::STAY,
        }
    }

    /// The HEDAC policy of agent `id` of `scenario`.
    pub fn for_agent(scenario: &Scenario, id: u32) -> Self {
        let footprints: Vec<Footprint> = scenario
            .kinds
            .iter()
            .map(|k| Footprint {
                radius: k.sensor.radius,
                spread: k.sensor.spread,
            })
            .collect();
        let own = scenario.agents.get(id as usize).map_or(0, |a| a.kind);
        let w = &scenario.config.world;
        Self::new(&scenario.config.hedac, w.width, w.height, own, &footprints)
    }

    /// Bin a target density (row-major over the grid, summing to 1) onto the coarse grid.
    pub fn set_target(&mut self, density: &[f64]) {
        debug_assert_eq!(density.len(), self.width * self.height);
        self.mass.iter_mut().for_each(|m| *m = 0.0);
        for (y, row) in density.chunks_exact(self.width).take(self.height).enumerate() {
            let base = (y / self.block) * self.cw;
            for (x, &p) in row.iter().enumerate() {
                self.mass[base + x / self.block] += p;
            }
        }
        self.has_target = true;
    }

    /// Deposit one coverage sample: the footprint of kind `kind` at `pos`.
    ///
    /// The footprint is normalised to 1 over its part inside the grid. Unknown kinds use the
    /// agent's own footprint.
    pub fn observe(&mut self, kind: usize, pos: Pos) {
        let Some(k) = self.kernels.get(kind).or_else(|| self.kernels.get(self.own_kind)) else {
            return;
        };
        let (w, h) = (self.width, self.height);
        let pos = Pos::new(pos.x.clamp(0, w as i32 - 1), pos.y.clamp(0, h as i32 - 1));
        let rect = Rect::around(pos, k.radius, w, h);
        let side = (2 * k.radius + 1) as usize;
        let (ox, rw) = ((rect.x0 - pos.x + k.radius) as usize, rect.width());
        let rows = (rect.y0..rect.y1).map(|y| (y as usize, (y - pos.y + k.radius) as usize * side + ox));
        // A footprint inside the grid has the precomputed total; a clipped one is re-summed.
        let total = if rect.area() == side * side {
            k.total
        } else {
            rows.clone()
                .map(|(_, o)| k.weights[o..o + rw].iter().sum::<f64>())
                .sum()
        };
        if total.is_nan() || total <= 0.0 {
            return;
        }
        let inv = 1.0 / total;
        let x0 = rect.x0 as usize;
        for (y, o) in rows {
            let cover = &mut self.cover[(y / self.block) * self.cw..];
            for (j, &wt) in k.weights[o..o + rw].iter().enumerate() {
                cover[(x0 + j) / self.block] += wt * inv;
            }
        }
        self.samples += 1;
    }

    /// The uncovered target mass `Σ max(0, m − c̄)`, in `[0, 1]` (1 before any sample).
    pub fn uncovered_mass(&self) -> f64 {
        let inv = if self.samples == 0 {
            0.0
        } else {
            1.0 / self.samples as f64
        };
        self.mass
            .iter()
            .zip(&self.cover)
            .map(|(&m, &c)| (m - c * inv).max(0.0))
            .sum()
    }

    /// Recompute the source and relax the potential by `sweeps` Gauss–Seidel sweeps.
    fn solve(&mut self, sweeps: u32) {
        let inv = if self.samples == 0 {
            0.0
        } else {
            1.0 / self.samples as f64
        };
        for ((s, &m), &c) in self.source.iter_mut().zip(&self.mass).zip(&self.cover) {
            *s = (m - c * inv).max(0.0);
        }
        let (cw, ch, stride) = (self.cw, self.ch, self.cw + 2);
        let u = &mut self.potential;
        for _ in 0..sweeps {
            for y in 0..ch {
                let row = (y + 1) * stride + 1;
                let s = &self.source[y * cw..(y + 1) * cw];
                let inv = &self.inv_diag[y * cw..(y + 1) * cw];
                for x in 0..cw {
                    let i = row + x;
                    // Everything but the left neighbour (just updated) first: a short dependency.
                    let rest = (u[i + 1] + u[i - stride]) + (u[i + stride] + s[x]);
                    u[i] = (u[i - 1] + rest) * inv[x];
                }
            }
        }
    }

    /// `∇u` at the coarse cell holding `pos`, by central differences (one-sided at borders).
    fn gradient(&self, pos: Pos) -> (f64, f64) {
        let cx = (pos.x.clamp(0, self.width as i32 - 1) as usize) / self.block;
        let cy = (pos.y.clamp(0, self.height as i32 - 1) as usize) / self.block;
        let u = |x: usize, y: usize| self.potential[(y + 1) * (self.cw + 2) + x + 1];
        let gx = u((cx + 1).min(self.cw - 1), cy) - u(cx.saturating_sub(1), cy);
        let gy = u(cx, (cy + 1).min(self.ch - 1)) - u(cx, cy.saturating_sub(1));
        (gx, gy)
    }
}

impl Policy for Hedac {
    fn select(&mut self, view: &View<'_>, _rng: &mut Rng) -> Move {
        if view.width != self.width || view.height != self.height {
            debug_assert!(false, "view of another grid");
            return Move::STAY;
        }
        if view.refreshed || !self.has_target {
            let mut density = std::mem::take(&mut self.density);
            target_density(view, self.target, &mut density);
            self.set_target(&density);
            self.density = density;
        }
        self.observe(view.kind, view.pos);
        for (id, peer) in view.peers.iter() {
            if id == view.id || self.peers_seen.get(&id).is_some_and(|&t| peer.tick <= t) {
                continue;
            }
            self.peers_seen.insert(id, peer.tick);
            self.observe(peer.kind, peer.pos);
        }
        let sweeps = if self.warm { self.iterations } else { self.cold_sweeps };
        self.warm = true;
        self.solve(sweeps);
        let (gx, gy) = self.gradient(view.pos);
        if let Some(m) = heading_move(gx, gy) {
            self.last = m;
        }
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::super::coverage::fixture::Fixture;
    use super::*;
    use crate::rng::{self, Purpose};

    const FOOT: Footprint = Footprint { radius: 3, spread: 1.5 };

    fn drive(cfg: &HedacConfig, size: usize, ticks: u64) -> Vec<f64> {
        let f = Fixture::new(size, size);
        let mut p = Hedac::new(cfg, size, size, 0, &[FOOT]);
        let mut rng = rng::stream(2, Purpose::Test, 0, 0, 0);
        let mut pos = Pos::new(1, 1);
        (0..ticks)
            .map(|t| {
                let mv = p.select(&f.view(t, pos, 1, 3), &mut rng);
                pos = mv.apply(pos, 1, size, size);
                p.uncovered_mass()
            })
            .collect()
    }

    /// Driven on a fixed map, one agent covers the target mass: the uncovered mass falls.
    #[test]
    fn uncovered_mass_falls_on_a_fixed_map() {
        let m = drive(&HedacConfig::default(), 50, 300);
        assert!(m[299] < 0.5 * m[0], "uncovered {:.3} -> {:.3}", m[0], m[299]);
        assert!(m[299] < m[99], "still falling: {:.3} -> {:.3}", m[99], m[299]);
    }

    /// On a world larger than `resolution`, the coarse solve still covers.
    #[test]
    fn coarse_grid_still_covers() {
        let cfg = HedacConfig {
            resolution: 32,
            ..HedacConfig::default()
        };
        let m = drive(&cfg, 96, 300);
        assert!(m[299] < 0.8 * m[0], "uncovered {:.3} -> {:.3}", m[0], m[299]);
    }

    #[test]
    fn same_inputs_same_moves() {
        let f = Fixture::new(40, 30);
        let run = || {
            let mut p = Hedac::new(&HedacConfig::default(), 40, 30, 0, &[FOOT]);
            let mut rng = rng::stream(5, Purpose::Test, 0, 0, 0);
            let mut pos = Pos::new(20, 0);
            (0..100)
                .map(|t| {
                    let mv = p.select(&f.view(t, pos, 1, 3), &mut rng);
                    pos = mv.apply(pos, 1, 40, 30);
                    mv
                })
                .collect::<Vec<_>>()
        };
        let a = run();
        assert_eq!(a, run());
        assert!(a.iter().any(|m| *m != Move::STAY));
    }

    /// A converged potential solves the discrete screened Poisson equation.
    #[test]
    fn converged_potential_solves_the_equation() {
        let cfg = HedacConfig {
            alpha: 0.5,
            ..HedacConfig::default()
        };
        let mut p = Hedac::new(&cfg, 12, 10, 0, &[FOOT]);
        let d: Vec<f64> = (0..120).map(|i| f64::from(i % 7) / 360.0).collect();
        p.set_target(&d);
        p.observe(0, Pos::new(4, 4));
        p.solve(400);
        let u = |x: usize, y: usize| p.potential[(y + 1) * 14 + x + 1];
        for (x, y) in [(0usize, 0usize), (5, 5), (11, 3), (6, 9)] {
            let mut lap = 0.0;
            for (nx, ny) in [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)] {
                if nx < 12 && ny < 10 {
                    lap += u(nx, ny) - u(x, y);
                }
            }
            let residual = 0.5 * u(x, y) - lap - p.source[y * 12 + x];
            assert!(residual.abs() < 1e-9, "residual {residual} at ({x}, {y})");
        }
    }

    /// A clipped footprint still deposits exactly one sample's worth of coverage.
    #[test]
    fn footprints_deposit_unit_mass() {
        let mut p = Hedac::new(&HedacConfig::default(), 20, 20, 0, &[FOOT]);
        p.observe(0, Pos::new(0, 0));
        p.observe(0, Pos::new(10, 10));
        p.observe(7, Pos::new(19, 5));
        assert!((p.cover.iter().sum::<f64>() - 3.0).abs() < 1e-12);
    }
}
