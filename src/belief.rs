//! An agent's belief: the field in information form and the targets in log-odds.
//!
//! Per cell, [`Belief`] keeps the precision `Λ` and information `η` that readings add
//! (`w/σ0²` and `w·z/σ0²`, a Kalman filter of a static value) and the summed log-likelihood
//! ratios of target detections. The accumulators are fixed-point integers: addition is then exact,
//! so fusing the same observations in any order gives bit-identical beliefs — the property the
//! consensus layer relies on. [`Belief::predict`] fills unvisited cells GP-style by Gaussian
//! smoothing of information and precision; [`map_error`] compares a prediction with the truth
//! (used only by the report).

use std::collections::BTreeSet;

use crate::grid::{Grid, Pos, Rect};
use crate::kernel::{self, Kernel1d, Scratch};
use crate::rng::mix64;
use crate::sensor::{Measurement, Sensor};
use crate::world::Prior;

/// Fixed-point scale of precision and information: `2^20` units per 1.0.
pub const FIELD_SCALE: f64 = (1u64 << 20) as f64;
/// Fixed-point scale of log-likelihood ratios: `2^24` units per nat.
pub const LLR_SCALE: f64 = (1u64 << 24) as f64;

/// `x as f64`, in plain lane arithmetic so that loops over accumulators vectorise (baseline
/// x86-64 has no packed `i64` to `f64` conversion): `x`'s two 32-bit halves are each exact in
/// an `f64`, and their sum is rounded once, to the correctly rounded `x` that `as` gives.
#[inline(always)]
pub(crate) fn to_f64(x: i64) -> f64 {
    f64::from((x >> 32) as i32) * 4_294_967_296.0 + f64::from(x as u32)
}

/// A sensor's per-offset tables in fixed point, ready to add into a belief.
#[derive(Debug, Clone)]
pub struct FixedSensor {
    side: usize,
    radius: i32,
    precision: Vec<i64>,
    precision_f: Vec<f64>,
    /// Readings all below this in magnitude make every product `z · precision_f` in a
    /// footprint small enough for [`add_row`]'s vector rounding (half the exact bound, so that
    /// the rounding of the bound and of the products cannot matter).
    small_reading: f64,
    llr_quiet: Vec<i64>,
    llr_alarm_minus_quiet: Vec<i64>,
}

impl FixedSensor {
    /// Convert a sensor's tables.
    pub fn new(s: &Sensor) -> Self {
        let (alarm, quiet) = s.llrs();
        let precision_f: Vec<f64> = s
            .precisions()
            .iter()
            .map(|&p| (f64::from(p) * FIELD_SCALE).round())
            .collect();
        Self {
            side: s.side(),
            radius: s.radius,
            precision: precision_f.iter().map(|&p| p as i64).collect(),
            small_reading: small_reading(&precision_f),
            precision_f,
            llr_quiet: quiet
                .iter()
                .map(|&q| (f64::from(q) * LLR_SCALE).round() as i64)
                .collect(),
            llr_alarm_minus_quiet: alarm
                .iter()
                .zip(quiet)
                .map(|(&a, &q)| (f64::from(a) * LLR_SCALE).round() as i64 - (f64::from(q) * LLR_SCALE).round() as i64)
                .collect(),
        }
    }

    /// Footprint half-width.
    pub fn radius(&self) -> i32 {
        self.radius
    }
}

/// The field belief's posterior at one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellPosterior {
    /// Posterior mean.
    pub mean: f64,
    /// Posterior variance.
    pub var: f64,
}

/// A predicted map: mean and variance per cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    /// Predicted field mean.
    pub mean: Grid<f32>,
    /// Predicted variance.
    pub var: Grid<f32>,
}

/// The prior in information form: one value for a flat prior (the default empty one, which
/// then costs nothing per cell), or one per cell.
#[derive(Debug, Clone)]
enum PriorField {
    Flat { prec: f32, info: f32 },
    Cells { prec: Vec<f32>, info: Vec<f32> },
}

impl PriorField {
    fn new(prior: &Prior) -> Self {
        let (m, v) = (prior.mean.as_slice(), prior.var.as_slice());
        let flat = |s: &[f32]| s.iter().all(|x| x.to_bits() == s[0].to_bits());
        if !m.is_empty() && flat(m) && flat(v) {
            let prec = 1.0 / v[0];
            return PriorField::Flat {
                prec,
                info: prec * m[0],
            };
        }
        let prec: Vec<f32> = v.iter().map(|&v| 1.0 / v).collect();
        let info = prec.iter().zip(m).map(|(p, m)| p * m).collect();
        PriorField::Cells { prec, info }
    }

    #[inline]
    fn prec(&self, i: usize) -> f32 {
        match self {
            PriorField::Flat { prec, .. } => *prec,
            PriorField::Cells { prec, .. } => prec[i],
        }
    }

    #[inline]
    fn info(&self, i: usize) -> f32 {
        match self {
            PriorField::Flat { info, .. } => *info,
            PriorField::Cells { info, .. } => info[i],
        }
    }
}

/// An agent's belief about the field and the targets.
#[derive(Debug, Clone)]
pub struct Belief {
    width: usize,
    height: usize,
    prior: PriorField,
    prec: Vec<i64>,
    info: Vec<i64>,
    evidence: Vec<i64>,
    prior_logodds: f64,
    confirm_logodds: f64,
    marked: BTreeSet<Pos>,
    dirty: Rect,
    updates: u64,
}

