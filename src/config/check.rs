//! The range checks every section shares: a value, its key path and the range allowed there.

use super::ConfigError;

/// `v` in `lo..=hi`, else an error at `path` stating `allowed`.
pub(super) fn check_range(path: &str, v: f64, lo: f64, hi: f64, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            path,
            format!("{v} is out of range; allowed {allowed}"),
        ))
    }
}

/// `v` in `lo..=hi` with `lo` excluded, else an error at `path` stating `allowed`.
pub(super) fn check_open_low(path: &str, v: f64, lo: f64, hi: f64, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v > lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            path,
            format!("{v} is out of range; allowed {allowed}"),
        ))
    }
}

/// `v` a probability, in `0..=1`.
pub(super) fn check_prob(path: &str, v: f64) -> Result<(), ConfigError> {
    check_range(path, v, 0.0, 1.0, "0..=1")
}
