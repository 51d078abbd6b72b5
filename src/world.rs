//! The ground truth: field, uncertainty map, targets, and the agents' a-priori map.
//!
//! [`World::generate`] draws a [`World`] from a [`WorldConfig`] and a seed: the field is a sum of
//! `m` correlated bivariate Gaussians (the report's formula), divided by its maximum and raised to
//! the baseline η; the uncertainty map is drawn the same way from its own stream; `k` targets sit
//! at distinct cells drawn with probability proportional to the field. [`World::prior`] gives the
//! belief an agent starts from. Only the world knows the truth: agents see it only through
//! [`crate::sensor::Sensor::measure`].

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::config::{CanopyConfig, PriorKind, ScenarioConfig, WorldConfig};
use crate::grid::{Grid, Pos};
use crate::rng::{self, Purpose};

/// One correlated bivariate Gaussian component of a field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gaussian {
    /// Mean column, cells.
    pub mx: f64,
    /// Mean row, cells.
    pub my: f64,
    /// Std along x, cells.
    pub sx: f64,
    /// Std along y, cells.
    pub sy: f64,
    /// Correlation ρ, |ρ| < 1.
    pub rho: f64,
}

impl Gaussian {
    /// The report's density `f_m(x, y)`.
    pub fn density(&self, x: f64, y: f64) -> f64 {
        let dx = (x - self.mx) / self.sx;
        let dy = (y - self.my) / self.sy;
        let one_m = 1.0 - self.rho * self.rho;
        let q = (dx * dx + dy * dy - 2.0 * self.rho * dx * dy) / one_m;
        (-0.5 * q).exp() / (std::f64::consts::TAU * self.sx * self.sy * one_m.sqrt())
    }
}

/// Draw the components of one field.
pub fn draw_gaussians(cfg: &WorldConfig, rng: &mut rng::Rng) -> Vec<Gaussian> {
    let [g0, g1] = cfg.gaussians;
    let m = rng.random_range(g0..=g1) as usize;
    let (w, h) = (cfg.width as f64, cfg.height as f64);
    (0..m)
        .map(|_| Gaussian {
            mx: rng.random_range(0.0..w),
            my: rng.random_range(0.0..h),
            sx: rng.random_range(cfg.sigma[0]..=cfg.sigma[1]) * w,
            sy: rng.random_range(cfg.sigma[0]..=cfg.sigma[1]) * w,
            rho: if cfg.correlation > 0.0 {
                rng.random_range(-cfg.correlation..=cfg.correlation)
            } else {
                0.0
            },
        })
        .collect()
}

/// The sum of `gaussians` at each cell centre, divided by its maximum (so the max is 1).
pub fn normalised_sum(width: usize, height: usize, gaussians: &[Gaussian]) -> Grid<f32> {
    let raw = Grid::from_fn(width, height, |x, y| {
        let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
        gaussians.iter().map(|g| g.density(cx, cy)).sum::<f64>()
    });
    let max = raw.as_slice().iter().copied().fold(0.0f64, f64::max);
    raw.map(|&v| if max > 0.0 { (v / max) as f32 } else { 1.0 })
}

/// Raise every cell to at least `eta`.
pub fn apply_baseline(g: &mut Grid<f32>, eta: f64) {
    let eta = eta as f32;
    for v in g.as_mut_slice() {
        *v = v.max(eta);
    }
}

/// Draw `k` distinct cells with probability proportional to `weights`.
///
/// The draws are successive, without replacement.
pub fn draw_targets(weights: &Grid<f32>, k: usize, rng: &mut rng::Rng) -> Vec<Pos> {
    let mut cum = Vec::with_capacity(weights.len());
    let mut total = 0.0f64;
    for &w in weights.as_slice() {
        total += f64::from(w.max(0.0));
        cum.push(total);
    }
    let k = k.min(weights.len());
    let mut taken = vec![false; weights.len()];
    let mut out = Vec::with_capacity(k);
    if total <= 0.0 {
        return out;
    }
    while out.len() < k {
        let u = rng.random::<f64>() * total;
        let i = cum.partition_point(|&c| c <= u).min(weights.len() - 1);
        if !taken[i] {
            taken[i] = true;
            out.push(weights.pos_of(i));
        }
    }
    out
}

