//! Trained TD models: one versioned file per agent kind.
//!
//! A [`TdModel`] is the value function of the TD policy for one kind: its [`Architecture`] (the
//! linear function over the [`FEATURE_SET`] hand features, or the network over the
//! [`INPUT_SET`] egocentric view with its hidden width), its parameters, and the
//! [`TrainingMeta`] that says how it was made (episodes, the world seeds it saw, the command, a
//! hash of the training scenario). The bytes on disk are produced and checked by
//! [`encode_model`] and [`decode_model`]. [`load`] reads a file and checks it against the kind
//! and the `[td]` architecture it is meant for; [`save`] writes one. [`load_team`] loads a
//! validated scenario's `team[i].model` files (config only resolves their paths), and
//! [`load_entry`] one entry's, as an agent process does for its own; their error,
//! [`TeamModelError`], names the key as a config error would.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, Scenario, TdConfig, ValueKind};

/// Identifier of the feature vector the TD policy computes per candidate move.
///
/// A model trained on another feature set cannot be used.
pub const FEATURE_SET: &str = "td-moves-v1";

/// The features of one candidate move, in weight order (see `policy::td` for their definitions).
pub const FEATURE_NAMES: [&str; FEATURES] = [
    "bias",
    "rate_dest",
    "rate_ahead",
    "rate_sector",
    "var_ahead",
    "own_region",
    "owned_tiles",
    "target_belief",
    "peer_same",
    "peer_other",
    "border",
    "bump",
    "trail",
];

/// Number of features, and of weights in a model.
pub const FEATURES: usize = 13;

/// Name of the network's input layout (`policy::td::inputs`); a model trained on another
/// cannot be used.
pub const INPUT_SET: &str = "td-ego-v1";

/// Inputs per move of the network: 8 boxes of 8 channels and 10 more (`policy::td::inputs`).
pub const INPUTS: usize = 8 * 8 + 10;

/// Parameters of a one-hidden-layer network with `inputs` inputs and `hidden` units.
pub const fn network_params(inputs: usize, hidden: usize) -> usize {
    hidden * inputs + 2 * hidden + 1
}

/// The first world seed training uses; evaluation uses seeds below it.
///
/// Evaluation (e.g. `compare`) counts from 1 upward, so a trained model never saw an evaluation
/// world.
pub const TRAINING_SEED_BASE: u64 = 1_000_000;

/// How a model was trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrainingMeta {
    /// Training episodes (full runs) behind the weights; 0 for a hand-written model.
    pub episodes: u64,
    /// Inclusive range of world seeds the episodes ran on; `[0, 0]` with no episodes.
    pub seeds: [u64; 2],
    /// FNV-1a hash of the training scenario (its JSON, with the seed and models left out).
    pub config_hash: u64,
    /// The `--seed` the training was started with.
    pub train_seed: u64,
    /// Episodes run from the same weights before they were combined (`--batch`).
    pub batch: u64,
    /// The command that trained it, as typed (arguments joined by spaces); empty if unknown.
    pub command: String,
}

impl TrainingMeta {
    /// Whether any training world seed falls in the inclusive range `lo..=hi`.
    ///
    /// A comparison on those seeds would evaluate the model on worlds it was trained on.
    pub fn overlaps(&self, lo: u64, hi: u64) -> bool {
        self.episodes > 0 && self.seeds[0] <= hi && lo <= self.seeds[1]
    }
}

/// The shape of a model's value function.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Architecture {
    /// `w·φ` over named hand features.
    Linear {
        /// The feature set, [`FEATURE_SET`].
        feature_set: String,
        /// The feature names, [`FEATURE_NAMES`].
        features: Vec<String>,
    },
    /// One hidden tanh layer over an input layout.
    Network {
        /// The input layout, [`INPUT_SET`].
        input_set: String,
        /// Inputs per move, [`INPUTS`].
        inputs: u32,
        /// Hidden units.
        hidden: u32,
    },
}

impl Architecture {
    /// The architecture this build computes for `[td]` settings `td`.
    pub fn for_config(td: &TdConfig) -> Architecture {
        match td.value {
            ValueKind::Linear => Architecture::Linear {
                feature_set: FEATURE_SET.to_string(),
                features: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
            },
            ValueKind::Network => Architecture::Network {
                input_set: INPUT_SET.to_string(),
                inputs: INPUTS as u32,
                hidden: td.hidden,
            },
        }
    }

    /// Its parameter count.
    pub fn params(&self) -> usize {
        match self {
            Architecture::Linear { features, .. } => features.len(),
            Architecture::Network { inputs, hidden, .. } => network_params(*inputs as usize, *hidden as usize),
        }
    }

