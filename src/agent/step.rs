//! The agent's synchronous, deterministic core.
//!
//! [`Agent::step`] wires the stages for one tick from its own state only.

use std::sync::Arc;

use super::gain::{footprint_state, information_gained};
use super::summary::summary_chunks;
use super::{AgentError, Mailbox};
use crate::belief::{Belief, FixedSensor, PredictScratch, Predicted, Smoother};
use crate::config::Scenario;
use crate::consensus::{History, SeqSet};
use crate::decompose::{Decomposer, ResponsibleMap};
use crate::grid::{Move, Pos};
use crate::model::TdModel;
use crate::ownership::{Ownership, OwnershipParams};
use crate::policy::{self, Feedback, PeerState, PeerTable, Policy, View};
use crate::rng::{self, Purpose, Rng};
use crate::sensor::{Measurement, Observation, Sensor};
use crate::wire::{self, FinalReport, Header, PeerBody, PeerMessage};
use crate::world::Prior;

/// The negotiation's parameters for an agent of the scenario `cfg`.
///
/// A new claim stands `ownership.confirm` ticks plus the round trip of the configured link (twice
/// its delay and jitter, the most a claim and the holder's objection take to arrive), and claims
/// sent before one of its own could arrive are no challenge: the link's nominal latency is part
/// of the configuration every agent is given, not something it observes.
fn ownership_params(cfg: &crate::config::ScenarioConfig) -> OwnershipParams {
    let mut p = OwnershipParams::from(&cfg.ownership);
    p.latency = u64::from(cfg.comms.delay.saturating_add(cfg.comms.jitter));
    p.confirm += 2 * p.latency;
    p
}

/// What one step produces.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// Messages for the peers.
    pub outbox: Vec<PeerMessage>,
    /// The move.
    pub mv: Move,
    /// Cells newly confirmed as targets.
    pub marks: Vec<Pos>,
}

thread_local! {
    /// Working buffers of the predicted map.
    ///
    /// They hold nothing between refreshes, so one set per thread serves every agent the thread
    /// runs.
    static PREDICT_SCRATCH: std::cell::RefCell<PredictScratch> = std::cell::RefCell::new(PredictScratch::default());
}

/// The first half of a tick, kept until the move is chosen ([`Agent::sense`], [`Agent::act`]).
#[derive(Debug)]
pub struct Sensed {
    /// The tick.
    pub tick: u64,
    /// Where the agent is.
    pub pos: Pos,
    sensing: bool,
    refreshed: bool,
    own: Arc<Observation>,
    marks: Vec<Pos>,
    claims_out: Option<crate::ownership::Claims>,
    /// What its last move led to: the raw material of a reward.
    pub feedback: Feedback,
}

/// The agent's [`View`] at the decision point of `$sensed`, borrowing its fields one by one (so
/// that its policy can be borrowed mutably beside it).
macro_rules! view_of {
    ($a:expr, $sensed:expr) => {{
        let spec = &$a.scenario.kinds[$a.kind];
        View {
            id: $a.id,
            tick: $sensed.tick,
            pos: $sensed.pos,
            kind: $a.kind,
            speed: spec.speed,
            radius: spec.sensor.radius as i32,
            rank: $a.rank,
            width: $a.belief.width(),
            height: $a.belief.height(),
            belief: &$a.belief,
            predicted: &$a.predicted,
            responsible: &$a.responsible,
            refreshed: $sensed.refreshed,
            owned_tiles: &$a.owned_tiles,
            peer_tiles: &$a.peer_tiles,
            peers: &$a.peers,
        }
    }};
}