/// The canopy `c(x) ∈ {0, 1}` of a `width × height` map: `cover` of its cells, in patches.
///
/// Each patch is a round Gaussian bump (centre uniform over the map, std uniform in 4–15% of the
/// width); the cells where their sum is highest, `cover` of them, are under canopy. No cover, no
/// draw: the stream is not touched.
pub fn draw_canopy(cfg: &CanopyConfig, width: usize, height: usize, rng: &mut rng::Rng) -> Grid<f32> {
    let cells = width * height;
    let under = (cfg.cover * cells as f64).round() as usize;
    if under == 0 {
        return Grid::filled(width, height, 0.0);
    }
    let [lo, hi] = cfg.patches;
    let n = rng.random_range(lo..=hi) as usize;
    let patches: Vec<(f64, f64, f64)> = (0..n)
        .map(|_| {
            let x = rng.random::<f64>() * width as f64;
            let y = rng.random::<f64>() * height as f64;
            let s = rng.random_range(0.04..=0.15) * width as f64;
            (x, y, s)
        })
        .collect();
    let bump = Grid::from_fn(width, height, |x, y| {
        let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
        patches
            .iter()
            .map(|&(cx, cy, s)| (-((px - cx).powi(2) + (py - cy).powi(2)) / (2.0 * s * s)).exp())
            .sum::<f64>()
    });
    // The `under` highest cells, ties broken by index, so the cover is exact.
    let mut order: Vec<usize> = (0..cells).collect();
    order.sort_by(|&a, &b| bump.as_slice()[b].total_cmp(&bump.as_slice()[a]).then(a.cmp(&b)));
    let mut canopy = Grid::filled(width, height, 0.0f32);
    for &i in &order[..under.min(cells)] {
        canopy.as_mut_slice()[i] = 1.0;
    }
    canopy
}

/// The canopy map of `scenario`'s world, which every agent starts knowing (aerial imagery);
/// `None` without canopy, or when the agents must learn it (`world.canopy.known = false`).
///
/// It is drawn from the canopy's own random stream, as [`World::generate`] draws it, and nothing
/// else: the targets, decoys and field stay unknown. Drawn once per process for a given world
/// and seed (a large team on a large map would otherwise draw it once per agent).
pub fn known_canopy(scenario: &crate::config::Scenario) -> Option<std::sync::Arc<Grid<f32>>> {
    use std::sync::{Arc, Mutex};
    type Key = (u64, usize, usize, u64, [u32; 2]);
    static LAST: Mutex<Option<(Key, Arc<Grid<f32>>)>> = Mutex::new(None);
    let (seed, w) = (scenario.config.seed, &scenario.config.world);
    if w.canopy.cover <= 0.0 || !w.canopy.known {
        return None;
    }
    let key = (seed, w.width, w.height, w.canopy.cover.to_bits(), w.canopy.patches);
    let mut last = LAST.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((k, map)) = last.as_ref() {
        if *k == key {
            return Some(map.clone());
        }
    }
    let mut rng = rng::stream(seed, Purpose::Canopy, 0, 0, 0);
    let map = Arc::new(draw_canopy(&w.canopy, w.width, w.height, &mut rng));
    *last = Some((key, map.clone()));
    Some(map)
}

/// `k` decoys drawn like targets (by `weights`), never on a target or on each other.
pub fn draw_decoys(weights: &Grid<f32>, targets: &[Pos], k: usize, rng: &mut rng::Rng) -> Vec<Pos> {
    if k == 0 {
        return Vec::new();
    }
    let mut w = weights.clone();
    for &t in targets {
        if w.in_bounds(t) {
            w[t] = 0.0;
        }
    }
    let open = w.as_slice().iter().filter(|&&v| v > 0.0).count();
    draw_targets(&w, k.min(open), rng)
}