    /// A one-line description, e.g. `network td-ego-v1 (72 inputs, 32 hidden)`.
    pub fn describe(&self) -> String {
        match self {
            Architecture::Linear { feature_set, features } => {
                format!("linear {feature_set} ({} features)", features.len())
            }
            Architecture::Network {
                input_set,
                inputs,
                hidden,
            } => format!("network {input_set} ({inputs} inputs, {hidden} hidden)"),
        }
    }
}

/// The TD policy's value function for one kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TdModel {
    /// The kind's name (`uav`, `ugv`, ...).
    pub kind: String,
    /// The value function's shape.
    pub arch: Architecture,
    /// Its parameters: one weight per feature, or the network's flattened parameters.
    pub weights: Vec<f64>,
    /// How it was trained.
    pub meta: TrainingMeta,
}

impl TdModel {
    /// A model of `kind` with this architecture and these parameters.
    pub fn new(kind: &str, arch: Architecture, weights: Vec<f64>, meta: TrainingMeta) -> TdModel {
        TdModel {
            kind: kind.to_string(),
            arch,
            weights,
            meta,
        }
    }

    /// A linear model of `kind` over this build's hand features.
    pub fn linear(kind: &str, weights: Vec<f64>, meta: TrainingMeta) -> TdModel {
        let td = TdConfig {
            value: ValueKind::Linear,
            ..TdConfig::default()
        };
        TdModel::new(kind, Architecture::for_config(&td), weights, meta)
    }

    /// Check that the model is for `kind` and has the architecture `td` asks for.
    pub fn check(&self, kind: &str, td: &TdConfig) -> Result<(), ModelError> {
        if self.kind != kind {
            return Err(ModelError::WrongKind {
                found: self.kind.clone(),
                expected: kind.to_string(),
            });
        }
        let want = Architecture::for_config(td);
        if self.arch != want {
            return Err(ModelError::Features {
                found: self.arch.describe(),
                expected: want.describe(),
            });
        }
        if self.weights.len() != want.params() {
            return Err(ModelError::Features {
                found: format!("{} parameters", self.weights.len()),
                expected: format!("{} parameters", want.params()),
            });
        }
        if self.weights.iter().any(|w| !w.is_finite()) {
            return Err(ModelError::Corrupt("a weight is not finite".into()));
        }
        Ok(())
    }
}

/// Why a model file cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What the file system said.
        message: String,
    },
    /// Not a hetsearch model file.
    #[error("not a hetsearch model file (bad magic)")]
    Magic,
    /// A model format this build does not read.
    #[error("model format version {found}; this build reads version {expected}")]
    Version {
        /// Version in the file.
        found: u16,
        /// Version this build reads.
        expected: u16,
    },
    /// The bytes after the header do not decode (truncated or corrupt).
    #[error("corrupt or truncated model: {0}")]
    Corrupt(String),
    /// A model of another kind.
    #[error("the model is for kind `{found}`, not `{expected}`")]
    WrongKind {
        /// Kind in the file.
        found: String,
        /// Kind of the team entry.
        expected: String,
    },
    /// Another architecture, input layout, size or parameter count.
    #[error("architecture mismatch: the model is {found}; the scenario's [td] asks for {expected}")]
    Features {
        /// What the file has.
        found: String,
        /// What this build computes.
        expected: String,
    },
}

/// Read a model file and check it against `kind` and the `[td]` settings `td`.
pub fn load(path: &Path, kind: &str, td: &TdConfig) -> Result<TdModel, ModelError> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let m = decode_model(&bytes)?;
    m.check(kind, td)?;
    Ok(m)
}

/// A team entry's model file that cannot be used.
///
/// It holds the entry, the file as its `model` key names it, and why. It prints as the config
/// error it is (`team[0].model: models/uav.bin: ...`, one line), and converts into a
/// [`ConfigError`] for callers that report those.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("team[{entry}].model: {}: {source}", file.display())]
pub struct TeamModelError {
    /// Index of the team entry.
    pub entry: usize,
    /// The file, as the entry's `model` key names it.
    pub file: PathBuf,
    /// What is wrong with it.
    #[source]
    pub source: ModelError,
}

impl From<TeamModelError> for ConfigError {
    fn from(e: TeamModelError) -> Self {
        ConfigError {
            path: format!("team[{}].model", e.entry),
            message: format!("{}: {}", e.file.display(), e.source),
        }
    }
}

/// A scenario that cannot be used, as the CLI names it: `ORIGIN: KEY: MESSAGE`, one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}: {error}")]
pub struct LoadError {
    /// The scenario file, or `default scenario`.
    pub origin: String,
    /// The key and what is wrong with it.
    pub error: ConfigError,
}

