//! The `[td]` table: the TD policy's learning parameters and reward weights.
//!
//! [`TdConfig`] holds the step size, discount, trace decay and exploration schedule;
//! [`RewardConfig`] (`[td.reward]`) weighs each term of the reward the agent earns per tick.
//! [`validate`] checks every value and names its key path (`td.alpha`, `td.reward.step`).

use serde::{Deserialize, Serialize};

use super::check::{check_open_low, check_prob, check_range};
use super::ConfigError;

/// TD(λ) learning parameters (`[td]`): SARSA(λ) over the value of each candidate move.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TdConfig {
    /// α: step size of each weight update, per unit of TD error. Default 0.001; >0..=1.
    ///
    /// Features are in [0, 1]; benches/README.md ("Training") records why the default is small.
    pub alpha: f64,
    /// γ: discount per tick. Default 0.95; 0..1 (1 excluded).
    pub gamma: f64,
    /// λ: eligibility-trace decay per tick. Default 0.8; 0..=1.
    pub lambda: f64,
    /// ε: probability of a uniformly random move at tick 0. Default 0.1; 0..=1.
    pub epsilon: f64,
    /// Factor ε is multiplied by every tick the agent acts. Default 0.999; >0..=1.
    pub epsilon_decay: f64,
    /// Floor ε never decays below, a probability. Default 0.01; 0..=epsilon.
    pub epsilon_min: f64,
    /// Eligibility traces: `accumulating` (e ← γλe + ∇q) or `replacing` (e ← max(γλe, φ)).
    ///
    /// Default `accumulating`. The network's traces always accumulate (a gradient has no
    /// natural cap); `replacing` applies to the linear value function.
    pub trace: TraceKind,
    /// Learn online during the run. Default true; false runs the model's weights frozen.
    pub learn: bool,
    /// The value function: `network` (a small neural network over the agent's egocentric,
    /// multi-resolution view of its own maps) or `linear` (weights over 13 hand-made features,
    /// started from the hand prior without a model). Default `network`.
    pub value: ValueKind,
    /// Hidden units of the network value function. Default 32; 1..=64.
    pub hidden: u32,
    /// Ticks a chosen move is held before the agent chooses again (a semi-Markov step: the
    /// held ticks' rewards are one transition). Default 5; 1 chooses every tick; 1..=100. A move
    /// that would leave the grid ends the hold.
    ///
    /// benches/README.md ("Training") records why 5: held moves stop a per-tick chooser's
    /// dithering between near-equal values.
    pub hold: u32,
    /// Reward weights (`[td.reward]`). Default: [`RewardConfig::default`].
    pub reward: RewardConfig,
}

impl Default for TdConfig {
    fn default() -> Self {
        Self {
            alpha: 0.001,
            gamma: 0.95,
            lambda: 0.8,
            epsilon: 0.1,
            epsilon_decay: 0.999,
            epsilon_min: 0.01,
            trace: TraceKind::Accumulating,
            learn: true,
            value: ValueKind::Network,
            hidden: 32,
            hold: 5,
            reward: RewardConfig::default(),
        }
    }
}

/// Which function approximates the value of a move.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ValueKind {
    /// One hidden tanh layer over the egocentric view (`policy::td::inputs`).
    Network,
    /// Linear in 13 hand-made features of the move (`policy::td::linear`).
    Linear,
}

impl ValueKind {
    /// The name in config files.
    pub fn name(self) -> &'static str {
        match self {
            ValueKind::Network => "network",
            ValueKind::Linear => "linear",
        }
    }
}

/// How eligibility traces take in a new feature vector.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TraceKind {
    /// e ← γλ·e + φ.
    Accumulating,
    /// e ← max(γλ·e, φ), elementwise.
    Replacing,
}

/// Weights of the reward terms (`[td.reward]`), each unitless.
///
/// The reward of a tick is `region·r + info·g + confirm·c − boundary·b − step`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Weight of the region term `r`, per tick. Default 0.05; 0..=1000.
    ///
    /// `r` is +1 in a cell its kind is responsible for (+1 more in a tile it owns) and −1 in
    /// another kind's.
    pub region: f64,
    /// Weight of the information term `g`, per nat per footprint cell. Default 2; 0..=1000.
    ///
    /// `g` is the information its own measurement gained (field and target beliefs), divided by
    /// its footprint's cell count.
    pub info: f64,
    /// Weight of the confirmation term `c`, per target its own measurement confirmed.
    ///
    /// Default 20; 0..=1000.
    pub confirm: f64,
    /// Weight of the boundary term `b`, per move that tried to leave the grid.
    ///
    /// Default 0.5; 0..=1000.
    pub boundary: f64,
    /// Cost of every tick. Default 0.01; 0..=1000.
    pub step: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            region: 0.05,
            info: 2.0,
            confirm: 20.0,
            boundary: 0.5,
            step: 0.01,
        }
    }
}

/// Check every `[td]` value.
pub fn validate(t: &TdConfig) -> Result<(), ConfigError> {
    check_open_low("td.alpha", t.alpha, 0.0, 1.0, "0 < α <= 1")?;
    if !(t.gamma.is_finite() && (0.0..1.0).contains(&t.gamma)) {
        return Err(ConfigError::new(
            "td.gamma",
            format!("{} is out of range; allowed 0..1 (1 excluded)", t.gamma),
        ));
    }
    check_prob("td.lambda", t.lambda)?;
    check_prob("td.epsilon", t.epsilon)?;
    check_open_low("td.epsilon_decay", t.epsilon_decay, 0.0, 1.0, "0 < d <= 1")?;
    check_range("td.epsilon_min", t.epsilon_min, 0.0, t.epsilon, "0..=td.epsilon")?;
    check_range("td.hidden", f64::from(t.hidden), 1.0, 64.0, "1..=64")?;
    check_range("td.hold", f64::from(t.hold), 1.0, 100.0, "1..=100")?;
    let r = &t.reward;
    for (key, v) in [
        ("td.reward.region", r.region),
        ("td.reward.info", r.info),
        ("td.reward.confirm", r.confirm),
        ("td.reward.boundary", r.boundary),
        ("td.reward.step", r.step),
    ] {
        check_range(key, v, 0.0, 1000.0, "0..=1000")?;
    }
    Ok(())
}
