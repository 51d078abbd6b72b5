//! The parameters of the negotiation: the `[ownership]` keys an agent works with.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Parameters of the ownership negotiation (the `[ownership]` table of the scenario).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OwnershipParams {
    /// Most tiles an agent prices per round (its best ones).
    ///
    /// A claim set holds at most this many tiles, which bounds the message size at 9 bytes per
    /// tile or fewer (bincode, varint tile index). Default 64; 1..=4096.
    pub max_bids: usize,
    /// Bundle capacity: most tiles one agent may own.
    ///
    /// 0 = automatic, ceil(tiles of its kind / live agents of its kind), which spreads the tiles
    /// evenly. Default 0; 0..=4096.
    pub bundle: usize,
    /// Time-to-live of a peer's claims, ticks.
    ///
    /// A peer whose latest claim set is older than this is dropped and its tiles freed.
    /// Default 30; 1..=1,000,000.
    pub ttl: u64,
    /// Travel-time horizon, ticks: a tile this many ticks away bids half its value.
    ///
    /// See [`compute_bids`](super::compute_bids). Default 50; >0..=1,000,000.
    pub horizon: f64,
    /// Hysteresis: a tile another agent holds is taken only with a bid `1 + margin` times its.
    ///
    /// Default 1 (twice the bid); 0..=10.
    pub margin: f64,
    /// Ticks a new claim stands before its claimant counts the tile as owned.
    ///
    /// Long enough for a peer that holds the tile, and missed that it was taken, to object (see
    /// [`Ownership::take_defence`](super::Ownership::take_defence)); the agent adds twice the link's configured delay and jitter.
    /// Default 8; 0..=1000.
    pub confirm: u64,
    /// The link's configured one-way latency bound, ticks (delay plus jitter); not a config key.
    ///
    /// A peer's claims made sooner than this after a claim of this agent cannot have heard of it,
    /// so they are no challenge.
    #[serde(skip)]
    pub latency: u64,
}

impl Default for OwnershipParams {
    fn default() -> Self {
        Self {
            max_bids: 64,
            bundle: 0,
            ttl: 30,
            horizon: 50.0,
            margin: 1.0,
            confirm: 8,
            latency: 0,
        }
    }
}

impl From<&crate::config::OwnershipConfig> for OwnershipParams {
    fn from(c: &crate::config::OwnershipConfig) -> Self {
        Self {
            max_bids: c.max_bids,
            bundle: c.bundle,
            ttl: c.ttl,
            horizon: c.horizon,
            margin: c.margin,
            confirm: c.confirm,
            latency: 0,
        }
    }
}

impl OwnershipParams {
    /// Check every field against its allowed range; errors name the key under `ownership.`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let err = |key: &str, allowed: &str, v: String| ConfigError {
            path: format!("ownership.{key}"),
            message: format!("{v} is out of range; allowed {allowed}"),
        };
        if !(1..=4096).contains(&self.max_bids) {
            return Err(err("max_bids", "1..=4096", self.max_bids.to_string()));
        }
        if self.bundle > 4096 {
            return Err(err("bundle", "0..=4096", self.bundle.to_string()));
        }
        if !(1..=1_000_000).contains(&self.ttl) {
            return Err(err("ttl", "1..=1000000", self.ttl.to_string()));
        }
        if !(self.horizon > 0.0 && self.horizon <= 1e6) {
            return Err(err("horizon", ">0..=1000000", self.horizon.to_string()));
        }
        if !(0.0..=10.0).contains(&self.margin) {
            return Err(err("margin", "0..=10", self.margin.to_string()));
        }
        if self.confirm > 1000 {
            return Err(err("confirm", "0..=1000", self.confirm.to_string()));
        }
        Ok(())
    }
}

