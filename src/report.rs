//! The run's report: `results.json`, `timeline.csv` and the figures a paper would show.
//!
//! [`Results`] is the JSON summary built from a [`RunRecord`]; [`write()`] puts it, the timeline and
//! the PNG figures (ground truth with trajectories and targets, predicted mean, variance,
//! responsible map, map error over time) into the output directory. The report is the only place
//! where beliefs are compared with the truth.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::{RuntimeMode, ScenarioConfig};
use crate::figures;
use crate::grid::Pos;
use crate::runtime::RunRecord;
use crate::wire::DropCause;

mod plots;
pub mod replay;
mod timeline;

pub use plots::ground_truth_pixels;

/// Errors writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// JSON serialisation failed.
    #[error("results.json: {0}")]
    Json(#[from] serde_json::Error),
    /// A figure failed.
    #[error("figure {name}: {source}")]
    Figure {
        /// The figure.
        name: String,
        /// The cause.
        source: figures::FigureError,
    },
}

/// Map error summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapErrorSummary {
    /// KL of the normalised truth to the sampled agents' final predicted maps (mean), nats.
    pub kl_final: Option<f64>,
    /// RMSE of the same, field units.
    pub rmse_final: Option<f64>,
    /// Agents whose maps were sampled.
    pub sampled_agents: Vec<u32>,
}

/// Message summary over all agents.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MessageSummary {
    /// Peer messages published.
    pub sent: u64,
    /// Bytes published.
    pub sent_bytes: u64,
    /// Deliveries (one message to one receiver).
    pub delivered: u64,
    /// Drops at receivers, all causes.
    pub dropped: u64,
    /// Drops by cause.
    pub dropped_by_cause: BTreeMap<DropCause, u64>,
    /// Peer observations fused.
    pub fused: u64,
    /// Deliveries plus drops: every (message, receiver) pair the link model decided on.
    pub offered: u64,
    /// Actions the world refused, by cause; absent when there were none.
    ///
    /// The causes: not from the agent they name, undecodable, refused by the transport.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub refused_by_world: BTreeMap<DropCause, u64>,
}

/// The common map and its repair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConsensusSummary {
    /// Bytes of repair traffic (digests and retransmissions), all agents.
    pub repair_bytes: u64,
    /// Repair bytes per agent per tick.
    pub repair_bytes_per_agent_tick: f64,
    /// Largest RMS difference between a sampled agent's final predicted mean and the common map's.
    pub divergence_final: Option<f64>,
    /// Largest divergence seen at any sample.
    pub divergence_max: Option<f64>,
    /// Agents whose final field belief equals the common map exactly.
    pub agents_equal_to_common_map: usize,
    /// Hash of the common map's field accumulators (hex).
    pub common_field_hash: String,
}

/// Region ownership.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OwnershipSummary {
    /// Whether negotiation was on.
    pub enabled: bool,
    /// Conflicts (tiles two live agents of one kind each believe they own) per tick, mean.
    pub conflicts_mean: f64,
    /// Conflicts (tiles with two live owners) at the last tick.
    pub conflicts_final: usize,
    /// Most conflicts at any tick.
    pub conflicts_max: usize,
    /// Ticks with at least one conflict.
    pub ticks_with_conflicts: usize,
    /// Conflicts seen: a tile's run of consecutive conflicting ticks is one.
    pub conflicts_seen: usize,
    /// How long a conflict lasted, ticks, median (one still open at the end counts to the end).
    pub conflict_life_median: Option<f64>,
    /// The same, 90th percentile.
    pub conflict_life_p90: Option<f64>,
    /// Hand-overs: a tile's sole owner became another agent.
    pub handovers: u64,
    /// Hand-overs per tile that had a sole owner at some tick.
    pub handovers_per_tile: f64,
    /// Fraction of footprint area on cells another agent of the looker's kind covered earlier.
    ///
    /// Measured with negotiation on or off, so the two can be compared.
    pub duplicated_coverage: f64,
    /// Bytes of ownership traffic (claim sets), all agents.
    pub bytes: u64,
    /// The same per agent per tick.
    pub bytes_per_agent_tick: f64,
    /// Orphaned tiles at the last tick.
    pub orphans_final: usize,
    /// Per lost agent: its tiles and how many ticks until all had live owners.
    pub reassignments: Vec<crate::runtime::Reassignment>,
    /// Largest re-assignment latency, ticks (lost to all tiles re-owned).
    pub reassignment_latency_max: Option<u64>,
    /// Tiles claimed at the end, by agent.
    pub tiles_claimed: BTreeMap<u32, usize>,
}