impl Belief {
    /// A belief starting from `prior`, with per-cell target prior probability `target_prior` and
    /// the confirm threshold `confirm` (posterior probability).
    pub fn new(prior: &Prior, target_prior: f64, confirm: f64) -> Belief {
        let n = prior.mean.len();
        Belief {
            width: prior.mean.width(),
            height: prior.mean.height(),
            prior: PriorField::new(prior),
            prec: written_zeros(n),
            info: written_zeros(n),
            evidence: written_zeros(n),
            prior_logodds: logit(target_prior),
            confirm_logodds: logit(confirm),
            marked: BTreeSet::new(),
            dirty: Rect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            updates: 0,
        }
    }

    /// Grid width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Grid height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Fuse one measurement taken with `sensor` (own or a peer's). Returns the cells whose target
    /// posterior passed the confirm threshold with this update and were not marked before; they
    /// are now marked.
    pub fn apply(&mut self, sensor: &FixedSensor, m: &Measurement) -> Vec<Pos> {
        apply_footprint(self, sensor, m)
    }

    /// Ask the memory system for the accumulators of `rect`, the footprint a later
    /// [`Belief::apply`] will add into, without waiting for them. A team's beliefs do not fit in
    /// cache, and a footprint's rows are a few cache lines each, a grid row apart: too short and
    /// too far apart for the hardware prefetcher, so without this every row of every fused
    /// footprint waits for memory in turn. Only a hint: it changes no value, and a rect off the
    /// grid is clipped.
    ///
    /// The agents call it as they fuse their inbox; it is public only for `benches/model.rs`,
    /// which measures what it saves.
    #[doc(hidden)]
    #[inline]
    pub fn prefetch(&self, rect: Rect) {
        let x0 = rect.x0.max(0) as usize;
        let x1 = (rect.x1.max(0) as usize).min(self.width);
        let y1 = (rect.y1.max(0) as usize).min(self.height);
        if x0 >= x1 {
            return;
        }
        const LINE: usize = 64 / std::mem::size_of::<i64>();
        for y in rect.y0.max(0) as usize..y1 {
            let (a, b) = (y * self.width + x0, y * self.width + x1 - 1);
            for v in [&self.prec, &self.info, &self.evidence] {
                let mut i = a;
                while i <= b {
                    crate::hint::prefetch(&v[i]);
                    i += LINE;
                }
                if (i - LINE) / LINE != b / LINE {
                    crate::hint::prefetch(&v[b]);
                }
            }
        }
    }

    /// Log-odds of a target at row-major cell `i`.
    #[inline]
    pub fn logodds_at(&self, i: usize) -> f64 {
        self.prior_logodds + self.evidence[i] as f64 / LLR_SCALE
    }

    /// The prior log-odds and every cell's fixed-point evidence (log-odds are
    /// `prior + evidence / LLR_SCALE`), for loops over the whole grid.
    pub fn logodds_parts(&self) -> (f64, &[i64]) {
        (self.prior_logodds, &self.evidence)
    }

    /// Posterior probability of a target at `c`.
    pub fn target_probability(&self, c: Pos) -> f64 {
        sigmoid(self.logodds_at(self.idx(c)))
    }

    /// Target log-odds of every cell.
    pub fn logodds_grid(&self) -> Grid<f32> {
        Grid::from_fn(self.width, self.height, |x, y| {
            self.logodds_at(y * self.width + x) as f32
        })
    }

    /// Cells this belief has confirmed (marked), in order.
    pub fn marked(&self) -> &BTreeSet<Pos> {
        &self.marked
    }

    /// Whether the target posterior at `c` has passed the confirm threshold.
    pub fn is_confirmed(&self, c: Pos) -> bool {
        self.logodds_at(self.idx(c)) >= self.confirm_logodds
    }

    /// Posterior mean and variance of the field at `c` (no smoothing).
    pub fn posterior(&self, c: Pos) -> CellPosterior {
        let i = self.idx(c);
        let p = f64::from(self.prior.prec(i)) + self.prec[i] as f64 / FIELD_SCALE;
        let e = f64::from(self.prior.info(i)) + self.info[i] as f64 / FIELD_SCALE;
        CellPosterior {
            mean: e / p,
            var: 1.0 / p,
        }
    }

    /// Posterior precision of every cell (prior plus readings).
    pub fn precision_grid(&self) -> Grid<f32> {
        Grid::from_fn(self.width, self.height, |x, y| {
            let i = y * self.width + x;
            self.prior.prec(i) + (self.prec[i] as f64 / FIELD_SCALE) as f32
        })
    }

    /// Raw posterior mean of every cell (no smoothing: unvisited cells keep the prior mean).
    pub fn mean_grid(&self) -> Grid<f32> {
        Grid::from_fn(self.width, self.height, |x, y| {
            self.posterior(Pos::new(x as i32, y as i32)).mean as f32
        })
    }

    /// Precision added by readings only, per cell (no prior).
    pub fn reading_precision(&self) -> Grid<f32> {
        Grid::from_fn(self.width, self.height, |x, y| {
            (self.prec[y * self.width + x] as f64 / FIELD_SCALE) as f32
        })
    }

    /// Information added by readings only, per cell (no prior).
    pub fn reading_information(&self) -> Grid<f32> {
        Grid::from_fn(self.width, self.height, |x, y| {
            (self.info[y * self.width + x] as f64 / FIELD_SCALE) as f32
        })
    }

    /// The predicted map: readings' information and precision smoothed with a Gaussian of std
    /// `length_scale`, added to the prior — a kernel-regression stand-in for a Gaussian process.
    pub fn predict(&self, smoother: &Smoother, scratch: &mut PredictScratch) -> Predicted {
        let mut out = Predicted {
            mean: Grid::filled(self.width, self.height, 0.0),
            var: Grid::filled(self.width, self.height, 0.0),
        };
        self.predict_into(smoother, scratch, &mut out);
        out
    }

