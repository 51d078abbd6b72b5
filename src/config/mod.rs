//! Scenario and agent-kind configuration: parse, then validate once.
//!
//! A scenario file (`configs/*.toml`) deserialises into [`ScenarioConfig`], one struct per
//! section, with unknown keys rejected; agent kinds (`agents/*.toml`) into [`KindConfig`].
//! [`Scenario::from_toml`] applies `--set key=value` overrides ([`apply_override`]), then
//! [`Scenario::validate`] checks every value against its allowed range, resolves each team
//! entry's kind file, expands the team into agents and returns a [`Scenario`] that the rest of the
//! crate trusts. Every error is a [`ConfigError`] naming the key path (`team[1].count`,
//! `comms.loss`) and what is allowed.
//!
//! A team entry's `model` file is only located here (relative to the config's folder) and allowed
//! or refused (only `policy = "td"` takes one); reading it is a later stage's job
//! (`model::load_team`), so this module reads no files but configs and kinds.
//!
//! The files: one per group of sections, holding their structs, defaults and range checks
//! (`world`, `team`, `comms`, `consensus`, `runtime`, `report`, `faults`, `belief`, `coverage`,
//! `td`); `kinds` (agent kind files), `check` (the shared range checks), `validate` (the
//! validation pass) and `overrides` (the `--set` parser).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::grid::Pos;

mod belief;
mod check;
mod comms;
mod consensus;
mod coverage;
mod faults;
mod kinds;
mod overrides;
mod report;
mod runtime;
mod td;
mod team;
#[cfg(test)]
mod tests;
mod validate;
mod world;

pub use belief::{BeliefConfig, DecomposeConfig};
pub use comms::{BurstConfig, CommsConfig};
pub use consensus::{ConsensusConfig, OwnershipConfig};
pub use coverage::{ErgodicBands, ErgodicConfig, HedacConfig, TargetDensity};
pub use faults::FaultConfig;
pub use kinds::{load_kind, parse_kind, KindConfig, SensorConfig, BUILTIN_KINDS};
pub use overrides::apply_override;
pub use report::ReportConfig;
pub use runtime::{RuntimeConfig, RuntimeMode, StopRule, SINGLE_THREAD_TEAM};
pub use td::{RewardConfig, TdConfig, TraceKind, ValueKind};
pub use team::{PolicyKind, TeamConfig};
pub use world::{CanopyConfig, PriorKind, StartKind, WorldConfig};

/// The scenario the binary runs when given no config file.
pub const DEFAULT_SCENARIO: &str = include_str!("../../configs/default.toml");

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

/// A scenario file, as written; each section's struct documents its keys' units and defaults.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// The run seed; every random draw derives from it. Default 7; any u64.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Upper bound on the run length, ticks. Default 3000; 1..=10,000,000.
    #[serde(default = "d_max_ticks")]
    pub max_ticks: u64,
    /// The world to search (`[world]`). Default: [`WorldConfig::default`].
    #[serde(default)]
    pub world: WorldConfig,
    /// The team (`[[team]]`): one entry per group of agents of one kind and policy. Required.
    pub team: Vec<TeamConfig>,
    /// The link model between agents (`[comms]`). Default: lossless, no delay, no limits.
    #[serde(default)]
    pub comms: CommsConfig,
    /// How agents run (`[runtime]`). Default: [`RuntimeConfig::default`].
    #[serde(default)]
    pub runtime: RuntimeConfig,
    /// Belief model parameters (`[belief]`). Default: [`BeliefConfig::default`].
    #[serde(default)]
    pub belief: BeliefConfig,
    /// Responsible-map parameters (`[decompose]`). Default: [`DecomposeConfig::default`].
    #[serde(default)]
    pub decompose: DecomposeConfig,
    /// What the report records (`[report]`). Default: [`ReportConfig::default`].
    #[serde(default)]
    pub report: ReportConfig,
    /// Common-map repair (`[consensus]`). Default: [`ConsensusConfig::default`].
    #[serde(default)]
    pub consensus: ConsensusConfig,
    /// Region ownership negotiation (`[ownership]`). Default: off.
    #[serde(default)]
    pub ownership: OwnershipConfig,
    /// Faults injected on purpose (`[[faults]]`). Default: none.
    #[serde(default)]
    pub faults: Vec<FaultConfig>,
    /// The TD policy's learning parameters and reward weights (`[td]`). Default: [`TdConfig::default`].
    #[serde(default)]
    pub td: TdConfig,
    /// Parameters of the `ergodic` policy (`[ergodic]`). Default: [`ErgodicConfig::default`].
    #[serde(default)]
    pub ergodic: ErgodicConfig,
    /// Parameters of the `hedac` policy (`[hedac]`). Default: [`HedacConfig::default`].
    #[serde(default)]
    pub hedac: HedacConfig,
}

fn d_seed() -> u64 {
    7
}
fn d_max_ticks() -> u64 {
    3000
}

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
    /// Per team entry, its `model` file resolved against the config's folder; `None` without one.
    ///
    /// Validation checks only that the entry may have one; reading the file is a later stage's
    /// job (`model::load_team`). Serialised under the key `models`: sweeps hash a scenario's JSON
    /// (`runs.csv`'s `config_hash`), and another key would make every stored run stale.
    #[serde(default, rename = "models")]
    pub model_files: Vec<Option<PathBuf>>,
}

impl Scenario {
    /// Parse and validate a scenario from TOML text, with overrides applied first.
    ///
    /// `base` is the directory that relative kind and model paths resolve against; `overrides`
    /// are `key=value` strings (`comms.loss=0.3`, `team[0].count=4`).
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

    /// Prior probability that a cell holds a decoy: decoys over cells, 0 without decoys.
    pub fn decoy_prior(&self) -> f64 {
        let w = &self.config.world;
        let cells = (w.width * w.height) as f64;
        (w.decoys as f64 / cells).min(0.5 - self.target_prior() / 2.0)
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn deserialize_with_path<T: serde::de::DeserializeOwned>(v: toml::Value) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let msg = one_line(&inner);
        // An unknown key's path usually ends with the key already (`comms.los`); inside an
        // internally tagged table (`[[faults]]`) it stops at the table (`faults[0]`).
        if let Some(rest) = msg.strip_prefix("unknown field `") {
            if let Some((key, tail)) = rest.split_once('`') {
                let full = if path == "." || path.is_empty() {
                    key.to_string()
                } else if path == key || path.ends_with(&format!(".{key}")) {
                    path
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
