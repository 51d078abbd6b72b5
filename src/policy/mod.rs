//! Search policies: one trait, several strategies.
//!
//! A [`Policy`] picks a [`Move`] from the agent's own [`View`]: its belief, its predicted and
//! responsible maps, its owned tiles and its peers' last known positions — never the truth.
//! [`Policy::learn`] is called after every step with the step's [`Feedback`] (what the agent's
//! own measurement gained, whether its last move bumped the border) so that learning policies
//! update online; the others ignore it. [`Policy::learned`] hands a learning policy's weights to
//! the agent's final report, for training across episodes. [`build`] turns a [`PolicyKind`] from
//! the config into an implementation. The coverage policies, [`Ergodic`] and [`Hedac`], spread
//! their effort over a target density from the agent's own maps (shared helpers in `coverage`).

mod coverage;
mod ergodic;
mod greedy;
mod hedac;
mod lawnmower;
pub mod observation;
mod random;
pub mod td;

pub use ergodic::{Band, Ergodic};
pub use greedy::Greedy;
pub use hedac::{Footprint, Hedac};
pub use lawnmower::Lawnmower;
pub use random::RandomWalk;
pub use td::Td;

use serde::{Deserialize, Serialize};

use crate::belief::{Belief, Predicted};
use crate::config::{PolicyKind, Scenario};
use crate::decompose::ResponsibleMap;
use crate::grid::Move;
use crate::grid::Pos;
use crate::model::TdModel;
use crate::rng::Rng;

/// What an agent knows of a peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerState {
    /// Last position heard of.
    pub pos: Pos,
    /// Tick it was heard of.
    pub tick: u64,
    /// The peer's kind index.
    pub kind: usize,
}

/// Peers' last known states, a slot per agent id, iterated in id order.
///
/// Every message updates its sender's, so a large team's tick does one index per message here
/// instead of a tree search.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PeerTable {
    slots: Vec<Option<PeerState>>,
    len: usize,
}

impl PeerTable {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Set agent `id`'s state; returns the one it replaces.
    pub fn insert(&mut self, id: u32, state: PeerState) -> Option<PeerState> {
        let i = id as usize;
        if i >= self.slots.len() {
            self.slots.resize(i + 1, None);
        }
        let old = self.slots[i].replace(state);
        self.len += usize::from(old.is_none());
        old
    }

    /// Agent `id`'s state, if heard of.
    pub fn get(&self, id: u32) -> Option<&PeerState> {
        self.slots.get(id as usize)?.as_ref()
    }

    /// Number of peers heard of.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no peer was heard of.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// `(id, state)` of every peer heard of, by id.
    pub fn iter(&self) -> impl Iterator<Item = (u32, &PeerState)> + '_ {
        self.slots
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.as_ref().map(|s| (i as u32, s)))
    }

    /// The states of every peer heard of, by id.
    pub fn values(&self) -> impl Iterator<Item = &PeerState> + '_ {
        self.slots.iter().flatten()
    }
}

/// The agent's own view, all a policy may look at.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The agent's id.
    pub id: u32,
    /// The current tick.
    pub tick: u64,
    /// Where the agent is.
    pub pos: Pos,
    /// Its kind index.
    pub kind: usize,
    /// Its speed, cells per tick.
    pub speed: u32,
    /// Its footprint half-width, cells.
    pub radius: i32,
    /// Its rank among the agents of its kind, and how many there are.
    pub rank: (usize, usize),
    /// Grid width.
    pub width: usize,
    /// Grid height.
    pub height: usize,
    /// Its belief.
    pub belief: &'a Belief,
    /// Its predicted map (refreshed every `decompose.every` ticks).
    pub predicted: &'a Predicted,
    /// Its responsible map (refreshed with the predicted map).
    pub responsible: &'a ResponsibleMap,
    /// Whether the maps were refreshed this tick.
    pub refreshed: bool,
    /// Tiles it owns (empty when ownership negotiation is off).
    pub owned_tiles: &'a [Pos],
    /// Tiles a peer of its kind owns, as far as it has heard (empty when negotiation is off).
    pub peer_tiles: &'a [Pos],
    /// Peers' last known states.
    pub peers: &'a PeerTable,
}

/// What the agent observed of its own last tick: the raw material of a learning policy's reward.
///
/// Computed from the agent's own state only.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Feedback {
    /// Information its own measurement this tick added to its belief, nats.
    ///
    /// The field belief's entropy reduction over the footprint plus the target belief's. Computed
    /// only for a policy whose [`Policy::wants_information`] is true; 0 otherwise.
    pub info_gain: f64,
    /// Cells of its footprint (0 when sensing was off).
    pub footprint: usize,
    /// Targets its own measurement confirmed this tick.
    pub confirmed: usize,
    /// Whether its last move tried to leave the grid (and was clipped).
    pub bumped: bool,
}