    /// [`Belief::predict`] into an existing map, reusing its buffers (a refresh then allocates
    /// nothing: on large grids fresh buffers cost more in page faults than the arithmetic).
    pub fn predict_into(&self, smoother: &Smoother, scratch: &mut PredictScratch, out: &mut Predicted) {
        self.predict_window(smoother, scratch, out, Rect::full(self.width, self.height));
    }

    /// [`Belief::predict_into`] of the cells in `win` only: each is bit-identical to what the
    /// whole-map prediction gives there, and cells outside `win` are left as they are. The
    /// readings within the smoother's radius of `win` are read, nothing else. A refresh after a
    /// change confined to a window `d` recomputes `d` grown by [`Smoother::radius`].
    pub fn predict_window(&self, smoother: &Smoother, scratch: &mut PredictScratch, out: &mut Predicted, win: Rect) {
        let (w, h) = (self.width, self.height);
        if out.mean.width() != w || out.mean.height() != h {
            out.mean = Grid::filled(w, h, 0.0);
        }
        if out.var.width() != w || out.var.height() != h {
            out.var = Grid::filled(w, h, 0.0);
        }
        let win = Rect {
            x0: win.x0.max(0),
            y0: win.y0.max(0),
            x1: win.x1.min(w as i32),
            y1: win.y1.min(h as i32),
        };
        if win.is_empty() {
            return;
        }
        let r = smoother.kernel.radius() as i32;
        self.load_window(scratch, win.grow(r, w, h));
        let n = w * h;
        scratch.sprec.resize(n, 0.0);
        scratch.sinfo.resize(n, 0.0);
        let k = &smoother.kernel;
        kernel::convolve_window(
            &scratch.prec,
            w,
            h,
            k,
            win.cols(),
            win.rows(),
            &mut scratch.k,
            &mut scratch.sprec,
        );
        kernel::convolve_window(
            &scratch.info,
            w,
            h,
            k,
            win.cols(),
            win.rows(),
            &mut scratch.k,
            &mut scratch.sinfo,
        );
        let mean = out.mean.as_mut_slice();
        let var = out.var.as_mut_slice();
        for y in win.rows() {
            let span = y * w + win.x0 as usize..y * w + win.x1 as usize;
            let (sp, si) = (&scratch.sprec[span.clone()], &scratch.sinfo[span.clone()]);
            let (mean, var) = (&mut mean[span.clone()], &mut var[span.clone()]);
            match &self.prior {
                PriorField::Flat { prec, info } => {
                    for i in 0..sp.len() {
                        let p = prec + sp[i].max(0.0);
                        let e = info + si[i];
                        mean[i] = e / p;
                        var[i] = 1.0 / p;
                    }
                }
                PriorField::Cells { prec, info } => {
                    let (pp, pi) = (&prec[span.clone()], &info[span]);
                    for i in 0..sp.len() {
                        let p = pp[i] + sp[i].max(0.0);
                        let e = pi[i] + si[i];
                        mean[i] = e / p;
                        var[i] = 1.0 / p;
                    }
                }
            }
        }
    }

    /// Leave-one-cell-out cross-validation error of [`Belief::predict`] with `smoother`, from the
    /// belief's own readings (never the truth): at every cell `i` with readings, the prediction
    /// from all other cells' readings, `(Λ0μ0 + S_η − η_i) / (Λ0 + S_Λ − Λ_i)`, is compared with
    /// the cell's own reading mean `η_i/Λ_i`; squared errors are weighted by
    /// `1 / (1/Λ_i + 1/Λ0)`, the inverse of the error's expected variance, and averaged. Lower is
    /// better. Cost: one [`Belief::predict`]. `None` when no cell has readings.
    pub fn loo_error(&self, smoother: &Smoother, scratch: &mut PredictScratch) -> Option<f64> {
        self.load_readings(scratch);
        self.loo_loaded(smoother, scratch)
    }

    /// The smoother, among std `candidates` (cells), with the lowest [`Belief::loo_error`]: the
    /// predicted map's length scale chosen by the agent from its own data. Ties and a belief
    /// without readings give the first candidate; an empty list gives [`Smoother::default`].
    pub fn select_smoother(&self, candidates: &[f64], scratch: &mut PredictScratch) -> Smoother {
        self.load_readings(scratch);
        let mut best: Option<(f64, f64)> = None;
        for &l in candidates {
            let err = self.loo_loaded(&Smoother::new(l), scratch);
            if let Some(e) = err {
                if best.is_none_or(|b| e < b.1) {
                    best = Some((l, e));
                }
            }
        }
        match (best, candidates.first()) {
            (Some((l, _)), _) => Smoother::new(l),
            (None, Some(&l)) => Smoother::new(l),
            (None, None) => Smoother::default(),
        }
    }

    /// Readings' precision and information per cell, in `f32`, into `scratch.prec` and
    /// `scratch.info`.
    fn load_readings(&self, scratch: &mut PredictScratch) {
        self.load_window(scratch, Rect::full(self.width, self.height));
    }

    /// [`Belief::load_readings`] of the cells in `win` only (the rest of the scratch is left as
    /// it is).
    fn load_window(&self, scratch: &mut PredictScratch, win: Rect) {
        load_window(self, scratch, win);
    }

