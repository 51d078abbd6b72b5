//! The `[report]` section: what a run's report records.

use serde::{Deserialize, Serialize};

use super::check::check_range;
use super::ConfigError;

/// What the report records (`[report]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ReportConfig {
    /// Ticks between map-error samples. Default 20; 1..=100,000.
    ///
    /// At each sample the sampled agents send a snapshot of their map.
    pub every: u32,
    /// Write PNG figures. Default true.
    pub figures: bool,
    /// Record a replay (`replay.bin`, what `hetsearch view` plays). Default: unset, on when its
    /// estimated size is at most 64 MiB (`report::replay::enabled`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<bool>,
}

impl Default for ReportConfig {
    fn default() -> Self {
        Self {
            every: 20,
            figures: true,
            replay: None,
        }
    }
}

/// Check every `[report]` value.
pub(super) fn validate_report(r: &ReportConfig) -> Result<(), ConfigError> {
    check_range("report.every", f64::from(r.every), 1.0, 1e5, "1..=100000")
}
