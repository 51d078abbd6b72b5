//! The actor loop of one agent.
//!
//! It is a thin async shell that moves bytes between the transport and the agent's synchronous
//! core.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;

use super::{Agent, AgentError, Intake, Mailbox, Sensed};
use crate::config::{RewardConfig, Scenario};
use crate::grid::{Grid, Move};
use crate::model::TdModel;
use crate::policy::observation::{observe, ObsLayout};
use crate::transport::{Endpoint, WORLD};
use crate::wire::{self, Action, Control, DropCause, DropCounts, MessageCounters, PeerBody};
use crate::world::Prior;

/// What a piloted agent tells its pilot at each decision point: its observation, the reward of
/// its last move, and its traffic so far.
#[derive(Debug)]
pub struct Decision {
    /// The agent's id.
    pub agent: u32,
    /// The tick it decides at.
    pub tick: u64,
    /// Its observation's window ([`ObsLayout::window_len`] elements).
    pub window: Vec<f32>,
    /// Its observation's vector ([`ObsLayout::vector_len`] elements).
    pub vector: Vec<f32>,
    /// The reward of its last move ([`crate::policy::reward`]).
    pub reward: f64,
    /// Its messages: sent, delivered, dropped by cause.
    pub counters: MessageCounters,
}

/// What a pilot tells a piloted agent waiting at its decision point.
#[derive(Debug)]
pub enum Command {
    /// Take this move and finish the tick.
    Move(Move),
    /// Answer with the move the agent's own policy would choose, and keep waiting.
    Suggest(oneshot::Sender<Move>),
}

/// The channels of an agent whose moves come from outside (the Python environment's caller).
///
/// At each decision point the agent sends a [`Decision`] and waits for [`Command`]s until a
/// move; peers, consensus and the link model are those of every other agent.
pub struct Pilot {
    /// The observation's shape.
    pub layout: ObsLayout,
    /// The reward's weights.
    pub reward: RewardConfig,
    /// Where its decisions go.
    pub decisions: mpsc::UnboundedSender<Decision>,
    /// Where its commands come from.
    pub commands: mpsc::UnboundedReceiver<Command>,
}

impl Pilot {
    /// Report the decision point of `sensed` and wait for the move; `Err` when the pilot is gone.
    async fn decide(&mut self, a: &mut Agent, sensed: &Sensed) -> Result<Move, AgentError> {
        let mut window = vec![0.0; self.layout.window_len()];
        let mut vector = vec![0.0; self.layout.vector_len()];
        let view = a.view(sensed);
        observe(&self.layout, &view, &mut window, &mut vector);
        let decision = Decision {
            agent: a.id(),
            tick: sensed.tick,
            window,
            vector,
            reward: crate::policy::reward(&self.reward, &sensed.feedback, &view),
            counters: a.mailbox.counters.clone(),
        };
        self.decisions.send(decision).map_err(|_| AgentError::PilotGone)?;
        loop {
            match self.commands.recv().await.ok_or(AgentError::PilotGone)? {
                Command::Move(mv) => return Ok(mv),
                Command::Suggest(reply) => {
                    let _ = reply.send(a.choose(sensed));
                }
            }
        }
    }
}

/// Agent `id`, built from `prior`, whose grids are then let go.
///
/// The belief holds what it needs of them, and they are not kept for the agent's lifetime (half a
/// MiB each at 256×256).
fn build(
    scenario: &Arc<Scenario>,
    id: u32,
    model: Option<&TdModel>,
    prior: &mut Prior,
    piloted: bool,
) -> Result<Agent, AgentError> {
    let mut agent = Agent::new(scenario.clone(), id, prior, model)?;
    if piloted {
        agent = agent.piloted();
    }
    *prior = Prior {
        mean: Grid::filled(0, 0, 0.0),
        var: Grid::filled(0, 0, 0.0),
    };
    Ok(agent)
}

