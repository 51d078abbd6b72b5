//! Scenario and agent-kind configuration: parse, then validate once.
//!
//! A scenario file (`configs/*.toml`) deserialises into [`ScenarioConfig`] with unknown keys
//! rejected; agent kinds (`agents/*.toml`) into [`KindConfig`]. [`Scenario::from_toml`] applies
//! `--set key=value` overrides, resolves each team entry's kind file, checks every value against
//! its allowed range and returns a [`Scenario`] that the rest of the crate trusts. Every error is a
//! [`ConfigError`] naming the key path (`team[1].count`, `comms.loss`) and what is allowed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::grid::Pos;
use crate::model::TdModel;

mod td;
pub use td::{RewardConfig, TdConfig, TraceKind};

/// The scenario the binary runs when given no config file.
pub const DEFAULT_SCENARIO: &str = include_str!("../configs/default.toml");

/// Agent kinds shipped with the crate, usable by name from anywhere.
pub const BUILTIN_KINDS: &[(&str, &str)] = &[
    ("uav", include_str!("../agents/uav.toml")),
    ("ugv", include_str!("../agents/ugv.toml")),
    ("beam", include_str!("../agents/beam.toml")),
];

/// A configuration error: the key path, and what is wrong or allowed there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ConfigError {
    /// Key path, e.g. `team[1].count`; `<file>` for errors about the whole file.
    pub path: String,
    /// What is wrong, including the allowed range where there is one.
    pub message: String,
}

impl ConfigError {
    fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            message: message.into(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Raw configuration, as written by users.
// ---------------------------------------------------------------------------------------------

/// A scenario file. Every field documents its unit and default.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// The run seed; every random draw derives from it. Default 7.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Upper bound on the run length, in ticks. Default 3000; 1..=10,000,000.
    #[serde(default = "d_max_ticks")]
    pub max_ticks: u64,
    /// The world to search.
    #[serde(default)]
    pub world: WorldConfig,
    /// The team: one entry per group of agents of one kind and policy.
    pub team: Vec<TeamConfig>,
    /// The link model between agents.
    #[serde(default)]
    pub comms: CommsConfig,
    /// How agents run.
    #[serde(default)]
    pub runtime: RuntimeConfig,
    /// Belief model parameters.
    #[serde(default)]
    pub belief: BeliefConfig,
    /// Responsible-map parameters.
    #[serde(default)]
    pub decompose: DecomposeConfig,
    /// What the report records.
    #[serde(default)]
    pub report: ReportConfig,
    /// Consensus: common-map repair.
    #[serde(default)]
    pub consensus: ConsensusConfig,
    /// Region ownership negotiation.
    #[serde(default)]
    pub ownership: OwnershipConfig,
    /// Faults injected on purpose.
    #[serde(default)]
    pub faults: Vec<FaultConfig>,
    /// The TD policy's learning parameters and reward weights.
    #[serde(default)]
    pub td: TdConfig,
    /// Parameters of the `ergodic` policy.
    #[serde(default)]
    pub ergodic: ErgodicConfig,
    /// Parameters of the `hedac` policy.
    #[serde(default)]
    pub hedac: HedacConfig,
}

/// Consensus parameters: repair of the common map, and region ownership negotiation.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ConsensusConfig {
    /// Repair lost observations: gossip digests and retransmit from a bounded history. Default true.
    pub repair: bool,
    /// Ticks between an agent's digests. Default 5; 1..=10,000.
    pub digest_every: u32,
    /// Own observations each agent keeps for retransmission. Default 512; 0..=100,000.
    pub history: usize,
    /// Observations an agent retransmits per tick, at most. Default 16; 1..=1,000.
    pub budget: usize,
    /// Ticks before the same observation may be retransmitted again. Default 8; 1..=10,000.
    pub resend_after: u64,
    /// Where a peer lacks observations that fell out of the history, send a conservative
    /// summary (covariance intersection) of them instead. Default true.
    pub summary: bool,
}

/// Region ownership: tiles of the responsible map negotiated among agents of the right kind.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OwnershipConfig {
    /// Negotiate tile owners. Default false.
    pub enabled: bool,
    /// Ticks between an agent's bid broadcasts. Default 5; 1..=10,000.
    pub bid_every: u32,
    /// Most tiles an agent bids on (its best ones). Default 64; 1..=4096.
    pub max_bids: usize,
    /// Most tiles one agent may own; 0 = tiles bid on / agents bidding, rounded up. Default 0; 0..=4096.
    pub bundle: usize,
    /// Ticks after which a silent peer's claims lapse and its tiles are re-negotiated. Default 30; 1..=1,000,000.
    pub ttl: u64,
    /// Travel-time horizon, ticks: a tile this far away bids half its value. Default 50; >0..=1,000,000.
    pub horizon: f64,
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

fn d_seed() -> u64 {
    7
}
fn d_max_ticks() -> u64 {
    3000
}