/// One agent's line in the results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentSummary {
    /// Agent id.
    pub id: u32,
    /// Kind name.
    pub kind: String,
    /// Policy name.
    pub policy: String,
    /// Euclidean distance travelled, cells.
    pub distance: f64,
    /// Tick it was declared lost, if it was.
    pub lost_at: Option<u64>,
    /// Why it was declared lost.
    pub lost_reason: Option<String>,
    /// Hash of its final belief (hex), if it reported.
    pub belief_hash: Option<String>,
}

/// One target's line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetSummary {
    /// Where it is.
    pub pos: Pos,
    /// Tick it was first marked.
    pub marked_at: Option<u64>,
    /// Whether it is under canopy; left out in a world without canopy.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covered: Option<bool>,
}

/// `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Results {
    /// The run seed.
    pub seed: u64,
    /// `tasks` or `processes`.
    pub mode: RuntimeMode,
    /// Ticks run.
    pub ticks: u64,
    /// Number of targets.
    pub targets_total: usize,
    /// Targets marked.
    pub targets_marked: usize,
    /// Ticks until every target was marked; null if not all were.
    pub ticks_to_mark_all: Option<u64>,
    /// Per target.
    pub targets: Vec<TargetSummary>,
    /// Per decoy, with the tick it was first (falsely) marked; left out in a world without.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub decoys: Vec<TargetSummary>,
    /// Map error.
    pub map_error: MapErrorSummary,
    /// Final coverage: fraction of cells inside any footprint.
    pub coverage: f64,
    /// Messages.
    pub messages: MessageSummary,
    /// Marks on cells without a target.
    pub false_marks: u64,
    /// Per kind, the fraction of its footprint area under canopy; left out without canopy.
    ///
    /// Where ownership works, the kind responsible for the canopy tiles spends more of its
    /// looks there.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub looks_under_canopy: BTreeMap<String, f64>,
    /// Per kind, the share of its agents' ticks spent where their own responsible maps give
    /// their kind (as each agent believed, not the truth).
    pub time_in_own_region: BTreeMap<String, f64>,
    /// The common map and its repair.
    pub consensus: ConsensusSummary,
    /// Region ownership.
    pub ownership: OwnershipSummary,
    /// Per agent.
    pub agents: Vec<AgentSummary>,
    /// A hash over every agent's final belief hash (hex), for determinism checks.
    pub belief_hash: String,
    /// Wall time of the ticks, seconds (wall clock).
    pub wall_seconds: f64,
    /// Ticks per second (wall clock).
    pub ticks_per_second: f64,
    /// Launch to first tick, seconds (wall clock).
    pub startup_seconds: f64,
    /// The configuration as validated.
    pub config: ScenarioConfig,
}

/// Keys of `results.json` that depend on the wall clock.
///
/// Everything else is a function of the scenario and seed.
pub const WALL_CLOCK_KEYS: [&str; 3] = ["wall_seconds", "ticks_per_second", "startup_seconds"];

