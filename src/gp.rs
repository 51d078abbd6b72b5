//! Exact Gaussian-process regression of the field: the reference the fast predicted map
//! ([`crate::belief::Belief::predict`]) is measured against.
//!
//! The model: `f ~ GP(μ0, k)` with a constant prior mean `μ0` (subtracted, so the GP proper is
//! zero-mean), the RBF kernel `k(a, b) = σf²·exp(−|a − b|²/2ℓ²)` with fixed length scale `ℓ` and
//! signal variance `σf²`, and readings `z_i = f(x_i) + N(0, v_i)` with a per-sample noise variance
//! `v_i` (heteroscedastic: a reading's variance is the inverse of its precision, `σ0²/w`).
//! [`ExactGp::fit`] factors `K + diag(v)` by Cholesky ([`nalgebra::linalg::Cholesky`]) and solves
//! for `α = (K + diag(v))⁻¹ (z − μ0)`; [`ExactGp::predict_grid`] gives the predictive mean
//! `μ0 + k*ᵀα` and variance `σf² − k*ᵀ(K + diag(v))⁻¹k*` of every cell of a grid.
//!
//! Cost: fitting is `n³/3` flops for `n` samples; the grid's variances need `L⁻¹K*` for all `m`
//! cells, `n²·m` flops, done block by block of cells with matrix products (`gemm`), so thousands
//! of samples on a 64×64 grid take seconds in a release build. Duplicate sample positions are
//! fine as long as their noise is positive; if the factorisation still fails (zero noise,
//! duplicates, rounding), a growing jitter is added to the diagonal and reported by
//! [`ExactGp::jitter`].

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector, Dyn};
use serde::{Deserialize, Serialize};

use crate::belief::Predicted;
use crate::grid::{Grid, Pos};
use crate::sensor::{Measurement, Sensor};

/// One reading for the GP: the cell, the value read, and the reading's noise variance.
pub type Sample = (Pos, f64, f64);

/// Fixed hyper-parameters of the GP.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpParams {
    /// RBF length scale `ℓ`, cells.
    pub length_scale: f64,
    /// Signal (prior) variance `σf²`.
    pub signal_var: f64,
    /// Constant prior mean `μ0`.
    pub prior_mean: f64,
}

impl Default for GpParams {
    /// `ℓ = 2` cells (the belief's default length scale), and the flat prior of an empty map:
    /// mean 0.5, variance 1/12.
    fn default() -> Self {
        Self {
            length_scale: 2.0,
            signal_var: 1.0 / 12.0,
            prior_mean: 0.5,
        }
    }
}