/// The world: grid, ground-truth field, targets and the agents' prior.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Grid width, cells. Default 64; 4..=4096.
    pub width: usize,
    /// Grid height, cells. Default 64; 4..=4096.
    pub height: usize,
    /// Number of Gaussians `m`, drawn uniformly from this inclusive range. Default [16, 32].
    pub gaussians: [u32; 2],
    /// Range of each Gaussian's standard deviations, as a fraction of the width. Default [0.03, 0.12].
    pub sigma: [f64; 2],
    /// Upper bound on |ρ|, the correlation of each Gaussian. Default 0.7; 0..0.99.
    pub correlation: f64,
    /// η: every cell's field value is at least this. Default 0.1; 0..1.
    pub baseline: f64,
    /// Number of static targets. Default 6; 1..=cells.
    pub targets: usize,
    /// The agents' starting belief: `empty` or `given`. Default `empty`.
    pub prior: PriorKind,
    /// With `prior = "given"`: std of the a-priori map's noise where the uncertainty map is 1.
    /// Default 0.3; 0..=1.
    pub prior_noise: f64,
    /// Where the agents start: `edge` (spread along the bottom edge, as a team deployed from
    /// one side) or `spread` (on an even lattice over the whole map, as a team dropped across
    /// the area). Default `edge`.
    pub start: StartKind,
}

/// How the agents are deployed at tick 0.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum StartKind {
    /// Evenly along the bottom edge.
    #[default]
    Edge,
    /// On an even lattice over the whole map.
    Spread,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            gaussians: [16, 32],
            sigma: [0.03, 0.12],
            correlation: 0.7,
            baseline: 0.1,
            targets: 6,
            prior: PriorKind::Empty,
            prior_noise: 0.3,
            start: StartKind::Edge,
        }
    }
}

/// How agents' beliefs start.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum PriorKind {
    /// Flat and uncertain.
    Empty,
    /// An imperfect a-priori map: the field degraded by noise scaled by the uncertainty map.
    Given,
}

/// One group of agents in the team.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TeamConfig {
    /// A built-in kind (`uav`, `ugv`, `beam`), a name under `agents/`, or a path to a kind file.
    pub kind: String,
    /// Number of agents. 1..=4096.
    pub count: usize,
    /// Search policy. Default `greedy`.
    #[serde(default = "d_policy")]
    pub policy: PolicyKind,
    /// A trained model file for the `td` policy (`hetsearch train` writes them), relative to
    /// the config file's folder. Default none: the policy starts from a hand-written prior.
    #[serde(default)]
    pub model: Option<PathBuf>,
}

fn d_policy() -> PolicyKind {
    PolicyKind::Greedy
}

/// The search policies, by name.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// Temporal-difference learning over move features.
    Td,
    /// Spectral multiscale coverage.
    Ergodic,
    /// Heat-equation-driven area coverage.
    Hedac,
    /// Toward the highest information-gain rate of the agent's kind.
    Greedy,
    /// Boustrophedon sweep at the footprint width.
    Lawnmower,
    /// Uniformly random moves.
    Random,
}

impl PolicyKind {
    /// Every policy, in a fixed order.
    pub const ALL: [PolicyKind; 6] = [
        PolicyKind::Td,
        PolicyKind::Ergodic,
        PolicyKind::Hedac,
        PolicyKind::Greedy,
        PolicyKind::Lawnmower,
        PolicyKind::Random,
    ];

    /// The name used in configs.
    pub fn name(self) -> &'static str {
        match self {
            PolicyKind::Td => "td",
            PolicyKind::Ergodic => "ergodic",
            PolicyKind::Hedac => "hedac",
            PolicyKind::Greedy => "greedy",
            PolicyKind::Lawnmower => "lawnmower",
            PolicyKind::Random => "random",
        }
    }

    /// Whether this build provides the policy.
    pub fn is_available(self) -> bool {
        matches!(
            self,
            PolicyKind::Td
                | PolicyKind::Ergodic
                | PolicyKind::Hedac
                | PolicyKind::Greedy
                | PolicyKind::Lawnmower
                | PolicyKind::Random
        )
    }

    /// Parse a config name.
    pub fn parse(s: &str) -> Option<PolicyKind> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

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
    /// Radio range, cells (Euclidean, sender to receiver); 0 = unlimited. Default 0.
    pub range: u32,
    /// Bytes a receiver accepts per tick; 0 = unlimited. Default 0.
    pub bandwidth: u64,
    /// Gilbert–Elliott burst loss, per directed link.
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

/// Gilbert–Elliott two-state burst loss.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BurstConfig {
    /// P(good → bad) per message. 0..=1.
    pub enter: f64,
    /// P(bad → good) per message. 0..=1.
    pub leave: f64,
    /// Loss probability in the bad state. 0..=1.
    pub loss: f64,
}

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

/// Belief model parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BeliefConfig {
    /// Posterior probability at which a target is marked. Default 0.99; 0.5..1.
    pub confirm: f64,
    /// Prior probability that a cell holds a target; 0 = targets / cells. Default 0; 0..0.5.
    pub target_prior: f64,
    /// Prior mean of the field with `prior = "empty"`. Default 0.5; 0..=1.
    pub prior_mean: f64,
    /// Prior variance of the field with `prior = "empty"`. Default 1/12 (a uniform on [0, 1]); >0..=10.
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

/// Responsible-map parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DecomposeConfig {
    /// Tile edge, cells. Default 8; 1..=256.
    pub tile: usize,
    /// Ticks between recomputations of an agent's predicted and responsible maps. Default 10;
    /// 1..=10,000. (Over 20 seeds of the default scenario, 10 finds the targets as fast as 5 at
    /// about 1.3× the ticks per second; see benches/README.md.) Agent `i` refreshes at the
    /// ticks `≡ i (mod every)`, so a team's refreshes spread evenly over the ticks.
    pub every: u32,
    /// γ: information is weighted by the predicted field raised to this power, so that
    /// likely areas are worth more. Default 2; 0..=8.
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

