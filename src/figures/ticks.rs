//! Axis ticks and number formatting.
//!
//! [`AxisSpec`] picks 1-2-5 ticks on linear axes and decades (or mantissas) on logarithmic ones,
//! and labels them in few digits.

use super::canvas::{text_width, Axis};

/// One axis in plot space: linear values, or `log10` of the values for a log axis.
#[derive(Debug, Clone)]
pub(super) struct AxisSpec {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) log: bool,
    pub(super) major: Vec<f64>,
    pub(super) minor: Vec<f64>,
    /// Tick step of a linear axis, for choosing decimals.
    pub(super) step: f64,
}

impl AxisSpec {
    /// A linear axis over `[lo, hi]` (`lo < hi`) with about `target` ticks at 1-2-5 steps.
    pub(super) fn linear(lo: f64, hi: f64, target: usize) -> Self {
        Self::linear_min_step(lo, hi, target, 0.0)
    }

    /// Like [`AxisSpec::linear`], with ticks at least `min_step` apart (1 for cell axes).
    pub(super) fn linear_min_step(lo: f64, hi: f64, target: usize, min_step: f64) -> Self {
        let step = nice_step((hi - lo) / target.max(1) as f64).max(min_step);
        let mut major = Vec::new();
        let mut k = (lo / step).ceil();
        while k * step <= hi + step * 1e-9 && major.len() < 100 {
            major.push(k * step);
            k += 1.0;
        }
        AxisSpec {
            lo,
            hi,
            log: false,
            major,
            minor: Vec::new(),
            step,
        }
    }

    /// A logarithmic axis over values `[lo, hi]` (`0 < lo < hi`), with ticks at decades.
    ///
    /// A range of too few decades gets 1-2-5 or 1…9 mantissas instead.
    pub(super) fn log(lo: f64, hi: f64) -> Self {
        let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo {
            (lo, hi)
        } else {
            (1.0, 10.0)
        };
        let (llo, lhi) = (lo.log10(), hi.log10());
        let inside = |v: f64| v >= llo - 1e-9 && v <= lhi + 1e-9;
        let (d0, d1) = (llo.floor() as i32, lhi.ceil() as i32);
        let with_mantissas = |ms: &[f64]| -> Vec<f64> {
            (d0..=d1)
                .flat_map(|d| ms.iter().map(move |m| m.log10() + f64::from(d)))
                .filter(|&v| inside(v))
                .collect()
        };
        let decades = with_mantissas(&[1.0]);
        let (mut major, mut minor) = if decades.len() > 10 {
            // Many decades: label every `stride`-th (a 1-2-5 step), light lines at the others
            // while they are few enough to stay light.
            let stride = nice_step(decades.len() as f64 / 8.0).max(1.0).round() as i64;
            let (major, others): (Vec<f64>, Vec<f64>) =
                decades.iter().partition(|d| (d.round() as i64).rem_euclid(stride) == 0);
            (major, if decades.len() <= 60 { others } else { Vec::new() })
        } else {
            (decades, with_mantissas(&[2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]))
        };
        if major.len() < 3 {
            major = with_mantissas(&[1.0, 2.0, 5.0]);
            minor = with_mantissas(&[3.0, 4.0, 6.0, 7.0, 8.0, 9.0]);
        }
        if major.len() < 3 {
            major = with_mantissas(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            minor.clear();
        }
        if major.len() < 2 {
            // Less than a factor of ~1.1: plain linear ticks on the values, placed in log space.
            let lin = AxisSpec::linear(lo, hi, 4);
            major = lin.major.iter().map(|v| v.log10()).collect();
            minor.clear();
        }
        AxisSpec {
            lo: llo,
            hi: lhi,
            log: true,
            major,
            minor,
            step: 0.0,
        }
    }

    /// A linear or log axis over data values `[min, max]`, padded by `pad` of the span per side.
    ///
    /// A zero span and no data get a range of their own.
    pub(super) fn for_data(extent: Option<(f64, f64)>, pad: f64, log: bool, target: usize) -> Self {
        if log {
            let (lo, hi) = match extent {
                Some((a, b)) if a > 0.0 && b > 0.0 => (a.log10(), b.log10()),
                _ => (0.0, 1.0),
            };
            let (lo, hi) = if hi - lo < 1e-9 {
                (lo - 0.5, hi + 0.5)
            } else {
                (lo - pad * (hi - lo), hi + pad * (hi - lo))
            };
            // Keep 10^lo and 10^hi normal, non-zero floats.
            let (lo, hi) = (lo.max(-300.0), hi.min(300.0));
            AxisSpec::log(10f64.powf(lo), 10f64.powf(hi.max(lo + 1e-6)))
        } else {
            let (lo, hi) = extent.unwrap_or((0.0, 1.0));
            let (lo, hi) = if hi - lo <= f64::EPSILON * lo.abs().max(hi.abs()).max(1e-300) {
                let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                (lo - d, hi + d)
            } else {
                (lo - pad * (hi - lo), hi + pad * (hi - lo))
            };
            AxisSpec::linear(lo, hi, target)
        }
    }

    /// The plotters coordinate with these ticks.
    pub(super) fn coord(&self) -> Axis {
        Axis {
            lo: self.lo,
            hi: self.hi,
            major: self.major.clone(),
            minor: self.minor.clone(),
        }
    }

    /// Plot-space position of data value `v`, if it can be drawn on this axis.
    pub(super) fn to_plot(&self, v: f64) -> Option<f64> {
        if !v.is_finite() {
            None
        } else if self.log {
            (v > 0.0).then(|| v.log10())
        } else {
            Some(v)
        }
    }

    /// Tick label for plot-space position `v`.
    pub(super) fn label(&self, v: f64) -> String {
        if self.log {
            fmt_num(10f64.powf(v))
        } else {
            fmt_tick(v, self.step)
        }
    }

    /// Widest tick label, in pixels at `size`.
    pub(super) fn max_label_width(&self, size: f64) -> u32 {
        self.major
            .iter()
            .map(|&v| text_width(&self.label(v), size))
            .max()
            .unwrap_or(0)
    }
}

/// The 1-2-5 × 10^k step nearest above `raw`.
fn nice_step(raw: f64) -> f64 {
    if !raw.is_finite() || raw <= 0.0 {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// A tick label on a linear axis with step `step`, with as many decimals as the step needs.
///
/// Very large or small magnitudes are written in scientific notation.
pub(super) fn fmt_tick(v: f64, step: f64) -> String {
    if v.abs() < step * 1e-6 {
        return "0".to_string();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci(v);
    }
    // Steps are 1, 2 or 5 × 10^k, so this many decimals shows every tick exactly.
    let decimals = if step >= 1.0 {
        0
    } else {
        ((-step.log10() - 1e-9).ceil() as usize).min(8)
    };
    format!("{v:.decimals$}")
}

/// A number in at most four significant digits, scientific outside `[1e-3, 1e5)`.
pub(super) fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci(v);
    }
    let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Scientific notation with a trimmed mantissa: `1e5`, `2.5e-4`.
fn fmt_sci(v: f64) -> String {
    let s = format!("{v:.2e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            format!("{m}e{e}")
        }
        None => s,
    }
}

/// Smallest and largest of the values, if any.
pub(super) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}
