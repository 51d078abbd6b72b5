//! Order statistics: the percentiles and medians of samples, one rule for every summary.
//!
//! [`percentile`] interpolates linearly between order statistics (the "type 7" rule of R and
//! NumPy's default), so [`median`] of an even-sized sample is the mean of the middle two.
//! [`percentile_of_sorted`] is the same rule on a sample already sorted, for callers that need
//! several quantiles of one sample (a box plot's quartiles) or the sorted values themselves.

/// The `p`-quantile (`p` in 0..=1) of `values`, interpolated between order statistics.
///
/// `None` for an empty sample or a `p` outside 0..=1. Non-finite values are ignored.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    if !(0.0..=1.0).contains(&p) {
        return None;
    }
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    percentile_of_sorted(&v, p)
}

/// The median of `values` (non-finite values ignored); `None` for an empty sample.
pub fn median(values: &[f64]) -> Option<f64> {
    percentile(values, 0.5)
}

/// The `p`-quantile of `sorted`, finite values in ascending order, by [`percentile`]'s rule.
///
/// `None` for an empty sample or a `p` outside 0..=1.
pub fn percentile_of_sorted(sorted: &[f64], p: f64) -> Option<f64> {
    debug_assert!(
        sorted.windows(2).all(|w| w[0] <= w[1]) && sorted.iter().all(|x| x.is_finite()),
        "percentile_of_sorted needs finite values in ascending order"
    );
    if !(0.0..=1.0).contains(&p) || sorted.is_empty() {
        return None;
    }
    let h = p * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn median_and_percentiles_interpolate_between_order_statistics() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[f64::NAN, 5.0]), Some(5.0));
        let v = [10.0, 20.0, 30.0, 40.0, 50.0];
        assert_eq!(percentile(&v, 0.0), Some(10.0));
        assert_eq!(percentile(&v, 1.0), Some(50.0));
        assert_eq!(percentile(&v, 0.25), Some(20.0));
        // h = 0.9 · 4 = 3.6: 40 + 0.6 · 10.
        assert!(close(percentile(&v, 0.9).unwrap_or(0.0), 46.0, 1e-12));
        // h = 0.1 · 3 = 0.3 on [1, 2, 3, 4].
        assert!(close(percentile(&[4.0, 3.0, 2.0, 1.0], 0.1).unwrap_or(0.0), 1.3, 1e-12));
        assert_eq!(percentile(&v, 1.5), None);
        assert_eq!(percentile(&[7.0], 0.9), Some(7.0));
    }

    #[test]
    fn sorted_percentiles_follow_the_same_rule() {
        let v = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0];
        for p in [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0] {
            assert_eq!(percentile_of_sorted(&v, p), percentile(&v, p), "p = {p}");
        }
        assert_eq!(percentile_of_sorted(&[], 0.5), None);
        assert_eq!(percentile_of_sorted(&v, -0.1), None);
    }
}
