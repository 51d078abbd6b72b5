//! The `[consensus]` and `[ownership]` sections: repair of the common map, and tile negotiation.
//!
//! [`ConsensusConfig`] bounds digests, history and retransmission; [`OwnershipConfig`] the
//! auction over tiles of the responsible map. [`validate_consensus`] and [`validate_ownership`]
//! check every value and name its key path.

use serde::{Deserialize, Serialize};

use super::check::{check_open_low, check_range};
use super::ConfigError;

/// Consensus parameters (`[consensus]`): repair of the common map.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ConsensusConfig {
    /// Repair lost observations by digests and retransmission from a bounded history. Default true.
    pub repair: bool,
    /// Ticks between an agent's digests. Default 5; 1..=10,000.
    pub digest_every: u32,
    /// Own observations each agent keeps for retransmission, a count. Default 512; 0..=100,000.
    pub history: usize,
    /// Observations an agent retransmits per tick, at most. Default 16; 1..=1,000.
    pub budget: usize,
    /// Ticks before the same observation may be retransmitted again. Default 8; 1..=10,000.
    pub resend_after: u64,
    /// Send a conservative summary of observations that fell out of the history. Default true.
    ///
    /// Where a peer lacks such observations, it gets their covariance intersection instead.
    pub summary: bool,
}

/// Region ownership (`[ownership]`): tiles of the responsible map negotiated within each kind.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OwnershipConfig {
    /// Negotiate tile owners. Default false.
    pub enabled: bool,
    /// Ticks between an agent's bid broadcasts. Default 5; 1..=10,000.
    pub bid_every: u32,
    /// Most tiles an agent bids on (its best ones). Default 64; 1..=4096.
    pub max_bids: usize,
    /// Most tiles one agent may own; 0 = tiles bid on / agents bidding, rounded up.
    ///
    /// Default 0; 0..=4096.
    pub bundle: usize,
    /// Ticks after which a silent peer's claims lapse and its tiles are re-negotiated.
    ///
    /// Default 30; 1..=1,000,000.
    pub ttl: u64,
    /// Travel-time horizon, ticks: a tile this far away bids half its value.
    ///
    /// Default 50; >0..=1,000,000.
    pub horizon: f64,
    /// Hysteresis: a tile another agent holds is taken only with a bid `1 + margin` times its,
    /// and a held tile ranks `1 + margin` times its bid in its holder's bundle.
    ///
    /// Default 1 (twice the bid); 0..=10.
    pub margin: f64,
    /// Ticks a new claim stands before its claimant counts the tile as owned, so that a peer
    /// holding it can object; agents add twice `comms.delay + comms.jitter`. Default 8; 0..=1000.
    pub confirm: u64,
}

impl Default for OwnershipConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            bid_every: 5,
            max_bids: 64,
            bundle: 0,
            ttl: 30,
            horizon: 50.0,
            margin: 1.0,
            confirm: 8,
        }
    }
}

impl Default for ConsensusConfig {
    fn default() -> Self {
        Self {
            repair: true,
            digest_every: 5,
            history: 512,
            budget: 16,
            resend_after: 8,
            summary: true,
        }
    }
}

/// Check every `[consensus]` value.
pub(super) fn validate_consensus(cs: &ConsensusConfig) -> Result<(), ConfigError> {
    check_range(
        "consensus.digest_every",
        f64::from(cs.digest_every),
        1.0,
        1e4,
        "1..=10000",
    )?;
    check_range("consensus.history", cs.history as f64, 0.0, 1e5, "0..=100000")?;
    check_range("consensus.budget", cs.budget as f64, 1.0, 1e3, "1..=1000")?;
    check_range("consensus.resend_after", cs.resend_after as f64, 1.0, 1e4, "1..=10000")?;
    Ok(())
}

/// Check every `[ownership]` value.
pub(super) fn validate_ownership(o: &OwnershipConfig) -> Result<(), ConfigError> {
    check_range("ownership.bid_every", f64::from(o.bid_every), 1.0, 1e4, "1..=10000")?;
    check_range("ownership.max_bids", o.max_bids as f64, 1.0, 4096.0, "1..=4096")?;
    check_range("ownership.bundle", o.bundle as f64, 0.0, 4096.0, "0..=4096")?;
    check_range("ownership.ttl", o.ttl as f64, 1.0, 1e6, "1..=1000000")?;
    check_open_low("ownership.horizon", o.horizon, 0.0, 1e6, "0 < h <= 1000000")?;
    check_range("ownership.margin", o.margin, 0.0, 10.0, "0..=10")?;
    check_range("ownership.confirm", o.confirm as f64, 0.0, 1000.0, "0..=1000")?;
    Ok(())
}
