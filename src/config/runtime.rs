//! The `[runtime]` section: how and where agents run, and when a run ends.
//!
//! [`RuntimeConfig`] holds the mode ([`RuntimeMode`]), the world's deadline per move, the thread
//! count, the stop rule ([`StopRule`]), whether a run may start without some agents, the
//! shortest tick, and where hosts mode listens and how long it waits for its hosts. [`validate_runtime`] checks every value.

use serde::{Deserialize, Serialize};

use super::check::check_range;
use super::ConfigError;

/// How agents run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    /// Where agents run: `tasks` (tokio tasks in one process) or `processes`. Default `tasks`.
    pub mode: RuntimeMode,
    /// How long the world waits for an agent's move before declaring it lost, milliseconds.
    ///
    /// Default 5000; 1..=600,000.
    pub deadline_ms: u64,
    /// Worker threads for tasks mode; 0 picks. Default 0; 0..=1024.
    ///
    /// `1` runs the world and every agent on the calling thread (a current-thread tokio
    /// runtime); `n ≥ 2` a pool of `n` worker threads; `0` the current thread for teams of up to
    /// [`SINGLE_THREAD_TEAM`] agents, where the lockstep hand-offs between threads cost more than
    /// a second core gains, else one worker per core. (In processes mode the launcher runs only
    /// the world, on one thread.)
    pub threads: usize,
    /// End the run when every target is marked (`found`) or only at `max_ticks`. Default `found`.
    pub stop: StopRule,
    /// Run on when agents are lost before the first tick, instead of failing the run.
    ///
    /// Lost before the first tick: they never said hello, or exited first. Default `false`.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub allow_lost_at_start: bool,
    /// The shortest wall-clock time of a tick, milliseconds: the world starts a tick no sooner
    /// than this after the last one started. `0` runs as fast as the agents go. Default 0;
    /// 0..=60,000.
    #[serde(skip_serializing_if = "is_zero")]
    pub tick_ms: u64,
    /// Hosts mode: the zenoh endpoint the world listens on, e.g. `tcp/10.77.0.1:7447`
    /// (`--listen` on the command line). Default `tcp/127.0.0.1:7447`.
    #[serde(skip_serializing_if = "is_default_listen")]
    pub listen: String,
    /// Hosts mode: how long the world waits for every host to connect before the run fails
    /// naming the hosts that did not, milliseconds. Default 10,000; 100..=600,000.
    #[serde(skip_serializing_if = "is_default_connect_timeout")]
    pub connect_timeout_ms: u64,
}

/// `runtime.listen`'s default.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";
const DEFAULT_CONNECT_TIMEOUT_MS: u64 = 10_000;

fn is_zero(v: &u64) -> bool {
    *v == 0
}

fn is_default_listen(v: &str) -> bool {
    v == DEFAULT_LISTEN
}

fn is_default_connect_timeout(v: &u64) -> bool {
    *v == DEFAULT_CONNECT_TIMEOUT_MS
}

/// Largest team, in agents, that `runtime.threads = 0` runs on one thread.
///
/// Below it one thread beats a pool, above it the pool wins; benches/README.md ("Whole runs")
/// keeps the measurements this threshold comes from.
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
            allow_lost_at_start: false,
            tick_ms: 0,
            listen: DEFAULT_LISTEN.to_owned(),
            connect_timeout_ms: DEFAULT_CONNECT_TIMEOUT_MS,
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
    /// Agents' processes on several hosts (a hosts file says where): iceoryx2 inside a host,
    /// zenoh between hosts. Needs the `zenoh` feature.
    Hosts,
}

/// Check every `[runtime]` value.
pub(super) fn validate_runtime(r: &RuntimeConfig) -> Result<(), ConfigError> {
    check_range("runtime.deadline_ms", r.deadline_ms as f64, 1.0, 6e5, "1..=600000")?;
    check_range("runtime.threads", r.threads as f64, 0.0, 1024.0, "0..=1024")?;
    check_range("runtime.tick_ms", r.tick_ms as f64, 0.0, 6e4, "0..=60000")?;
    check_range(
        "runtime.connect_timeout_ms",
        r.connect_timeout_ms as f64,
        100.0,
        6e5,
        "100..=600000",
    )?;
    let endpoint = r.listen.split_once('/');
    if !matches!(endpoint, Some((proto, addr)) if !proto.is_empty() && !addr.is_empty()) {
        return Err(ConfigError::new(
            "runtime.listen",
            format!(
                "{:?} is not a zenoh endpoint; allowed PROTOCOL/ADDRESS, e.g. \"tcp/10.77.0.1:7447\"",
                r.listen
            ),
        ));
    }
    Ok(())
}
