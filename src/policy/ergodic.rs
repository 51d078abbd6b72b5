//! Ergodic search: spectral multiscale coverage, with heterogeneous frequency bands.
//!
//! After Mathew & Mezić, "Metrics for ergodicity and design of ergodic dynamics for multi-agent
//! systems" (Physica D 240, 2011), with the heterogeneous frequency bands of Sartoretti, Rao &
//! Choset ("Spectral-based distributed ergodic coverage for heterogeneous multi-agent search").
//!
//! A trajectory is *ergodic* with respect to a distribution φ when the time it spends in every
//! region is proportional to that region's mass. On the grid, mapped to the unit square with cell
//! centres `x̃ = (x + ½)/W`, the cosine basis `f_k(x̃, ỹ) = cos(k1 π x̃)·cos(k2 π ỹ)/h_k`
//! (`h_k` makes it orthonormal; `k1, k2 < K`) gives the distribution's coefficients
//! `φ_k = Σ_cells φ·f_k` and the trajectory's time-averaged coefficients
//! `c_k = (1/n) Σ_samples f_k(x_τ)`. The ergodic metric is `Σ_k Λ_k (c_k − φ_k)²` with Sobolev
//! weights `Λ_k = (1 + |k|²)^(-3/2)`: large scales count most. The feedback law moves the agent
//! down the metric's gradient, along `−B` with `B = Σ_k Λ_k (c_k − φ_k) ∇f_k(x)`, snapped to the
//! nearest of the 8 moves at the kind's speed.
//!
//! **What it knows.** φ is the agent's own target density ([`TargetDensity`]: its kind's gain
//! rate, or predicted mean × variance), re-projected whenever its maps are refreshed. The samples
//! are its own position every tick and each peer's last known position from [`View::peers`],
//! counted once per new report tick — never the truth, never another agent's memory.
//!
//! **Heterogeneous bands** (`bands = "kind"`). A footprint `d = 2r + 1` cells wide resolves a
//! cosine whose half-period is at least `d` cells, i.e. the wavenumbers
//! `ν_k = √((k1/W)² + (k2/H)²) ≤ 1/d` (in half-cycles per cell). The distinct footprint widths of
//! the team, broadest first, split the spectrum: a kind's band runs from the next broader kind's
//! limit (0 for the broadest) up to its own limit (no limit for the narrowest). So a broad, fast
//! uav spreads the large-scale mass while a narrow ugv works the fine detail that only it can
//! see. Coefficients outside the band keep the weight `leak · Λ_k`, so that an agent still drifts
//! toward mass no one of its band sees; a band holding no coefficient but `k = 0` falls back to
//! the whole spectrum.
//!
//! **Cost.** Per-axis tables of `cos`, and of the derivative `∂f/∂x`, per cell column and row are
//! built once; `f_k(x) = a_{k1}(x)·b_{k2}(y)`, so a sample update and the control are `O(K²)`
//! multiply-adds with no trigonometry. A refresh projects φ separably, rows first:
//! `O(W·H·K + H·K²)`.

use std::collections::BTreeMap;
use std::f64::consts::PI;

use super::coverage::{heading_move, target_density};
use super::{Policy, View};
use crate::config::{ErgodicBands, ErgodicConfig, Scenario, TargetDensity};
use crate::grid::Move;
use crate::grid::Pos;
use crate::rng::Rng;

/// Most coefficients per axis (the config allows 2..=64).
const MAX_K: usize = 64;

/// The wavenumber band an agent works on, in half-cycles per cell (`ν_k`, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// Lower edge, exclusive (0: the band starts at `k = 0`, included).
    pub lo: f64,
    /// Upper edge, inclusive (`f64::INFINITY`: no upper edge).
    pub hi: f64,
}

impl Band {
    /// The whole spectrum.
    pub const ALL: Band = Band {
        lo: 0.0,
        hi: f64::INFINITY,
    };

    /// The band of a kind with footprint half-width `radius` in a team of half-widths `team`.
    ///
    /// `team` includes the kind's own. The band runs from the next broader footprint's limit to
    /// its own, `1/(2r + 1)`; the broadest kind starts at 0, the narrowest has no upper edge.
    pub fn for_kind(radius: u32, team: &[u32]) -> Band {
        let width = |r: u32| 2.0 * f64::from(r) + 1.0;
        let d = width(radius);
        let broader = team.iter().map(|&r| width(r)).filter(|&e| e > d).reduce(f64::min);
        let narrower = team.iter().any(|&r| width(r) < d);
        Band {
            lo: broader.map_or(0.0, |e| 1.0 / e),
            hi: if narrower { 1.0 / d } else { f64::INFINITY },
        }
    }