/// Send the agent's predicted map (and with `full`, variance and responsible map) in row chunks.
fn publish_maps<C: Endpoint>(control: &mut C, a: &Agent, tick: u64, full: bool) -> Result<(), AgentError> {
    let w = a.belief().width();
    let h = a.belief().height();
    let per = wire::rows_per_chunk(w, if full { 13 } else { 4 });
    let precision = if full {
        a.belief().reading_precision().into_vec()
    } else {
        Vec::new()
    };
    let part = |v: &[f32], span: std::ops::Range<usize>| if full { v[span].to_vec() } else { Vec::new() };
    let mut y0 = 0;
    while y0 < h {
        let y1 = (y0 + per).min(h);
        let span = y0 * w..y1 * w;
        let msg = Action::MapRows {
            version: wire::VERSION,
            agent: a.id(),
            tick,
            rows: [y0 as u32, y1 as u32],
            mean: a.predicted().mean.as_slice()[span.clone()].to_vec(),
            var: part(a.predicted().var.as_slice(), span.clone()),
            responsible: if full {
                a.responsible().cells.as_slice()[span.clone()].to_vec()
            } else {
                Vec::new()
            },
            precision: part(&precision, span),
        };
        control.publish(&wire::encode(&msg)?)?;
        y0 = y1;
    }
    Ok(())
}

/// After taking in what `peers` had: whether to take in again, once more has come.
///
/// No while every peer's messages that `sent` counts are in ([`Mailbox::heard_all`]); nor at
/// `until`, when the missing ones are given up on (and said so).
async fn wait_for_peers<P: Endpoint>(
    peers: &mut P,
    mailbox: &mut Mailbox,
    sent: &[u64],
    until: Instant,
) -> Result<bool, AgentError> {
    if mailbox.heard_all(sent) {
        return Ok(false);
    }
    match tokio::time::timeout_at(until, peers.readable()).await {
        Ok(r) => r.map(|()| true).map_err(AgentError::from),
        Err(_) => {
            let missing = mailbox.give_up(sent);
            tracing::debug!(missing, "peer messages the world counted did not come in time");
            Ok(false)
        }
    }
}