/// What the coverage policies (`ergodic`, `hedac`) spread their effort over: a density built from
/// the agent's own maps, normalised to sum 1, recomputed whenever the maps are refreshed.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TargetDensity {
    /// The agent's own kind's information-gain rate (field information weighted by the predicted
    /// field, plus target-detection information), from its responsible map.
    Gain,
    /// Predicted mean × predicted variance: likely and still uncertain.
    Uncertainty,
}

/// How the `ergodic` policy shares the spectrum among kinds.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ErgodicBands {
    /// Each kind works on the wavenumbers its footprint resolves and a broader kind of the team
    /// does not (Sartoretti, Rao & Choset); the rest is damped by `leak`.
    Kind,
    /// Every agent works on every coefficient (plain Mathew & Mezić).
    All,
}

/// Spectral multiscale coverage (`policy = "ergodic"`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ErgodicConfig {
    /// Cosine coefficients per axis, K (K×K in all; at most the grid side along each axis).
    /// Default 20; 2..=64.
    pub coefficients: usize,
    /// Frequency bands: `kind` (by footprint) or `all`. Default `all`: over seeds 1..=12 of the
    /// default scenario (both teams ergodic), `all` marked every target in 193 ticks on average,
    /// `kind` in 248 (leak 0.1) to 209 (leak 0.8); see benches/README.md, "Policies".
    pub bands: ErgodicBands,
    /// Weight of the coefficients outside an agent's band, with `bands = "kind"`. Default 0.1; 0..=1.
    pub leak: f64,
    /// The target distribution. Default `gain`.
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
    /// α in (α − Δ)u = s, per cell²: the potential of a source falls off over about 1/√α cells.
    /// Default 0.05 (about 4.5 cells: over seeds 1..=12 of the default scenario it marked every
    /// target in 207 ticks on average, against 318 with 0.01 and 218 with 0.1); >0..=100.
    pub alpha: f64,
    /// Gauss–Seidel sweeps per tick, warm-started from the last tick's potential. Default 4;
    /// 1..=1000.
    pub iterations: u32,
    /// Longest side of the grid the potential is solved on, cells; larger worlds are binned
    /// into square blocks to fit. Default 64; 8..=4096.
    pub resolution: usize,
    /// The target distribution. Default `gain`.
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

/// What the report records.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ReportConfig {
    /// Ticks between map-error samples (sampled agents send a snapshot of their map). Default 20;
    /// 1..=100,000.
    pub every: u32,
    /// Write PNG figures. Default true.
    pub figures: bool,
}

impl Default for ReportConfig {
    fn default() -> Self {
        Self {
            every: 20,
            figures: true,
        }
    }
}

/// A fault injected on purpose.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum FaultConfig {
    /// Kill agent `agent` at tick `tick` (SIGKILL in processes mode, task abort in tasks mode).
    Kill {
        /// Agent index, 0-based in team order.
        agent: usize,
        /// Tick at which it dies.
        tick: u64,
    },
    /// Agent `agent` stops answering for `ticks` ticks from `tick`.
    Pause {
        /// Agent index.
        agent: usize,
        /// First silent tick.
        tick: u64,
        /// Number of silent ticks.
        ticks: u64,
    },
    /// Every sensor is off from `from` to `to` (exclusive): agents move and talk but measure
    /// nothing — a quiet phase for consensus.
    Blind {
        /// First blind tick.
        from: u64,
        /// First tick with sensing back.
        to: u64,
    },
    /// Cut every link between `groups[0]` and `groups[1]` from `from` to `to` (exclusive).
    Partition {
        /// Two disjoint groups of agent indices.
        groups: [Vec<usize>; 2],
        /// First tick of the cut.
        from: u64,
        /// First tick after it heals.
        to: u64,
    },
}

/// An agent kind file (`agents/<name>.toml`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KindConfig {
    /// The kind's name, unique in a team.
    pub name: String,
    /// Cells per tick (Chebyshev). 1..=64.
    pub speed: u32,
    /// The sensor.
    pub sensor: SensorConfig,
}

/// A kind's sensor.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Footprint half-width `r`, cells. 0..=64.
    pub radius: u32,
    /// Footprint Gaussian std `s`, cells. >0..=64.
    pub spread: f64,
    /// Reading noise std `σ0` at the footprint centre. >0..=10.
    pub noise: f64,
    /// Detection probability `pd` at the centre. >0..=1.
    pub detect: f64,
    /// False-alarm probability `pfa` per cell. 0..<detect.
    pub false_alarm: f64,
}

// ---------------------------------------------------------------------------------------------
// Validated scenario.
// ---------------------------------------------------------------------------------------------

/// One agent of the team, expanded from the team entries.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AgentSpec {
    /// Agent id: index in team order.
    pub id: u32,
    /// Index into [`Scenario::kinds`].
    pub kind: usize,
    /// Index into the team entries.
    pub team: usize,
    /// Its policy.
    pub policy: PolicyKind,
    /// Where it starts.
    pub start: Pos,
}

/// A validated scenario: everything the run needs, trusted by the rest of the crate.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Scenario {
    /// The configuration as validated.
    pub config: ScenarioConfig,
    /// The distinct kinds of the team, in order of first appearance.
    pub kinds: Vec<KindConfig>,
    /// Every agent.
    pub agents: Vec<AgentSpec>,
    /// Per team entry, the TD model loaded from its `model` key (or set by training).
    #[serde(default)]
    pub models: Vec<Option<TdModel>>,
}