    /// Whether wavenumber `nu` lies in the band.
    pub fn contains(&self, nu: f64) -> bool {
        nu <= self.hi && (nu > self.lo || (self.lo == 0.0 && nu >= 0.0))
    }
}

/// The ergodic policy's state: basis tables, the target's and the trajectory's coefficients.
#[derive(Debug, Clone)]
pub struct Ergodic {
    width: usize,
    height: usize,
    /// Coefficients along x and y.
    kx: usize,
    ky: usize,
    /// `ax[x·kx + k1] = cos(k1 π (x + ½)/W)/h_{k1}`, and its derivative per cell in `dax`.
    ax: Vec<f64>,
    dax: Vec<f64>,
    /// The same along y, indexed `[y·ky + k2]`.
    ay: Vec<f64>,
    day: Vec<f64>,
    /// Sobolev weights `Λ_k`, row-major `[k1·ky + k2]`.
    lambda: Vec<f64>,
    /// `Λ_k` times the band mask: the weights of the control law.
    weight: Vec<f64>,
    /// Target coefficients `φ_k`.
    phi: Vec<f64>,
    /// Σ over samples of `f_k(x_τ)`; `c_k = sums / samples`.
    sums: Vec<f64>,
    samples: u64,
    /// Per peer, the report tick last counted as a sample.
    peers_seen: BTreeMap<u32, u64>,
    target: TargetDensity,
    has_target: bool,
    density: Vec<f64>,
    rows: Vec<f64>,
    last: Move,
}

impl Ergodic {
    /// An ergodic policy on a `width × height` grid working on `band`.
    pub fn new(cfg: &ErgodicConfig, width: usize, height: usize, band: Band) -> Self {
        let kx = cfg.coefficients.clamp(1, width.clamp(1, MAX_K));
        let ky = cfg.coefficients.clamp(1, height.clamp(1, MAX_K));
        let (ax, dax) = axis_tables(width, kx);
        let (ay, day) = axis_tables(height, ky);
        let mut lambda = Vec::with_capacity(kx * ky);
        let mut in_band = Vec::with_capacity(kx * ky);
        for k1 in 0..kx {
            for k2 in 0..ky {
                let (a, b) = (k1 as f64, k2 as f64);
                lambda.push((1.0 + a * a + b * b).powf(-1.5));
                let nu = ((a / width as f64).powi(2) + (b / height as f64).powi(2)).sqrt();
                in_band.push(band.contains(nu));
            }
        }
        // A band without any coefficient but k = 0 cannot steer: fall back to the whole spectrum.
        let steerable = in_band.iter().skip(1).any(|&b| b);
        let leak = cfg.leak.clamp(0.0, 1.0);
        let weight = lambda
            .iter()
            .zip(&in_band)
            .map(|(&l, &b)| if b || !steerable { l } else { leak * l })
            .collect();
        Self {
            width,
            height,
            kx,
            ky,
            ax,
            dax,
            ay,
            day,
            weight,
            phi: vec![0.0; kx * ky],
            sums: vec![0.0; kx * ky],
            lambda,
            samples: 0,
            peers_seen: BTreeMap::new(),
            target: cfg.target,
            has_target: false,
            density: Vec::new(),
            rows: Vec::new(),
            last: Move::STAY,
        }
    }

    /// The ergodic policy of agent `id` of `scenario`, with its kind's band.
    pub fn for_agent(scenario: &Scenario, id: u32) -> Self {
        let cfg = &scenario.config.ergodic;
        let band = match cfg.bands {
            ErgodicBands::All => Band::ALL,
            ErgodicBands::Kind => {
                let team: Vec<u32> = scenario.kinds.iter().map(|k| k.sensor.radius).collect();
                let own = scenario
                    .agents
                    .get(id as usize)
                    .and_then(|a| scenario.kinds.get(a.kind))
                    .map_or(0, |k| k.sensor.radius);
                Band::for_kind(own, &team)
            }
        };
        let w = &scenario.config.world;
        Self::new(cfg, w.width, w.height, band)
    }

