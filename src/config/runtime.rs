//! The `[runtime]` section: how and where agents run, and when a run ends.
//!
//! [`RuntimeConfig`] holds the mode ([`RuntimeMode`]), the world's deadline per move, the thread
//! count and the stop rule ([`StopRule`]). [`validate_runtime`] checks every value.

use serde::{Deserialize, Serialize};

use super::check::check_range;
use super::ConfigError;

/// How agents run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    /// `tasks` (tokio tasks in one process) or `processes` (one OS process per agent).
    pub mode: RuntimeMode,
    /// How long the world waits for an agent's move before declaring it lost, milliseconds.
    /// Default 5000; 1..=600,000.
    pub deadline_ms: u64,
    /// Threads for tasks mode. `1` runs the world and every agent on the calling thread (a
    /// current-thread tokio runtime); `n ≥ 2` a pool of `n` worker threads; `0` (the default)
    /// picks: the current thread for teams of up to [`SINGLE_THREAD_TEAM`] agents, where the
    /// lockstep hand-offs between threads cost more than a second core gains, else one worker
    /// per core. 0..=1024. (In processes mode the launcher runs only the world, on one thread.)
    pub threads: usize,
    /// End the run when every target is marked (`found`) or only at `max_ticks`. Default `found`.
    pub stop: StopRule,
}

/// Largest team `runtime.threads = 0` runs on one thread. Measured on 2 cores (64×64, greedy):
/// at 4 agents one thread gives ~1.35× the ticks per second of a 2-worker pool, at 8 ~1.25×,
/// at 16 they are even, at 32 the pool gives ~1.3× (benches/README.md, "Whole runs").
pub const SINGLE_THREAD_TEAM: usize = 12;

/// When a run ends.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StopRule {
    /// When every target is marked, or at `max_ticks`.
    Found,
    /// Only at `max_ticks`.
    MaxTicks,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        Self {
            mode: RuntimeMode::Tasks,
            deadline_ms: 5000,
            threads: 0,
            stop: StopRule::Found,
        }
    }
}

/// Where agents run.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RuntimeMode {
    /// Tokio tasks in one process.
    Tasks,
    /// One OS process per agent, over iceoryx2 shared memory.
    Processes,
}

/// Check every `[runtime]` value.
pub(super) fn validate_runtime(r: &RuntimeConfig) -> Result<(), ConfigError> {
    check_range("runtime.deadline_ms", r.deadline_ms as f64, 1.0, 6e5, "1..=600000")?;
    check_range("runtime.threads", r.threads as f64, 0.0, 1024.0, "0..=1024")?;
    Ok(())
}
