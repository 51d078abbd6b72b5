//! The training checkpoint: every replica's weights and curve between rounds, in a versioned
//! file written atomically.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{ReplicaState, TrainError};
use crate::model::Architecture;

/// The saved state of a training between rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Fingerprint of the scenario ([`super::config_hash`]).
    pub config_hash: u64,
    /// `--seed`.
    pub seed: u64,
    /// `--batch`.
    pub batch: u64,
    /// The architecture per TD kind index.
    pub arch: BTreeMap<usize, Architecture>,
    /// Every replica's state.
    pub replicas: Vec<ReplicaState>,
}

/// Magic bytes of a checkpoint file.
const CHECKPOINT_MAGIC: [u8; 8] = *b"HSTDCKPT";
/// Version of the checkpoint layout.
const CHECKPOINT_VERSION: u16 = 1;
/// Largest checkpoint file, bytes.
const MAX_CHECKPOINT: usize = 256 * 1024 * 1024;

fn checkpoint_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_CHECKPOINT>()
}

impl Checkpoint {
    /// Write it atomically (a temporary file renamed over the old one).
    pub fn save(&self, path: &Path) -> Result<(), TrainError> {
        let err = |message: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            message,
        };
        let mut bytes = bincode::serde::encode_to_vec((CHECKPOINT_MAGIC, CHECKPOINT_VERSION), checkpoint_config())
            .map_err(|e| err(e.to_string()))?;
        bytes.extend(bincode::serde::encode_to_vec(self, checkpoint_config()).map_err(|e| err(e.to_string()))?);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, &bytes).map_err(|e| err(e.to_string()))?;
        std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
    }

    /// Read one; `None` if the file does not exist.
    pub fn load(path: &Path) -> Result<Option<Checkpoint>, TrainError> {
        let err = |message: String| TrainError::Checkpoint {
            path: path.to_path_buf(),
            message,
        };
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(err(e.to_string())),
        };
        if bytes.len() < 8 || bytes[..8] != CHECKPOINT_MAGIC {
            return Err(err("not a hetsearch training checkpoint".into()));
        }
        let ((_, version), used): (([u8; 8], u16), usize) =
            bincode::serde::decode_from_slice(&bytes, checkpoint_config()).map_err(|e| err(e.to_string()))?;
        if version != CHECKPOINT_VERSION {
            return Err(err(format!(
                "checkpoint version {version}; this build reads version {CHECKPOINT_VERSION}"
            )));
        }
        match bincode::serde::decode_from_slice::<Checkpoint, _>(&bytes[used..], checkpoint_config()) {
            Ok((c, n)) if used + n == bytes.len() => Ok(Some(c)),
            Ok(_) => Err(err("trailing bytes".into())),
            Err(e) => Err(err(format!("corrupt: {e}"))),
        }
    }
}
