//! Statistics for experiment summaries: order statistics, least squares, the t quantile.
//!
//! [`percentile`] and [`median`] are the crate's order statistics (`crate::stats`), re-exported
//! here beside the rest. [`ols`] fits `y = a + b·x` and returns the slope's standard error;
//! [`power_law`] does the same on log–log axes, where the slope is the scaling exponent, with a
//! confidence interval from [`t_quantile`]. The t quantile inverts the t distribution's CDF,
//! computed from the regularised incomplete beta function, by bisection: accurate to about 1e-10,
//! with no table and no dependency.

pub use crate::stats::{median, percentile};

/// An ordinary least-squares line `y = intercept + slope·x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// The slope `b`.
    pub slope: f64,
    /// The intercept `a`.
    pub intercept: f64,
    /// Standard error of the slope; `None` with fewer than 3 points.
    ///
    /// Two points leave no residual degrees of freedom.
    pub slope_se: Option<f64>,
    /// Number of points fitted.
    pub n: usize,
}

impl LineFit {
    /// The two-sided confidence interval of the slope at `level` (e.g. 0.95).
    ///
    /// It comes from the t distribution with `n - 2` degrees of freedom; `None` with fewer than 3
    /// points.
    pub fn slope_ci(&self, level: f64) -> Option<(f64, f64)> {
        let se = self.slope_se?;
        let t = t_quantile(0.5 + level / 2.0, (self.n - 2) as f64)?;
        Some((self.slope - t * se, self.slope + t * se))
    }
}

/// Least-squares fit of `y = a + b·x` over the pairs with both coordinates finite.
///
/// `None` with fewer than 2 such points or when every x is the same.
pub fn ols(points: &[(f64, f64)]) -> Option<LineFit> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let n = p.len();
    // A single distinct x has no slope (rounding in the mean would otherwise fake one).
    if n < 2 || p.iter().all(|q| q.0 == p[0].0) {
        return None;
    }
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n as f64;
    let my = p.iter().map(|q| q.1).sum::<f64>() / n as f64;
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let slope_se = (n > 2).then(|| {
        let sse: f64 = p.iter().map(|q| (q.1 - intercept - slope * q.0).powi(2)).sum();
        (sse / (n - 2) as f64 / sxx).sqrt()
    });
    Some(LineFit {
        slope,
        intercept,
        slope_se,
        n,
    })
}

/// A power law `y = a·x^b` fitted by least squares on `(ln x, ln y)`.
///
/// Only points with both coordinates positive and finite count. The returned line's slope is
/// the exponent `b` and its intercept `ln a`.
pub fn power_law(points: &[(f64, f64)]) -> Option<LineFit> {
    let logs: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    ols(&logs)
}

