//! Map error: how far a predicted field is from the truth (for the report only).

use crate::grid::Grid;

/// Error of a predicted field against the truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapError {
    /// KL divergence of the normalised truth to the normalised prediction, nats.
    pub kl: f64,
    /// Root-mean-square error of the prediction, field units.
    pub rmse: f64,
}

/// KL(truth ‖ prediction) of both normalised to sum 1, and the RMSE.
///
/// Predictions are clipped below at 1e-6. Only the report calls this: agents never see the truth.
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
