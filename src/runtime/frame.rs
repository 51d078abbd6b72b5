//! What the world knows at the end of a tick, for a recorder or a live view ([`Frame`]).
//!
//! [`super::Progress::frame`] hands one over after every tick. Everything in it is the world's own
//! (the truth, every position, the counts agents report in their actions): it is for people
//! watching a run, never for an agent.

use std::collections::{BTreeMap, BTreeSet};

use crate::belief::{Belief, Predicted};
use crate::grid::{Grid, Pos};
use crate::wire::DropCounts;

use super::TimelineRow;

/// The world at the end of tick [`Frame::tick`].
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// The tick.
    pub tick: u64,
    /// Every agent's position after the tick's moves (a lost agent's last one).
    pub positions: &'a [Pos],
    /// The cells each agent marked this tick.
    pub marks: &'a BTreeMap<u32, Vec<Pos>>,
    /// Per target, the tick it was first marked at.
    pub marked_at: &'a [Option<u64>],
    /// Per agent, its counts as of its last action: peer messages sent, delivered, dropped, and
    /// repair bytes sent.
    pub counters: &'a [[u64; 4]],
    /// Per agent, its drops by cause as of its last action.
    pub dropped: &'a [DropCounts],
    /// Agents still in the run.
    pub live: &'a BTreeSet<u32>,
    /// The tiles each agent claimed in its last action.
    pub claims: &'a BTreeMap<u32, Vec<u32>>,
    /// The tick's timeline row (as in `timeline.csv`).
    pub row: &'a TimelineRow,
    /// At ticks where the sampled agents' maps came in (every `report.every`): the common map.
    pub common: Option<Common<'a>>,
}

/// The common map at a sample tick, and the sampled agents' own maps against it.
#[derive(Debug, Clone, Copy)]
pub struct Common<'a> {
    /// The world's fusion of every observation, as a belief.
    pub belief: &'a Belief,
    /// Its predicted map.
    pub predicted: &'a Predicted,
    /// Each sampled agent's own predicted mean, with its RMS difference from the common mean.
    pub agents: &'a [(u32, Grid<f32>, f64)],
}

/// [`Common`], owned.
type OwnedCommon = (Belief, Predicted, Vec<(u32, Grid<f32>, f64)>);

/// A [`Frame`] that owns its data: to take it from the world's task to the caller's.
#[derive(Debug, Clone)]
pub struct OwnedFrame {
    tick: u64,
    positions: Vec<Pos>,
    marks: BTreeMap<u32, Vec<Pos>>,
    marked_at: Vec<Option<u64>>,
    counters: Vec<[u64; 4]>,
    dropped: Vec<DropCounts>,
    live: BTreeSet<u32>,
    claims: BTreeMap<u32, Vec<u32>>,
    row: TimelineRow,
    common: Option<OwnedCommon>,
}

impl OwnedFrame {
    /// A copy of `f`.
    pub fn of(f: &Frame<'_>) -> Self {
        Self {
            tick: f.tick,
            positions: f.positions.to_vec(),
            marks: f.marks.clone(),
            marked_at: f.marked_at.to_vec(),
            counters: f.counters.to_vec(),
            dropped: f.dropped.to_vec(),
            live: f.live.clone(),
            claims: f.claims.clone(),
            row: f.row.clone(),
            common: f
                .common
                .map(|c| (c.belief.clone(), c.predicted.clone(), c.agents.to_vec())),
        }
    }

    /// The frame it holds.
    pub fn frame(&self) -> Frame<'_> {
        Frame {
            tick: self.tick,
            positions: &self.positions,
            marks: &self.marks,
            marked_at: &self.marked_at,
            counters: &self.counters,
            dropped: &self.dropped,
            live: &self.live,
            claims: &self.claims,
            row: &self.row,
            common: self.common.as_ref().map(|(belief, predicted, agents)| Common {
                belief,
                predicted,
                agents,
            }),
        }
    }
}