/// Why a GP could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// A hyper-parameter is out of range.
    #[error("invalid GP parameter {name} = {value}: {allowed}")]
    InvalidParams {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A sample has a non-finite value or a negative or non-finite noise variance.
    #[error("sample {index}: {reason}")]
    InvalidSample {
        /// Index in the input slice.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// `K + diag(v)` stayed indefinite even with the largest jitter tried.
    #[error("covariance not positive definite even with jitter {jitter:e}")]
    NotPositiveDefinite {
        /// The last jitter tried.
        jitter: f64,
    },
}

/// Jitters tried, as multiples of `σf²`, after a plain factorisation fails.
const JITTERS: [f64; 7] = [1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4];

/// Cells per block of [`ExactGp::predict_grid`].
const CELL_BLOCK: usize = 256;
/// Rows of the triangular factor per step of the blocked solve.
const SOLVE_BLOCK: usize = 128;

/// `exp(−d²/2ℓ²)` for integer offsets `d ≥ 0`, tabulated until it underflows to zero.
#[derive(Debug, Clone)]
struct AxisKernel {
    lut: Vec<f64>,
}

impl AxisKernel {
    fn new(length_scale: f64) -> Self {
        let inv = 1.0 / (2.0 * length_scale * length_scale);
        let mut lut = Vec::new();
        let mut d = 0u32;
        loop {
            let v = (-f64::from(d) * f64::from(d) * inv).exp();
            if v == 0.0 || d > 1 << 20 {
                break;
            }
            lut.push(v);
            d += 1;
        }
        Self { lut }
    }

    #[inline]
    fn at(&self, d: i32) -> f64 {
        self.lut.get(d.unsigned_abs() as usize).copied().unwrap_or(0.0)
    }
}

/// A fitted exact GP.
#[derive(Debug, Clone)]
pub struct ExactGp {
    params: GpParams,
    pos: Vec<Pos>,
    alpha: DVector<f64>,
    /// The Cholesky factor `L` of `K + diag(v)` (lower triangle; the upper one is zero).
    l: Option<DMatrix<f64>>,
    jitter: f64,
    axis: AxisKernel,
}

impl ExactGp {
    /// Fit the GP to `samples` (cell, value, noise variance). No sample gives the prior.
    pub fn fit(samples: &[Sample], params: GpParams) -> Result<ExactGp, GpError> {
        check_params(&params)?;
        for (index, &(_, z, v)) in samples.iter().enumerate() {
            if !z.is_finite() {
                return Err(GpError::InvalidSample {
                    index,
                    reason: format!("value {z} is not finite"),
                });
            }
            if !(v.is_finite() && v >= 0.0) {
                return Err(GpError::InvalidSample {
                    index,
                    reason: format!("noise variance {v} must be finite and >= 0"),
                });
            }
        }
        let axis = AxisKernel::new(params.length_scale);
        let n = samples.len();
        let pos: Vec<Pos> = samples.iter().map(|s| s.0).collect();
        let resid = DVector::from_iterator(n, samples.iter().map(|s| s.1 - params.prior_mean));
        if n == 0 {
            return Ok(ExactGp {
                params,
                pos,
                alpha: resid,
                l: None,
                jitter: 0.0,
                axis,
            });
        }
        let sf2 = params.signal_var;
        let build = |jitter: f64| {
            // Only the lower triangle is filled: the factorisation reads only that, and the
            // factor's upper triangle then stays zero.
            let mut k = DMatrix::<f64>::zeros(n, n);
            for j in 0..n {
                let pj = pos[j];
                let col = &mut k.as_mut_slice()[j * n..(j + 1) * n];
                col[j] = sf2 + samples[j].2 + jitter;
                for i in j + 1..n {
                    let pi = pos[i];
                    col[i] = sf2 * axis.at(pi.x - pj.x) * axis.at(pi.y - pj.y);
                }
            }
            k
        };
        let mut jitter = 0.0;
        let mut l = cholesky(build(0.0));
        for &j in &JITTERS {
            if l.is_some() {
                break;
            }
            jitter = j * sf2;
            l = cholesky(build(jitter));
        }
        let l = l.ok_or(GpError::NotPositiveDefinite { jitter })?;
        let y = l.solve_lower_triangular(&resid).unwrap_or(resid);
        let alpha = l.tr_solve_lower_triangular(&y).unwrap_or(y);
        Ok(ExactGp {
            params,
            pos,
            alpha,
            l: Some(l),
            jitter,
            axis,
        })
    }

    /// The hyper-parameters.
    pub fn params(&self) -> &GpParams {
        &self.params
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the GP holds no sample (it then predicts its prior).
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// The jitter that had to be added to the diagonal for the factorisation to succeed
    /// (0 if none).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    #[inline]
    fn k(&self, a: Pos, b: Pos) -> f64 {
        self.params.signal_var * self.axis.at(a.x - b.x) * self.axis.at(a.y - b.y)
    }

    /// Predictive mean and variance at one cell.
    pub fn predict(&self, c: Pos) -> (f64, f64) {
        let sf2 = self.params.signal_var;
        let Some(l) = &self.l else {
            return (self.params.prior_mean, sf2);
        };
        let ks = DVector::from_iterator(self.len(), self.pos.iter().map(|&p| self.k(c, p)));
        let mean = self.params.prior_mean + ks.dot(&self.alpha);
        let v = l.solve_lower_triangular(&ks).unwrap_or(ks);
        (mean, (sf2 - v.norm_squared()).max(0.0))
    }

    /// Predictive mean and variance on every cell of a `width × height` grid.
    pub fn predict_grid(&self, width: usize, height: usize) -> Predicted {
        self.predict_cells(width, height, true)
    }

    /// Predictive mean only (the variance grid is filled with `σf²`): `n·m` work instead of
    /// `n²·m`.
    pub fn predict_mean_grid(&self, width: usize, height: usize) -> Grid<f32> {
        self.predict_cells(width, height, false).mean
    }

    fn predict_cells(&self, width: usize, height: usize, with_var: bool) -> Predicted {
        let m = width * height;
        let n = self.len();
        let sf2 = self.params.signal_var;
        let mut mean = vec![self.params.prior_mean as f32; m];
        let mut var = vec![sf2 as f32; m];
        let Some(l) = &self.l else {
            return grids(width, height, mean, var);
        };
        // U = Lᵀ, so that the blocked solve below reads whole columns.
        let u = if with_var { l.transpose() } else { DMatrix::zeros(0, 0) };
        let mut w = vec![0.0f64; CELL_BLOCK * n];
        let mut mu = DVector::<f64>::zeros(CELL_BLOCK);
        let mut sq = vec![0.0f64; CELL_BLOCK];
        for c0 in (0..m).step_by(CELL_BLOCK) {
            let b = CELL_BLOCK.min(m - c0);
            let w = &mut w[..b * n];
            // W (b × n, column-major): W[j, i] = k(cell c0 + j, sample i).
            for (i, &p) in self.pos.iter().enumerate() {
                let col = &mut w[i * b..(i + 1) * b];
                for (j, v) in col.iter_mut().enumerate() {
                    let c = c0 + j;
                    let (cx, cy) = ((c % width) as i32, (c / width) as i32);
                    *v = sf2 * self.axis.at(cx - p.x) * self.axis.at(cy - p.y);
                }
            }
            // Mean: μ0 + W α.
            {
                let wv = DMatrixView::from_slice(w, b, n);
                let mut mu = mu.rows_mut(0, b);
                mu.gemv(1.0, &wv, &self.alpha, 0.0);
                for j in 0..b {
                    mean[c0 + j] = (self.params.prior_mean + mu[j]) as f32;
                }
            }
            if !with_var {
                continue;
            }
            // Variance: σf² − rowsum((W L⁻ᵀ)²). Solve X Lᵀ = X U = W in place, by blocks of
            // SOLVE_BLOCK columns: X_J = (W_J − X_{<J} U_{<J,J}) U_JJ⁻¹.
            for r0 in (0..n).step_by(SOLVE_BLOCK) {
                let r1 = (r0 + SOLVE_BLOCK).min(n);
                let (done, rest) = w.split_at_mut(r0 * b);
                let cur = &mut rest[..(r1 - r0) * b];
                if r0 > 0 {
                    let prev = DMatrixView::from_slice(done, b, r0);
                    let mut curm = DMatrixViewMut::from_slice(cur, b, r1 - r0);
                    curm.gemm(-1.0, &prev, &u.view((0, r0), (r0, r1 - r0)), 1.0);
                }
                // The small upper-triangular block, column by column.
                for c in r0..r1 {
                    let (left, right) = cur.split_at_mut((c - r0) * b);
                    let col = &mut right[..b];
                    for k in r0..c {
                        let f = u[(k, c)];
                        if f != 0.0 {
                            let xk = &left[(k - r0) * b..(k - r0 + 1) * b];
                            for (x, &y) in col.iter_mut().zip(xk) {
                                *x -= f * y;
                            }
                        }
                    }
                    let d = 1.0 / u[(c, c)];
                    col.iter_mut().for_each(|x| *x *= d);
                }
            }
            let sq = &mut sq[..b];
            sq.iter_mut().for_each(|s| *s = 0.0);
            for i in 0..n {
                for (s, &x) in sq.iter_mut().zip(&w[i * b..(i + 1) * b]) {
                    *s += x * x;
                }
            }
            for j in 0..b {
                var[c0 + j] = (sf2 - sq[j]).max(0.0) as f32;
            }
        }
        grids(width, height, mean, var)
    }
}

/// Block size of [`cholesky`].
const CHOL_BLOCK: usize = 192;

/// Cholesky factorisation `A = L Lᵀ` of a symmetric positive-definite matrix of which only the
/// lower triangle is read; `None` if it is not positive definite. Right-looking and blocked:
/// each diagonal block is factored by [`nalgebra::linalg::Cholesky`], the panel below it solved
/// against that factor, and the trailing matrix updated with matrix products (`gemm`), which is
/// where the `n³/3` flops go. (nalgebra's own factorisation, unblocked, is several times slower
/// on thousands of samples.) The returned factor's upper triangle is zero.
pub fn cholesky(mut a: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    assert_eq!(n, a.ncols(), "cholesky: the matrix must be square");
    let mut panel_t = Vec::new();
    for k0 in (0..n).step_by(CHOL_BLOCK) {
        let k1 = (k0 + CHOL_BLOCK).min(n);
        let b = k1 - k0;
        let lkk = nalgebra::linalg::Cholesky::new(a.view((k0, k0), (b, b)).into_owned())?.unpack();
        a.view_mut((k0, k0), (b, b)).copy_from(&lkk);
        let rest = n - k1;
        if rest == 0 {
            break;
        }
        // Panel: P = A[k1.., k0..k1] Lkk⁻ᵀ, computed as Pᵀ = Lkk⁻¹ A[k1.., k0..k1]ᵀ (b × rest).
        panel_t.clear();
        panel_t.resize(b * rest, 0.0);
        let mut pt = DMatrixViewMut::from_slice(&mut panel_t, b, rest);
        pt.copy_from(&a.view((k1, k0), (rest, b)).transpose());
        if !lkk.solve_lower_triangular_mut(&mut pt) {
            return None;
        }
        a.view_mut((k1, k0), (rest, b)).copy_from(&pt.transpose());
        // Trailing update of the lower triangle, block column by block column:
        // A[j0.., j0..j1] −= P[j0.., :] P[j0..j1, :]ᵀ.
        for j0 in (k1..n).step_by(CHOL_BLOCK) {
            let j1 = (j0 + CHOL_BLOCK).min(n);
            let (o0, w) = (j0 - k1, n - j0);
            // P[j0.., :] as a (w × b) view of Pᵀ's columns o0.. (row stride b, column stride 1).
            let p_rows = nalgebra::MatrixView::<f64, Dyn, Dyn, Dyn, Dyn>::from_slice_with_strides_generic(
                &panel_t[o0 * b..],
                Dyn(w),
                Dyn(b),
                Dyn(b),
                Dyn(1),
            );
            let p_cols = DMatrixView::from_slice(&panel_t[o0 * b..(o0 + j1 - j0) * b], b, j1 - j0);
            a.view_mut((j0, j0), (w, j1 - j0)).gemm(-1.0, &p_rows, &p_cols, 1.0);
        }
    }
    // Clear what is left of the input above the diagonal.
    for j in 1..n {
        a.view_mut((0, j), (j, 1)).fill(0.0);
    }
    Some(a)
}

fn grids(width: usize, height: usize, mean: Vec<f32>, var: Vec<f32>) -> Predicted {
    Predicted {
        mean: Grid::from_vec(width, height, mean).unwrap_or_else(|| Grid::filled(width, height, 0.0)),
        var: Grid::from_vec(width, height, var).unwrap_or_else(|| Grid::filled(width, height, 0.0)),
    }
}

fn check_params(p: &GpParams) -> Result<(), GpError> {
    let bad = |name, value, allowed| Err(GpError::InvalidParams { name, value, allowed });
    if !(p.length_scale.is_finite() && p.length_scale > 0.0) {
        return bad("length_scale", p.length_scale, "finite and > 0");
    }
    if !(p.signal_var.is_finite() && p.signal_var > 0.0) {
        return bad("signal_var", p.signal_var, "finite and > 0");
    }
    if !p.prior_mean.is_finite() {
        return bad("prior_mean", p.prior_mean, "finite");
    }
    Ok(())
}

/// The readings of a measurement as GP samples: each cell of the footprint, its reading, and
/// its noise variance `σ0²/w` (the inverse of the reading's precision).
pub fn samples_from_measurement(sensor: &Sensor, m: &Measurement) -> Vec<Sample> {
    m.rect
        .cells()
        .zip(&m.readings)
        .map(|(c, &z)| {
            let lam = f64::from(sensor.precisions()[sensor.offset_index(m.pos, c)]);
            (c, f64::from(z), 1.0 / lam)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(l: f64, sf2: f64, m0: f64) -> GpParams {
        GpParams {
            length_scale: l,
            signal_var: sf2,
            prior_mean: m0,
        }
    }

    /// Two samples, solved by hand with the 2×2 inverse.
    #[test]
    fn two_sample_posterior_matches_the_closed_form() {
        let p = params(1.5, 0.3, 0.5);
        let (a, b) = (Pos::new(1, 1), Pos::new(2, 3));
        let (za, zb, va, vb) = (0.9, 0.2, 0.01, 0.04);
        let gp = ExactGp::fit(&[(a, za, va), (b, zb, vb)], p).unwrap();
        let k = |x: Pos, y: Pos| 0.3 * (-(x.distance(y).powi(2)) / (2.0 * 1.5 * 1.5)).exp();
        let (k11, k22, k12) = (0.3 + va, 0.3 + vb, k(a, b));
        let det = k11 * k22 - k12 * k12;
        let inv = [[k22 / det, -k12 / det], [-k12 / det, k11 / det]];
        let r = [za - 0.5, zb - 0.5];
        let g = Predicted::clone(&gp.predict_grid(5, 6));
        for c in [a, b, Pos::new(0, 0), Pos::new(4, 5), Pos::new(1, 2)] {
            let ks = [k(c, a), k(c, b)];
            let alpha = [inv[0][0] * r[0] + inv[0][1] * r[1], inv[1][0] * r[0] + inv[1][1] * r[1]];
            let mean = 0.5 + ks[0] * alpha[0] + ks[1] * alpha[1];
            let quad =
                ks[0] * (inv[0][0] * ks[0] + inv[0][1] * ks[1]) + ks[1] * (inv[1][0] * ks[0] + inv[1][1] * ks[1]);
            let var = 0.3 - quad;
            let (m1, v1) = gp.predict(c);
            assert!(
                (m1 - mean).abs() < 1e-12 && (v1 - var).abs() < 1e-12,
                "{c:?}: ({m1}, {v1}) vs ({mean}, {var})"
            );
            assert!((f64::from(g.mean[c]) - mean).abs() < 1e-6, "grid mean at {c:?}");
            assert!((f64::from(g.var[c]) - var).abs() < 1e-6, "grid var at {c:?}");
        }
        assert_eq!(gp.jitter(), 0.0);
    }

    /// Many dense, accurate samples of a smooth field reproduce it.
    #[test]
    fn dense_accurate_samples_reproduce_a_smooth_field() {
        let (w, h) = (30, 30);
        let field = Grid::from_fn(w, h, |x, y| {
            let g =
                |cx: f64, cy: f64, s: f64| (-((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / (2.0 * s * s)).exp();
            (0.1 + 0.8 * g(10.0, 12.0, 5.0) + 0.5 * g(22.0, 20.0, 4.0)) as f32
        });
        // Every other cell, on a lattice, plus every cell of one row; noise std 0.01.
        let mut samples = Vec::new();
        for c in field.rect().cells() {
            if (c.x + c.y) % 2 == 0 || c.y == 7 {
                samples.push((c, f64::from(field[c]), 1e-4));
            }
        }
        let gp = ExactGp::fit(&samples, params(3.0, 0.1, 0.5)).unwrap();
        let pred = gp.predict_grid(w, h);
        let e = crate::belief::map_error(&field, &pred.mean);
        assert!(e.kl < 1e-4 && e.rmse < 0.01, "{e:?}");
        let flat = crate::belief::map_error(&field, &Grid::filled(w, h, 0.5));
        assert!(e.kl < flat.kl / 100.0);
        // The mean-only path agrees.
        let mean = gp.predict_mean_grid(w, h);
        assert!(mean
            .as_slice()
            .iter()
            .zip(pred.mean.as_slice())
            .all(|(a, b)| (a - b).abs() < 1e-6));
    }

    /// At a sample the predictive variance is at most its noise variance; far away it is the
    /// prior variance, and the mean the prior mean.
    #[test]
    fn variance_is_below_the_noise_at_samples_and_the_prior_far_away() {
        let p = params(2.0, 0.08, 0.5);
        let samples: Vec<Sample> = (0..12)
            .map(|i| {
                (
                    Pos::new(i % 4, i / 4),
                    0.2 + 0.05 * f64::from(i),
                    0.001 + 0.002 * f64::from(i % 3),
                )
            })
            .collect();
        let gp = ExactGp::fit(&samples, p).unwrap();
        let g = gp.predict_grid(40, 40);
        for &(c, _, v) in &samples {
            assert!(f64::from(g.var[c]) <= v * (1.0 + 1e-5), "{c:?}: {} > {v}", g.var[c]);
        }
        let far = Pos::new(39, 39);
        assert!((f64::from(g.var[far]) - 0.08).abs() < 1e-6);
        assert!((f64::from(g.mean[far]) - 0.5).abs() < 1e-6);
        // In between, variance grows with distance from the data.
        assert!(g.var[Pos::new(6, 2)] < g.var[Pos::new(10, 2)]);
    }

    /// Repeated readings of one cell act as one reading of the combined precision; zero-noise
    /// duplicates need jitter but still fit.
    #[test]
    fn duplicate_positions_do_not_break_it() {
        let p = params(2.0, 0.1, 0.5);
        let c = Pos::new(3, 3);
        let dup = [
            (c, 0.7, 0.02),
            (c, 0.9, 0.02),
            (c, 0.8, 0.01),
            (Pos::new(6, 3), 0.4, 0.01),
        ];
        let gp = ExactGp::fit(&dup, p).unwrap();
        assert_eq!(gp.jitter(), 0.0);
        // Combined: precision 50 + 50 + 100 = 200, mean (35 + 45 + 80) / 200 = 0.8.
        let one = ExactGp::fit(&[(c, 0.8, 1.0 / 200.0), (Pos::new(6, 3), 0.4, 0.01)], p).unwrap();
        for q in [c, Pos::new(0, 0), Pos::new(5, 4)] {
            let (a, b) = (gp.predict(q), one.predict(q));
            assert!(
                (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
                "{q:?}: {a:?} vs {b:?}"
            );
        }
        let exact = [(c, 0.5, 0.0), (c, 0.5, 0.0), (Pos::new(4, 3), 0.6, 0.0)];
        let gp = ExactGp::fit(&exact, p).unwrap();
        assert!(gp.jitter() > 0.0);
        let (m, v) = gp.predict(c);
        assert!((m - 0.5).abs() < 1e-3 && (0.0..1e-3).contains(&v), "({m}, {v})");
    }

    #[test]
    fn no_samples_give_the_prior_and_bad_input_is_an_error() {
        let p = params(2.0, 0.1, 0.4);
        let g = ExactGp::fit(&[], p).unwrap().predict_grid(3, 3);
        assert!(g.mean.as_slice().iter().all(|&m| (m - 0.4).abs() < 1e-7));
        assert!(g.var.as_slice().iter().all(|&v| (v - 0.1).abs() < 1e-7));
        assert!(matches!(
            ExactGp::fit(&[], params(0.0, 0.1, 0.4)),
            Err(GpError::InvalidParams { .. })
        ));
        assert!(matches!(
            ExactGp::fit(&[(Pos::new(0, 0), 0.5, -1.0)], p),
            Err(GpError::InvalidSample { index: 0, .. })
        ));
        assert!(matches!(
            ExactGp::fit(&[(Pos::new(0, 0), f64::NAN, 0.1)], p),
            Err(GpError::InvalidSample { index: 0, .. })
        ));
    }

    /// The blocked solve crosses block boundaries correctly: a GP with more samples than one
    /// solve block and more cells than one cell block agrees with the per-cell prediction.
    #[test]
    fn blocked_grid_prediction_matches_per_cell() {
        let p = params(2.5, 0.1, 0.5);
        let samples: Vec<Sample> = (0..300)
            .map(|i: i32| {
                let c = Pos::new((i * 7) % 23, (i * 11) % 19);
                (
                    c,
                    0.5 + 0.3 * (f64::from(i) * 0.37).sin(),
                    0.001 + 0.001 * f64::from(i % 5),
                )
            })
            .collect();
        let gp = ExactGp::fit(&samples, p).unwrap();
        let g = gp.predict_grid(23, 19);
        for c in [
            Pos::new(0, 0),
            Pos::new(22, 18),
            Pos::new(11, 9),
            Pos::new(5, 17),
            Pos::new(20, 3),
        ] {
            let (m, v) = gp.predict(c);
            assert!((f64::from(g.mean[c]) - m).abs() < 1e-5, "mean at {c:?}");
            assert!(
                (f64::from(g.var[c]) - v).abs() < 1e-6,
                "var at {c:?}: {} vs {v}",
                g.var[c]
            );
        }
    }

    /// The blocked factorisation equals nalgebra's on a matrix spanning several blocks.
    #[test]
    fn blocked_cholesky_matches_nalgebra() {
        let n = 2 * CHOL_BLOCK + 37;
        let pos: Vec<Pos> = (0..n as i32).map(|i| Pos::new((i * 13) % 41, (i * 7) % 29)).collect();
        let axis = AxisKernel::new(3.0);
        let a = DMatrix::from_fn(n, n, |i, j| {
            let k = axis.at(pos[i].x - pos[j].x) * axis.at(pos[i].y - pos[j].y);
            if i == j {
                k + 0.01
            } else {
                k
            }
        });
        let l = cholesky(a.clone()).unwrap();
        let reference = nalgebra::linalg::Cholesky::new(a.clone()).unwrap().unpack();
        assert!((&l - &reference).amax() < 1e-9, "{}", (&l - &reference).amax());
        assert!((&l * l.transpose() - &a).amax() < 1e-9);
        let mut bad = a;
        bad[(n - 1, n - 1)] = -1.0;
        assert!(cholesky(bad).is_none());
    }
}