/// An agent: its kind, belief, maps, policy and message state.
pub struct Agent {
    id: u32,
    pub(super) kind: usize,
    scenario: Arc<Scenario>,
    sensors: Vec<FixedSensor>,
    belief: Belief,
    pub(super) smoother: Smoother,
    decomposer: Decomposer,
    predicted: Predicted,
    responsible: ResponsibleMap,
    last_refresh: Option<u64>,
    policy: Box<dyn Policy>,
    rng: Rng,
    rank: (usize, usize),
    seq: u64,
    observations: u64,
    /// Every observation fused, by (agent, number): the belief is a function of this set.
    fused: SeqSet,
    history: History,
    peers: PeerTable,
    owned_tiles: Vec<Pos>,
    /// Tiles a peer of its kind owns, in its view.
    peer_tiles: Vec<Pos>,
    ownership: Option<Ownership>,
    /// Fixed-point sum of own observations that fell out of the history, for summaries.
    evicted: Option<Belief>,
    summary_wanted: bool,
    summary_sent: Option<u64>,
    /// Claims made last tick, adopted at this one.
    pending_claims: Option<crate::ownership::Claims>,
    /// Where it was and which move it chose last tick (for the border feedback).
    last_move: Option<(Pos, Move)>,
    /// Ticks acted, and of those the ticks it stood where its own responsible map gives its kind.
    acted: u64,
    in_region: u64,
    /// Whether its moves come from outside ([`Agent::piloted`]): its feedback then always carries
    /// the information gained.
    piloted: bool,
    /// The receive side.
    pub mailbox: Mailbox,
}

impl Agent {
    /// Agent `id` of `scenario`, starting from `prior`.
    ///
    /// A TD agent's weights start from `model`, its team entry's (see `model::load_entry`), or the
    /// hand prior without one.
    pub fn new(scenario: Arc<Scenario>, id: u32, prior: &Prior, model: Option<&TdModel>) -> Result<Agent, AgentError> {
        let spec = &scenario.agents[id as usize];
        let cfg = &scenario.config;
        let belief = Belief::for_scenario(&scenario, prior);
        let smoother = Smoother::new(cfg.belief.length_scale);
        let predicted = PREDICT_SCRATCH.with_borrow_mut(|s| belief.predict(&smoother, s));
        let decomposer = Decomposer::new(&scenario.kinds, &cfg.decompose).keeping(spec.kind);
        let responsible = decomposer.decompose(&predicted, &belief);
        let same: Vec<u32> = scenario
            .agents
            .iter()
            .filter(|a| a.kind == spec.kind)
            .map(|a| a.id)
            .collect();
        let rank = (same.iter().position(|&a| a == id).unwrap_or(0), same.len());
        Ok(Agent {
            id,
            kind: spec.kind,
            sensors: scenario
                .kinds
                .iter()
                .map(|k| FixedSensor::new(&Sensor::new(&k.sensor)))
                .collect(),
            belief,
            smoother,
            decomposer,
            predicted,
            responsible,
            last_refresh: None,
            policy: policy::build(spec.policy, &scenario, id, model)?,
            rng: rng::stream(cfg.seed, Purpose::Policy, u64::from(id), 0, 0),
            rank,
            seq: 0,
            observations: 0,
            fused: SeqSet::new(),
            history: History::new(if cfg.consensus.repair { cfg.consensus.history } else { 0 }),
            peers: PeerTable::new(),
            owned_tiles: Vec::new(),
            peer_tiles: Vec::new(),
            ownership: cfg
                .ownership
                .enabled
                .then(|| Ownership::new(id, spec.kind, ownership_params(cfg), &same)),
            pending_claims: None,
            last_move: None,
            acted: 0,
            in_region: 0,
            piloted: false,
            evicted: None,
            summary_wanted: false,
            summary_sent: None,
            mailbox: Mailbox::new(scenario.clone(), id),
            scenario,
        })
    }

    /// This agent, with its moves chosen from outside: its feedback then always carries the
    /// information gained, which a reward needs whatever its own policy wants.
    pub fn piloted(mut self) -> Agent {
        self.piloted = true;
        self
    }

    /// Its kind index.
    pub fn kind(&self) -> usize {
        self.kind
    }

    /// This agent's id.
    pub fn id(&self) -> u32 {
        self.id
    }

    /// Its belief.
    pub fn belief(&self) -> &Belief {
        &self.belief
    }

    /// Its latest predicted map.
    pub fn predicted(&self) -> &Predicted {
        &self.predicted
    }

    /// Its latest responsible map.
    pub fn responsible(&self) -> &ResponsibleMap {
        &self.responsible
    }

