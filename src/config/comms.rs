//! The `[comms]` section: the link model every receiver applies.
//!
//! [`CommsConfig`] holds loss, delay, jitter, range and bandwidth; [`BurstConfig`] the optional
//! Gilbert–Elliott burst loss. [`validate_comms`] checks every value and names its key path.

use serde::{Deserialize, Serialize};

use super::check::{check_prob, check_range};
use super::ConfigError;

/// The link model, applied by each receiver.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CommsConfig {
    /// Probability that a receiver misses a message (Bernoulli). Default 0; 0..=1.
    pub loss: f64,
    /// Delay, ticks, on top of the one tick every message takes. Default 0; 0..=1000.
    pub delay: u32,
    /// Extra delay, ticks, uniform in 0..=jitter. Default 0; 0..=1000.
    pub jitter: u32,
    /// Radio range, cells (Euclidean, sender to receiver); 0 = unlimited. Default 0; 0..=100,000.
    pub range: u32,
    /// Bytes a receiver accepts per tick; 0 = unlimited. Default 0.
    pub bandwidth: u64,
    /// Gilbert–Elliott burst loss, per directed link. Default none (no burst loss).
    pub burst: Option<BurstConfig>,
}

impl Default for CommsConfig {
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay: 0,
            jitter: 0,
            range: 0,
            bandwidth: 0,
            burst: None,
        }
    }
}

/// Gilbert–Elliott two-state burst loss (`comms.burst`); every key is required.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BurstConfig {
    /// P(good → bad), probability per message. Required; 0..=1.
    pub enter: f64,
    /// P(bad → good), probability per message. Required; 0..=1.
    pub leave: f64,
    /// Probability that a message is lost in the bad state. Required; 0..=1.
    pub loss: f64,
}

/// Check every `[comms]` value.
pub(super) fn validate_comms(c: &CommsConfig) -> Result<(), ConfigError> {
    check_prob("comms.loss", c.loss)?;
    check_range("comms.delay", f64::from(c.delay), 0.0, 1000.0, "0..=1000")?;
    check_range("comms.jitter", f64::from(c.jitter), 0.0, 1000.0, "0..=1000")?;
    check_range(
        "comms.range",
        f64::from(c.range),
        0.0,
        1e5,
        "0..=100000 (0 = unlimited)",
    )?;
    if let Some(b) = &c.burst {
        check_prob("comms.burst.enter", b.enter)?;
        check_prob("comms.burst.leave", b.leave)?;
        check_prob("comms.burst.loss", b.loss)?;
    }
    Ok(())
}
