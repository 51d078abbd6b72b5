//! One run stepped from outside: some agents' moves come from a caller, one decision point per
//! call. This is what the Python environment drives.
//!
//! An [`Episode`] is a tasks-mode run on a tokio runtime of its own (with the worker threads
//! `hetsearch run` would use). The run goes on only as far as the piloted agents' next decision
//! point: every other task then waits for them while the caller thinks. The world, the agents the
//! caller does not drive, peers, the link model and consensus are exactly those of `hetsearch
//! run`; a piloted agent differs only in where its move comes from (its pilot, in `agent`).
//! Nothing waits on the wall clock for a piloted agent: the caller may think as long as it likes
//! (no agent is lost to `runtime.deadline_ms`).

use std::sync::{Arc, Mutex};

use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;

use super::tasks::{sizing, spawn};
use super::{Progress, RunError, RunRecord};
use crate::agent::{BySegment, Command, Decision, PeerSlots, Pilot};
use crate::config::Scenario;
use crate::grid::{Move, Pos};
use crate::model;
use crate::policy::observation::ObsLayout;
use crate::transport::local::LocalNetwork;

/// Errors of an episode.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// The run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A controlled agent's id is not in the team.
    #[error("controlled agent {0} is not in the team of {1}")]
    UnknownAgent(u32, usize),
    /// The moves do not fit the agents at their decision points; nothing was changed.
    #[error("{0}")]
    Moves(String),
    /// The episode has ended.
    #[error("the episode has ended; start a new one")]
    Ended,
}

/// A piloted agent's messages so far.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Traffic {
    /// Peer messages it published.
    pub sent: u64,
    /// Peer messages delivered to it, after the link model.
    pub delivered: u64,
    /// Peer observations it fused.
    pub fused: u64,
    /// Messages dropped at it, by cause (`"loss"`, `"range"`, …), causes without a drop left out.
    pub dropped: Vec<(String, u64)>,
}

/// A piloted agent at a decision point: what it observes, and the reward of its last move.
#[derive(Debug, Clone)]
pub struct AgentStep {
    /// The tick it decides at.
    pub tick: u64,
    /// Its observation's window ([`ObsLayout`]).
    pub window: Vec<f32>,
    /// Its observation's vector.
    pub vector: Vec<f32>,
    /// The reward of the move before ([`crate::policy::reward`]); 0 at the first tick.
    pub reward: f64,
    /// Its traffic.
    pub traffic: Traffic,
}

impl From<Decision> for AgentStep {
    fn from(d: Decision) -> AgentStep {
        let c = &d.counters;
        let traffic = Traffic {
            sent: c.sent,
            delivered: c.delivered,
            fused: c.fused,
            dropped: c
                .dropped
                .iter()
                .map(|(cause, n)| (cause.name().to_string(), n))
                .collect(),
        };
        AgentStep {
            tick: d.tick,
            window: d.window,
            vector: d.vector,
            reward: d.reward,
            traffic,
        }
    }
}

/// What the world reports as it goes, for the episode.
#[derive(Debug)]
enum Event {
    /// The world sent tick `tick`'s measurements and waits for these piloted agents (indices).
    Measured(u64, Vec<usize>),
    /// The world declared this piloted agent lost.
    Lost(usize),
}

/// Every agent's trajectory and the targets marked, as the world records them (for figures).
#[derive(Debug, Clone, Default)]
pub struct Tracks {
    /// Per agent, its positions from the start.
    pub trajectories: Vec<Vec<Pos>>,
    /// Per target, the tick it was first marked at.
    pub marked_at: Vec<Option<u64>>,
}

/// The world task's progress: what the episode needs to know of the world.
struct Watch {
    /// Team index → piloted index.
    piloted: Vec<Option<usize>>,
    events: mpsc::UnboundedSender<Event>,
    tracks: Arc<Mutex<Tracks>>,
}

impl Progress for Watch {
    fn measured(&mut self, tick: u64, waiting: &std::collections::BTreeSet<u32>) {
        let at: Vec<usize> = waiting
            .iter()
            .filter_map(|&a| self.piloted.get(a as usize).copied().flatten())
            .collect();
        let _ = self.events.send(Event::Measured(tick, at));
    }

    fn lost(&mut self, _tick: u64, agent: u32) {
        if let Some(i) = self.piloted.get(agent as usize).copied().flatten() {
            let _ = self.events.send(Event::Lost(i));
        }
    }

    fn moved(&mut self, _tick: u64, positions: &[Pos], marked_at: &[Option<u64>]) {
        // A poisoned lock only means a reader panicked; the tracks are still whole.
        let mut t = self.tracks.lock().unwrap_or_else(|e| e.into_inner());
        if t.trajectories.len() != positions.len() {
            t.trajectories = positions.iter().map(|&p| vec![p]).collect();
        } else {
            for (tr, &p) in t.trajectories.iter_mut().zip(positions) {
                tr.push(p);
            }
        }
        t.marked_at = marked_at.to_vec();
    }
}

