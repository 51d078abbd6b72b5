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

use crate::grid::{Grid, Patches, Pos, Rect};
use crate::kernel::{self, Kernel1d, Scratch};
use crate::rng::mix64;
use crate::sensor::Measurement;
use crate::world::Prior;

mod error;
mod fixed;
mod footprint;
mod predict;

pub use error::{map_error, MapError};
pub use fixed::FixedSensor;
use footprint::apply_footprint;
pub use predict::{PredictScratch, Predicted, Smoother, LENGTH_SCALES};

/// Fixed-point scale of precision and information: `2^20` units per 1.0.
pub const FIELD_SCALE: f64 = (1u64 << 20) as f64;
/// Fixed-point scale of log-likelihood ratios: `2^24` units per nat.
pub const LLR_SCALE: f64 = (1u64 << 24) as f64;

/// `x as f64`, in plain lane arithmetic so that loops over accumulators vectorise.
///
/// Baseline x86-64 has no packed `i64` to `f64` conversion. `x`'s two 32-bit halves are each exact
/// in an `f64`, and their sum is rounded once, to the correctly rounded `x` that `as` gives.
#[inline(always)]
pub(crate) fn to_f64(x: i64) -> f64 {
    f64::from((x >> 32) as i32) * 4_294_967_296.0 + f64::from(x as u32)
}

/// The field belief's posterior at one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellPosterior {
    /// Posterior mean.
    pub mean: f64,
    /// Posterior variance.
    pub var: f64,
}

/// The prior in information form: one value for a flat prior, or one per cell.
///
/// A flat prior is the default empty one, which then costs nothing per cell.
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
    /// Per cell, the summed log-likelihood ratios of a decoy against nothing; empty when the
    /// world has no decoys, and the target state is then {nothing, target}.
    decoy: Vec<i64>,
    /// `ln(π_T/π_N)` and `ln(π_D/π_N)`: without decoys, `π_N = 1 − π_T` and the second is −∞.
    target_vs_nothing: f64,
    decoy_vs_nothing: f64,
    /// Per cell, 1 under canopy: empty when no cell is known to be.
    cover: Vec<u8>,
    /// Whether the canopy is learnt from readings: each reading's own cover list then decides
    /// how it is fused, and `cover` only records what readings have shown.
    cover_from_readings: bool,
    confirm_logodds: f64,
    marked: BTreeSet<Pos>,
    dirty: Patches,
    updates: u64,
}

impl Belief {
    /// A belief starting from `prior`, with target prior `target_prior` and threshold `confirm`.
    ///
    /// `target_prior` is the per-cell target prior probability; `confirm` is the confirm threshold,
    /// a posterior probability.
    pub fn new(prior: &Prior, target_prior: f64, confirm: f64) -> Belief {
        let n = prior.mean.len();
        Belief {
            width: prior.mean.width(),
            height: prior.mean.height(),
            prior: PriorField::new(prior),
            prec: written_zeros(n),
            info: written_zeros(n),
            evidence: written_zeros(n),
            decoy: Vec::new(),
            target_vs_nothing: logit(target_prior),
            decoy_vs_nothing: f64::NEG_INFINITY,
            cover: Vec::new(),
            cover_from_readings: false,
            confirm_logodds: logit(confirm),
            marked: BTreeSet::new(),
            dirty: Patches::new(),
            updates: 0,
        }
    }

    /// An agent's starting belief in `scenario` from `prior`: the scenario's target and decoy
    /// priors, its confirm threshold, and the canopy map it knows.
    pub fn for_scenario(scenario: &crate::config::Scenario, prior: &Prior) -> Belief {
        let target = scenario.target_prior();
        let b = Belief::new(prior, target, scenario.config.belief.confirm).with_decoys(target, scenario.decoy_prior());
        let canopy = &scenario.config.world.canopy;
        match crate::world::known_canopy(scenario) {
            Some(map) => b.with_canopy(&map),
            None if canopy.cover > 0.0 && !canopy.known => b.learning_canopy(),
            None => b,
        }
    }

    /// This belief, with a third target state: a decoy, of per-cell prior `decoy_prior`.
    ///
    /// Each cell is then nothing, a decoy or a target, with priors `1 − π_T − π_D`, `π_D`, `π_T`;
    /// a reading adds the log-likelihood ratios of a target and of a decoy, each against nothing,
    /// and a cell is marked when the posterior of a target (not a decoy) passes the threshold. A
    /// prior of 0 leaves the belief as it was.
    pub fn with_decoys(mut self, target_prior: f64, decoy_prior: f64) -> Belief {
        if decoy_prior > 0.0 {
            let nothing = 1.0 - target_prior - decoy_prior;
            self.target_vs_nothing = (target_prior / nothing).ln();
            self.decoy_vs_nothing = (decoy_prior / nothing).ln();
            self.decoy = written_zeros(self.prec.len());
        }
        self
    }