/// The starting field belief of every agent: a mean and a variance per cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Prior {
    /// Prior mean of the field per cell.
    pub mean: Grid<f32>,
    /// Prior variance per cell.
    pub var: Grid<f32>,
}

/// The ground truth of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The field `p(x, y) ∈ [η, 1]`.
    pub field: Grid<f32>,
    /// The uncertainty map, in `[η, 1]`.
    pub uncertainty: Grid<f32>,
    /// Target cells, distinct.
    pub targets: Vec<Pos>,
    /// Grid of target presence (for O(1) lookups).
    pub has_target: Grid<bool>,
    /// The canopy `c(x)`: 1 under cover, 0 in the open.
    pub canopy: Grid<f32>,
    /// Decoy cells, distinct, none on a target.
    pub decoys: Vec<Pos>,
    /// Grid of decoy presence.
    pub has_decoy: Grid<bool>,
    /// Whether a reading reports which of its cells are under canopy (the agents learn the map
    /// from readings: `world.canopy.known = false`).
    pub cover_in_readings: bool,
}

impl World {
    /// Draw a world from its configuration and the run seed.
    pub fn generate(cfg: &WorldConfig, seed: u64) -> World {
        let (w, h) = (cfg.width, cfg.height);
        let g = draw_gaussians(cfg, &mut rng::stream(seed, Purpose::Field, 0, 0, 0));
        let mut field = normalised_sum(w, h, &g);
        apply_baseline(&mut field, cfg.baseline);
        let u = draw_gaussians(cfg, &mut rng::stream(seed, Purpose::Uncertainty, 0, 0, 0));
        let mut uncertainty = normalised_sum(w, h, &u);
        apply_baseline(&mut uncertainty, cfg.baseline);
        let targets = draw_targets(&field, cfg.targets, &mut rng::stream(seed, Purpose::Targets, 0, 0, 0));
        let canopy = draw_canopy(&cfg.canopy, w, h, &mut rng::stream(seed, Purpose::Canopy, 0, 0, 0));
        let decoys = draw_decoys(&field, &targets, cfg.decoys, &mut rng::stream(seed, Purpose::Decoys, 0, 0, 0));
        let mut world = World::from_parts(field, uncertainty, targets).with_cover(canopy, decoys);
        world.cover_in_readings = cfg.canopy.cover > 0.0 && !cfg.canopy.known;
        world
    }

    /// This world with a canopy and decoys (cells off the grid, or on a target, are left out).
    pub fn with_cover(mut self, canopy: Grid<f32>, decoys: Vec<Pos>) -> World {
        if canopy.width() == self.width() && canopy.height() == self.height() {
            self.canopy = canopy;
        }
        self.decoys = decoys
            .into_iter()
            .filter(|&d| self.has_target.in_bounds(d) && !self.has_target[d])
            .collect();
        for &d in &self.decoys {
            self.has_decoy[d] = true;
        }
        self
    }

    /// A world from a given field, uncertainty map and targets (for tests and constructed maps).
    pub fn from_parts(field: Grid<f32>, uncertainty: Grid<f32>, targets: Vec<Pos>) -> World {
        let mut has_target = Grid::filled(field.width(), field.height(), false);
        for &t in &targets {
            if has_target.in_bounds(t) {
                has_target[t] = true;
            }
        }
        let (w, h) = (field.width(), field.height());
        World {
            field,
            uncertainty,
            targets,
            has_target,
            canopy: Grid::filled(w, h, 0.0),
            decoys: Vec::new(),
            has_decoy: Grid::filled(w, h, false),
            cover_in_readings: false,
        }
    }

    /// Grid width, cells.
    pub fn width(&self) -> usize {
        self.field.width()
    }