    /// Smooth the loaded readings into `scratch.sprec` and `scratch.sinfo`.
    fn smooth(&self, smoother: &Smoother, scratch: &mut PredictScratch) {
        let (w, h) = (self.width, self.height);
        scratch.sprec.resize(w * h, 0.0);
        scratch.sinfo.resize(w * h, 0.0);
        kernel::convolve(
            &scratch.prec,
            w,
            h,
            &smoother.kernel,
            0..h,
            &mut scratch.k,
            &mut scratch.sprec,
        );
        kernel::convolve(
            &scratch.info,
            w,
            h,
            &smoother.kernel,
            0..h,
            &mut scratch.k,
            &mut scratch.sinfo,
        );
    }

    fn loo_loaded(&self, smoother: &Smoother, scratch: &mut PredictScratch) -> Option<f64> {
        self.smooth(smoother, scratch);
        // The kernel's centre tap is 1: cell i's own readings add exactly (Λ_i, η_i) at i.
        let (mut se, mut sw) = (0.0f64, 0.0f64);
        for i in 0..self.width * self.height {
            let li = f64::from(scratch.prec[i]);
            if li <= 0.0 {
                continue;
            }
            let l0 = f64::from(self.prior.prec(i));
            let p = l0 + (f64::from(scratch.sprec[i]) - li).max(0.0);
            let e = f64::from(self.prior.info(i)) + f64::from(scratch.sinfo[i]) - f64::from(scratch.info[i]);
            let d = f64::from(scratch.info[i]) / li - e / p;
            let wgt = 1.0 / (1.0 / li + 1.0 / l0);
            se += wgt * d * d;
            sw += wgt;
        }
        (sw > 0.0).then(|| se / sw)
    }

    /// The region changed since the last [`Belief::take_dirty`], left in place.
    pub fn dirty(&self) -> Rect {
        self.dirty
    }

    /// The region changed since the last [`Belief::take_dirty`].
    pub fn take_dirty(&mut self) -> Rect {
        std::mem::replace(
            &mut self.dirty,
            Rect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
        )
    }

    /// Number of measurements fused so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// A 64-bit hash of the whole belief state (accumulators and marks), for determinism checks.
    pub fn hash(&self) -> u64 {
        self.hash_from(self.field_hash())
    }

    /// [`Belief::hash`] from an already computed [`Belief::field_hash`] (the accumulators are
    /// most of the work: a whole 256×256 belief is 1.5 MiB to hash).
    pub fn hash_from(&self, field_hash: u64) -> u64 {
        let mut h = field_hash;
        for m in &self.marked {
            h = mix64(h ^ ((m.x as u64) << 32 | m.y as u32 as u64));
        }
        h
    }

    /// Conservative merge of a peer's summary of rows `y0..y1` (fixed-point accumulators of a
    /// set of observations that may overlap this belief's in unknown ways): in every cell where
    /// the summary is more precise than this belief, the cell takes the summary's values; elsewhere
    /// it is kept. This is covariance intersection with the weight chosen per cell at 0 or 1: the
    /// result is never more precise than the larger of the two, so never more precise than the
    /// centralised fusion of everything. Idempotent. Returns how many cells changed.
    pub fn absorb_summary(&mut self, y0: usize, prec: &[i64], info: &[i64], evidence: &[i64]) -> usize {
        let start = y0 * self.width;
        let end = (start + prec.len()).min(self.prec.len());
        if prec.len() != info.len() || prec.len() != evidence.len() || start >= end {
            return 0;
        }
        let mut changed = 0;
        for (j, i) in (start..end).enumerate() {
            if prec[j] > self.prec[i] {
                self.prec[i] = prec[j];
                self.info[i] = info[j];
                self.evidence[i] = evidence[j];
                changed += 1;
            }
        }
        if changed > 0 {
            self.dirty = self.dirty.union(&Rect {
                x0: 0,
                y0: y0 as i32,
                x1: self.width as i32,
                y1: (end.div_ceil(self.width)) as i32,
            });
        }
        changed
    }

    /// A 64-bit hash of the accumulators only: equal for two beliefs that fused the same
    /// observations, in whatever order (marks, which record when a threshold was crossed, are
    /// left out).
    pub fn field_hash(&self) -> u64 {
        // Four independent chains per array: a single chain of `mix64` is latency-bound.
        fn lanes(seed: u64, v: &[i64]) -> u64 {
            let mut h = [seed, seed ^ 1, seed ^ 2, seed ^ 3].map(mix64);
            let chunks = v.chunks_exact(4);
            let tail = chunks.remainder();
            for c in chunks {
                for j in 0..4 {
                    h[j] = mix64(h[j] ^ c[j] as u64);
                }
            }
            for (j, &x) in tail.iter().enumerate() {
                h[j] = mix64(h[j] ^ x as u64);
            }
            h.iter().fold(seed, |acc, &x| mix64(acc ^ x))
        }
        let h = mix64(self.width as u64 ^ ((self.height as u64) << 32));
        let h = lanes(h, &self.prec);
        let h = lanes(h, &self.info);
        lanes(h, &self.evidence)
    }

    /// The raw accumulators `(precision, information, evidence)` in fixed point, row-major.
    pub fn accumulators(&self) -> (&[i64], &[i64], &[i64]) {
        (&self.prec, &self.info, &self.evidence)
    }

    #[inline]
    fn idx(&self, c: Pos) -> usize {
        debug_assert!(c.x >= 0 && c.y >= 0 && (c.x as usize) < self.width && (c.y as usize) < self.height);
        c.y as usize * self.width + c.x as usize
    }
}

/// The predicted map's smoothing kernel.
#[derive(Debug, Clone)]
pub struct Smoother {
    kernel: Kernel1d,
    length_scale: f64,
}