    /// This belief, knowing which cells are under canopy (`canopy` ≥ 0.5 there).
    ///
    /// A reading of a cell under canopy is fused with its sensor's tables for cover. A map of
    /// another shape, or with no cover, leaves the belief as it was.
    pub fn with_canopy(mut self, canopy: &Grid<f32>) -> Belief {
        if canopy.width() == self.width && canopy.height() == self.height && canopy.as_slice().iter().any(|&c| c >= 0.5) {
            self.cover = canopy.as_slice().iter().map(|&c| u8::from(c >= 0.5)).collect();
        }
        self
    }

    /// A belief of this one's shape, target states and canopy, with nothing fused: the sum of a
    /// set of observations alone (its priors are flat, and it marks nothing it is not told to).
    pub fn empty_like(&self) -> Belief {
        let flat = Prior {
            mean: Grid::filled(self.width, self.height, 0.5),
            var: Grid::filled(self.width, self.height, 1.0),
        };
        let mut b = Belief::new(&flat, 0.25, 0.99);
        if self.has_decoys() {
            b = b.with_decoys(0.25, 0.25);
        }
        b.cover = self.cover.clone();
        b.cover_from_readings = self.cover_from_readings;
        b
    }

    /// This belief, learning the canopy from readings: each reading is fused by the cover it
    /// reports (`Measurement::cover`), and the cells any reading showed under canopy are
    /// recorded (for planning; a cell never shown is taken to be open).
    ///
    /// Fusion still depends on each reading alone, so it stays exact and order-free; the record
    /// is a union, so it is too.
    pub fn learning_canopy(mut self) -> Belief {
        self.cover = vec![0; self.prec.len()];
        self.cover_from_readings = true;
        self
    }

    /// Whether the target state has a decoy among its values.
    pub fn has_decoys(&self) -> bool {
        !self.decoy.is_empty()
    }

    /// Whether the belief knows cell `i` (row-major) to be under canopy.
    #[inline]
    pub fn covered_at(&self, i: usize) -> bool {
        self.cover.get(i).is_some_and(|&c| c != 0)
    }

    /// Per cell, 1 under canopy; empty when no cell is known to be.
    pub fn cover(&self) -> &[u8] {
        &self.cover
    }

    /// Grid width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Grid height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Fuse one measurement taken with `sensor` (own or a peer's).
    ///
    /// Returns the cells whose target posterior passed the confirm threshold with this update and
    /// were not marked before; they are now marked.
    pub fn apply(&mut self, sensor: &FixedSensor, m: &Measurement) -> Vec<Pos> {
        apply_footprint(self, sensor, m)
    }