    /// Grid height, cells.
    pub fn height(&self) -> usize {
        self.field.height()
    }

    /// [`World::prior`] as `cfg` configures it: its `world.prior` kind, belief prior and prior
    /// noise, and its seed.
    pub fn configured_prior(&self, cfg: &ScenarioConfig) -> Prior {
        let b = &cfg.belief;
        self.prior(cfg.world.prior, b.prior_mean, b.prior_var, cfg.world.prior_noise, cfg.seed)
    }

    /// The belief every agent starts from.
    ///
    /// With `empty`, a flat `prior_mean` and `prior_var`; with `given`, the field plus noise of std
    /// `prior_noise · u(x, y)`, with that variance.
    pub fn prior(&self, kind: PriorKind, prior_mean: f64, prior_var: f64, prior_noise: f64, seed: u64) -> Prior {
        let (w, h) = (self.width(), self.height());
        match kind {
            PriorKind::Empty => Prior {
                mean: Grid::filled(w, h, prior_mean as f32),
                var: Grid::filled(w, h, prior_var as f32),
            },
            PriorKind::Given => {
                let mut r = rng::stream(seed, Purpose::Prior, 0, 0, 0);
                let mut mean = Grid::filled(w, h, 0.0f32);
                let mut var = Grid::filled(w, h, 0.0f32);
                for i in 0..self.field.len() {
                    let std = prior_noise * f64::from(self.uncertainty.as_slice()[i]);
                    let m = f64::from(self.field.as_slice()[i]) + std * rng::normal(&mut r);
                    mean.as_mut_slice()[i] = m.clamp(0.0, 1.0) as f32;
                    var.as_mut_slice()[i] = (std * std).max(1e-4) as f32;
                }
                Prior { mean, var }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> WorldConfig {
        WorldConfig {
            width: 48,
            height: 32,
            ..WorldConfig::default()
        }
    }

    #[test]
    fn field_is_normalised_then_raised_to_baseline() {
        let c = cfg();
        let g = draw_gaussians(&c, &mut rng::stream(11, Purpose::Field, 0, 0, 0));
        let raw = normalised_sum(c.width, c.height, &g);
        assert!((raw.max_value() - 1.0).abs() < 1e-6, "max before baseline is 1");
        assert!(raw.min_value() < c.baseline as f32, "some cells below the baseline");
        let w = World::generate(&c, 11);
        assert!(w.field.as_slice().iter().all(|&v| v >= c.baseline as f32 && v <= 1.0));
        assert!(w
            .uncertainty
            .as_slice()
            .iter()
            .all(|&v| v >= c.baseline as f32 && v <= 1.0));
        assert_eq!(w, World::generate(&c, 11), "same seed, same world");
        assert_ne!(w.field, World::generate(&c, 12).field, "another seed, another field");
    }

    #[test]
    fn rectangular_grids_and_distinct_targets() {
        let c = WorldConfig {
            width: 40,
            height: 7,
            targets: 30,
            ..WorldConfig::default()
        };
        let w = World::generate(&c, 5);
        assert_eq!((w.width(), w.height()), (40, 7));
        let mut t = w.targets.clone();
        t.sort();
        t.dedup();
        assert_eq!(t.len(), 30);
        assert!(t.iter().all(|p| w.field.in_bounds(*p)));
    }

    /// Targets are drawn ∝ field.
    ///
    /// Over many seeds, the share of targets in the cells whose field is above the median matches
    /// that half's share of the total field mass.
    #[test]
    fn targets_are_drawn_proportional_to_field() {
        // A fixed two-level field: 64 cells at 1.0, 192 at 0.25. Expected share of single draws
        // in the high cells: 64 / (64 + 48) = 4/7.
        let field = Grid::from_fn(16, 16, |x, _| if x < 4 { 1.0f32 } else { 0.25 });
        let n = 4000;
        let mut high = 0;
        for s in 0..n {
            let t = draw_targets(&field, 1, &mut rng::stream(s, Purpose::Targets, 0, 0, 0));
            if t[0].x < 4 {
                high += 1;
            }
        }
        let share = high as f64 / n as f64;
        let expect = 4.0 / 7.0;
        // Binomial std at n = 4000 is ~0.0078; allow 4 sigma.
        assert!((share - expect).abs() < 0.032, "share {share:.3} vs {expect:.3}");
    }

    #[test]
    fn given_prior_degrades_the_field_by_the_uncertainty() {
        let c = cfg();
        let w = World::generate(&c, 3);
        let p = w.prior(PriorKind::Given, 0.5, 0.1, 0.3, 3);
        let mut err_low = (0.0, 0usize);
        let mut err_high = (0.0, 0usize);
        for i in 0..w.field.len() {
            let e = f64::from((p.mean.as_slice()[i] - w.field.as_slice()[i]).abs());
            let u = w.uncertainty.as_slice()[i];
            let v = f64::from(p.var.as_slice()[i]);
            assert!((v - (0.3 * f64::from(u)).powi(2).max(1e-4)).abs() < 1e-6);
            if u < 0.3 {
                err_low.0 += e;
                err_low.1 += 1;
            } else if u > 0.7 {
                err_high.0 += e;
                err_high.1 += 1;
            }
        }
        assert!(err_low.1 > 0 && err_high.1 > 0);
        assert!(err_low.0 / (err_low.1 as f64) < err_high.0 / (err_high.1 as f64));
    }

    /// A canopy and decoys leave the field, the uncertainty and the targets as they were (their
    /// streams are their own); the canopy covers exactly its fraction of the cells, the decoys
    /// are as many as asked, distinct and never on a target; the same seed gives the same world.
    #[test]
    fn canopy_and_decoys_are_drawn_apart_from_the_rest() {
        let plain = World::generate(&cfg(), 5);
        assert!(plain.canopy.as_slice().iter().all(|&c| c == 0.0) && plain.decoys.is_empty());
        let mut c = cfg();
        c.canopy.cover = 0.35;
        c.decoys = 9;
        let w = World::generate(&c, 5);
        assert_eq!((&w.field, &w.uncertainty, &w.targets), (&plain.field, &plain.uncertainty, &plain.targets));
        let under = w.canopy.as_slice().iter().filter(|&&v| v == 1.0).count();
        assert_eq!(under, (0.35_f64 * 48.0 * 32.0).round() as usize);
        assert!(w.canopy.as_slice().iter().all(|&v| v == 0.0 || v == 1.0));
        assert_eq!(w.decoys.len(), 9);
        let distinct: std::collections::BTreeSet<Pos> = w.decoys.iter().copied().collect();
        assert_eq!(distinct.len(), 9);
        assert!(w.decoys.iter().all(|d| !w.has_target[*d] && w.has_decoy[*d]));
        assert_eq!(w, World::generate(&c, 5));
        assert_ne!(w.canopy, World::generate(&c, 6).canopy);
    }

    /// The canopy is patches, not noise: most cells under it have most of their neighbours
    /// under it too.
    #[test]
    fn the_canopy_comes_in_patches() {
        let mut c = cfg();
        c.canopy.cover = 0.3;
        let w = World::generate(&c, 9);
        let (wd, ht) = (w.width() as i32, w.height() as i32);
        let mut inside = 0usize;
        let mut total = 0usize;
        for y in 0..ht {
            for x in 0..wd {
                if w.canopy[Pos::new(x, y)] != 1.0 {
                    continue;
                }
                for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                    let n = Pos::new(x + dx, y + dy);
                    if w.canopy.in_bounds(n) {
                        total += 1;
                        inside += usize::from(w.canopy[n] == 1.0);
                    }
                }
            }
        }
        assert!(inside as f64 > 0.8 * total as f64, "{inside} of {total} neighbours under canopy");
    }
}