/// Length scales (cells) that [`Belief::select_smoother`] is meant to choose from: √2 steps from
/// 0.5 to 4 cells.
pub const LENGTH_SCALES: [f64; 7] = [0.5, 0.707, 1.0, 1.414, 2.0, 2.828, 4.0];

impl Smoother {
    /// A smoother of std `length_scale` cells, truncated at 3 std.
    pub fn new(length_scale: f64) -> Self {
        let r = (3.0 * length_scale).ceil() as usize;
        Self {
            kernel: Kernel1d::gaussian(r, length_scale),
            length_scale,
        }
    }

    /// The kernel's half-width, cells: how far one cell's readings reach in the prediction.
    pub fn radius(&self) -> usize {
        self.kernel.radius()
    }

    /// The kernel's std, cells.
    pub fn length_scale(&self) -> f64 {
        self.length_scale
    }
}

impl Default for Smoother {
    /// The default length scale of the belief config, 2 cells.
    fn default() -> Self {
        Smoother::new(2.0)
    }
}

/// Reusable buffers for [`Belief::predict`].
#[derive(Debug, Default, Clone)]
pub struct PredictScratch {
    prec: Vec<f32>,
    info: Vec<f32>,
    sprec: Vec<f32>,
    sinfo: Vec<f32>,
    k: Scratch,
}

/// `n` zeros, written now. `vec![0; n]` maps its pages lazily to the kernel's shared zero page;
/// a belief is read (by map refreshes) around cells before peers' footprints first write them,
/// and each such first write is then a copy-on-write fault whose TLB flush interrupts every other
/// core running the team: with 1,000 agents, a sixth of a run. Written zeros are ordinary
/// first-touch faults, taken once, here.
#[allow(clippy::slow_vector_initialization)] // the point: `vec![0; n]` is the lazy kind
fn written_zeros(n: usize) -> Vec<i64> {
    let mut v = Vec::with_capacity(n);
    v.resize(n, 0);
    // The zeroing itself may be turned into a lazily mapped zeroed allocation; a store the
    // compiler cannot see through, one per page, makes sure every page is really written.
    for x in v.iter_mut().step_by(4096 / std::mem::size_of::<i64>()) {
        *x = std::hint::black_box(0);
    }
    v
}

crate::avx2_dispatch! {
    /// [`Belief::load_window`], compiled for AVX2 too.
    fn load_window(b: &Belief, scratch: &mut PredictScratch, win: Rect) {
        let n = b.width * b.height;
        scratch.prec.resize(n, 0.0);
        scratch.info.resize(n, 0.0);
        for y in win.rows() {
            let span = y * b.width + win.x0 as usize..y * b.width + win.x1 as usize;
            for i in span {
                scratch.prec[i] = (to_f64(b.prec[i]) / FIELD_SCALE) as f32;
                scratch.info[i] = (to_f64(b.info[i]) / FIELD_SCALE) as f32;
            }
        }
    }
}

crate::avx2_dispatch! {
    /// [`Belief::apply`], compiled for AVX2 too: the team's most frequent loop.
    fn apply_footprint(b: &mut Belief, sensor: &FixedSensor, m: &Measurement) -> Vec<Pos> {
        let rect = m.rect;
        debug_assert!(rect.x0 >= 0 && rect.y0 >= 0);
        debug_assert!(rect.x1 as usize <= b.width && rect.y1 as usize <= b.height);
        debug_assert_eq!(m.readings.len(), rect.area());
        let rw = rect.width();
        // One pass over the readings instead of one per row over their products: a
        // measurement's readings are almost always far below the bound (a peer's are checked
        // against `MAX_READING`), and when they are not, each row checks its own.
        let small = all_below(&m.readings, sensor.small_reading);
        for (row, y) in (rect.y0..rect.y1).enumerate() {
            let base = y as usize * b.width + rect.x0 as usize;
            let oy = (y - m.pos.y + sensor.radius) as usize * sensor.side;
            let o0 = oy + (rect.x0 - m.pos.x + sensor.radius) as usize;
            let prec = &mut b.prec[base..base + rw];
            let info = &mut b.info[base..base + rw];
            let ev = &mut b.evidence[base..base + rw];
            let sp = &sensor.precision[o0..o0 + rw];
            let spf = &sensor.precision_f[o0..o0 + rw];
            let sq = &sensor.llr_quiet[o0..o0 + rw];
            let z = &m.readings[row * rw..(row + 1) * rw];
            add_row(prec, info, ev, sp, spf, sq, z, small);
        }
        let mut newly = Vec::new();
        for &j in &m.alarms {
            let j = j as usize;
            let c = Pos::new(rect.x0 + (j % rw) as i32, rect.y0 + (j / rw) as i32);
            let o = (c.y - m.pos.y + sensor.radius) as usize * sensor.side + (c.x - m.pos.x + sensor.radius) as usize;
            let i = c.y as usize * b.width + c.x as usize;
            b.evidence[i] += sensor.llr_alarm_minus_quiet[o];
            if b.logodds_at(i) >= b.confirm_logodds && b.marked.insert(c) {
                newly.push(c);
            }
        }
        b.dirty = b.dirty.union(&rect);
        b.updates += 1;
        newly
    }
}

/// Products `z · precision` below this in magnitude are rounded in vector lanes by [`add_row`].
const ROUNDING_LIMIT: f64 = 2_251_799_813_685_248.0; // 2^51

/// [`FixedSensor`]'s bound on readings, for its fixed-point precisions `precision_f`.
fn small_reading(precision_f: &[f64]) -> f64 {
    let max = precision_f.iter().map(|p| p.abs()).fold(0.0, f64::max);
    ROUNDING_LIMIT / max.max(1.0) / 2.0
}

