//! What the world knows at the end of a tick, for a recorder or a live view ([`Frame`]).
//!
//! [`super::Progress::frame`] hands one over after every tick. Everything in it is the world's own
//! (the truth, every position, the counts agents report in their actions): it is for people
//! watching a run, never for an agent.

use std::collections::{BTreeMap, BTreeSet};

use crate::belief::{Belief, Predicted};
use crate::grid::{Grid, Pos};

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
