//! Exact Gaussian-process regression of the field.
//!
//! It is the reference the fast predicted map ([`crate::belief::Belief::predict`]) is measured
//! against.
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
    /// `ℓ = 2` cells (the belief's default length scale), and the flat prior of an empty map.
    ///
    /// That prior has mean 0.5 and variance 1/12.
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

    /// The jitter that had to be added to the diagonal for the factorisation to succeed.
    ///
    /// It is 0 if none was needed.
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

    /// Predictive mean only (the variance grid is filled with `σf²`): `n·m` work instead of `n²·m`.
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

/// Cholesky factorisation `A = L Lᵀ` of a symmetric positive-definite matrix.
///
/// Only the lower triangle is read; `None` if it is not positive definite. Right-looking and
/// blocked: each diagonal block is factored by [`nalgebra::linalg::Cholesky`], the panel below it
/// solved against that factor, and the trailing matrix updated with matrix products (`gemm`), which
/// is where the `n³/3` flops go; nalgebra's own factorisation is unblocked, and slower on thousands
/// of samples (benches/README.md, "The model"). The returned factor's upper triangle is zero.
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

/// The readings of a measurement as GP samples, with the noise the fast map gives them.
///
/// Each sample is a cell of the footprint, its reading, and its noise variance: the inverse of the
/// reading's precision, `σ0²/w` on open ground and `σ0²/(w·(1 − occlusion))` for a cell
/// `covered(j, cell)` says is under canopy (`j` is the cell's place in the footprint, row-major),
/// as the sensor's covered tables give it to a belief.
pub fn samples_from_measurement(sensor: &Sensor, m: &Measurement, covered: impl Fn(usize, Pos) -> bool) -> Vec<Sample> {
    let (open, under) = (sensor.precisions(), &sensor.covered().precision);
    m.rect
        .cells()
        .zip(&m.readings)
        .enumerate()
        .map(|(j, (c, &z))| {
            let o = sensor.offset_index(m.pos, c);
            let lam = f64::from(if covered(j, c) { under[o] } else { open[o] });
            (c, f64::from(z), 1.0 / lam)
        })
        .collect()
}

#[cfg(test)]
mod tests;