/// The actor loop of one agent.
///
/// Wait for the world's control messages; on each measurement, drain the peers' messages, step,
/// publish the observation, then the action. Returns when the world says stop (after sending the
/// final report) or goes away.
///
/// `control` subscribes to this agent's control topic and publishes on the actions topic;
/// `peers` publishes and subscribes on the peer topic, and `intake` takes in what it received.
/// With `prior = "given"` the world first sends the a-priori map in row chunks. With a `pilot`,
/// the moves come from it ([`Pilot`]) instead of the agent's policy.
pub async fn run_agent<C: Endpoint, P: Endpoint, I: Intake<P>>(
    scenario: Arc<Scenario>,
    id: u32,
    model: Option<TdModel>,
    mut control: C,
    mut peers: P,
    mut intake: I,
    mut pilot: Option<Pilot>,
) -> Result<(), AgentError> {
    let (w, h) = (scenario.config.world.width, scenario.config.world.height);
    let b = &scenario.config.belief;
    let mut prior = Prior {
        mean: Grid::filled(w, h, b.prior_mean as f32),
        var: Grid::filled(w, h, b.prior_var as f32),
    };
    let mut agent: Option<Agent> = None;
    if scenario.config.world.prior != crate::config::PriorKind::Given {
        // Nothing more to wait for: the agent is built before it says hello, so that its
        // allocation is start-up, not its first tick (a 1,000-agent team at 256×256 writes
        // 1.5 GiB of beliefs).
        agent = Some(build(&scenario, id, model.as_ref(), &mut prior, pilot.is_some())?);
    }
    control.publish(&wire::encode(&Action::Hello {
        version: wire::VERSION,
        agent: id,
    })?)?;
    let mut queue: Vec<Control> = Vec::new();
    let mut last_tick = 0u64;
    let mut measured: Option<u64> = None;
    // Control messages refused before the agent exists (with a given prior, it is built at the
    // first measurement), counted with its traffic once it does.
    let mut refused = DropCounts::default();
    // How long it waits for the peer messages a control message says were published: at most
    // half the world's deadline, so that its action is still in time, and a second (on a LAN
    // they take well under a millisecond; a host cut off costs this once).
    let catch_up = Duration::from_millis(scenario.config.runtime.deadline_ms / 2).min(Duration::from_secs(1));
    loop {
        control.readable().await?;
        control.drain(&mut |m| {
            // Only the world publishes control; what else arrives, or does not decode, is counted.
            if m.origin != WORLD {
                return refused.add(DropCause::Forged, 1);
            }
            match wire::decode::<Control>(m.bytes) {
                Ok(c) => queue.push(c),
                Err(_) => refused.add(DropCause::Malformed, 1),
            }
        })?;
        control.take_rejected().count_into(&mut refused);
        for c in queue.drain(..) {
            if let Err(cause) = wire::validate_control(&c, &scenario, id, measured) {
                tracing::debug!(agent = id, ?cause, "control message refused");
                refused.add(cause, 1);
                continue;
            }
            match c {
                Control::Prior { rows, mean, var, .. } => {
                    // In the grid, one mean and one variance per cell: `validate_control` said so.
                    let (y0, y1) = (rows[0] as usize, rows[1] as usize);
                    prior.mean.as_mut_slice()[y0 * w..y1 * w].copy_from_slice(&mean);
                    prior.var.as_mut_slice()[y0 * w..y1 * w].copy_from_slice(&var);
                }
                Control::Measure {
                    tick,
                    measurement,
                    snapshot,
                    peers_sent,
                    ..
                } => {
                    if agent.is_none() {
                        agent = Some(build(&scenario, id, model.as_ref(), &mut prior, pilot.is_some())?);
                    }
                    let Some(a) = agent.as_mut() else { continue };
                    last_tick = tick;
                    measured = Some(tick);
                    a.mailbox.count_refused(&mut refused);
                    a.mailbox.at(measurement.pos);
                    let until = Instant::now() + catch_up;
                    loop {
                        let (mailbox, fused) = a.mailbox_and_fused();
                        intake.take_in(&mut peers, mailbox, tick, Some(fused))?;
                        if !wait_for_peers(&mut peers, mailbox, &peers_sent, until).await? {
                            break;
                        }
                    }
                    peers.take_rejected().count_into(&mut a.mailbox.counters.dropped);
                    let inbox = a.mailbox.deliver(tick, measurement.pos);
                    let out = match pilot.as_mut() {
                        None => a.step(tick, &measurement, &inbox),
                        Some(p) => {
                            let sensed = a.sense(tick, &measurement, &inbox);
                            let mv = p.decide(a, &sensed).await?;
                            a.act(sensed, mv)
                        }
                    };
                    for msg in &out.outbox {
                        let bytes = wire::encode_peer(msg)?;
                        a.mailbox.counters.sent += 1;
                        a.mailbox.counters.sent_bytes += bytes.len() as u64;
                        match msg.body {
                            PeerBody::Observation(_) => {}
                            PeerBody::Claims(_) => a.mailbox.counters.ownership_bytes += bytes.len() as u64,
                            _ => a.mailbox.counters.repair_bytes += bytes.len() as u64,
                        }
                        peers.publish(&bytes)?;
                    }
                    if snapshot {
                        a.refresh_predicted();
                        publish_maps(&mut control, a, tick, false)?;
                    }
                    let c = &a.mailbox.counters;
                    let act = Action::Act {
                        version: wire::VERSION,
                        agent: id,
                        tick,
                        mv: out.mv,
                        marks: out.marks,
                        counters: [c.sent, c.delivered, c.dropped_total(), c.repair_bytes],
                        dropped: c.dropped.clone(),
                        field_hash: snapshot.then(|| a.belief().field_hash()),
                        owned: a.owned_tile_indices(),
                    };
                    control.publish(&wire::encode(&act)?)?;
                }
                Control::Stop { peers_sent, .. } => {
                    if agent.is_none() {
                        agent = Some(build(&scenario, id, model.as_ref(), &mut prior, pilot.is_some())?);
                    }
                    if let Some(a) = agent.as_mut() {
                        // What peers sent at the last tick is in by now (they publish before they
                        // act, and the world stops after their acts): take it in and count its
                        // drops, so the final counts do not depend on who drained first.
                        let until = Instant::now() + catch_up;
                        loop {
                            intake.take_in(&mut peers, &mut a.mailbox, last_tick, None)?;
                            if !wait_for_peers(&mut peers, &mut a.mailbox, &peers_sent, until).await? {
                                break;
                            }
                        }
                        peers.take_rejected().count_into(&mut a.mailbox.counters.dropped);
                        a.mailbox.count_refused(&mut refused);
                        a.mailbox.count_early(u64::MAX);
                        let report = Box::new(a.final_report());
                        publish_maps(&mut control, a, u64::MAX, true)?;
                        control.publish(&wire::encode(&Action::Final {
                            version: wire::VERSION,
                            agent: id,
                            report,
                        })?)?;
                    }
                    return Ok(());
                }
            }
        }
    }
}
