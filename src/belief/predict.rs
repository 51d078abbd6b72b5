//! The predicted map: readings' information and precision smoothed by a Gaussian kernel.
//!
//! A cheap stand-in for Gaussian-process regression ([`crate::gp`] is the exact reference):
//! [`Belief::predict`] smooths the readings' information and precision with a [`Smoother`] and adds
//! the prior; [`Belief::predict_window`] recomputes only a window, bit-identical to the whole.

use super::*;

/// A predicted map: mean and variance per cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    /// Predicted field mean.
    pub mean: Grid<f32>,
    /// Predicted variance.
    pub var: Grid<f32>,
}

impl Belief {
    /// The predicted map, a kernel-regression stand-in for a Gaussian process.
    ///
    /// Readings' information and precision are smoothed with a Gaussian of std `length_scale` and
    /// added to the prior.
    pub fn predict(&self, smoother: &Smoother, scratch: &mut PredictScratch) -> Predicted {
        let mut out = Predicted {
            mean: Grid::filled(self.width, self.height, 0.0),
            var: Grid::filled(self.width, self.height, 0.0),
        };
        self.predict_into(smoother, scratch, &mut out);
        out
    }

    /// [`Belief::predict`] into an existing map, reusing its buffers.
    ///
    /// A refresh then allocates nothing: on large grids fresh buffers cost more in page faults than
    /// the arithmetic.
    pub fn predict_into(&self, smoother: &Smoother, scratch: &mut PredictScratch, out: &mut Predicted) {
        self.predict_window(smoother, scratch, out, Rect::full(self.width, self.height));
    }

    /// [`Belief::predict_into`] of the cells in `win` only.
    ///
    /// Each is bit-identical to what the whole-map prediction gives there, and cells outside `win`
    /// are left as they are. The readings within the smoother's radius of `win` are read, nothing
    /// else. A refresh after a change confined to a window `d` recomputes `d` grown by
    /// `Smoother::radius`.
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

    /// Leave-one-cell-out cross-validation error of [`Belief::predict`] with `smoother`.
    ///
    /// It is computed from the belief's own readings (never the truth): at every cell `i` with
    /// readings, the prediction from all other cells' readings,
    /// `(Λ0μ0 + S_η − η_i) / (Λ0 + S_Λ − Λ_i)`, is compared with the cell's own reading mean
    /// `η_i/Λ_i`; squared errors are weighted by `1 / (1/Λ_i + 1/Λ0)`, the inverse of the error's
    /// expected variance, and averaged. Lower is better. Cost: one [`Belief::predict`]. `None` when
    /// no cell has readings.
    pub fn loo_error(&self, smoother: &Smoother, scratch: &mut PredictScratch) -> Option<f64> {
        self.load_readings(scratch);
        self.loo_loaded(smoother, scratch)
    }

    /// The smoother, among std `candidates` (cells), with the lowest [`Belief::loo_error`].
    ///
    /// This is the predicted map's length scale chosen by the agent from its own data. Ties and a
    /// belief without readings give the first candidate; an empty list gives `Smoother::default`.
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

    /// Readings' precision and information per cell, in `f32`.
    ///
    /// They go into `scratch.prec` and `scratch.info`.
    fn load_readings(&self, scratch: &mut PredictScratch) {
        self.load_window(scratch, Rect::full(self.width, self.height));
    }

    /// [`Belief::load_readings`] of the cells in `win` only.
    ///
    /// The rest of the scratch is left as it is.
    pub(super) fn load_window(&self, scratch: &mut PredictScratch, win: Rect) {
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
}

/// The predicted map's smoothing kernel.
#[derive(Debug, Clone)]
pub struct Smoother {
    kernel: Kernel1d,
    length_scale: f64,
}

/// Length scales (cells) that [`Belief::select_smoother`] is meant to choose from.
///
/// They go in √2 steps from 0.5 to 4 cells.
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

crate::avx2_dispatch! {
    /// [`Belief::load_window`], compiled for AVX2 too.
    pub(super) fn load_window(b: &Belief, scratch: &mut PredictScratch, win: Rect) {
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