    /// Project a target density (row-major over the grid, summing to 1) onto the basis.
    ///
    /// `φ_k = Σ_y b_{k2}(y) Σ_x a_{k1}(x) φ(x, y)`, rows first.
    pub fn set_target(&mut self, density: &[f64]) {
        let (w, h, kx, ky) = (self.width, self.height, self.kx, self.ky);
        debug_assert_eq!(density.len(), w * h);
        self.rows.clear();
        self.rows.resize(h * kx, 0.0);
        for (y, row) in density.chunks_exact(w).take(h).enumerate() {
            let t = &mut self.rows[y * kx..(y + 1) * kx];
            for (x, &p) in row.iter().enumerate() {
                if p != 0.0 {
                    let a = &self.ax[x * kx..(x + 1) * kx];
                    t.iter_mut().zip(a).for_each(|(t, &a)| *t += p * a);
                }
            }
        }
        self.phi.iter_mut().for_each(|v| *v = 0.0);
        for y in 0..h {
            let b = &self.ay[y * ky..(y + 1) * ky];
            for k1 in 0..kx {
                let t = self.rows[y * kx + k1];
                let phi = &mut self.phi[k1 * ky..(k1 + 1) * ky];
                phi.iter_mut().zip(b).for_each(|(p, &b)| *p += t * b);
            }
        }
        self.has_target = true;
    }

    /// Count one trajectory sample at `pos` (clipped to the grid): `O(K²)`.
    pub fn observe(&mut self, pos: Pos) {
        let (x, y) = self.cell(pos);
        let (kx, ky) = (self.kx, self.ky);
        let a = &self.ax[x * kx..(x + 1) * kx];
        let b = &self.ay[y * ky..(y + 1) * ky];
        for (k1, &a) in a.iter().enumerate() {
            let s = &mut self.sums[k1 * ky..(k1 + 1) * ky];
            s.iter_mut().zip(b).for_each(|(s, &b)| *s += a * b);
        }
        self.samples += 1;
    }

    /// The ergodic metric `Σ_k Λ_k (c_k − φ_k)²` over the whole spectrum (0 before any sample).
    pub fn metric(&self) -> f64 {
        if self.samples == 0 {
            return 0.0;
        }
        let inv = 1.0 / self.samples as f64;
        self.lambda
            .iter()
            .zip(self.sums.iter().zip(&self.phi))
            .map(|(&l, (&s, &p))| l * (s * inv - p).powi(2))
            .sum()
    }

    /// The control vector `B = Σ_k w_k (c_k − φ_k) ∇f_k(x)` at `pos`, per cell: `O(K²)`.
    fn control(&self, pos: Pos) -> (f64, f64) {
        if self.samples == 0 {
            return (0.0, 0.0);
        }
        let inv = 1.0 / self.samples as f64;
        let (x, y) = self.cell(pos);
        let (kx, ky) = (self.kx, self.ky);
        let (a, da) = (&self.ax[x * kx..(x + 1) * kx], &self.dax[x * kx..(x + 1) * kx]);
        let (b, db) = (&self.ay[y * ky..(y + 1) * ky], &self.day[y * ky..(y + 1) * ky]);
        // Accumulate along k1 per k2 column (element-wise, so it vectorises), then contract the
        // two length-K columns with the y tables: B = Σ_k2 b'(y) Σ_k1 a(x)·d_k, and likewise for x.
        let mut tx = [0.0f64; MAX_K];
        let mut ty = [0.0f64; MAX_K];
        let (tx, ty) = (&mut tx[..ky], &mut ty[..ky]);
        for k1 in 0..kx {
            let r = k1 * ky..(k1 + 1) * ky;
            let (w, s, p) = (&self.weight[r.clone()], &self.sums[r.clone()], &self.phi[r]);
            let (dak, ak) = (da[k1], a[k1]);
            for k2 in 0..ky {
                let d = w[k2] * (s[k2] * inv - p[k2]);
                tx[k2] += dak * d;
                ty[k2] += ak * d;
            }
        }
        let bx: f64 = tx.iter().zip(b).map(|(t, b)| t * b).sum();
        let by: f64 = ty.iter().zip(db).map(|(t, b)| t * b).sum();
        (bx, by)
    }

    fn cell(&self, pos: Pos) -> (usize, usize) {
        (
            pos.x.clamp(0, self.width as i32 - 1) as usize,
            pos.y.clamp(0, self.height as i32 - 1) as usize,
        )
    }
}