/// The reward of a tick under the weights `w` (the `[td.reward]` keys): region, measurement,
/// boundary and step terms.
///
/// `region·r + info·g + confirm·c − boundary·b − step`, where `r` is +1 in a cell its kind is
/// responsible for (+1 more in a tile it owns) and −1 in another kind's, `g` the information its
/// own measurement gained per footprint cell, `c` the targets it confirmed, and `b` 1 when its
/// last move tried to leave the grid. The TD policy learns from it; the Python environment hands
/// it to an outside learner.
pub fn reward(w: &crate::config::RewardConfig, fb: &Feedback, view: &View<'_>) -> f64 {
    let mut region = if view.responsible.kind_at(view.pos) == view.kind {
        1.0
    } else {
        -1.0
    };
    if !view.owned_tiles.is_empty() && view.owned_tiles.contains(&view.responsible.tile_of(view.pos)) {
        region += 1.0;
    }
    let info = if fb.footprint > 0 {
        fb.info_gain / fb.footprint as f64
    } else {
        0.0
    };
    w.region * region + w.info * info + w.confirm * fb.confirmed as f64
        - if fb.bumped { w.boundary } else { 0.0 }
        - w.step
}

/// A search strategy.
pub trait Policy: Send {
    /// Choose this tick's move.
    fn select(&mut self, view: &View<'_>, rng: &mut Rng) -> Move;

    /// What the last move led to, for learning policies; called before this tick's `select`.
    ///
    /// Default: ignored.
    fn learn(&mut self, _feedback: &Feedback, _view: &View<'_>) {}

    /// Whether [`Policy::learn`] uses [`Feedback::info_gain`].
    ///
    /// Default: no.
    ///
    /// The information gained is computed per footprint cell every tick (logarithms and
    /// exponentials), so the agent skips it (leaves it 0) for a policy that does not.
    fn wants_information(&self) -> bool {
        false
    }

    /// What the policy has learned, for the final report. Default: nothing.
    fn learned(&self) -> Option<Learned> {
        None
    }
}

/// Errors building a policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The policy is not available in this build.
    #[error("policy `{0}` is not available; available: {available}", available = PolicyKind::available_names())]
    Unavailable(&'static str),
}

/// Build the policy for agent `id` of a scenario; `model` is its team entry's TD model, if any.
///
/// Only `td` uses `model` (the weights it starts from); the other policies ignore it.
pub fn build(
    kind: PolicyKind,
    scenario: &Scenario,
    id: u32,
    model: Option<&TdModel>,
) -> Result<Box<dyn Policy>, PolicyError> {
    match kind {
        PolicyKind::Td => {
            let kind = scenario.agents.get(id as usize).map_or(0, |a| a.kind);
            Ok(Box::new(Td::for_agent(scenario, kind, model)))
        }
        PolicyKind::Ergodic => Ok(Box::new(Ergodic::for_agent(scenario, id))),
        PolicyKind::Hedac => Ok(Box::new(Hedac::for_agent(scenario, id))),
        PolicyKind::Greedy => Ok(Box::new(Greedy::default())),
        PolicyKind::Lawnmower => Ok(Box::new(Lawnmower::default())),
        PolicyKind::Random => Ok(Box::new(RandomWalk)),
    }
}

/// Most weights a [`Learned`] report may carry: a network of the largest `td.hidden` fits.
pub const MAX_WEIGHTS: usize = 8192;
const _: () = assert!(crate::model::network_params(crate::model::INPUTS, 64) <= MAX_WEIGHTS);

/// A learning policy's state at the end of a run, for training across episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Learned {
    /// Final weights: one per feature, or the network's flattened parameters (at most
    /// [`MAX_WEIGHTS`]).
    pub weights: Vec<f64>,
    /// Total reward the agent earned in the run.
    pub reward: f64,
    /// TD updates it made.
    pub updates: u64,
}

impl Learned {
    /// Whether the report is usable: bounded and finite. A bad one is ignored by the world.
    pub fn is_valid(&self) -> bool {
        self.weights.len() <= MAX_WEIGHTS && self.weights.iter().all(|w| w.is_finite()) && self.reward.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The peer table holds what a map of the same inserts holds, in id order.
        #[test]
        fn peer_table_equals_a_map(inserts in proptest::collection::vec((0u32..300, 0u64..50), 0..100)) {
            let mut t = PeerTable::new();
            let mut m = std::collections::BTreeMap::new();
            for (id, tick) in inserts {
                let s = PeerState { pos: Pos::new(id as i32, 1), tick, kind: (id % 3) as usize };
                proptest::prop_assert_eq!(t.insert(id, s), m.insert(id, s));
            }
            proptest::prop_assert_eq!(t.len(), m.len());
            proptest::prop_assert_eq!(t.is_empty(), m.is_empty());
            proptest::prop_assert!(t.iter().eq(m.iter().map(|(&id, s)| (id, s))));
            proptest::prop_assert!(t.values().eq(m.values()));
            for id in 0..310 {
                proptest::prop_assert_eq!(t.get(id), m.get(&id));
            }
        }
    }
}
