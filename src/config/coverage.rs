//! The `[ergodic]` and `[hedac]` sections: the coverage policies' parameters.
//!
//! Both spread their effort over a [`TargetDensity`]; [`ErgodicConfig`] adds the spectrum's size
//! and how kinds share it ([`ErgodicBands`]), [`HedacConfig`] the heat equation's solver.
//! [`validate_coverage_policies`] checks every value and names its key path.

use serde::{Deserialize, Serialize};

use super::check::{check_open_low, check_prob, check_range};
use super::ConfigError;

/// What the coverage policies (`ergodic`, `hedac`) spread their effort over.
///
/// A density built from the agent's own maps, normalised to sum 1, recomputed whenever the maps
/// are refreshed.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TargetDensity {
    /// The agent's own kind's information-gain rate, from its responsible map.
    ///
    /// Field information weighted by the predicted field, plus target-detection information.
    Gain,
    /// Predicted mean × predicted variance: likely and still uncertain.
    Uncertainty,
}

/// How the `ergodic` policy shares the spectrum among kinds.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ErgodicBands {
    /// Each kind works on the wavenumbers its footprint resolves and no broader kind's does.
    ///
    /// After Sartoretti, Rao & Choset; the rest of the spectrum is damped by `leak`.
    Kind,
    /// Every agent works on every coefficient (plain Mathew & Mezić).
    All,
}

/// Spectral multiscale coverage (`policy = "ergodic"`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ErgodicConfig {
    /// Cosine coefficients per axis, K: K×K in all, at most the grid side along each axis.
    ///
    /// A count. Default 20; 2..=64.
    pub coefficients: usize,
    /// Frequency bands: `kind` (by footprint) or `all`. Default `all`.
    ///
    /// benches/README.md ("Policies") compares the two.
    pub bands: ErgodicBands,
    /// Weight of the coefficients outside an agent's band, with `bands = "kind"`. Unitless.
    ///
    /// Default 0.1; 0..=1.
    pub leak: f64,
    /// The target distribution: `gain` or `uncertainty`. Default `gain`.
    pub target: TargetDensity,
}

impl Default for ErgodicConfig {
    fn default() -> Self {
        Self {
            coefficients: 20,
            bands: ErgodicBands::All,
            leak: 0.1,
            target: TargetDensity::Gain,
        }
    }
}

/// Heat-equation-driven area coverage (`policy = "hedac"`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HedacConfig {
    /// α in (α − Δ)u = s, per cell²: a source's potential falls off over about 1/√α cells.
    ///
    /// Default 0.05 (about 4.5 cells); >0..=100.
    pub alpha: f64,
    /// Gauss–Seidel sweeps per tick, warm-started from the last tick's potential.
    ///
    /// Default 4; 1..=1000.
    pub iterations: u32,
    /// Longest side of the grid the potential is solved on, cells. Default 64; 8..=4096.
    ///
    /// Larger worlds are binned into square blocks to fit.
    pub resolution: usize,
    /// The target distribution: `gain` or `uncertainty`. Default `gain`.
    pub target: TargetDensity,
}

impl Default for HedacConfig {
    fn default() -> Self {
        Self {
            alpha: 0.05,
            iterations: 4,
            resolution: 64,
            target: TargetDensity::Gain,
        }
    }
}

/// Check every `[ergodic]` and `[hedac]` value.
pub(super) fn validate_coverage_policies(e: &ErgodicConfig, h: &HedacConfig) -> Result<(), ConfigError> {
    check_range("ergodic.coefficients", e.coefficients as f64, 2.0, 64.0, "2..=64")?;
    check_prob("ergodic.leak", e.leak)?;
    check_open_low("hedac.alpha", h.alpha, 0.0, 100.0, "0 < α <= 100")?;
    check_range("hedac.iterations", f64::from(h.iterations), 1.0, 1000.0, "1..=1000")?;
    check_range("hedac.resolution", h.resolution as f64, 8.0, 4096.0, "8..=4096")?;
    Ok(())
}