/// Per-cell tables of the normalised cosine and its derivative, along one axis.
///
/// The axis has `n` cells, the tables `k` coefficients per cell, indexed `[cell·k + k1]`. The
/// cosine is normalised by `h = 1` for `k1 = 0`, `1/√2` otherwise, which makes the basis
/// orthonormal over cell centres; the derivative is per cell.
fn axis_tables(n: usize, k: usize) -> (Vec<f64>, Vec<f64>) {
    let mut f = Vec::with_capacity(n * k);
    let mut df = Vec::with_capacity(n * k);
    for c in 0..n {
        let t = (c as f64 + 0.5) / n as f64;
        for k1 in 0..k {
            let norm = if k1 == 0 { 1.0 } else { std::f64::consts::SQRT_2 };
            let w = k1 as f64 * PI;
            f.push(norm * (w * t).cos());
            df.push(-norm * (w / n as f64) * (w * t).sin());
        }
    }
    (f, df)
}

impl Policy for Ergodic {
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
        self.observe(view.pos);
        for (id, peer) in view.peers.iter() {
            if id == view.id || self.peers_seen.get(&id).is_some_and(|&t| peer.tick <= t) {
                continue;
            }
            self.peers_seen.insert(id, peer.tick);
            self.observe(peer.pos);
        }
        let (bx, by) = self.control(view.pos);
        if let Some(m) = heading_move(-bx, -by) {
            self.last = m;
        }
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::super::coverage::fixture::Fixture;
    use super::*;
    use crate::policy::PeerState;
    use crate::rng::{self, Purpose};

    fn cfg() -> ErgodicConfig {
        ErgodicConfig::default()
    }

    #[test]
    fn basis_is_orthonormal_over_cell_centres() {
        let (a, _) = axis_tables(50, 20);
        for k in 0..20 {
            for l in 0..20 {
                let dot: f64 = (0..50).map(|x| a[x * 20 + k] * a[x * 20 + l]).sum::<f64>() / 50.0;
                let want = if k == l { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-9, "<f_{k}, f_{l}> = {dot}");
            }
        }
    }

    #[test]
    fn derivative_table_matches_finite_differences() {
        let (a, da) = axis_tables(64, 8);
        // Continuous cos at a half-cell offset either side of a cell centre.
        let f = |x: f64, k: usize| std::f64::consts::SQRT_2 * (k as f64 * PI * x / 64.0).cos();
        for x in [3usize, 20, 41] {
            for k in 1..8 {
                let fd = f(x as f64 + 0.5 + 1e-4, k) - f(x as f64 + 0.5 - 1e-4, k);
                assert!((fd / 2e-4 - da[x * 8 + k]).abs() < 1e-6);
                assert!((a[x * 8 + k] - f(x as f64 + 0.5, k)).abs() < 1e-12);
            }
        }
    }

    /// The separable projection equals the direct double sum.
    #[test]
    fn separable_projection_matches_direct_sum() {
        let f = Fixture::new(24, 16);
        let mut e = Ergodic::new(&cfg(), 24, 16, Band::ALL);
        let mut d = Vec::new();
        target_density(&f.view(0, Pos::new(0, 0), 1, 1), TargetDensity::Gain, &mut d);
        e.set_target(&d);
        for k1 in 0..e.kx {
            for k2 in 0..e.ky {
                let direct: f64 = (0..16)
                    .flat_map(|y| (0..24).map(move |x| (x, y)))
                    .map(|(x, y)| d[y * 24 + x] * e.ax[x * e.kx + k1] * e.ay[y * e.ky + k2])
                    .sum();
                assert!((direct - e.phi[k1 * e.ky + k2]).abs() < 1e-12);
            }
        }
        assert!((e.phi[0] - 1.0).abs() < 1e-12, "φ_0 is the total mass");
    }

    /// The factored control law equals the direct sum `Σ_k w_k (c_k − φ_k) ∇f_k(x)`.
    #[test]
    fn control_matches_direct_sum() {
        let f = Fixture::new(30, 20);
        let mut e = Ergodic::new(&cfg(), 30, 20, Band::for_kind(3, &[8, 3]));
        let mut d = Vec::new();
        target_density(&f.view(0, Pos::new(0, 0), 1, 1), TargetDensity::Gain, &mut d);
        e.set_target(&d);
        for p in [Pos::new(2, 3), Pos::new(17, 11), Pos::new(29, 0)] {
            e.observe(p);
        }
        let at = Pos::new(9, 14);
        let (bx, by) = e.control(at);
        let (mut dx, mut dy) = (0.0, 0.0);
        for k1 in 0..e.kx {
            for k2 in 0..e.ky {
                let k = k1 * e.ky + k2;
                let c = e.weight[k] * (e.sums[k] / e.samples as f64 - e.phi[k]);
                dx += c * e.dax[9 * e.kx + k1] * e.ay[14 * e.ky + k2];
                dy += c * e.ax[9 * e.kx + k1] * e.day[14 * e.ky + k2];
            }
        }
        assert!(
            (bx - dx).abs() < 1e-12 && (by - dy).abs() < 1e-12,
            "({bx}, {by}) vs ({dx}, {dy})"
        );
    }

