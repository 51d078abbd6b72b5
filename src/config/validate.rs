//! The validation pass: every section's ranges, the team's kinds and agents, their start cells.
//!
//! [`Scenario::validate`] checks each section (the checks sit beside its structs), loads and
//! de-duplicates the team's kinds, expands the team entries into agents and places them.

use std::path::Path;

use super::belief::{validate_belief, validate_decompose};
use super::comms::validate_comms;
use super::consensus::{validate_consensus, validate_ownership};
use super::coverage::validate_coverage_policies;
use super::faults::validate_faults;
use super::kinds::{load_kind, KindConfig};
use super::report::validate_report;
use super::runtime::validate_runtime;
use super::team::PolicyKind;
use super::world::{validate_world, StartKind};
use super::{check::check_range, td, AgentSpec, ConfigError, Scenario, ScenarioConfig};
use crate::grid::Pos;

impl Scenario {
    /// Validate a parsed configuration.
    pub fn validate(config: ScenarioConfig, base: &Path) -> Result<Self, ConfigError> {
        check_range("max_ticks", config.max_ticks as f64, 1.0, 1e7, "1..=10000000")?;
        validate_world(&config.world)?;
        validate_comms(&config.comms)?;
        validate_runtime(&config.runtime)?;
        validate_belief(&config.belief)?;
        validate_decompose(&config.decompose, &config.world)?;
        validate_coverage_policies(&config.ergodic, &config.hedac)?;
        validate_report(&config.report)?;
        validate_consensus(&config.consensus)?;
        validate_ownership(&config.ownership)?;
        td::validate(&config.td)?;

        if config.team.is_empty() {
            return Err(ConfigError::new("team", "at least one [[team]] entry is required"));
        }
        let mut kinds: Vec<KindConfig> = Vec::new();
        let mut agents = Vec::new();
        let mut model_files = Vec::new();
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
                        PolicyKind::available_names()
                    ),
                ));
            }
            if entry.model.is_some() && entry.policy != PolicyKind::Td {
                return Err(ConfigError::new(
                    format!("{path}.model"),
                    "a model file applies only to policy = \"td\"",
                ));
            }
            model_files.push(entry.model.as_ref().map(|file| base.join(file)));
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
            model_files,
        })
    }
}

/// Agents start spread evenly along the bottom edge, as a team deployed from one side.
fn start_position(i: usize, n: usize, width: usize, height: usize) -> Pos {
    let x = ((2 * i + 1) * width / (2 * n)).min(width - 1);
    let row = (i * width / n.max(1)) / width; // 0: one row suffices for n <= width
    Pos::new(x as i32, row.min(height - 1) as i32)
}

/// Agents start on an even lattice of `cols × rows ≥ n` cells over the map, in row-major order.
///
/// The lattice's cells are the cell centres of a grid as square as the map allows.
fn spread_position(i: usize, n: usize, width: usize, height: usize) -> Pos {
    let n = n.max(1);
    let cols = ((n as f64 * width as f64 / height as f64).sqrt().ceil() as usize).clamp(1, n);
    let rows = n.div_ceil(cols);
    let (c, r) = (i % cols, i / cols);
    let x = ((2 * c + 1) * width / (2 * cols)).min(width - 1);
    let y = ((2 * r + 1) * height / (2 * rows)).min(height - 1);
    Pos::new(x as i32, y as i32)
}