/// The scenario file `config` (or the embedded default) with the `KEY=VALUE` overrides `set`,
/// validated, its team's model files read and checked: what `hetsearch run` loads.
pub fn load_scenario(config: Option<&Path>, set: &[String]) -> Result<Scenario, LoadError> {
    let result = match config {
        Some(p) => Scenario::load(p, set),
        None => Scenario::default_with(set),
    };
    result
        .and_then(|s| match load_team(&s) {
            Ok(_) => Ok(s),
            Err(e) => Err(ConfigError::from(e)),
        })
        .map_err(|error| LoadError {
            origin: config.map_or("default scenario".to_string(), |p| p.display().to_string()),
            error,
        })
}

/// The TD model of every team entry of a validated scenario, `None` where an entry names none.
///
/// Each file is read from the path validation resolved ([`Scenario::model_files`]) and checked
/// against the entry's kind.
pub fn load_team(scenario: &Scenario) -> Result<Vec<Option<TdModel>>, TeamModelError> {
    (0..scenario.config.team.len())
        .map(|entry| load_entry(scenario, entry))
        .collect()
}

/// The TD model of team entry `entry` of a validated scenario, if the entry names one.
pub fn load_entry(scenario: &Scenario, entry: usize) -> Result<Option<TdModel>, TeamModelError> {
    let Some(Some(path)) = scenario.model_files.get(entry) else {
        return Ok(None);
    };
    let file = scenario
        .config
        .team
        .get(entry)
        .and_then(|t| t.model.clone())
        .unwrap_or_else(|| path.clone());
    let kind = scenario
        .agents
        .iter()
        .find(|a| a.team == entry)
        .map_or("", |a| scenario.kinds[a.kind].name.as_str());
    load(path, kind, &scenario.config.td)
        .map(Some)
        .map_err(|source| TeamModelError { entry, file, source })
}

/// Write a model file (creating its folder), returning the bytes written.
pub fn save(path: &Path, model: &TdModel) -> Result<Vec<u8>, ModelError> {
    let io = |e: std::io::Error| ModelError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let bytes = encode_model(model)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(path, &bytes).map_err(io)?;
    Ok(bytes)
}

/// FNV-1a, 64 bits: a stable hash for config fingerprints.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Magic bytes that open a model file.
pub const MODEL_MAGIC: [u8; 8] = *b"HSTDMODL";

/// Version of the model file layout.
///
/// Version 2 added the architecture (version 1 held linear weights only).
pub const MODEL_VERSION: u16 = 2;

/// Largest model file, bytes.
pub const MAX_MODEL: usize = 256 * 1024;

fn model_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_MODEL>()
}

/// Encode a TD model file: [`MODEL_MAGIC`], [`MODEL_VERSION`], then the model.
pub fn encode_model(m: &TdModel) -> Result<Vec<u8>, ModelError> {
    let enc = |e: bincode::error::EncodeError| ModelError::Corrupt(e.to_string());
    let mut bytes = bincode::serde::encode_to_vec((MODEL_MAGIC, MODEL_VERSION), model_config()).map_err(enc)?;
    bytes.extend(bincode::serde::encode_to_vec(m, model_config()).map_err(enc)?);
    if bytes.len() > MAX_MODEL {
        return Err(ModelError::Corrupt(format!(
            "{} bytes; at most {MAX_MODEL}",
            bytes.len()
        )));
    }
    Ok(bytes)
}

/// Decode a TD model file from untrusted bytes.
///
/// Magic and version come first, so that a file of another version is named as such; then the
/// whole rest, with no trailing bytes.
pub fn decode_model(bytes: &[u8]) -> Result<TdModel, ModelError> {
    if bytes.len() > MAX_MODEL {
        return Err(ModelError::Corrupt(format!(
            "{} bytes; at most {MAX_MODEL}",
            bytes.len()
        )));
    }
    if bytes.len() < MODEL_MAGIC.len() || bytes[..MODEL_MAGIC.len()] != MODEL_MAGIC {
        return Err(ModelError::Magic);
    }
    let ((_, version), used): (([u8; 8], u16), usize) =
        bincode::serde::decode_from_slice(bytes, model_config()).map_err(|e| ModelError::Corrupt(e.to_string()))?;
    if version != MODEL_VERSION {
        return Err(ModelError::Version {
            found: version,
            expected: MODEL_VERSION,
        });
    }
    let rest = &bytes[used..];
    match bincode::serde::decode_from_slice::<TdModel, _>(rest, model_config()) {
        Ok((m, n)) if n == rest.len() => Ok(m),
        Ok(_) => Err(ModelError::Corrupt("trailing bytes".into())),
        Err(e) => Err(ModelError::Corrupt(e.to_string())),
    }
}

#[cfg(test)]
mod tests;