/// One run with some agents piloted from outside. See the module doc.
pub struct Episode {
    runtime: tokio::runtime::Runtime,
    scenario: Arc<Scenario>,
    layout: ObsLayout,
    controlled: Vec<u32>,
    world: Option<JoinHandle<Result<RunRecord, RunError>>>,
    decisions: mpsc::UnboundedReceiver<Decision>,
    events: mpsc::UnboundedReceiver<Event>,
    commands: Vec<mpsc::UnboundedSender<Command>>,
    /// Per piloted agent: its latest decision point.
    latest: Vec<Option<AgentStep>>,
    /// Per piloted agent: whether it waits for a move now.
    deciding: Vec<bool>,
    /// Per piloted agent: whether the world declared it lost.
    lost: Vec<bool>,
    tracks: Arc<Mutex<Tracks>>,
    record: Option<RunRecord>,
}

impl Episode {
    /// Start `scenario` with the agents `controlled` (team ids) piloted, and run it to their
    /// first decision point.
    ///
    /// TD agents that are not piloted start from their team entries' model files.
    pub fn start(scenario: Scenario, controlled: &[u32], layout: ObsLayout) -> Result<Episode, EpisodeError> {
        let n = scenario.team_size();
        let mut controlled = controlled.to_vec();
        controlled.sort_unstable();
        controlled.dedup();
        if let Some(&bad) = controlled.iter().find(|&&a| a as usize >= n) {
            return Err(EpisodeError::UnknownAgent(bad, n));
        }
        let scenario = Arc::new(scenario);
        // The runtime `hetsearch run` would use; the results do not depend on it.
        let threads = super::worker_threads(&scenario);
        let mut builder = if threads == 1 {
            tokio::runtime::Builder::new_current_thread()
        } else {
            let mut b = tokio::runtime::Builder::new_multi_thread();
            b.worker_threads(threads);
            b
        };
        let runtime = builder
            .enable_all()
            .build()
            .map_err(|e| RunError::Launch(format!("cannot start the tokio runtime: {e}")))?;
        let models = model::load_team(&scenario).map_err(RunError::from)?;
        let (decision_tx, decisions) = mpsc::unbounded_channel();
        let (event_tx, events) = mpsc::unbounded_channel();
        let mut piloted = vec![None; n];
        let mut pilots: Vec<Option<Pilot>> = (0..n).map(|_| None).collect();
        let mut commands = Vec::with_capacity(controlled.len());
        for (i, &a) in controlled.iter().enumerate() {
            let (tx, rx) = mpsc::unbounded_channel();
            commands.push(tx);
            piloted[a as usize] = Some(i);
            pilots[a as usize] = Some(Pilot {
                layout: layout.clone(),
                reward: scenario.config.td.reward.clone(),
                decisions: decision_tx.clone(),
                commands: rx,
            });
        }
        drop(decision_tx);
        let tracks = Arc::new(Mutex::new(Tracks::default()));
        let watch = Watch {
            piloted,
            events: event_tx,
            tracks: tracks.clone(),
        };
        let world = {
            let _guard = runtime.enter();
            let net = LocalNetwork::<PeerSlots>::with_slots(sizing(&scenario));
            spawn(scenario.clone(), &models, net, BySegment, pilots, watch, false)?
        };
        let k = controlled.len();
        let mut episode = Episode {
            runtime,
            scenario,
            layout,
            controlled,
            world: Some(world),
            decisions,
            events,
            commands,
            latest: vec![None; k],
            deciding: vec![false; k],
            lost: vec![false; k],
            tracks,
            record: None,
        };
        episode.advance()?;
        Ok(episode)
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The observation's shape.
    pub fn layout(&self) -> &ObsLayout {
        &self.layout
    }

    /// The piloted agents' team ids, ascending: piloted index `i` is agent `controlled()[i]`.
    pub fn controlled(&self) -> &[u32] {
        &self.controlled
    }

    /// Piloted agent `i`'s latest decision point (`None` before its first).
    pub fn latest(&self, i: usize) -> Option<&AgentStep> {
        self.latest.get(i)?.as_ref()
    }

    /// Whether piloted agent `i` waits for a move now (not when paused by a fault, lost, or the
    /// run is over).
    pub fn deciding(&self, i: usize) -> bool {
        self.deciding.get(i).copied().unwrap_or(false)
    }

    /// Whether the world declared piloted agent `i` lost.
    pub fn is_lost(&self, i: usize) -> bool {
        self.lost.get(i).copied().unwrap_or(false)
    }

    /// The run's record once it has ended.
    pub fn record(&self) -> Option<&RunRecord> {
        self.record.as_ref()
    }

    /// Every agent's trajectory and the targets marked so far.
    pub fn tracks(&self) -> Tracks {
        self.tracks.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Give every deciding agent its move (`moves[i]` for piloted agent `i`, `None` for one that
    /// is not deciding), and run to the next decision point or the end.
    ///
    /// Moves that do not fit (a missing one, one for an agent not deciding, the wrong count) are
    /// refused before anything changes.
    pub fn step(&mut self, moves: &[Option<Move>]) -> Result<(), EpisodeError> {
        if self.record.is_some() {
            return Err(EpisodeError::Ended);
        }
        if moves.len() != self.controlled.len() {
            return Err(EpisodeError::Moves(format!(
                "{} moves for {} piloted agents",
                moves.len(),
                self.controlled.len()
            )));
        }
        for (i, mv) in moves.iter().enumerate() {
            match (self.deciding[i], mv) {
                (true, None) => {
                    return Err(EpisodeError::Moves(format!("agent {} has no move", self.controlled[i])));
                }
                (false, Some(_)) => {
                    return Err(EpisodeError::Moves(format!(
                        "agent {} is not at a decision point",
                        self.controlled[i]
                    )));
                }
                _ => {}
            }
        }
        for (i, mv) in moves.iter().enumerate() {
            if let Some(mv) = mv {
                self.deciding[i] = false;
                // A send fails only when the agent's task has ended: the world then declares it
                // lost, which `advance` hears of.
                let _ = self.commands[i].send(Command::Move(*mv));
            }
        }
        self.advance()
    }

    /// The move each deciding agent's own configured policy would choose now (`None` for one not
    /// deciding). It changes nothing a move does not: the policy draws from the agent's own
    /// random stream, as it would in `hetsearch run`.
    pub fn suggest(&mut self) -> Result<Vec<Option<Move>>, EpisodeError> {
        if self.record.is_some() {
            return Err(EpisodeError::Ended);
        }
        let mut replies = Vec::with_capacity(self.controlled.len());
        for i in 0..self.controlled.len() {
            if self.deciding[i] {
                let (tx, rx) = oneshot::channel();
                let _ = self.commands[i].send(Command::Suggest(tx));
                replies.push(Some(rx));
            } else {
                replies.push(None);
            }
        }
        let moves = self.runtime.block_on(async {
            let mut out = Vec::with_capacity(replies.len());
            for r in replies {
                out.push(match r {
                    Some(rx) => rx.await.ok(),
                    None => None,
                });
            }
            out
        });
        Ok(moves)
    }

    /// Run until every piloted agent the world waits for has decided, or the run ends.
    fn advance(&mut self) -> Result<(), EpisodeError> {
        let Some(world) = self.world.as_mut() else {
            return Err(EpisodeError::Ended);
        };
        let (decisions, events) = (&mut self.decisions, &mut self.events);
        let (latest, deciding, lost) = (&mut self.latest, &mut self.deciding, &mut self.lost);
        let controlled = &self.controlled;
        // The tick the world measured last, and the piloted agents it waits for there that have
        // not decided yet.
        let mut waiting: Option<(u64, Vec<usize>)> = None;
        let ended = self.runtime.block_on(async {
            loop {
                if let Some((_, w)) = &waiting {
                    if w.is_empty() {
                        return None;
                    }
                }
                tokio::select! {
                    biased;
                    Some(e) = events.recv() => match e {
                        Event::Measured(tick, at) => {
                            let missing = at.into_iter().filter(|&i| !deciding[i]).collect();
                            waiting = Some((tick, missing));
                        }
                        Event::Lost(i) => {
                            lost[i] = true;
                            deciding[i] = false;
                            if let Some((_, w)) = waiting.as_mut() {
                                w.retain(|&j| j != i);
                            }
                        }
                    },
                    Some(d) = decisions.recv() => {
                        let Some(i) = controlled.iter().position(|&a| a == d.agent) else { continue };
                        deciding[i] = true;
                        if let Some((t, w)) = waiting.as_mut() {
                            if *t == d.tick {
                                w.retain(|&j| j != i);
                            }
                        }
                        latest[i] = Some(AgentStep::from(d));
                    }
                    r = &mut *world => return Some(r),
                }
            }
        });
        if let Some(r) = ended {
            self.world = None;
            self.deciding.iter_mut().for_each(|d| *d = false);
            let record = r.map_err(|e| RunError::Launch(format!("the world's task failed: {e}")))??;
            self.record = Some(record);
        }
        Ok(())
    }
}