    /// One tick of the agent: [`Agent::sense`], then its policy's move, then [`Agent::act`].
    ///
    /// Fuse the own measurement and the delivered peer messages, answer digests, refresh the maps
    /// when due, choose a move, and emit the observation (and digests and repairs) for the peers.
    /// An empty measurement (sensing off) is neither fused nor sent.
    pub fn step(&mut self, tick: u64, m: &Measurement, inbox: &[PeerMessage]) -> StepOutput {
        let sensed = self.sense(tick, m, inbox);
        let mv = self.choose(&sensed);
        self.act(sensed, mv)
    }

    /// The first half of a tick: everything before the move is chosen.
    ///
    /// Fuse the own measurement and the delivered peer messages, refresh the maps when due, run
    /// the ownership round, and let the policy learn from what its last move led to. The agent is
    /// then at its decision point: [`Agent::view`] is what it knows, [`Agent::choose`] what its
    /// policy would do, and [`Agent::act`] finishes the tick with a move from anywhere (an
    /// environment's caller drives a piloted agent this way).
    pub fn sense(&mut self, tick: u64, m: &Measurement, inbox: &[PeerMessage]) -> Sensed {
        let mut marks = Vec::new();
        let sensing = !m.rect.is_empty();
        let spec = &self.scenario.kinds[self.kind];
        let mut feedback = Feedback {
            bumped: self
                .last_move
                .is_some_and(|(p, mv)| mv.leaves_grid(p, spec.speed, self.belief.width(), self.belief.height())),
            ..Feedback::default()
        };
        let own = Arc::new(Observation {
            agent: self.id,
            kind: self.kind as u16,
            number: self.observations,
            tick,
            measurement: m.clone(),
        });
        if sensing {
            self.fused.insert(self.id, own.number);
            let before = (self.piloted || self.policy.wants_information()).then(|| footprint_state(&self.belief, m.rect));
            let confirmed = self.belief.apply(&self.sensors[self.kind], m);
            if let Some(before) = before {
                feedback.info_gain = information_gained(&before, &footprint_state(&self.belief, m.rect));
            }
            feedback.footprint = m.rect.area();
            feedback.confirmed = confirmed.len();
            marks.extend(confirmed);
        }
        let scenario = self.scenario.clone();
        let mut claims_changed = self.fuse_inbox(&scenario, tick, inbox, &mut marks);
        // Agents refresh in turn (agent `i` at ticks ≡ i mod `every`), so that a large team's
        // refreshes spread over the ticks instead of all landing on one.
        let every = u64::from(self.scenario.config.decompose.every);
        let phase = u64::from(self.id) % every;
        let refreshed = self.last_refresh.is_none_or(|t| tick > t && tick % every == phase);
        if refreshed {
            self.refresh_maps();
            self.last_refresh = Some(tick);
        }
        let spec = &scenario.kinds[self.kind];
        let mut claims_out = None;
        if let Some(o) = self.ownership.as_mut() {
            let oc = &scenario.config.ownership;
            // Claims made last tick take effect now, when the peers hear of them too, so that
            // with lossless links no tile has two owners for a tick.
            if let Some(c) = self.pending_claims.take() {
                o.adopt(c, tick);
                claims_changed = true;
            }
            let expired = o.expire(tick);
            // Every round re-announces the whole claim set, changed or not: a peer that missed
            // the last one hears it again.
            if tick % u64::from(oc.bid_every) == u64::from(self.id) % u64::from(oc.bid_every) {
                let c = o.rebid(m.pos, spec.speed, &self.responsible, tick);
                self.pending_claims = Some(c.clone());
                claims_out = Some(c);
                o.clear_defence();
            } else if o.take_defence() {
                // A peer claimed a tile this agent holds with a worse bid: it missed these claims.
                claims_out = o.own_claims().cloned();
            }
            if claims_changed || !expired.is_empty() || o.unsettled(tick) {
                o.refresh(tick);
                self.owned_tiles = o.owned();
                self.peer_tiles = o.peer_owned();
            }
        }
        self.acted += 1;
        self.in_region += u64::from(self.responsible.kind_at(m.pos) == self.kind);
        let sensed = Sensed {
            tick,
            pos: m.pos,
            sensing,
            refreshed,
            own,
            marks,
            claims_out,
            feedback,
        };
        let view = view_of!(self, sensed);
        self.policy.learn(&feedback, &view);
        sensed
    }