/// Whether every reading in `z` is below `bound` in magnitude (one pass, no early exit, so
/// that it vectorises).
fn all_below(z: &[f32], bound: f64) -> bool {
    z.iter().fold(true, |ok, &z| ok & (f64::from(z).abs() < bound))
}

/// One footprint row of [`Belief::apply`]: `prec += sp`, `info += round(z·spf)`, `ev += sq`.
///
/// The rounding is done in `f64` lanes, so that the loop vectorises on baseline x86-64 (which
/// has no packed `f64 → i64` conversion): adding `1.5·2⁵²` rounds to the nearest integer (ties
/// to even) and leaves it in the low bits of the sum, and the ties are then moved away from
/// zero. It equals [`round_to_i64`] bit for bit for `|x| < 2⁵¹`; a row with a larger product
/// (only an extreme sensor precision can give one) takes the scalar path.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn add_row(
    prec: &mut [i64],
    info: &mut [i64],
    ev: &mut [i64],
    sp: &[i64],
    spf: &[f64],
    sq: &[i64],
    z: &[f32],
    known_small: bool,
) {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    let n = z.len();
    let (prec, info, ev, sp, spf, sq) = (
        &mut prec[..n],
        &mut info[..n],
        &mut ev[..n],
        &sp[..n],
        &spf[..n],
        &sq[..n],
    );
    for i in 0..n {
        prec[i] += sp[i];
        ev[i] += sq[i];
    }
    let small = known_small || (0..n).fold(true, |ok, i| ok & ((f64::from(z[i]) * spf[i]).abs() < ROUNDING_LIMIT));
    if !small {
        for i in 0..n {
            info[i] += round_to_i64(f64::from(z[i]) * spf[i]);
        }
        return;
    }
    let magic = MAGIC.to_bits() as i64;
    for i in 0..n {
        let x = f64::from(z[i]) * spf[i];
        let y = x + MAGIC;
        let d = x - (y - MAGIC);
        let up = i64::from(d == 0.5 && x > 0.0) - i64::from(d == -0.5 && x < 0.0);
        info[i] += (y.to_bits() as i64 - magic) + up;
    }
}

/// `x.round() as i64` (half away from zero, saturating, NaN to 0), bit for bit, without the libm
/// call that `f64::round` becomes on baseline x86-64: truncate, then step away from zero if the
/// (exactly computed) fractional part is at least one half.
#[inline]
fn round_to_i64(x: f64) -> i64 {
    let t = x as i64;
    let d = x - t as f64;
    t.saturating_add(i64::from(d >= 0.5) - i64::from(d <= -0.5))
}

/// `ln(p / (1 − p))`.
pub fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// `1 / (1 + e^−x)`.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Error of a predicted field against the truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapError {
    /// KL divergence of the normalised truth to the normalised prediction, nats.
    pub kl: f64,
    /// Root-mean-square error of the prediction, field units.
    pub rmse: f64,
}