impl Scenario {
    /// Parse and validate a scenario from TOML text. `base` is the directory that relative kind
    /// paths resolve against; `overrides` are `key=value` strings (`comms.loss=0.3`,
    /// `team[0].count=4`) applied before validation.
    pub fn from_toml(text: &str, base: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let mut value: toml::Value =
            toml::from_str(text).map_err(|e| ConfigError::new("<file>", one_line(&e.to_string())))?;
        for o in overrides {
            apply_override(&mut value, o)?;
        }
        let config: ScenarioConfig = deserialize_with_path(value)?;
        Self::validate(config, base)
    }

    /// The built-in default scenario, with overrides.
    pub fn default_with(overrides: &[String]) -> Result<Self, ConfigError> {
        Self::from_toml(DEFAULT_SCENARIO, Path::new("."), overrides)
    }

    /// Load a scenario file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::new("<file>", format!("cannot read {}: {e}", path.display())))?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, base, overrides)
    }

    /// Validate a parsed configuration.
    pub fn validate(config: ScenarioConfig, base: &Path) -> Result<Self, ConfigError> {
        check_range("max_ticks", config.max_ticks as f64, 1.0, 1e7, "1..=10000000")?;
        validate_world(&config.world)?;
        validate_comms(&config.comms)?;
        validate_runtime(&config.runtime)?;
        validate_belief(&config.belief)?;
        validate_decompose(&config.decompose, &config.world)?;
        validate_coverage_policies(&config.ergodic, &config.hedac)?;
        check_range("report.every", f64::from(config.report.every), 1.0, 1e5, "1..=100000")?;
        let cs = &config.consensus;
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
        let o = &config.ownership;
        check_range("ownership.bid_every", f64::from(o.bid_every), 1.0, 1e4, "1..=10000")?;
        check_range("ownership.max_bids", o.max_bids as f64, 1.0, 4096.0, "1..=4096")?;
        check_range("ownership.bundle", o.bundle as f64, 0.0, 4096.0, "0..=4096")?;
        check_range("ownership.ttl", o.ttl as f64, 1.0, 1e6, "1..=1000000")?;
        check_open_low("ownership.horizon", o.horizon, 0.0, 1e6, "0 < h <= 1000000")?;
        td::validate(&config.td)?;

        if config.team.is_empty() {
            return Err(ConfigError::new("team", "at least one [[team]] entry is required"));
        }
        let mut kinds: Vec<KindConfig> = Vec::new();
        let mut agents = Vec::new();
        let mut models = Vec::new();
        for (t, entry) in config.team.iter().enumerate() {
            let path = format!("team[{t}]");
            check_range(&format!("{path}.count"), entry.count as f64, 1.0, 4096.0, "1..=4096")?;
            let kind = load_kind(&entry.kind, base).map_err(|e| ConfigError {
                path: if e.path == "<kind>" {
                    format!("{path}.kind")
                } else {
                    format!("{path}.kind ({}): {}", entry.kind, e.path)
                },
                message: e.message,
            })?;
            let k = match kinds.iter().position(|k| k.name == kind.name) {
                Some(i) if kinds[i] != kind => {
                    return Err(ConfigError::new(
                        format!("{path}.kind"),
                        format!("a different kind named `{}` is already in the team", kind.name),
                    ))
                }
                Some(i) => i,
                None => {
                    kinds.push(kind);
                    kinds.len() - 1
                }
            };
            if !entry.policy.is_available() {
                return Err(ConfigError::new(
                    format!("{path}.policy"),
                    format!(
                        "policy `{}` is not available in this build; available: {}",
                        entry.policy.name(),
                        PolicyKind::ALL
                            .iter()
                            .filter(|p| p.is_available())
                            .map(|p| p.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
            if entry.model.is_some() && entry.policy != PolicyKind::Td {
                return Err(ConfigError::new(
                    format!("{path}.model"),
                    "a model file applies only to policy = \"td\"",
                ));
            }
            models.push(match &entry.model {
                Some(file) => Some(
                    crate::model::load(&base.join(file), &kinds[k].name)
                        .map_err(|e| ConfigError::new(format!("{path}.model"), format!("{}: {e}", file.display())))?,
                ),
                None => None,
            });
            for _ in 0..entry.count {
                agents.push(AgentSpec {
                    id: agents.len() as u32,
                    kind: k,
                    team: t,
                    policy: entry.policy,
                    start: Pos::default(),
                });
            }
        }
        let n = agents.len();
        if n > 4096 {
            return Err(ConfigError::new("team", format!("{n} agents; at most 4096 allowed")));
        }
        let (w, h) = (config.world.width, config.world.height);
        for a in agents.iter_mut() {
            a.start = match config.world.start {
                StartKind::Edge => start_position(a.id as usize, n, w, h),
                StartKind::Spread => spread_position(a.id as usize, n, w, h),
            };
        }
        validate_faults(&config.faults, n, config.max_ticks)?;
        Ok(Scenario {
            config,
            kinds,
            agents,
            models,
        })
    }

    /// Total number of agents.
    pub fn team_size(&self) -> usize {
        self.agents.len()
    }

    /// The kind of agent `id`.
    pub fn kind_of(&self, id: u32) -> &KindConfig {
        &self.kinds[self.agents[id as usize].kind]
    }

    /// Prior probability that a cell holds a target.
    pub fn target_prior(&self) -> f64 {
        let b = &self.config.belief;
        if b.target_prior > 0.0 {
            b.target_prior
        } else {
            let cells = (self.config.world.width * self.config.world.height) as f64;
            (self.config.world.targets as f64 / cells).clamp(1e-6, 0.5)
        }
    }
}

/// Agents start spread evenly along the bottom edge, as a team deployed from one side.
fn start_position(i: usize, n: usize, width: usize, height: usize) -> Pos {
    let x = ((2 * i + 1) * width / (2 * n)).min(width - 1);
    let row = (i * width / n.max(1)) / width; // 0: one row suffices for n <= width
    Pos::new(x as i32, row.min(height - 1) as i32)
}

/// Agents start on an even lattice of `cols × rows ≥ n` cells over the map (cell centres of a
/// grid as square as the map allows), in row-major order.
fn spread_position(i: usize, n: usize, width: usize, height: usize) -> Pos {
    let n = n.max(1);
    let cols = ((n as f64 * width as f64 / height as f64).sqrt().ceil() as usize).clamp(1, n);
    let rows = n.div_ceil(cols);
    let (c, r) = (i % cols, i / cols);
    let x = ((2 * c + 1) * width / (2 * cols)).min(width - 1);
    let y = ((2 * r + 1) * height / (2 * rows)).min(height - 1);
    Pos::new(x as i32, y as i32)
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn deserialize_with_path<T: serde::de::DeserializeOwned>(v: toml::Value) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let msg = one_line(&inner);
        // For an unknown key, the path is the table that holds it; name the key itself.
        if let Some(rest) = msg.strip_prefix("unknown field `") {
            if let Some((key, tail)) = rest.split_once('`') {
                let full = if path == "." || path.is_empty() {
                    key.to_string()
                } else {
                    format!("{path}.{key}")
                };
                return ConfigError::new(full, format!("unknown key{tail}"));
            }
        }
        let path = if path == "." || path.is_empty() {
            "<file>".to_string()
        } else {
            path
        };
        ConfigError::new(path, msg)
    })
}

fn check_range(path: &str, v: f64, lo: f64, hi: f64, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            path,
            format!("{v} is out of range; allowed {allowed}"),
        ))
    }
}