    /// A single agent driven on a fixed map makes its trajectory ergodic: the metric falls.
    #[test]
    fn ergodic_metric_falls_on_a_fixed_map() {
        let f = Fixture::new(50, 50);
        let mut e = Ergodic::new(&cfg(), 50, 50, Band::ALL);
        let mut rng = rng::stream(1, Purpose::Test, 0, 0, 0);
        let mut pos = Pos::new(2, 2);
        let mut metric = Vec::new();
        for t in 0..300 {
            let mv = e.select(&f.view(t, pos, 1, 2), &mut rng);
            pos = mv.apply(pos, 1, 50, 50);
            metric.push(e.metric());
        }
        let (first, last) = (metric[0], metric[299]);
        assert!(last < 0.1 * first, "metric {first:.5} -> {last:.5}");
        assert!(
            metric[299] < metric[99],
            "still falling: {} -> {}",
            metric[99],
            metric[299]
        );
    }

    /// Peers' reports count once per new report tick; stale reports add nothing.
    #[test]
    fn peer_samples_count_once_per_report() {
        let mut f = Fixture::new(32, 32);
        let mut e = Ergodic::new(&cfg(), 32, 32, Band::ALL);
        let mut rng = rng::stream(1, Purpose::Test, 0, 0, 0);
        let peer = |tick| PeerState {
            pos: Pos::new(20, 20),
            tick,
            kind: 0,
        };
        f.peers.insert(1, peer(0));
        e.select(&f.view(0, Pos::new(3, 3), 1, 2), &mut rng);
        assert_eq!(e.samples, 2);
        e.select(&f.view(1, Pos::new(3, 3), 1, 2), &mut rng);
        assert_eq!(e.samples, 3, "a stale peer report is not a new sample");
        f.peers.insert(1, peer(1));
        e.select(&f.view(2, Pos::new(3, 3), 1, 2), &mut rng);
        assert_eq!(e.samples, 5);
    }

    #[test]
    fn same_inputs_same_moves() {
        let f = Fixture::new(40, 30);
        let run = || {
            let mut e = Ergodic::new(&cfg(), 40, 30, Band::for_kind(3, &[8, 3]));
            let mut rng = rng::stream(5, Purpose::Test, 0, 0, 0);
            let mut pos = Pos::new(20, 0);
            (0..100)
                .map(|t| {
                    let mv = e.select(&f.view(t, pos, 1, 3), &mut rng);
                    pos = mv.apply(pos, 1, 40, 30);
                    mv
                })
                .collect::<Vec<_>>()
        };
        let a = run();
        assert_eq!(a, run());
        assert!(a.iter().any(|m| *m != Move::STAY));
    }

    /// Broad kinds get the low band, narrow kinds the high band, and a lone kind everything.
    #[test]
    fn bands_split_the_spectrum_by_footprint() {
        let uav = Band::for_kind(8, &[8, 3]);
        let ugv = Band::for_kind(3, &[8, 3]);
        assert_eq!(uav.lo, 0.0);
        assert!((uav.hi - 1.0 / 17.0).abs() < 1e-12);
        assert_eq!(ugv.lo, uav.hi);
        assert_eq!(ugv.hi, f64::INFINITY);
        for nu in [0.0, 0.03, 1.0 / 17.0, 0.06, 0.3] {
            assert!(uav.contains(nu) != ugv.contains(nu), "ν = {nu} in exactly one band");
        }
        assert_eq!(Band::for_kind(3, &[3]), Band::ALL);
        // The uav's control weights damp high wavenumbers.
        let e = Ergodic::new(&cfg(), 64, 64, uav);
        assert_eq!(e.weight[1], e.lambda[1]);
        assert!((e.weight[19 * 20 + 19] - 0.1 * e.lambda[19 * 20 + 19]).abs() < 1e-15);
    }
}