impl Results {
    /// Summarise a run.
    pub fn from_record(r: &RunRecord) -> Results {
        let sc = &r.scenario;
        let msgs = r.messages();
        let dropped = msgs.dropped_total();
        let agents = sc
            .agents
            .iter()
            .map(|a| AgentSummary {
                id: a.id,
                kind: sc.kinds[a.kind].name.clone(),
                policy: a.policy.name().to_string(),
                distance: r.distance[a.id as usize],
                lost_at: r.lost[a.id as usize].as_ref().map(|l| l.0),
                lost_reason: r.lost[a.id as usize].as_ref().map(|l| l.1.clone()),
                belief_hash: r.finals[a.id as usize]
                    .as_ref()
                    .map(|f| format!("{:016x}", f.belief_hash)),
            })
            .collect();
        let mut h = 0u64;
        for f in &r.finals {
            h = crate::rng::mix64(h ^ f.as_ref().map_or(0, |f| f.belief_hash));
        }
        let covered = r.covered.as_slice().iter().filter(|&&c| c).count();
        Results {
            seed: sc.config.seed,
            mode: sc.config.runtime.mode,
            ticks: r.ticks,
            targets_total: r.world.targets.len(),
            targets_marked: r.marked_at.iter().filter(|m| m.is_some()).count(),
            ticks_to_mark_all: r.ticks_to_mark_all(),
            targets: r
                .world
                .targets
                .iter()
                .zip(&r.marked_at)
                .map(|(&pos, &marked_at)| TargetSummary {
                    pos,
                    marked_at,
                    covered: r.covered_at(pos),
                })
                .collect(),
            decoys: r
                .world
                .decoys
                .iter()
                .map(|&pos| TargetSummary {
                    pos,
                    marked_at: r.false_marked.get(&pos).copied(),
                    covered: r.covered_at(pos),
                })
                .collect(),
            map_error: MapErrorSummary {
                kl_final: r.final_error.map(|e| e.kl),
                rmse_final: r.final_error.map(|e| e.rmse),
                sampled_agents: r.maps.keys().copied().collect(),
            },
            coverage: covered as f64 / r.covered.len() as f64,
            messages: MessageSummary {
                sent: msgs.sent,
                sent_bytes: msgs.sent_bytes,
                delivered: msgs.delivered,
                dropped,
                offered: msgs.delivered + dropped,
                dropped_by_cause: msgs.dropped.to_map(),
                fused: msgs.fused,
                refused_by_world: r.refused.to_map(),
            },
            false_marks: r.false_marks,
            looks_under_canopy: if sc.config.world.canopy.cover > 0.0 {
                sc.kinds
                    .iter()
                    .zip(&r.looks_under_canopy)
                    .map(|(k, &f)| (k.name.clone(), f))
                    .collect()
            } else {
                BTreeMap::new()
            },
            time_in_own_region: sc
                .kinds
                .iter()
                .enumerate()
                .filter_map(|(k, spec)| {
                    let (acted, inside) = sc
                        .agents
                        .iter()
                        .filter(|a| a.kind == k)
                        .filter_map(|a| r.finals.get(a.id as usize)?.as_ref())
                        .fold((0u64, 0u64), |(t, i), f| {
                            (t.saturating_add(f.ticks_acted), i.saturating_add(f.ticks_in_region))
                        });
                    (acted > 0).then(|| (spec.name.clone(), inside as f64 / acted as f64))
                })
                .collect(),
            consensus: {
                let common = r.common.field_hash();
                let reference = r.common.predict(
                    &crate::belief::Smoother::new(sc.config.belief.length_scale),
                    &mut Default::default(),
                );
                ConsensusSummary {
                    repair_bytes: msgs.repair_bytes,
                    repair_bytes_per_agent_tick: msgs.repair_bytes as f64
                        / (r.ticks.max(1) * sc.team_size() as u64) as f64,
                    divergence_final: r
                        .maps
                        .values()
                        .map(|m| crate::runtime::rms_difference(&m.mean, &reference.mean))
                        .max_by(f64::total_cmp),
                    divergence_max: r.timeline.iter().filter_map(|t| t.divergence).max_by(f64::total_cmp),
                    agents_equal_to_common_map: r.finals.iter().flatten().filter(|f| f.field_hash == common).count(),
                    common_field_hash: format!("{common:016x}"),
                }
            },
            ownership: OwnershipSummary {
                enabled: sc.config.ownership.enabled,
                conflicts_mean: r.claim_stats.conflicts_mean,
                conflicts_final: r.timeline.last().map_or(0, |t| t.conflicts),
                conflicts_max: r.timeline.iter().map(|t| t.conflicts).max().unwrap_or(0),
                ticks_with_conflicts: r.claim_stats.ticks_with_conflicts,
                conflicts_seen: r.claim_stats.conflicts_seen,
                conflict_life_median: r.claim_stats.conflict_life_median,
                conflict_life_p90: r.claim_stats.conflict_life_p90,
                handovers: r.claim_stats.handovers,
                handovers_per_tile: r.claim_stats.handovers_per_tile(),
                duplicated_coverage: r.duplicated,
                bytes: msgs.ownership_bytes,
                bytes_per_agent_tick: msgs.ownership_bytes as f64 / (r.ticks.max(1) * sc.team_size() as u64) as f64,
                orphans_final: r.timeline.last().map_or(0, |t| t.orphans),
                reassignments: r.reassignments.clone(),
                reassignment_latency_max: r
                    .reassignments
                    .iter()
                    .filter_map(|x| x.reassigned_at.map(|t| t.saturating_sub(x.lost_at)))
                    .max(),
                tiles_claimed: r.claims.iter().map(|(&a, t)| (a, t.len())).collect(),
            },
            agents,
            belief_hash: format!("{h:016x}"),
            wall_seconds: r.wall_seconds,
            ticks_per_second: if r.wall_seconds > 0.0 {
                r.ticks as f64 / r.wall_seconds
            } else {
                0.0
            },
            startup_seconds: r.startup_seconds,
            config: sc.config.clone(),
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Write `results.json`, `timeline.csv` and (unless disabled) the figures into `dir`.
pub fn write(dir: &Path, record: &RunRecord) -> Result<Results, ReportError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let results = Results::from_record(record);
    let path = dir.join("results.json");
    std::fs::write(&path, serde_json::to_string_pretty(&results)?).map_err(io_err(&path))?;
    timeline::write(&dir.join("timeline.csv"), record)?;
    if record.scenario.config.report.figures {
        plots::write_figures(dir, record)?;
    }
    Ok(results)
}