    /// Ask the memory system for the accumulators of `rect`, without waiting for them.
    ///
    /// `rect` is the footprint a later [`Belief::apply`] will add into. A team's beliefs do not fit
    /// in cache, and a footprint's rows are a few cache lines each, a grid row apart: too short and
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
            for v in [&self.prec, &self.info, &self.evidence, &self.decoy] {
                if v.is_empty() {
                    continue;
                }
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

    /// Log-odds of a target (against nothing or a decoy) at row-major cell `i`.
    ///
    /// With decoys it is `ln(π_T/π_N) + e_T − ln(1 + e^{ln(π_D/π_N) + e_D})`, where `e_T` and `e_D`
    /// are the cell's summed ratios of a target and of a decoy against nothing.
    #[inline]
    pub fn logodds_at(&self, i: usize) -> f64 {
        if self.decoy.is_empty() {
            return self.target_vs_nothing + self.evidence[i] as f64 / LLR_SCALE;
        }
        self.target_vs_nothing + self.evidence[i] as f64 / LLR_SCALE - softplus(self.decoy_logodds_at(i))
    }

    /// Log-odds of a decoy against nothing at row-major cell `i` (−∞ without decoys).
    #[inline]
    pub fn decoy_logodds_at(&self, i: usize) -> f64 {
        match self.decoy.get(i) {
            Some(&e) => self.decoy_vs_nothing + e as f64 / LLR_SCALE,
            None => f64::NEG_INFINITY,
        }
    }

    /// The log-odds of a target and of a decoy against nothing, in parts for loops over the grid:
    /// `ln(π_T/π_N)` and the cells' target evidence, `ln(π_D/π_N)` and their decoy evidence
    /// (empty without decoys, when the second log-odds is −∞). Each is `prior + evidence /
    /// LLR_SCALE`.
    pub fn state_parts(&self) -> (f64, &[i64], f64, &[i64]) {
        (self.target_vs_nothing, &self.evidence, self.decoy_vs_nothing, &self.decoy)
    }

    /// Posterior probabilities `(nothing, decoy, target)` at `c`.
    pub fn state_probabilities(&self, c: Pos) -> [f64; 3] {
        let i = self.idx(c);
        let t = sigmoid(self.logodds_at(i));
        let d = sigmoid(self.decoy_logodds_at(i)) * (1.0 - t);
        [1.0 - t - d, d, t]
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

    /// The region changed since the last [`Belief::take_dirty`], left in place.
    pub fn dirty(&self) -> &Patches {
        &self.dirty
    }

    /// The region changed since the last [`Belief::take_dirty`].
    pub fn take_dirty(&mut self) -> Patches {
        std::mem::take(&mut self.dirty)
    }

    /// Number of measurements fused so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// A 64-bit hash of the whole belief state (accumulators and marks), for determinism checks.
    pub fn hash(&self) -> u64 {
        self.hash_from(self.field_hash())
    }

    /// [`Belief::hash`] from an already computed [`Belief::field_hash`].
    ///
    /// Hashing the accumulators is most of the work.
    pub fn hash_from(&self, field_hash: u64) -> u64 {
        let mut h = field_hash;
        for m in &self.marked {
            h = mix64(h ^ ((m.x as u64) << 32 | m.y as u32 as u64));
        }
        h
    }

    /// Conservative merge of a peer's summary of rows `y0..y1`.
    ///
    /// The summary holds fixed-point accumulators of a set of observations that may overlap this
    /// belief's in unknown ways. In every cell where the summary is more precise than this belief,
    /// the cell takes the summary's values; elsewhere it is kept. This is covariance intersection
    /// with the weight chosen per cell at 0 or 1: the result is never more precise than the larger
    /// of the two, so never more precise than the centralised fusion of everything. Idempotent.
    /// Returns how many cells changed.
    ///
    /// `decoy` is the summary's decoy evidence: as long as the others when this belief has
    /// decoys, empty when it has none; any other length changes nothing.
    pub fn absorb_summary(&mut self, y0: usize, prec: &[i64], info: &[i64], evidence: &[i64], decoy: &[i64]) -> usize {
        let start = y0 * self.width;
        let end = (start + prec.len()).min(self.prec.len());
        let decoy_len = if self.decoy.is_empty() { 0 } else { prec.len() };
        if prec.len() != info.len() || prec.len() != evidence.len() || decoy.len() != decoy_len || start >= end {
            return 0;
        }
        let mut changed = 0;
        for (j, i) in (start..end).enumerate() {
            if prec[j] > self.prec[i] {
                self.prec[i] = prec[j];
                self.info[i] = info[j];
                self.evidence[i] = evidence[j];
                if let Some(d) = decoy.get(j) {
                    self.decoy[i] = *d;
                }
                changed += 1;
            }
        }
        if changed > 0 {
            self.dirty.add(Rect {
                x0: 0,
                y0: y0 as i32,
                x1: self.width as i32,
                y1: (end.div_ceil(self.width)) as i32,
            });
        }
        changed
    }

    /// A 64-bit hash of the accumulators only.
    ///
    /// It is equal for two beliefs that fused the same observations, in whatever order (marks,
    /// which record when a threshold was crossed, are left out).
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
        let h = lanes(h, &self.evidence);
        if self.decoy.is_empty() {
            h
        } else {
            lanes(h, &self.decoy)
        }
    }

    /// The raw accumulators `(precision, information, evidence)` in fixed point, row-major.
    pub fn accumulators(&self) -> (&[i64], &[i64], &[i64]) {
        (&self.prec, &self.info, &self.evidence)
    }

    /// The decoy evidence in fixed point, row-major; empty without decoys.
    pub fn decoy_evidence(&self) -> &[i64] {
        &self.decoy
    }

    #[inline]
    fn idx(&self, c: Pos) -> usize {
        debug_assert!(c.x >= 0 && c.y >= 0 && (c.x as usize) < self.width && (c.y as usize) < self.height);
        c.y as usize * self.width + c.x as usize
    }
}

/// `n` zeros, written now.
///
/// `vec![0; n]` maps its pages lazily to the kernel's shared zero page; a belief is read (by map
/// refreshes) around cells before peers' footprints first write them, and each such first write is
/// then a copy-on-write fault whose TLB flush interrupts every other core running the team, which
/// large teams feel (benches/README.md, "Whole runs"). Written zeros are ordinary first-touch
/// faults, taken once, here.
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

/// `ln(p / (1 − p))`.
pub fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// `ln(1 + e^x)`, without overflow.
pub fn softplus(x: f64) -> f64 {
    if x > 35.0 {
        x
    } else {
        x.exp().ln_1p()
    }
}

/// `1 / (1 + e^−x)`.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

#[cfg(test)]
mod tests;