fn check_open_low(path: &str, v: f64, lo: f64, hi: f64, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v > lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            path,
            format!("{v} is out of range; allowed {allowed}"),
        ))
    }
}

fn check_prob(path: &str, v: f64) -> Result<(), ConfigError> {
    check_range(path, v, 0.0, 1.0, "0..=1")
}

fn validate_world(w: &WorldConfig) -> Result<(), ConfigError> {
    check_range("world.width", w.width as f64, 4.0, 4096.0, "4..=4096")?;
    check_range("world.height", w.height as f64, 4.0, 4096.0, "4..=4096")?;
    let [g0, g1] = w.gaussians;
    if g0 < 1 || g1 < g0 || g1 > 1024 {
        return Err(ConfigError::new(
            "world.gaussians",
            format!("[{g0}, {g1}] is not a range; allowed [lo, hi] with 1 <= lo <= hi <= 1024"),
        ));
    }
    let [s0, s1] = w.sigma;
    if !(s0.is_finite() && s1.is_finite() && s0 > 0.0 && s1 >= s0 && s1 <= 2.0) {
        return Err(ConfigError::new(
            "world.sigma",
            format!("[{s0}, {s1}] is not a range; allowed [lo, hi] with 0 < lo <= hi <= 2"),
        ));
    }
    check_range("world.correlation", w.correlation, 0.0, 0.99, "0..=0.99")?;
    if !(w.baseline.is_finite() && (0.0..1.0).contains(&w.baseline)) {
        return Err(ConfigError::new(
            "world.baseline",
            format!("{} is out of range; allowed 0..1 (1 excluded)", w.baseline),
        ));
    }
    let cells = (w.width * w.height) as f64;
    check_range("world.targets", w.targets as f64, 1.0, cells, "1..=width*height")?;
    check_range("world.prior_noise", w.prior_noise, 0.0, 1.0, "0..=1")?;
    Ok(())
}

