//! The `[belief]` and `[decompose]` sections: an agent's maps and how often it recomputes them.
//!
//! [`BeliefConfig`] sets the belief's prior and the predicted map's smoothing; [`DecomposeConfig`]
//! the responsible map's tiles and refresh period. [`validate_belief`] and [`validate_decompose`]
//! check every value and name its key path.

use serde::{Deserialize, Serialize};

use super::check::{check_open_low, check_prob, check_range};
use super::world::WorldConfig;
use super::ConfigError;

/// Belief model parameters (`[belief]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BeliefConfig {
    /// Posterior probability at which a target is marked. Default 0.99; 0.5..1 (1 excluded).
    pub confirm: f64,
    /// Prior probability that a cell holds a target; 0 = targets / cells. Default 0; 0..0.5.
    pub target_prior: f64,
    /// Prior mean of the field with `prior = "empty"`, in field units. Default 0.5; 0..=1.
    pub prior_mean: f64,
    /// Prior variance of the field with `prior = "empty"`, in field units squared.
    ///
    /// Default 1/12 (a uniform on [0, 1]); >0..=10.
    pub prior_var: f64,
    /// Length scale of the predicted map's smoothing kernel, cells. Default 2.0; 0.3..=64.
    pub length_scale: f64,
}

impl Default for BeliefConfig {
    fn default() -> Self {
        Self {
            confirm: 0.99,
            target_prior: 0.0,
            prior_mean: 0.5,
            prior_var: 1.0 / 12.0,
            length_scale: 2.0,
        }
    }
}

/// Responsible-map parameters (`[decompose]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DecomposeConfig {
    /// Tile edge, cells. Default 8; 1..=256.
    pub tile: usize,
    /// Ticks between recomputations of an agent's predicted and responsible maps.
    ///
    /// Default 10; 1..=10,000. Agent `i` refreshes at the ticks `≡ i (mod every)`, so a team's
    /// refreshes spread evenly over the ticks.
    pub every: u32,
    /// γ, the exponent of the predicted field that weighs information. Unitless. Default 2; 0..=8.
    ///
    /// Likely areas are worth more the larger it is.
    pub focus: f64,
}

impl Default for DecomposeConfig {
    fn default() -> Self {
        Self {
            tile: 8,
            every: 10,
            focus: 2.0,
        }
    }
}

/// Check every `[belief]` value.
pub(super) fn validate_belief(b: &BeliefConfig) -> Result<(), ConfigError> {
    if !(b.confirm.is_finite() && b.confirm >= 0.5 && b.confirm < 1.0) {
        return Err(ConfigError::new(
            "belief.confirm",
            format!("{} is out of range; allowed 0.5..1 (1 excluded)", b.confirm),
        ));
    }
    if !(b.target_prior.is_finite() && (0.0..0.5).contains(&b.target_prior)) {
        return Err(ConfigError::new(
            "belief.target_prior",
            format!(
                "{} is out of range; allowed 0..0.5 (0 = targets / cells)",
                b.target_prior
            ),
        ));
    }
    check_prob("belief.prior_mean", b.prior_mean)?;
    check_open_low("belief.prior_var", b.prior_var, 0.0, 10.0, "0 < v <= 10")?;
    check_range("belief.length_scale", b.length_scale, 0.3, 64.0, "0.3..=64")?;
    Ok(())
}

/// Check every `[decompose]` value; the tile fits the grid.
pub(super) fn validate_decompose(d: &DecomposeConfig, w: &WorldConfig) -> Result<(), ConfigError> {
    let max_tile = w.width.max(w.height).min(256) as f64;
    check_range(
        "decompose.tile",
        d.tile as f64,
        1.0,
        max_tile,
        "1..=min(256, grid side)",
    )?;
    check_range("decompose.every", f64::from(d.every), 1.0, 1e4, "1..=10000")?;
    check_range("decompose.focus", d.focus, 0.0, 8.0, "0..=8")?;
    Ok(())
}