/// The `p`-quantile of Student's t distribution with `df` degrees of freedom.
///
/// `df` must be positive and may be fractional; `f64::INFINITY` gives the standard normal.
/// `None` for `p` outside (0, 1) or a `df` that is not positive.
pub fn t_quantile(p: f64, df: f64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) || df.is_nan() || df <= 0.0 {
        return None;
    }
    if df.is_infinite() {
        return Some(normal_quantile(p));
    }
    if p == 0.5 {
        return Some(0.0);
    }
    if p < 0.5 {
        return t_quantile(1.0 - p, df).map(|t| -t);
    }
    // Closed forms where they exist, bisection on the CDF otherwise.
    if df == 1.0 {
        return Some((std::f64::consts::PI * (p - 0.5)).tan());
    }
    if df == 2.0 {
        let a = 4.0 * p * (1.0 - p);
        return Some(2.0 * (p - 0.5) * (2.0 / a).sqrt());
    }
    let mut hi = 1.0;
    while t_cdf(hi, df) < p {
        hi *= 2.0;
        if hi > 1e12 {
            return Some(hi);
        }
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi.max(1.0) {
            break;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The CDF of Student's t distribution with `df > 0` degrees of freedom.
pub fn t_cdf(t: f64, df: f64) -> f64 {
    if t.is_nan() {
        return f64::NAN;
    }
    let x = df / (df + t * t);
    let tail = 0.5 * inc_beta(0.5 * df, 0.5, x);
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The standard normal quantile (Acklam's rational approximation, relative error below 1.2e-9).
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    const LOW: f64 = 0.024_25;
    if p < LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - LOW {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, nine coefficients; about 15 significant digits).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x)Γ(1-x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = COEF[0];
    let t = x + G + 0.5;
    for (i, c) in COEF.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised incomplete beta function I_x(a, b), by its continued fraction.
///
/// The fraction is evaluated by the modified Lentz method, using the symmetry
/// I_x(a, b) = 1 − I_{1−x}(b, a) where that converges faster.
fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_fraction(b, a, 1.0 - x) / b
    }
}

fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    const EPS: f64 = 1e-15;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=10_000 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn ols_matches_hand_computed_slope_error_and_interval() {
        // x̄ = 2.5, ȳ = 3.75, Sxx = 5, Sxy = 3.5: b = 0.7, a = 2.0; SSE = 2.3, s² = 1.15,
        // se(b) = sqrt(1.15 / 5); t(0.975, 2) = 4.302653.
        let fit = ols(&[(1.0, 2.0), (2.0, 4.0), (3.0, 5.0), (4.0, 4.0)]).expect("fit");
        assert!(close(fit.slope, 0.7, 1e-12));
        assert!(close(fit.intercept, 2.0, 1e-12));
        let se = fit.slope_se.expect("se");
        assert!(close(se, 0.23f64.sqrt(), 1e-12));
        let (lo, hi) = fit.slope_ci(0.95).expect("ci");
        let half = 4.302_652_729_911_275 * 0.23f64.sqrt();
        assert!(close(lo, 0.7 - half, 1e-9) && close(hi, 0.7 + half, 1e-9), "{lo} {hi}");
        // Two points: a line, no interval.
        let two = ols(&[(0.0, 1.0), (1.0, 3.0)]).expect("fit");
        assert!(close(two.slope, 2.0, 1e-12) && two.slope_ci(0.95).is_none());
        assert!(ols(&[(1.0, 1.0), (1.0, 2.0)]).is_none(), "no spread in x");
        // One team size (a sweep over mixes of 12 agents): no exponent, however many runs.
        let one_size: Vec<(f64, f64)> = (0..70).map(|i| (12.0, 80.0 + f64::from(i))).collect();
        assert!(power_law(&one_size).is_none());
        assert!(ols(&[(1.0, 1.0)]).is_none());
    }

    #[test]
    fn power_law_recovers_an_exact_exponent() {
        let pts: Vec<(f64, f64)> = [1.0f64, 2.0, 4.0, 8.0, 16.0]
            .iter()
            .map(|&x| (x, 3.0 * x.powf(-0.75)))
            .collect();
        let fit = power_law(&pts).expect("fit");
        assert!(close(fit.slope, -0.75, 1e-12));
        assert!(close(fit.intercept.exp(), 3.0, 1e-12));
        assert!(fit.slope_se.unwrap_or(1.0) < 1e-12);
        // Non-positive values are left out.
        assert_eq!(power_law(&[(0.0, 1.0), (1.0, 1.0), (2.0, 2.0)]).map(|f| f.n), Some(2));
    }

    #[test]
    fn t_quantiles_match_tables() {
        let cases = [
            (0.975, 1.0, 12.706_204_736),
            (0.975, 2.0, 4.302_652_730),
            (0.975, 3.0, 3.182_446_305),
            (0.975, 5.0, 2.570_581_836),
            (0.975, 10.0, 2.228_138_852),
            (0.975, 30.0, 2.042_272_456),
            (0.95, 5.0, 2.015_048_373),
            (0.995, 30.0, 2.749_995_654),
            (0.9, 1000.0, 1.282_398_7),
            (0.975, f64::INFINITY, 1.959_963_985),
        ];
        for (p, df, want) in cases {
            let got = t_quantile(p, df).expect("quantile");
            assert!(close(got, want, 1e-7), "t({p}, {df}) = {got}, want {want}");
            let neg = t_quantile(1.0 - p, df).expect("quantile");
            assert!(close(neg, -want, 1e-7), "symmetry at ({p}, {df})");
        }
        assert!(close(t_quantile(0.975, 1e7).unwrap_or(0.0), 1.959_964, 1e-5));
        assert_eq!(t_quantile(0.5, 4.0), Some(0.0));
        assert_eq!(t_quantile(1.0, 4.0), None);
        assert_eq!(t_quantile(0.9, 0.0), None);
    }

    #[test]
    fn t_cdf_inverts_the_quantile() {
        for df in [1.5, 4.0, 17.0] {
            for p in [0.6, 0.9, 0.99] {
                let t = t_quantile(p, df).expect("quantile");
                assert!(close(t_cdf(t, df), p, 1e-10), "df {df} p {p}");
            }
        }
    }
}