    /// What the agent knows at its decision point after [`Agent::sense`].
    pub fn view(&self, sensed: &Sensed) -> View<'_> {
        view_of!(self, sensed)
    }

    /// The move its own policy chooses at the decision point (from its random stream).
    pub fn choose(&mut self, sensed: &Sensed) -> Move {
        let view = view_of!(self, sensed);
        self.policy.select(&view, &mut self.rng)
    }

    /// The second half of a tick: take move `mv`, and emit the observation, digests and repairs.
    pub fn act(&mut self, sensed: Sensed, mv: Move) -> StepOutput {
        let Sensed {
            tick,
            sensing,
            own,
            mut marks,
            claims_out,
            pos,
            ..
        } = sensed;
        let scenario = self.scenario.clone();
        let cs = &scenario.config.consensus;
        self.last_move = Some((pos, mv));
        let mut outbox = Vec::new();
        if sensing {
            if let Some(old) = self.history.push(own.clone(), tick) {
                if cs.summary {
                    let sensor = &self.sensors[self.kind];
                    let belief = &self.belief;
                    self.evicted
                        .get_or_insert_with(|| belief.empty_like())
                        .apply(sensor, &old.measurement);
                }
            }
            self.observations += 1;
            outbox.push(PeerBody::Observation(own));
        }
        if self.summary_wanted && self.summary_sent.is_none_or(|t| tick >= t + cs.resend_after) {
            if let Some(ev) = &self.evicted {
                outbox.extend(summary_chunks(ev, self.history.first()));
                self.summary_sent = Some(tick);
            }
            self.summary_wanted = false;
        }
        if let Some(c) = claims_out {
            outbox.push(PeerBody::Claims(c));
        }
        if cs.repair {
            let repairs = self
                .history
                .plan_repair(tick, cs.budget.min(wire::MAX_REPAIR), cs.resend_after);
            if !repairs.is_empty() {
                outbox.push(PeerBody::Repair(repairs));
            }
            let d = u64::from(cs.digest_every);
            if tick % d == u64::from(self.id) % d {
                outbox.push(PeerBody::Digest(wire::VersionVector::from_pairs(
                    &self.fused.version_vector(),
                )));
            }
        }
        let outbox = outbox
            .into_iter()
            .map(|body| {
                let header = Header {
                    version: wire::VERSION,
                    sender: self.id,
                    seq: self.seq,
                    tick,
                    pos,
                };
                self.seq += 1;
                PeerMessage { header, body }
            })
            .collect();
        marks.sort();
        StepOutput { outbox, mv, marks }
    }

    /// Fuse a peer's observation unless it already was; returns newly confirmed cells.
    fn fuse(&mut self, o: &Observation) -> Vec<Pos> {
        if !self.fused.insert(o.agent, o.number) {
            return Vec::new();
        }
        self.mailbox.counters.fused += 1;
        self.belief.apply(&self.sensors[usize::from(o.kind)], &o.measurement)
    }

    /// Take in the delivered peer messages, in order.
    ///
    /// Fuse their observations and note their senders, claims, digests and summaries; newly confirmed
    /// cells go to `marks`. Returns whether a peer's claims changed.
    fn fuse_inbox(&mut self, scenario: &Scenario, tick: u64, inbox: &[PeerMessage], marks: &mut Vec<Pos>) -> bool {
        let mut claims_changed = false;
        for (k, msg) in inbox.iter().enumerate() {
            self.fetch_ahead(&inbox[k + 1..]);
            claims_changed |= self.take_message(scenario, tick, msg, marks);
        }
        claims_changed
    }

    /// Ask the memory system for what taking in the next messages will touch.
    ///
    /// It runs while this message is taken in, and asks for the next one's footprint in the belief
    /// and the fused set's slot of the sender four ahead. A team's beliefs and the slots of a
    /// tick's senders are out of cache. Only hints: nothing is read or changed.
    #[inline]
    fn fetch_ahead(&self, next: &[PeerMessage]) {
        if let Some(PeerBody::Observation(o)) = next.first().map(|m| &m.body) {
            self.belief.prefetch(o.measurement.rect);
        }
        if let Some(later) = next.get(3) {
            self.fused.prefetch(later.header.sender);
        }
    }

    /// Take in one delivered peer message; returns whether it changed a peer's claims.
    fn take_message(&mut self, scenario: &Scenario, tick: u64, msg: &PeerMessage, marks: &mut Vec<Pos>) -> bool {
        let cs = &scenario.config.consensus;
        let h = msg.header;
        let kind = scenario.agents[h.sender as usize].kind;
        self.peers.insert(
            h.sender,
            PeerState {
                pos: h.pos,
                tick: h.tick,
                kind,
            },
        );
        match &msg.body {
            PeerBody::Observation(o) => marks.extend(self.fuse(o)),
            PeerBody::Repair(obs) => {
                for o in obs {
                    marks.extend(self.fuse(o));
                }
            }
            PeerBody::Claims(c) => {
                if let Some(o) = self.ownership.as_mut() {
                    return o.observe(c, tick);
                }
            }
            PeerBody::Digest(v) => {
                if cs.repair {
                    let prefix = v.get(self.id).unwrap_or(0);
                    let lost = self.history.request(prefix, cs.budget);
                    self.summary_wanted |= lost > 0 && cs.summary;
                }
            }
            PeerBody::Summary {
                covers,
                rows,
                prec,
                info,
                evidence,
                decoy,
            } => {
                if cs.summary {
                    self.belief.absorb_summary(rows[0] as usize, prec, info, evidence, decoy);
                    if rows[1] as usize == self.belief.height() {
                        self.fused.insert_prefix(h.sender, *covers);
                    }
                }
            }
        }
        false
    }

    /// Tiles it owns, as row-major tile indices.
    pub fn owned_tile_indices(&self) -> Vec<u32> {
        self.ownership.as_ref().map(|o| o.owned_tiles()).unwrap_or_default()
    }

    /// The set of observations this agent has fused.
    pub fn fused(&self) -> &SeqSet {
        &self.fused
    }

    /// Its mailbox, and what it has fused (which the mailbox's intake reads).
    pub fn mailbox_and_fused(&mut self) -> (&mut Mailbox, &SeqSet) {
        (&mut self.mailbox, &self.fused)
    }

    /// Bring the predicted and responsible maps up to date with the belief.
    ///
    /// Only the region the belief changed in since the last refresh can differ, so only that
    /// region, grown by the smoother's and the footprints' reach, is recomputed; the result is
    /// bit-identical to recomputing both maps whole (the maps are whole-map exact from `Agent::new`
    /// on). The region is a few windows ([`crate::grid::Patches`]): agents far apart each leave
    /// one, and the map between them is not recomputed. Every window's predicted map is brought
    /// up to date before any responsible map is, which reads the predicted map around it.
    fn refresh_maps(&mut self) {
        let changed = self.belief.take_dirty();
        for win in self.predict_changed(&changed) {
            self.decomposer
                .decompose_window(&self.predicted, &self.belief, &mut self.responsible, win);
        }
    }

    /// Recompute the predicted map where a change confined to `changed` reaches.
    ///
    /// Returns the windows recomputed (none when nothing changed).
    fn predict_changed(&mut self, changed: &crate::grid::Patches) -> Vec<crate::grid::Rect> {
        let (w, h) = (self.belief.width(), self.belief.height());
        let wins = changed.grown(self.smoother.radius() as i32, w, h);
        for &win in &wins {
            PREDICT_SCRATCH.with_borrow_mut(|s| self.belief.predict_window(&self.smoother, s, &mut self.predicted, win));
        }
        wins
    }

    /// The final report (belief hash and counters), with the maps refreshed for the last time.
    pub fn final_report(&mut self) -> FinalReport {
        self.refresh_maps();
        let field_hash = self.belief.field_hash();
        FinalReport {
            belief_hash: self.belief.hash_from(field_hash),
            field_hash,
            observations_fused: self.fused.len(),
            messages: self.mailbox.counters.clone(),
            learned: self.policy.learned(),
            ticks_acted: self.acted,
            ticks_in_region: self.in_region,
        }
    }

    /// Bring the predicted map up to date now (for a snapshot).
    ///
    /// The responsible map is left as it is. As in `Agent::refresh_maps`, only the region changed
    /// since the last refresh is recomputed; the change stays pending for the next refresh of both
    /// maps.
    pub fn refresh_predicted(&mut self) {
        let changed = self.belief.dirty().clone();
        self.predict_changed(&changed);
    }
}
