//! The `[world]` section: the grid, the ground-truth field, the targets and the agents' prior.
//!
//! [`WorldConfig`] holds the keys, [`PriorKind`] and [`StartKind`] the closed choices among them;
//! [`validate_world`] checks every value and names its key path (`world.width`).

use serde::{Deserialize, Serialize};

use super::check::check_range;
use super::ConfigError;

/// The world: grid, ground-truth field, targets and the agents' prior.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Grid width, cells. Default 64; 4..=4096.
    pub width: usize,
    /// Grid height, cells. Default 64; 4..=4096.
    pub height: usize,
    /// Number of Gaussians `m` in the field, drawn uniformly from this inclusive range.
    ///
    /// A count. Default [16, 32]; `[lo, hi]` with 1 <= lo <= hi <= 1024.
    pub gaussians: [u32; 2],
    /// Range of each Gaussian's standard deviations, as a fraction of the width.
    ///
    /// Default [0.03, 0.12]; `[lo, hi]` with 0 < lo <= hi <= 2.
    pub sigma: [f64; 2],
    /// Upper bound on |ρ|, the correlation of each Gaussian. Unitless. Default 0.7; 0..=0.99.
    pub correlation: f64,
    /// η, the field's floor: every cell's value is at least this. Default 0.1; 0..1 (1 excluded).
    pub baseline: f64,
    /// Number of static targets. Default 6; 1..=width·height.
    pub targets: usize,
    /// The agents' starting belief: `empty` or `given`. Default `empty`.
    pub prior: PriorKind,
    /// Std of the a-priori map's noise where the uncertainty map is 1, with `prior = "given"`.
    ///
    /// In field units (the field is in [0, 1]). Default 0.3; 0..=1.
    pub prior_noise: f64,
    /// Where the agents start: `edge` or `spread`. Default `edge`.
    ///
    /// `edge` spreads them along the bottom edge, as a team deployed from one side; `spread` puts
    /// them on an even lattice over the whole map, as a team dropped across the area.
    pub start: StartKind,
    /// Patches of canopy (trees) over the map, which hide what is under them from some sensors.
    ///
    /// Default none (`cover = 0`).
    #[serde(skip_serializing_if = "CanopyConfig::is_none")]
    pub canopy: CanopyConfig,
    /// Decoys: objects that a sensor which cannot tell them apart reports as targets.
    ///
    /// Placed from the same density as the targets, never on one. Marking a decoy is a false
    /// mark. Default 0; 0..=width·height − targets.
    #[serde(skip_serializing_if = "is_zero")]
    pub decoys: usize,
}

/// The `[world.canopy]` section: how much of the map is under cover, in how many patches.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CanopyConfig {
    /// Fraction of the cells under canopy. Default 0 (none: the world without it); 0..=0.9.
    pub cover: f64,
    /// Number of patches, drawn uniformly from this inclusive range.
    ///
    /// Default [3, 8]; `[lo, hi]` with 1 <= lo <= hi <= 64.
    pub patches: [u32; 2],
    /// Whether the agents start knowing the canopy map (aerial imagery).
    ///
    /// With false, each reading reports which of its cells are under canopy, and an agent learns
    /// the map from its own readings and its peers'; until then it plans as if a cell were open.
    /// Default true.
    pub known: bool,
}

impl Default for CanopyConfig {
    fn default() -> Self {
        Self {
            cover: 0.0,
            patches: [3, 8],
            known: true,
        }
    }
}

impl CanopyConfig {
    /// Whether there is no canopy (and the section is left out when the config is written).
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }
}

fn is_zero(n: &usize) -> bool {
    *n == 0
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
            canopy: CanopyConfig::default(),
            decoys: 0,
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

/// Check every `[world]` value.
pub(super) fn validate_world(w: &WorldConfig) -> Result<(), ConfigError> {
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
    check_range("world.canopy.cover", w.canopy.cover, 0.0, 0.9, "0..=0.9")?;
    let [p0, p1] = w.canopy.patches;
    if p0 < 1 || p1 < p0 || p1 > 64 {
        return Err(ConfigError::new(
            "world.canopy.patches",
            format!("[{p0}, {p1}] is not a range; allowed [lo, hi] with 1 <= lo <= hi <= 64"),
        ));
    }
    let free = cells - w.targets as f64;
    check_range(
        "world.decoys",
        w.decoys as f64,
        0.0,
        free.max(0.0),
        "0..=width*height-targets",
    )?;
    Ok(())
}
