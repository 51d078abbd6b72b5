//! Agent kind files (`agents/*.toml`): speed and sensor, built in or on disk.
//!
//! A [`KindConfig`] is one kind with its [`SensorConfig`]. [`load_kind`] finds a kind by name or
//! path ([`BUILTIN_KINDS`] when no file matches) and [`parse_kind`] validates its text.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::check::{check_open_low, check_range};
use super::{deserialize_with_path, one_line, ConfigError};

/// Agent kinds shipped with the crate, usable by name from anywhere.
pub const BUILTIN_KINDS: &[(&str, &str)] = &[
    ("uav", include_str!("../../agents/uav.toml")),
    ("ugv", include_str!("../../agents/ugv.toml")),
    ("beam", include_str!("../../agents/beam.toml")),
];

/// An agent kind file (`agents/<name>.toml`); every key is required.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KindConfig {
    /// The kind's name, unique in a team: non-empty, `[A-Za-z0-9_-]`. Required.
    pub name: String,
    /// Speed, cells per tick (Chebyshev). Required; 1..=64.
    pub speed: u32,
    /// The sensor (`[sensor]`). Required.
    pub sensor: SensorConfig,
}

/// A kind's sensor (`[sensor]` of a kind file); every key is required.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Footprint half-width `r`, cells. Required; 0..=64.
    pub radius: u32,
    /// Footprint Gaussian std `s`, cells. Required; >0..=64.
    pub spread: f64,
    /// Reading noise std `σ0` at the footprint centre, in field units. Required; >0..=10.
    pub noise: f64,
    /// Detection probability `pd` at the footprint centre. Required; >0..=1.
    pub detect: f64,
    /// False-alarm probability `pfa`, per cell and look. Required; 0..detect (detect excluded).
    pub false_alarm: f64,
    /// How much canopy hides a cell from this sensor.
    ///
    /// Under canopy `c(x)`, detection and a reading's information scale with `1 − occlusion·c`.
    /// Default 0 (canopy hides nothing); 0..=1.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub occlusion: f64,
    /// Per look, the probability that a detected decoy is recognised as one.
    ///
    /// A decoy that is detected but not recognised raises an alarm, as a target does. Default 1
    /// (every decoy recognised); 0..=1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub discrimination: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn one() -> f64 {
    1.0
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

/// Load a kind by built-in name, by `agents/<name>.toml` (near `base` or here), or by path.
///
/// A file on disk wins over the built-in of the same name, so users can edit `agents/`.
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
    check_range("sensor.occlusion", s.occlusion, 0.0, 1.0, "0..=1")?;
    check_range("sensor.discrimination", s.discrimination, 0.0, 1.0, "0..=1")?;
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