fn validate_comms(c: &CommsConfig) -> Result<(), ConfigError> {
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

fn validate_runtime(r: &RuntimeConfig) -> Result<(), ConfigError> {
    check_range("runtime.deadline_ms", r.deadline_ms as f64, 1.0, 6e5, "1..=600000")?;
    check_range("runtime.threads", r.threads as f64, 0.0, 1024.0, "0..=1024")?;
    Ok(())
}

fn validate_belief(b: &BeliefConfig) -> Result<(), ConfigError> {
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

fn validate_decompose(d: &DecomposeConfig, w: &WorldConfig) -> Result<(), ConfigError> {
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

fn validate_coverage_policies(e: &ErgodicConfig, h: &HedacConfig) -> Result<(), ConfigError> {
    check_range("ergodic.coefficients", e.coefficients as f64, 2.0, 64.0, "2..=64")?;
    check_prob("ergodic.leak", e.leak)?;
    check_open_low("hedac.alpha", h.alpha, 0.0, 100.0, "0 < α <= 100")?;
    check_range("hedac.iterations", f64::from(h.iterations), 1.0, 1000.0, "1..=1000")?;
    check_range("hedac.resolution", h.resolution as f64, 8.0, 4096.0, "8..=4096")?;
    Ok(())
}

fn validate_faults(faults: &[FaultConfig], n: usize, max_ticks: u64) -> Result<(), ConfigError> {
    let agent_range = format!("0..{n} (agents in team order)");
    for (i, f) in faults.iter().enumerate() {
        let p = format!("faults[{i}]");
        let check_agent = |a: usize| {
            if a < n {
                Ok(())
            } else {
                Err(ConfigError::new(
                    format!("{p}.agent"),
                    format!("{a} is out of range; allowed {agent_range}"),
                ))
            }
        };
        let check_tick = |t: u64| check_range(&format!("{p}.tick"), t as f64, 0.0, max_ticks as f64, "0..=max_ticks");
        match f {
            FaultConfig::Kill { agent, tick } => {
                check_agent(*agent)?;
                check_tick(*tick)?;
            }
            FaultConfig::Pause { agent, tick, ticks } => {
                check_agent(*agent)?;
                check_tick(*tick)?;
                check_range(
                    &format!("{p}.ticks"),
                    *ticks as f64,
                    1.0,
                    max_ticks as f64,
                    "1..=max_ticks",
                )?;
            }
            FaultConfig::Blind { from, to } => {
                if to <= from {
                    return Err(ConfigError::new(
                        format!("{p}.to"),
                        format!("{to} must be greater than from = {from}"),
                    ));
                }
            }
            FaultConfig::Partition { groups, from, to } => {
                for (g, group) in groups.iter().enumerate() {
                    if group.is_empty() {
                        return Err(ConfigError::new(
                            format!("{p}.groups[{g}]"),
                            "a group needs at least one agent",
                        ));
                    }
                    for (j, &a) in group.iter().enumerate() {
                        if a >= n {
                            return Err(ConfigError::new(
                                format!("{p}.groups[{g}][{j}]"),
                                format!("{a} is out of range; allowed {agent_range}"),
                            ));
                        }
                    }
                }
                if groups[0].iter().any(|a| groups[1].contains(a)) {
                    return Err(ConfigError::new(
                        format!("{p}.groups"),
                        "the two groups must be disjoint",
                    ));
                }
                if to <= from {
                    return Err(ConfigError::new(
                        format!("{p}.to"),
                        format!("{to} must be greater than from = {from}"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Load a kind by built-in name, `agents/<name>.toml` under `base` or the working directory, or a
/// path. A file on disk wins over the built-in of the same name, so users can edit `agents/`.
pub fn load_kind(spec: &str, base: &Path) -> Result<KindConfig, ConfigError> {
    let looks_like_path = spec.ends_with(".toml") || spec.contains('/');
    let mut candidates: Vec<PathBuf> = Vec::new();
    if looks_like_path {
        candidates.push(base.join(spec));
        candidates.push(PathBuf::from(spec));
    } else {
        candidates.push(base.join("agents").join(format!("{spec}.toml")));
        candidates.push(base.join("..").join("agents").join(format!("{spec}.toml")));
        candidates.push(PathBuf::from("agents").join(format!("{spec}.toml")));
    }
    for c in &candidates {
        if c.is_file() {
            let text = std::fs::read_to_string(c)
                .map_err(|e| ConfigError::new("<kind>", format!("cannot read {}: {e}", c.display())))?;
            return parse_kind(&text);
        }
    }
    if !looks_like_path {
        if let Some((_, text)) = BUILTIN_KINDS.iter().find(|(n, _)| *n == spec) {
            return parse_kind(text);
        }
    }
    let builtins: Vec<&str> = BUILTIN_KINDS.iter().map(|(n, _)| *n).collect();
    Err(ConfigError::new(
        "<kind>",
        format!(
            "no kind file `{spec}` (looked for {}; built-in kinds: {})",
            candidates
                .iter()
                .map(|c| c.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            builtins.join(", ")
        ),
    ))
}

/// Parse and validate a kind file's text.
pub fn parse_kind(text: &str) -> Result<KindConfig, ConfigError> {
    let value: toml::Value = toml::from_str(text).map_err(|e| ConfigError::new("<file>", one_line(&e.to_string())))?;
    let k: KindConfig = deserialize_with_path(value)?;
    if k.name.is_empty()
        || !k
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(ConfigError::new(
            "name",
            format!("`{}` must be non-empty [A-Za-z0-9_-]", k.name),
        ));
    }
    check_range("speed", f64::from(k.speed), 1.0, 64.0, "1..=64")?;
    let s = &k.sensor;
    check_range("sensor.radius", f64::from(s.radius), 0.0, 64.0, "0..=64")?;
    check_open_low("sensor.spread", s.spread, 0.0, 64.0, "0 < s <= 64")?;
    check_open_low("sensor.noise", s.noise, 0.0, 10.0, "0 < σ0 <= 10")?;
    check_open_low("sensor.detect", s.detect, 0.0, 1.0, "0 < pd <= 1")?;
    if !(s.false_alarm.is_finite() && s.false_alarm >= 0.0 && s.false_alarm < s.detect) {
        return Err(ConfigError::new(
            "sensor.false_alarm",
            format!(
                "{} is out of range; allowed 0 <= pfa < detect ({})",
                s.false_alarm, s.detect
            ),
        ));
    }
    Ok(k)
}

/// Apply one `key.path=value` override to a parsed TOML tree. Paths use `.` for tables and
/// `[i]` for array entries (`team[1].count`). The value is parsed as TOML (`0.3`, `true`,
/// `[1, 2]`, `"text"`); a bare word is taken as a string.
pub fn apply_override(root: &mut toml::Value, o: &str) -> Result<(), ConfigError> {
    let (key, raw) = o
        .split_once('=')
        .ok_or_else(|| ConfigError::new(o, "an override is key=value, e.g. comms.loss=0.3"))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value = match toml::from_str::<BTreeMap<String, toml::Value>>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let mut segments: Vec<Segment> = Vec::new();
    for part in key.split('.') {
        let (name, rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            return Err(ConfigError::new(key, "empty key segment"));
        }
        segments.push(Segment::Key(name.to_string()));
        let mut rest = rest;
        while let Some(r) = rest.strip_prefix('[') {
            let (idx, tail) = r
                .split_once(']')
                .ok_or_else(|| ConfigError::new(key, "unclosed `[` in key"))?;
            let i: usize = idx
                .parse()
                .map_err(|_| ConfigError::new(key, format!("`{idx}` is not an index")))?;
            segments.push(Segment::Index(i));
            rest = tail;
        }
        if !rest.is_empty() {
            return Err(ConfigError::new(key, "unexpected text after `]`"));
        }
    }
    let mut cur = root;
    let last = segments.len() - 1;
    for (n, seg) in segments.iter().enumerate() {
        let is_last = n == last;
        cur = match seg {
            Segment::Key(k) => {
                let table = cur
                    .as_table_mut()
                    .ok_or_else(|| ConfigError::new(key, format!("`{k}` is inside a non-table value")))?;
                if is_last {
                    table.insert(k.clone(), value);
                    return Ok(());
                }
                let next_is_index = matches!(segments.get(n + 1), Some(Segment::Index(_)));
                table.entry(k.clone()).or_insert_with(|| {
                    if next_is_index {
                        toml::Value::Array(Vec::new())
                    } else {
                        toml::Value::Table(toml::map::Map::new())
                    }
                })
            }
            Segment::Index(i) => {
                let arr = cur
                    .as_array_mut()
                    .ok_or_else(|| ConfigError::new(key, "indexing a value that is not an array"))?;
                let len = arr.len();
                if *i >= len {
                    return Err(ConfigError::new(
                        key,
                        format!("index {i} out of range; the array has {len} entries"),
                    ));
                }
                if is_last {
                    arr[*i] = value;
                    return Ok(());
                }
                &mut arr[*i]
            }
        };
    }
    Ok(())
}

enum Segment {
    Key(String),
    Index(usize),
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
seed = 3
[world]
width = 32
height = 24
[[team]]
kind = "uav"
count = 2
[[team]]
kind = "ugv"
count = 1
"#;

    fn parse(extra: &[&str]) -> Result<Scenario, ConfigError> {
        let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml(BASE, Path::new("/nonexistent"), &o)
    }

    #[test]
    fn base_parses_and_expands_team() {
        let s = parse(&[]).expect("valid");
        assert_eq!(s.team_size(), 3);
        assert_eq!(s.kinds.len(), 2);
        assert_eq!(s.kind_of(2).name, "ugv");
        assert!(s.agents.iter().all(|a| a.start.x < 32 && a.start.y < 24));
    }

    #[test]
    fn default_scenario_is_valid() {
        let s = Scenario::default_with(&[]).expect("default");
        assert!(s.team_size() >= 4);
    }

    /// Every bad config names its key path.
    #[test]
    fn bad_configs_name_their_key_path() {
        let cases: &[(&[&str], &str)] = &[
            (&["world.baseline=1.5"], "world.baseline"),
            (&["world.width=2"], "world.width"),
            (&["world.gaussians=[5, 2]"], "world.gaussians"),
            (&["world.sigma=[0.1, 0.05]"], "world.sigma"),
            (&["world.correlation=1.2"], "world.correlation"),
            (&["world.targets=0"], "world.targets"),
            (&["world.prior=\"maybe\""], "world.prior"),
            (&["world.colour=3"], "world.colour"),
            (&["team[1].count=0"], "team[1].count"),
            (&["team[0].kind=\"hovercraft\""], "team[0].kind"),
            (&["team[0].policy=\"psychic\""], "team[0].policy"),
            (&["comms.loss=-0.1"], "comms.loss"),
            (&["comms.loss=\"lots\""], "comms.loss"),
            (
                &["comms.burst={ enter = 0.1, leave = 2.0, loss = 0.5 }"],
                "comms.burst.leave",
            ),
            (&["runtime.mode=\"threads\""], "runtime.mode"),
            (&["belief.confirm=1.0"], "belief.confirm"),
            (&["decompose.tile=0"], "decompose.tile"),
            (&["ergodic.coefficients=1"], "ergodic.coefficients"),
            (&["ergodic.bands=\"some\""], "ergodic.bands"),
            (&["ergodic.leak=1.5"], "ergodic.leak"),
            (&["ergodic.modes=3"], "ergodic.modes"),
            (&["hedac.alpha=0"], "hedac.alpha"),
            (&["hedac.iterations=0"], "hedac.iterations"),
            (&["hedac.resolution=4"], "hedac.resolution"),
            (&["hedac.target=\"truth\""], "hedac.target"),
            (&["max_ticks=0"], "max_ticks"),
            (&["speed=3"], "speed"),
            (
                &["faults=[{ kind = \"kill\", agent = 9, tick = 3 }]"],
                "faults[0].agent",
            ),
            (&["td.alpha=0"], "td.alpha"),
            (&["td.gamma=1.0"], "td.gamma"),
            (&["td.lambda=1.5"], "td.lambda"),
            (&["td.epsilon=0.05", "td.epsilon_min=0.1"], "td.epsilon_min"),
            (&["td.epsilon_decay=0"], "td.epsilon_decay"),
            (&["td.trace=\"dutch\""], "td.trace"),
            (&["td.reward.step=-1"], "td.reward.step"),
            (&["td.reward.bonus=1"], "td.reward.bonus"),
            (&["td.beta=1"], "td.beta"),
            (
                &["team[0].policy=\"td\"", "team[0].model=\"missing.bin\""],
                "team[0].model",
            ),
            (&["team[0].model=\"uav.bin\""], "team[0].model"),
        ];
        for (overrides, path) in cases {
            let err = parse(overrides).expect_err(&format!("{overrides:?} should fail"));
            assert!(
                err.path.starts_with(path),
                "{overrides:?}: expected path {path}, got `{err}`"
            );
        }
    }

    /// The coverage policies are available; an unavailable one (if this build lacks any) gets an
    /// error that lists them among the available ones.
    /// `world.start = "spread"` puts every agent on its own cell of a lattice over the whole
    /// map (here 1,000 agents on 256×128); the default deploys them along the bottom edge.
    #[test]
    fn spread_start_puts_agents_on_distinct_cells_over_the_map() {
        let s = Scenario::default_with(&[
            "world.width=256".into(),
            "world.height=128".into(),
            "team[0].count=500".into(),
            "team[1].count=500".into(),
            "world.start=\"spread\"".into(),
        ])
        .expect("scenario");
        let cells: std::collections::BTreeSet<(i32, i32)> = s.agents.iter().map(|a| (a.start.x, a.start.y)).collect();
        assert_eq!(cells.len(), 1000, "distinct cells");
        assert!(s
            .agents
            .iter()
            .all(|a| (0..256).contains(&a.start.x) && (0..128).contains(&a.start.y)));
        let ys: std::collections::BTreeSet<i32> = s.agents.iter().map(|a| a.start.y).collect();
        assert!(
            ys.len() > 10 && *ys.iter().next_back().unwrap_or(&0) > 100,
            "rows over the map: {ys:?}"
        );
        let edge = Scenario::default_with(&[]).expect("scenario");
        assert!(edge.agents.iter().all(|a| a.start.y == 0));
    }

    #[test]
    fn coverage_policies_are_available() {
        let s = parse(&[
            "team[0].policy=\"ergodic\"",
            "team[1].policy=\"hedac\"",
            "ergodic.coefficients=12",
        ])
        .expect("ergodic and hedac are available");
        assert_eq!(s.agents[0].policy, PolicyKind::Ergodic);
        assert_eq!(s.config.ergodic.coefficients, 12);
        assert_eq!(s.config.hedac, HedacConfig::default());
        if let Some(missing) = PolicyKind::ALL.into_iter().find(|p| !p.is_available()) {
            let err = parse(&[&format!("team[0].policy=\"{}\"", missing.name())]).expect_err("unavailable");
            assert_eq!(err.path, "team[0].policy");
            assert!(err.message.contains("ergodic, hedac, greedy"), "{err}");
        }
    }

    #[test]
    fn range_errors_state_the_allowed_range() {
        let err = parse(&["comms.loss=2"]).expect_err("out of range");
        assert_eq!(err.path, "comms.loss");
        assert!(err.message.contains("0..=1"), "{err}");
    }

    #[test]
    fn bad_kind_file_names_kind_key() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::create_dir_all(dir.path().join("agents")).expect("mkdir");
        std::fs::write(
            dir.path().join("agents/blimp.toml"),
            "name = \"blimp\"\nspeed = 0\n[sensor]\nradius = 2\nspread = 1.0\nnoise = 0.1\ndetect = 0.9\nfalse_alarm = 0.01\n",
        )
        .expect("write");
        let text = BASE.replace("kind = \"ugv\"", "kind = \"blimp\"");
        let err = Scenario::from_toml(&text, dir.path(), &[]).expect_err("speed 0");
        assert!(err.path.starts_with("team[1].kind"), "{err}");
        assert!(err.path.contains("speed"), "{err}");
    }

    /// A model file is resolved against the config's folder, loaded into the scenario, and
    /// refused when it is for another kind.
    #[test]
    fn team_model_is_loaded_and_checked_against_the_kind() {
        let dir = tempfile::tempdir().expect("tempdir");
        let weights = vec![0.5; crate::model::FEATURES];
        let m = TdModel::new("uav", weights.clone(), crate::model::TrainingMeta::default());
        crate::model::save(&dir.path().join("models/uav.bin"), &m).expect("save");
        let text = BASE.replace(
            "kind = \"uav\"\ncount = 2",
            "kind = \"uav\"\ncount = 2\npolicy = \"td\"\nmodel = \"models/uav.bin\"",
        );
        let s = Scenario::from_toml(&text, dir.path(), &[]).expect("valid");
        assert_eq!(s.models.len(), 2);
        assert_eq!(s.models[0].as_ref().map(|m| &m.weights), Some(&weights));
        assert_eq!(s.models[1], None);
        let json = serde_json::to_string(&s).expect("json");
        let back: Scenario = serde_json::from_str(&json).expect("back");
        assert_eq!(back, s, "the weights travel with the scenario");

        let wrong = text.replace(
            "kind = \"ugv\"\ncount = 1",
            "kind = \"ugv\"\ncount = 1\npolicy = \"td\"\nmodel = \"models/uav.bin\"",
        );
        let err = Scenario::from_toml(&wrong, dir.path(), &[]).expect_err("a uav model for ugvs");
        assert_eq!(err.path, "team[1].model");
        assert!(err.message.contains("kind `uav`, not `ugv`"), "{err}");
    }

    #[test]
    fn overrides_apply_to_nested_keys() {
        let s = parse(&["comms.loss=0.25", "team[0].count=5", "runtime.mode=processes"]).expect("ok");
        assert_eq!(s.config.comms.loss, 0.25);
        assert_eq!(s.team_size(), 6);
        assert_eq!(s.config.runtime.mode, RuntimeMode::Processes);
    }
}
