//! What a run leaves: its record, timeline rows and per-agent maps.

use crate::belief::{Belief, MapError};
use crate::config::Scenario;
use crate::grid::{Grid, Pos};
use crate::ownership::metrics::ClaimStats;
use crate::wire::{DropCounts, FinalReport, MessageCounters};
use crate::world::World;
use std::collections::BTreeMap;

/// One row of the timeline.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TimelineRow {
    /// The tick.
    pub tick: u64,
    /// Mean KL of sampled agents' predicted maps to the truth (latest sample).
    pub kl: Option<f64>,
    /// Mean RMSE of the same (latest sample).
    pub rmse: Option<f64>,
    /// Fraction of cells inside any footprint so far.
    pub coverage: f64,
    /// Targets marked so far.
    pub targets_marked: usize,
    /// Peer messages sent so far (all agents).
    pub sent: u64,
    /// Peer messages delivered so far (all receivers).
    pub delivered: u64,
    /// Peer messages dropped so far (all receivers, all causes).
    pub dropped: u64,
    /// Bytes of repair traffic (digests and retransmissions) sent so far (all agents).
    pub repair_bytes: u64,
    /// Largest RMS difference between a sampled agent's predicted mean and the common map's.
    ///
    /// It is taken at the latest sample.
    pub divergence: Option<f64>,
    /// Sampled agents whose field belief equals the common map exactly (latest sample).
    pub agreeing: Option<usize>,
    /// Tiles claimed by two or more live agents of one kind.
    pub conflicts: usize,
    /// Tiles whose sole owner became another agent at this tick.
    pub handovers: usize,
    /// Fraction of this tick's footprint area on cells another agent of the looker's kind
    /// covered at an earlier tick (0 without looks).
    pub duplicated: f64,
    /// Tiles last claimed by a lost agent that no live agent claims yet.
    pub orphans: usize,
    /// Live agents.
    pub live: usize,
}

/// The re-negotiation of a lost agent's tiles.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Reassignment {
    /// The lost agent.
    pub agent: u32,
    /// Tick it was declared lost.
    pub lost_at: u64,
    /// Tiles it claimed when lost.
    pub tiles: usize,
    /// Tick by which every one of them had a live owner again.
    pub reassigned_at: Option<u64>,
}

/// An agent's final maps, as it reported them.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentMaps {
    /// Predicted mean.
    pub mean: Grid<f32>,
    /// Predicted variance.
    pub var: Grid<f32>,
    /// Responsible kind per cell.
    pub responsible: Grid<u8>,
    /// Precision added by readings (no prior).
    pub precision: Grid<f32>,
}

/// Everything a run produced, for the report.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The scenario.
    pub scenario: Scenario,
    /// The truth.
    pub world: World,
    /// Ticks run.
    pub ticks: u64,
    /// Per target (in `world.targets` order), the tick it was first marked.
    pub marked_at: Vec<Option<u64>>,
    /// Marks on cells without a target.
    pub false_marks: u64,
    /// The cells without a target that any agent marked, with the tick of the first mark.
    pub false_marked: BTreeMap<Pos, u64>,
    /// Per agent, its positions at every tick it was alive.
    pub trajectories: Vec<Vec<Pos>>,
    /// Per agent, Euclidean distance travelled, cells.
    pub distance: Vec<f64>,
    /// Per agent, the tick it was declared lost and why.
    pub lost: Vec<Option<(u64, String)>>,
    /// Per tick.
    pub timeline: Vec<TimelineRow>,
    /// Per agent, its final report (None if lost).
    pub finals: Vec<Option<FinalReport>>,
    /// Final maps of the sampled agents.
    pub maps: BTreeMap<u32, AgentMaps>,
    /// Final map error of the sampled agents, mean.
    pub final_error: Option<MapError>,
    /// Cells covered by any footprint.
    pub covered: Grid<bool>,
    /// The common map: the centralised fusion of every observation taken in the run.
    pub common: Belief,
    /// Per agent, the tiles it claimed last (row-major tile indices).
    pub claims: BTreeMap<u32, Vec<u32>>,
    /// The reassignments of the tiles of every lost agent that held tiles.
    ///
    /// Per such agent: when it was lost, how many tiles it held, and the tick by which every one of
    /// them had a live owner again.
    pub reassignments: Vec<Reassignment>,
    /// Conflicts and hand-overs of the agents' announced tiles over the run.
    pub claim_stats: ClaimStats,
    /// Fraction of all footprint area on cells another agent of the looker's kind covered at an
    /// earlier tick.
    pub duplicated: f64,
    /// Per kind (team order), the fraction of its footprint area under canopy.
    pub looks_under_canopy: Vec<f64>,
    /// Wall time of the ticks, seconds.
    pub wall_seconds: f64,
    /// Wall time from launch to the first tick, seconds.
    pub startup_seconds: f64,
    /// Actions the world refused, by cause.
    ///
    /// The causes: not from the agent they name, undecodable, or refused by the transport
    /// (unauthenticated, replayed, evicted).
    pub refused: DropCounts,
}

impl RunRecord {
    /// Whether `c` is under canopy; `None` in a world without canopy.
    pub fn covered_at(&self, c: Pos) -> Option<bool> {
        (self.scenario.config.world.canopy.cover > 0.0).then(|| self.world.canopy[c] >= 0.5)
    }

    /// Tick at which the last target was marked, if all were.
    pub fn ticks_to_mark_all(&self) -> Option<u64> {
        self.marked_at
            .iter()
            .copied()
            .try_fold(0u64, |acc, t| t.map(|t| acc.max(t + 1)))
    }

    /// Message counters summed over agents that reported.
    pub fn messages(&self) -> MessageCounters {
        let mut c = MessageCounters::default();
        for f in self.finals.iter().flatten() {
            c.add(&f.messages);
        }
        c
    }
}

/// The mean of several agents' map errors; `None` for none.
pub(super) fn mean_error(errors: &[MapError]) -> Option<MapError> {
    let k = errors.len() as f64;
    (!errors.is_empty()).then(|| MapError {
        kl: errors.iter().map(|e| e.kl).sum::<f64>() / k,
        rmse: errors.iter().map(|e| e.rmse).sum::<f64>() / k,
    })
}

/// Root-mean-square difference of two grids of the same shape.
pub fn rms_difference(a: &Grid<f32>, b: &Grid<f32>) -> f64 {
    let n = a.len().max(1) as f64;
    let s: f64 = a
        .as_slice()
        .iter()
        .zip(b.as_slice())
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    (s / n).sqrt()
}

/// Agents whose maps are sampled for the report: at most 8, evenly spaced, agent 0 first.
pub fn sampled_agents(n: usize) -> Vec<u32> {
    let step = n.div_ceil(8).max(1);
    (0..n).step_by(step).map(|i| i as u32).collect()
}
