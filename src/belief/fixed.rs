//! A sensor's tables in the belief's fixed point, in the open and under canopy.

use super::footprint::small_reading;
use super::{FIELD_SCALE, LLR_SCALE};
use crate::sensor::Sensor;

/// A sensor's per-offset tables in fixed point, ready to add into a belief.
#[derive(Debug, Clone)]
pub struct FixedSensor {
    pub(super) side: usize,
    pub(super) radius: i32,
    pub(super) precision: Vec<i64>,
    pub(super) precision_f: Vec<f64>,
    /// The magnitude below which a footprint's readings suit [`add_row`]'s vector rounding.
    ///
    /// Readings all below this in magnitude make every product `z · precision_f` in a footprint
    /// small enough for that rounding. It is half the exact bound, so that the rounding of the bound
    /// and of the products cannot matter.
    pub(super) small_reading: f64,
    pub(super) llr_quiet: Vec<i64>,
    pub(super) llr_alarm_minus_quiet: Vec<i64>,
    /// A decoy's ratio of silence in the open, and of an alarm minus silence.
    pub(super) decoy_quiet: Vec<i64>,
    pub(super) decoy_alarm_minus_quiet: Vec<i64>,
    /// Every table again for a cell under canopy.
    pub(super) covered: CoveredTables,
}

/// [`FixedSensor`]'s tables for a cell under canopy.
#[derive(Debug, Clone)]
pub(super) struct CoveredTables {
    pub(super) precision: Vec<i64>,
    pub(super) precision_f: Vec<f64>,
    pub(super) llr_quiet: Vec<i64>,
    pub(super) llr_alarm_minus_quiet: Vec<i64>,
    pub(super) decoy_quiet: Vec<i64>,
    pub(super) decoy_alarm_minus_quiet: Vec<i64>,
}

/// Log-likelihood ratios in fixed point.
fn llr_fixed(v: &[f32]) -> Vec<i64> {
    v.iter().map(|&q| (f64::from(q) * LLR_SCALE).round() as i64).collect()
}

/// `alarm − quiet`, each rounded to fixed point first.
fn llr_step(alarm: &[f32], quiet: &[f32]) -> Vec<i64> {
    llr_fixed(alarm).iter().zip(llr_fixed(quiet)).map(|(a, q)| a - q).collect()
}

/// Precisions in fixed point, as `f64`s holding integers.
fn precision_fixed(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&p| (f64::from(p) * FIELD_SCALE).round()).collect()
}

impl FixedSensor {
    /// Convert a sensor's tables.
    pub fn new(s: &Sensor) -> Self {
        let (alarm, quiet) = s.llrs();
        let precision_f = precision_fixed(s.precisions());
        let c = s.covered();
        let covered_f = precision_fixed(&c.precision);
        let (decoy_alarm, decoy_quiet) = s.open_decoy_llrs();
        Self {
            side: s.side(),
            radius: s.radius,
            precision: precision_f.iter().map(|&p| p as i64).collect(),
            small_reading: small_reading(&precision_f).min(small_reading(&covered_f)),
            precision_f,
            llr_quiet: llr_fixed(quiet),
            llr_alarm_minus_quiet: llr_step(alarm, quiet),
            decoy_quiet: llr_fixed(decoy_quiet),
            decoy_alarm_minus_quiet: llr_step(decoy_alarm, decoy_quiet),
            covered: CoveredTables {
                precision: covered_f.iter().map(|&p| p as i64).collect(),
                precision_f: covered_f,
                llr_quiet: llr_fixed(&c.target_quiet),
                llr_alarm_minus_quiet: llr_step(&c.target_alarm, &c.target_quiet),
                decoy_quiet: llr_fixed(&c.decoy_quiet),
                decoy_alarm_minus_quiet: llr_step(&c.decoy_alarm, &c.decoy_quiet),
            },
        }
    }

    /// Footprint half-width.
    pub fn radius(&self) -> i32 {
        self.radius
    }
}