/// KL(truth ‖ prediction) of both normalised to sum 1 (predictions clipped below at 1e-6), and
/// the RMSE. Only the report calls this: agents never see the truth.
pub fn map_error(truth: &Grid<f32>, predicted: &Grid<f32>) -> MapError {
    debug_assert_eq!(truth.len(), predicted.len());
    let eps = 1e-6f64;
    let st: f64 = truth.as_slice().iter().map(|&v| f64::from(v).max(0.0)).sum();
    let sp: f64 = predicted.as_slice().iter().map(|&v| f64::from(v).max(eps)).sum();
    let mut kl = 0.0;
    let mut se = 0.0;
    for (&t, &p) in truth.as_slice().iter().zip(predicted.as_slice()) {
        let pt = f64::from(t).max(0.0) / st;
        let pp = f64::from(p).max(eps) / sp;
        if pt > 0.0 {
            kl += pt * (pt / pp).ln();
        }
        let d = f64::from(t) - f64::from(p);
        se += d * d;
    }
    MapError {
        kl: kl.max(0.0),
        rmse: (se / truth.len() as f64).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SensorConfig;
    use crate::rng::{self, Purpose};
    use crate::world::World;

    fn prior(w: usize, h: usize, mean: f32, var: f32) -> Prior {
        Prior {
            mean: Grid::filled(w, h, mean),
            var: Grid::filled(w, h, var),
        }
    }

    fn sensor(noise: f64) -> Sensor {
        Sensor::new(&SensorConfig {
            radius: 2,
            spread: 1.0,
            noise,
            detect: 0.9,
            false_alarm: 0.01,
        })
    }

    /// After n readings z_i of precision λ_i at a cell with prior (μ0, Λ0), the posterior
    /// precision is Λ0 + Σλ_i and the mean is (Λ0μ0 + Σλ_i z_i) / (Λ0 + Σλ_i).
    #[test]
    fn posterior_matches_closed_form() {
        let s = sensor(0.2);
        let fs = FixedSensor::new(&s);
        let (mu0, var0) = (0.5f64, 0.25f64);
        let mut b = Belief::new(&prior(9, 9, mu0 as f32, var0 as f32), 0.01, 0.99);
        let world = World::from_parts(Grid::filled(9, 9, 0.3), Grid::filled(9, 9, 0.5), vec![]);
        let mut r = rng::stream(1, Purpose::Test, 0, 0, 0);
        let mut sum_l = 0.0f64;
        let mut sum_lz = 0.0f64;
        let cell = Pos::new(5, 4);
        for k in 0..25 {
            let at = Pos::new(4 + (k % 3), 3 + (k % 2));
            let m = s.measure(&world, at, &mut r);
            let j = (cell.y - m.rect.y0) as usize * m.rect.width() + (cell.x - m.rect.x0) as usize;
            let o = s.offset_index(at, cell);
            let lam = f64::from(s.precisions()[o]);
            sum_l += lam;
            sum_lz += lam * f64::from(m.readings[j]);
            b.apply(&fs, &m);
        }
        let post = b.posterior(cell);
        let l0 = 1.0 / var0;
        let expect_var = 1.0 / (l0 + sum_l);
        let expect_mean = (l0 * mu0 + sum_lz) / (l0 + sum_l);
        assert!(
            (post.var - expect_var).abs() / expect_var < 1e-5,
            "{} vs {}",
            post.var,
            expect_var
        );
        assert!(
            (post.mean - expect_mean).abs() < 1e-5,
            "{} vs {}",
            post.mean,
            expect_mean
        );
    }

    /// Fusing the same measurements in any order gives the identical belief.
    #[test]
    fn fusion_order_does_not_matter() {
        let s = sensor(0.3);
        let fs = FixedSensor::new(&s);
        let world = World::from_parts(
            Grid::filled(12, 12, 0.4),
            Grid::filled(12, 12, 0.5),
            vec![Pos::new(6, 6)],
        );
        let mut r = rng::stream(2, Purpose::Test, 0, 0, 0);
        let ms: Vec<_> = (0..40)
            .map(|k| s.measure(&world, Pos::new(k % 12, (k * 7) % 12), &mut r))
            .collect();
        let mut a = Belief::new(&prior(12, 12, 0.5, 0.1), 0.01, 0.99);
        let mut b = a.clone();
        for m in &ms {
            a.apply(&fs, m);
        }
        for m in ms.iter().rev() {
            b.apply(&fs, m);
        }
        assert_eq!(a.accumulators(), b.accumulators());
        assert_eq!(a.hash(), b.hash());
    }

    /// Repeated detections at a target push its posterior past the threshold and mark it once.
    #[test]
    fn detections_mark_a_target_once() {
        let s = sensor(0.3);
        let fs = FixedSensor::new(&s);
        let t = Pos::new(4, 4);
        let world = World::from_parts(Grid::filled(9, 9, 0.4), Grid::filled(9, 9, 0.5), vec![t]);
        let mut b = Belief::new(&prior(9, 9, 0.5, 0.1), 0.001, 0.99);
        let mut r = rng::stream(3, Purpose::Test, 0, 0, 0);
        let mut marks = Vec::new();
        for _ in 0..20 {
            marks.extend(b.apply(&fs, &s.measure(&world, t, &mut r)));
        }
        assert_eq!(marks, vec![t]);
        assert!(b.target_probability(t) > 0.99);
        assert!(b.target_probability(Pos::new(0, 0)) < 0.01);
    }

    /// Map error falls as random readings accumulate, and the predicted map beats the raw mean on
    /// the cells no reading touched.
    #[test]
    fn map_error_falls_and_prediction_beats_raw_mean() {
        let cfg = crate::config::WorldConfig {
            width: 48,
            height: 48,
            ..Default::default()
        };
        let world = World::generate(&cfg, 21);
        let s = Sensor::new(&SensorConfig {
            radius: 1,
            spread: 1.0,
            noise: 0.05,
            detect: 0.9,
            false_alarm: 0.01,
        });
        let fs = FixedSensor::new(&s);
        let mut b = Belief::new(&prior(48, 48, 0.5, 1.0 / 12.0), 0.003, 0.99);
        let smoother = Smoother::new(2.0);
        let mut scratch = PredictScratch::default();
        let mut r = rng::stream(4, Purpose::Test, 0, 0, 0);
        use rand::Rng as _;
        let mut errors = Vec::new();
        let mut touched = Grid::filled(48, 48, false);
        for step in 0..=200 {
            if step % 50 == 0 {
                errors.push(map_error(&world.field, &b.predict(&smoother, &mut scratch).mean).kl);
            }
            let at = Pos::new(r.random_range(0..48), r.random_range(0..48));
            let m = s.measure(&world, at, &mut r);
            for c in m.rect.cells() {
                touched[c] = true;
            }
            b.apply(&fs, &m);
        }
        assert!(errors.windows(2).all(|w| w[1] < w[0]), "KL should fall: {errors:?}");
        let pred = b.predict(&smoother, &mut scratch).mean;
        let raw = b.mean_grid();
        let (mut ep, mut er, mut n) = (0.0f64, 0.0f64, 0);
        for i in 0..pred.len() {
            if !touched.as_slice()[i] {
                let t = f64::from(world.field.as_slice()[i]);
                ep += (f64::from(pred.as_slice()[i]) - t).powi(2);
                er += (f64::from(raw.as_slice()[i]) - t).powi(2);
                n += 1;
            }
        }
        assert!(n > 100, "enough unvisited cells: {n}");
        assert!(ep < 0.8 * er, "prediction {:.4} vs raw {:.4} (sum of squares)", ep, er);
    }

    /// Leave-one-cell-out selection from the agent's own readings: denser data choose a shorter
    /// length scale, and the chosen smoother is close to the best candidate in hindsight.
    #[test]
    fn selected_length_scale_follows_data_density() {
        let cfg = crate::config::WorldConfig {
            width: 48,
            height: 48,
            ..Default::default()
        };
        let world = World::generate(&cfg, 5);
        let s = Sensor::new(&SensorConfig {
            radius: 0,
            spread: 1.0,
            noise: 0.05,
            detect: 0.9,
            false_alarm: 0.001,
        });
        let fs = FixedSensor::new(&s);
        let empty = Belief::new(&prior(48, 48, 0.5, 1.0 / 12.0), 0.003, 0.99);
        let mut scratch = PredictScratch::default();
        assert_eq!(empty.loo_error(&Smoother::new(1.0), &mut scratch), None);
        assert_eq!(
            empty.select_smoother(&LENGTH_SCALES, &mut scratch).length_scale(),
            LENGTH_SCALES[0]
        );
        use rand::Rng as _;
        let mut r = rng::stream(6, Purpose::Test, 0, 0, 0);
        let mut chosen = Vec::new();
        let mut b = empty.clone();
        for n in [150, 2500] {
            while b.updates() < n {
                let at = Pos::new(r.random_range(0..48), r.random_range(0..48));
                b.apply(&fs, &s.measure(&world, at, &mut r));
            }
            let sel = b.select_smoother(&LENGTH_SCALES, &mut scratch);
            let kl = |sm: &Smoother, sc: &mut PredictScratch| map_error(&world.field, &b.predict(sm, sc).mean).kl;
            let best = LENGTH_SCALES
                .iter()
                .map(|&l| kl(&Smoother::new(l), &mut scratch))
                .fold(f64::MAX, f64::min);
            let got = kl(&sel, &mut scratch);
            let l = sel.length_scale();
            assert!(
                got <= 1.5 * best,
                "n = {n}: selected ℓ = {l} has KL {got:.4}, best {best:.4}"
            );
            chosen.push(sel.length_scale());
        }
        assert!(chosen[1] < chosen[0], "denser data, shorter length scale: {chosen:?}");
    }

    proptest::proptest! {
        /// The lane conversion gives the bits of `as f64` for any `i64`: small, near the 2⁵³
        /// where `f64` stops being exact, and anywhere.
        #[test]
        fn lane_conversion_equals_as(
            x in proptest::prop_oneof![
                proptest::num::i64::ANY,
                -(1i64 << 34)..(1i64 << 34),
                proptest::strategy::Strategy::prop_map(-4096i64..4096, |d| (1i64 << 53) + d),
                proptest::strategy::Strategy::prop_map(-4096i64..4096, |d| i64::MIN + 4096 + d),
            ],
        ) {
            proptest::prop_assert_eq!(to_f64(x).to_bits(), (x as f64).to_bits());
            proptest::prop_assert_eq!(to_f64(-x.max(i64::MIN + 1)).to_bits(), (-x.max(i64::MIN + 1) as f64).to_bits());
        }
    }

    /// The fixed-point rounding equals `f64::round` exactly, halves, huge values and NaN
    /// included.
    #[test]
    fn rounding_matches_f64_round() {
        let mut special = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
        ];
        special.extend([
            4503599627370495.5,
            4503599627370497.0,
            -4503599627370495.5,
            9.3e18,
            -9.3e18,
        ]);
        special.push(9.223_372_036_854_776e18);
        special.extend([f64::INFINITY, f64::NEG_INFINITY, f64::NAN, f64::MAX, f64::MIN, 1e-300]);
        let mut r = rng::stream(9, Purpose::Test, 0, 0, 0);
        use rand::Rng as _;
        for _ in 0..200_000 {
            let e = r.random_range(-4..64);
            let x = (r.random::<f64>() - 0.5) * 2f64.powi(e);
            special.push(x);
            special.push((x * 2.0).round() / 2.0); // exact halves
        }
        for &x in &special {
            assert_eq!(round_to_i64(x), x.round() as i64, "{x:e}");
        }
        // The row kernel's rounding, on products of f32 readings and whole-number scales as in
        // a real footprint, and on the plain values (`z = 1`), rows past 2^51 included.
        let scales: Vec<f64> = (0..special.len())
            .map(|_| (r.random::<f64>() * 2f64.powi(r.random_range(0..44))).round())
            .collect();
        for (xs, ks) in special.chunks(37).zip(scales.chunks(37)) {
            for (z, k) in [
                (xs.iter().map(|&x| x as f32).collect::<Vec<f32>>(), ks.to_vec()),
                (vec![1.0; xs.len()], xs.to_vec()),
            ] {
                let n = z.len();
                let zero = vec![0i64; n];
                // Each row checks its products, and then as `apply_footprint` decides it for
                // the whole measurement: from the readings and the sensor's bound.
                let known = all_below(&z, small_reading(&k));
                for known_small in [false, known] {
                    let (mut p, mut info, mut e) = (vec![1i64; n], vec![0i64; n], vec![-3i64; n]);
                    add_row(&mut p, &mut info, &mut e, &zero, &k, &zero, &z, known_small);
                    for i in 0..n {
                        let want = round_to_i64(f64::from(z[i]) * k[i]);
                        assert_eq!(
                            info[i], want,
                            "z = {:e}, scale = {:e}, known small {known_small}",
                            z[i], k[i]
                        );
                    }
                    assert!(p.iter().all(|&v| v == 1) && e.iter().all(|&v| v == -3));
                }
            }
        }
    }

    #[test]
    fn kl_is_zero_for_the_truth_itself() {
        let g = Grid::from_fn(8, 8, |x, y| 0.1 + (x * y) as f32 / 64.0);
        let e = map_error(&g, &g);
        assert!(e.kl.abs() < 1e-12 && e.rmse == 0.0);
        let flat = Grid::filled(8, 8, 0.5f32);
        assert!(map_error(&g, &flat).kl > 0.01);
    }
}
