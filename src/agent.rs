//! The agent: a synchronous, deterministic core and a thin async loop that moves bytes.
//!
//! [`Agent::step`] wires the stages for one tick — fuse its own measurement and what peers sent,
//! refresh its predicted and responsible maps, ask its policy for a move, and emit its
//! observation for the peers — from its own state only. A [`Mailbox`] sits in front of it: every
//! received byte string is decoded, validated and bound to the publisher it came from, then the
//! link model (loss, burst loss, delay, jitter, range, partitions, bandwidth) decides whether and
//! when it is delivered; duplicates are dropped; every outcome is counted. [`run_agent`] is the
//! actor loop over a transport's endpoints; it can be driven in tasks or in processes alike.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::belief::{Belief, FixedSensor, PredictScratch, Predicted, Smoother};
use crate::config::Scenario;
use crate::consensus::{History, SeqSet};
use crate::decompose::{Decomposer, ResponsibleMap};
use crate::grid::Move;
use crate::grid::{Grid, Pos};
use crate::model::TdModel;
use crate::ownership::{Ownership, OwnershipParams};
use crate::policy::{self, Feedback, PeerState, PeerTable, Policy, View};
use crate::reach::BlockIndex;
use crate::rng::{self, Purpose, Rng};
use crate::sensor::Observation;
use crate::sensor::{Measurement, Sensor};
use crate::transport::link::{Bandwidth, LinkModel};
use crate::transport::{Block, Drained, Endpoint, Memo, Origin, TransportError, BLOCK};
use crate::wire::{self, Action, Control, DropCause, FinalReport, Header, MessageCounters, PeerBody, PeerMessage};
use crate::world::Prior;

/// Errors of an agent.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// Its policy could not be built.
    #[error(transparent)]
    Policy(#[from] policy::PolicyError),
    /// Its transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A message of its own could not be encoded.
    #[error(transparent)]
    Wire(#[from] wire::WireError),
    /// The world closed before the run ended.
    #[error("the world went away")]
    WorldGone,
}

/// Receive-side state: validation, origin binding, link model, delay queue, deduplication.
#[derive(Debug)]
pub struct Mailbox {
    me: u32,
    scenario: Arc<Scenario>,
    link: LinkModel,
    bandwidth: Bandwidth,
    /// Validated messages not yet admitted (their send tick is not yet past).
    pending: Vec<Option<(PeerMessage, u64)>>,
    /// Admitted messages waiting for their delivery tick, keyed (tick, sender, seq).
    delayed: BTreeMap<(u64, u32, u64), (PeerMessage, u64)>,
    /// The publisher each sender id was first heard from, indexed by sender (validated to be a
    /// team index).
    origins: Vec<Option<Origin>>,
    /// The (sender, seq) pairs delivered or dropped as duplicates so far.
    seen: SeqSet,
    /// Counters.
    pub counters: MessageCounters,
    /// The receiver's position as of its latest measurement, once known (see [`Mailbox::at`]).
    here: Option<Pos>,
    /// Messages dropped on receipt that were sent at the receiving tick or later, with that
    /// tick: counted once their tick is past ([`Mailbox::deliver`]), so that the counts at every
    /// tick do not depend on whether a peer published before or after this agent drained. Each
    /// is (tick, cause, how many).
    early: Vec<(u64, DropCause, u64)>,
}

impl Mailbox {
    /// The mailbox of agent `me`.
    pub fn new(scenario: Arc<Scenario>, me: u32) -> Self {
        let c = &scenario.config;
        // How far the receiver can move before a message received now is admitted.
        let slack = f64::from(scenario.kind_of(me).speed) * std::f64::consts::SQRT_2;
        Self {
            me,
            link: LinkModel::new(c.seed, me, &c.comms, &c.faults).with_slack(slack),
            bandwidth: Bandwidth::new(c.comms.bandwidth),
            scenario,
            pending: Vec::new(),
            delayed: BTreeMap::new(),
            origins: Vec::new(),
            seen: SeqSet::new(),
            counters: MessageCounters::default(),
            here: None,
            early: Vec::new(),
        }
    }

    /// Tell the mailbox where its agent is (each tick, before receiving). A message received
    /// at tick `t` is admitted at `t` or at the next delivery, after at most one move, so with
    /// a finite range a message out of range by more than one move is dropped on receipt.
    pub fn at(&mut self, pos: Pos) {
        self.here = (self.scenario.config.comms.range > 0).then_some(pos);
    }

    /// Take in raw bytes from `origin` at tick `now`. Bad bytes are dropped and counted.
    pub fn receive(&mut self, origin: Origin, bytes: &[u8], now: u64) {
        let head = &bytes[..bytes.len().min(crate::transport::HEAD)];
        self.receive_headed(origin, head, bytes, &Memo::new(), now, None);
    }

    /// [`Mailbox::receive`], given a prefix `head` of `bytes` apart and the message's `memo` (as
    /// [`crate::transport::Endpoint::drain_heads`] hands them), and what the agent has fused, if
    /// given: a message dropped on its header is read no further than `head`; one in range is
    /// taken from its [`wire::Parsed`] form, which the first receiver of the same copy of the
    /// bytes leaves in `memo` for the others (so its observations are shared, not copied); a repair's
    /// observations the agent has are checked but not kept (see [`wire::receive_peer`]); and a
    /// summary of observations the agent has all fused is checked but its rows are not kept,
    /// so it is delivered as an empty summary. A summary carries every map row its observations
    /// touched (up to a whole map of accumulators), broadcast to every peer in range when one of
    /// them lacks what fell out of the sender's history: in a large range-limited team most
    /// receivers have it all, and each held its own copy of every summary for a tick.
    pub fn receive_headed(
        &mut self,
        origin: Origin,
        head: &[u8],
        bytes: &[u8],
        memo: &Memo,
        now: u64,
        fused: Option<&SeqSet>,
    ) {
        if let Some(pos) = self.here {
            // Large teams with a finite radio range: most messages are out of reach, and are
            // dropped on their header alone, before their body is decoded. The header is read
            // from the transport's copy of the message's start (beside its neighbours', in the
            // local transport's log), not from the shared parse below, which only receivers in
            // range touch.
            let h = match wire::peek_header(head, bytes, &self.scenario, self.me, now) {
                Ok(h) => h,
                Err(cause) => return self.counters.drop_one(cause),
            };
            if let Some(cause) = self.link.out_of_reach(h.sender, h.tick, h.pos, pos) {
                return self.drop_sent(h.tick, cause, 1, now);
            }
        }
        // What the bytes alone say, as another receiver of the same copy may have read it
        // already (see `wire::Parsed`); only this module puts anything in a peer message's memo.
        let own;
        let parsed = match memo
            .get_or_init(|| Box::new(wire::Parsed::new(head, bytes)))
            .downcast_ref::<wire::Parsed>()
        {
            Some(p) => p,
            None => {
                own = wire::Parsed::new(head, bytes);
                &own
            }
        };
        let known = |agent, number| fused.is_some_and(|f| f.contains(agent, number));
        let mut msg = match wire::accept(parsed, bytes, &self.scenario, self.me, now, &known) {
            Ok(m) => m,
            Err(cause) => return self.counters.drop_one(cause),
        };
        let sender = msg.header.sender;
        let s = sender as usize;
        if s >= self.origins.len() {
            self.origins.resize(s + 1, None);
        }
        match self.origins[s] {
            Some(o) if o != origin => return self.counters.drop_one(DropCause::Forged),
            Some(_) => {}
            None => self.origins[s] = Some(origin),
        }
        let own = match &msg.body {
            PeerBody::Observation(o) => o.agent == sender,
            PeerBody::Repair(obs) => obs.iter().all(|o| o.agent == sender),
            PeerBody::Bids(b) => b.agent == sender,
            PeerBody::Digest(_) | PeerBody::Summary { .. } => true,
        };
        if !own {
            return self.counters.drop_one(DropCause::Forged);
        }
        if let (
            PeerBody::Summary {
                covers,
                prec,
                info,
                evidence,
                ..
            },
            Some(f),
        ) = (&mut msg.body, fused)
        {
            if f.prefix(sender) >= *covers {
                (*prec, *info, *evidence) = Default::default();
            }
        }
        self.pending.push(Some((msg, bytes.len() as u64)));
    }

    /// Count `n` drops on receipt at tick `now` of messages sent at `tick`: at once if `tick` is
    /// past, else once it is.
    fn drop_sent(&mut self, tick: u64, cause: DropCause, n: u64, now: u64) {
        if tick >= now {
            self.early.push((tick, cause, n));
        } else {
            self.counters.dropped.add(cause, n);
        }
    }

    /// Take in a block of messages at tick `now`, as [`Mailbox::receive_headed`] would each of
    /// them whose origin is not `skip`, in order, with what the agent has fused.
    ///
    /// With a radio range, the block's [`BlockIndex`] (made by its first receiver, kept in its
    /// memo) leaves out the messages surely out of range: those are counted as dropped for
    /// range, as they would have been one by one, and only the rest are looked at.
    pub fn receive_block(&mut self, block: &dyn Block, skip: Origin, now: u64, fused: Option<&SeqSet>) {
        let one = |m: &mut Self, i: usize| {
            if let Some((origin, head, bytes, memo)) = block.get(i) {
                if origin != skip {
                    m.receive_headed(origin, head, bytes, memo, now, fused);
                }
            }
        };
        let n = block.len();
        if n > BLOCK {
            return (0..n).for_each(|i| one(self, i));
        }
        let mut visit = if n == BLOCK { u128::MAX } else { (1u128 << n) - 1 };
        if let (Some(pos), Some(r)) = (self.here, self.link.reach_square()) {
            let scenario = &self.scenario;
            let index = block
                .memo()
                .get_or_init(|| Box::new(BlockIndex::new(block, scenario)))
                .downcast_ref::<BlockIndex>();
            if let Some(index) = index {
                let own = index.of_origin(skip);
                // One by one: what the index left out, what names this receiver as its sender,
                // and (not at all) its own.
                let single = index.loose | index.of_sender(self.me) | own;
                visit = single;
                for t in &index.ticks {
                    if t.tick > now || self.link.cut_at(t.tick) {
                        visit |= t.all;
                        continue;
                    }
                    let near = index.near(t, pos, r);
                    visit |= near;
                    let far = t.all & !near & !single;
                    if far != 0 {
                        self.drop_sent(t.tick, DropCause::Range, u64::from(far.count_ones()), now);
                    }
                }
                visit &= !own;
            }
        }
        while visit != 0 {
            let i = visit.trailing_zeros() as usize;
            visit &= visit - 1;
            one(self, i);
        }
    }

    /// Count the drops on receipt of messages sent before tick `before`.
    pub fn count_early(&mut self, before: u64) {
        let counters = &mut self.counters;
        self.early.retain(|&(t, cause, n)| {
            if t < before {
                counters.dropped.add(cause, n);
            }
            t >= before
        });
    }

    fn is_duplicate(&mut self, sender: u32, seq: u64) -> bool {
        !self.seen.insert(sender, seq)
    }

    /// The messages delivered at tick `now` to a receiver at `my_pos`, in (sender, seq) order.
    ///
    /// Only messages sent before `now` are admitted, each exactly at the tick after it was sent,
    /// so the outcome does not depend on how early a fast peer's next message arrived.
    pub fn deliver(&mut self, now: u64, my_pos: Pos) -> Vec<PeerMessage> {
        self.count_early(now);
        // The messages sent before `now`, in (sender, seq) order. Indices are sorted, not the
        // messages: each message moves once, into the delay queue or the output (with a team's
        // worth of messages a tick, moving them through sorts and merges was a cost of its own).
        // Sorted by (sender, seq, arrival): the arrival index keeps duplicates in the order they
        // came, so the first to arrive is the one delivered.
        let mut order: Vec<(u32, u64, u32)> = self
            .pending
            .iter()
            .enumerate()
            .filter_map(|(i, p)| {
                let (m, _) = p.as_ref()?;
                (m.header.tick < now).then_some((m.header.sender, m.header.seq, i as u32))
            })
            .collect();
        order.sort_unstable();
        let key = |m: &PeerMessage| (m.header.sender, m.header.seq);
        // Delivery order is (tick due, sender, seq): first what fell due at earlier ticks, then
        // what is due now, the delay queue's and this batch's merged. What this batch delays
        // falls due after `now`, so the queue's due part can be taken first.
        let mut due_now: Vec<(PeerMessage, u64)> = Vec::new();
        let mut out = Vec::with_capacity(order.len());
        while let Some(entry) = self.delayed.first_entry() {
            match entry.key().0 {
                t if t < now => {
                    let m = entry.remove();
                    self.hand_over(now, m, &mut out);
                }
                t if t == now => due_now.push(entry.remove()),
                _ => break,
            }
        }
        let mut due_now = due_now.into_iter().peekable();
        const AHEAD: usize = 8;
        for &(sender, _, _) in order.iter().take(AHEAD) {
            self.seen.prefetch(sender);
        }
        for (k, &(_, _, i)) in order.iter().enumerate() {
            if let Some(&(sender, _, _)) = order.get(k + AHEAD) {
                self.seen.prefetch(sender);
            }
            let Some((m, len)) = self.pending[i as usize].take() else {
                continue;
            };
            let h = m.header;
            if self.is_duplicate(h.sender, h.seq) {
                self.counters.drop_one(DropCause::Duplicate);
                continue;
            }
            match self.link.admit(h.sender, h.seq, h.tick, h.pos, my_pos) {
                Ok(at) if at <= now => {
                    while let Some(d) = due_now.next_if(|d| key(&d.0) <= key(&m)) {
                        self.hand_over(now, d, &mut out);
                    }
                    self.hand_over(now, (m, len), &mut out);
                }
                Ok(at) => {
                    self.delayed.insert((at, h.sender, h.seq), (m, len));
                }
                Err(cause) => self.counters.drop_one(cause),
            }
        }
        for d in due_now {
            self.hand_over(now, d, &mut out);
        }
        self.pending.retain(Option::is_some);
        out
    }

    /// Deliver one message now, within the bandwidth.
    fn hand_over(&mut self, now: u64, (m, len): (PeerMessage, u64), out: &mut Vec<PeerMessage>) {
        if self.bandwidth.take(now, len) {
            self.counters.delivered += 1;
            self.counters.delivered_bytes += len;
            out.push(m);
        } else {
            self.counters.drop_one(DropCause::Bandwidth);
        }
    }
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
    /// Working buffers of the predicted map. They hold nothing between refreshes, so one set per
    /// thread serves every agent the thread runs.
    static PREDICT_SCRATCH: std::cell::RefCell<PredictScratch> = std::cell::RefCell::new(PredictScratch::default());
}

/// An agent: its kind, belief, maps, policy and message state.
pub struct Agent {
    id: u32,
    kind: usize,
    scenario: Arc<Scenario>,
    sensors: Vec<FixedSensor>,
    belief: Belief,
    smoother: Smoother,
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
    ownership: Option<Ownership>,
    /// Fixed-point sum of own observations that fell out of the history, for summaries.
    evicted: Option<Belief>,
    summary_wanted: bool,
    summary_sent: Option<u64>,
    pending_bids: Option<crate::ownership::BidVector>,
    /// Where it was and which move it chose last tick (for the border feedback).
    last_move: Option<(Pos, Move)>,
    /// The receive side.
    pub mailbox: Mailbox,
}

impl Agent {
    /// Agent `id` of `scenario`, starting from `prior`; a TD agent's weights start from `model`,
    /// its team entry's (see `model::load_entry`), or the hand prior without one.
    pub fn new(scenario: Arc<Scenario>, id: u32, prior: &Prior, model: Option<&TdModel>) -> Result<Agent, AgentError> {
        let spec = &scenario.agents[id as usize];
        let cfg = &scenario.config;
        let belief = Belief::new(prior, scenario.target_prior(), cfg.belief.confirm);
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
            ownership: cfg
                .ownership
                .enabled
                .then(|| Ownership::new(id, spec.kind, OwnershipParams::from(&cfg.ownership))),
            pending_bids: None,
            last_move: None,
            evicted: None,
            summary_wanted: false,
            summary_sent: None,
            mailbox: Mailbox::new(scenario.clone(), id),
            scenario,
        })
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

    /// One tick: fuse the own measurement and the delivered peer messages, answer digests,
    /// refresh the maps when due, choose a move, and emit the observation (and digests and
    /// repairs) for the peers. An empty measurement (sensing off) is neither fused nor sent.
    pub fn step(&mut self, tick: u64, m: &Measurement, inbox: &[PeerMessage]) -> StepOutput {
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
            let before = self
                .policy
                .wants_information()
                .then(|| footprint_state(&self.belief, m.rect));
            let confirmed = self.belief.apply(&self.sensors[self.kind], m);
            if let Some(before) = before {
                feedback.info_gain = information_gained(&before, &footprint_state(&self.belief, m.rect));
            }
            feedback.footprint = m.rect.area();
            feedback.confirmed = confirmed.len();
            marks.extend(confirmed);
        }
        let scenario = self.scenario.clone();
        let cs = &scenario.config.consensus;
        let mut bids_changed = false;
        for (k, msg) in inbox.iter().enumerate() {
            // The next footprint's accumulators are fetched while this one is fused.
            if let Some(PeerBody::Observation(next)) = inbox.get(k + 1).map(|m| &m.body) {
                self.belief.prefetch(next.measurement.rect);
            }
            if let Some(later) = inbox.get(k + 4) {
                self.fused.prefetch(later.header.sender);
            }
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
                PeerBody::Bids(b) => {
                    if let Some(o) = self.ownership.as_mut() {
                        bids_changed |= o.observe(b, tick);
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
                } => {
                    if cs.summary {
                        self.belief.absorb_summary(rows[0] as usize, prec, info, evidence);
                        if rows[1] as usize == self.belief.height() {
                            self.fused.insert_prefix(h.sender, *covers);
                        }
                    }
                }
            }
        }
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
        let mut bids_out = None;
        if let Some(o) = self.ownership.as_mut() {
            let oc = &scenario.config.ownership;
            // Bids computed last tick take effect now, when the peers hear of them too, so that
            // with lossless links every agent auctions over the same bids at the same tick.
            if let Some(b) = self.pending_bids.take() {
                o.set_own(b);
                bids_changed = true;
            }
            let expired = o.expire(tick);
            if tick % u64::from(oc.bid_every) == u64::from(self.id) % u64::from(oc.bid_every) {
                let b = crate::ownership::compute_bids(
                    self.id,
                    self.kind,
                    m.pos,
                    spec.speed,
                    &self.responsible,
                    &o.params().clone(),
                    tick,
                );
                o.set_tiles_width(self.responsible.tiles.width());
                self.pending_bids = Some(b.clone());
                bids_out = Some(b);
            }
            if bids_changed || !expired.is_empty() {
                o.assign();
                self.owned_tiles = o.owned();
            }
        }
        let view = View {
            id: self.id,
            tick,
            pos: m.pos,
            kind: self.kind,
            speed: spec.speed,
            radius: spec.sensor.radius as i32,
            rank: self.rank,
            width: self.belief.width(),
            height: self.belief.height(),
            belief: &self.belief,
            predicted: &self.predicted,
            responsible: &self.responsible,
            refreshed,
            owned_tiles: &self.owned_tiles,
            peers: &self.peers,
        };
        self.policy.learn(&feedback, &view);
        let mv = self.policy.select(&view, &mut self.rng);
        self.last_move = Some((m.pos, mv));
        let mut outbox = Vec::new();
        if sensing {
            if let Some(old) = self.history.push(own.clone(), tick) {
                if cs.summary {
                    let sensor = &self.sensors[self.kind];
                    let (w, h) = (self.belief.width(), self.belief.height());
                    self.evicted
                        .get_or_insert_with(|| {
                            let flat = Prior {
                                mean: Grid::filled(w, h, 0.5),
                                var: Grid::filled(w, h, 1.0),
                            };
                            Belief::new(&flat, 0.5, 0.99)
                        })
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
        if let Some(b) = bids_out {
            outbox.push(PeerBody::Bids(b));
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
                    pos: m.pos,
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

    /// Tiles it owns, as row-major tile indices.
    pub fn owned_tile_indices(&self) -> Vec<u32> {
        self.ownership.as_ref().map(|o| o.owned_tiles()).unwrap_or_default()
    }

    /// The set of observations this agent has fused.
    pub fn fused(&self) -> &SeqSet {
        &self.fused
    }

    /// Bring the predicted and responsible maps up to date with the belief. Only the region the
    /// belief changed in since the last refresh can differ, so only that region, grown by the
    /// smoother's and the footprints' reach, is recomputed; the result is bit-identical to
    /// recomputing both maps whole (the maps are whole-map exact from `Agent::new` on).
    fn refresh_maps(&mut self) {
        let changed = self.belief.take_dirty();
        if let Some(win) = self.predict_changed(changed) {
            self.decomposer
                .decompose_window(&self.predicted, &self.belief, &mut self.responsible, win);
        }
    }

    /// Recompute the predicted map where a change confined to `changed` reaches; returns that
    /// window (`None` when nothing changed).
    fn predict_changed(&mut self, changed: crate::grid::Rect) -> Option<crate::grid::Rect> {
        if changed.is_empty() {
            return None;
        }
        let (w, h) = (self.belief.width(), self.belief.height());
        let win = changed.grow(self.smoother.radius() as i32, w, h);
        PREDICT_SCRATCH.with_borrow_mut(|s| self.belief.predict_window(&self.smoother, s, &mut self.predicted, win));
        Some(win)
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
        }
    }

    /// Bring the predicted map up to date now (for a snapshot), leaving the responsible map as
    /// it is. As in `Agent::refresh_maps`, only the region changed since the last refresh is
    /// recomputed; the change stays pending for the next refresh of both maps.
    pub fn refresh_predicted(&mut self) {
        self.predict_changed(self.belief.dirty());
    }
}

/// Per footprint cell: field precision and target probability.
fn footprint_state(b: &Belief, rect: crate::grid::Rect) -> Vec<(f64, f64)> {
    rect.cells()
        .map(|c| (1.0 / b.posterior(c).var, b.target_probability(c)))
        .collect()
}

/// Nats gained between two footprint states: per cell, the field's entropy reduction
/// `½·ln(Λ'/Λ)` plus the target belief's divergence KL(q' ‖ q) — which, unlike an entropy
/// difference, never counts an alarm (a rise in q) as lost information.
fn information_gained(before: &[(f64, f64)], after: &[(f64, f64)]) -> f64 {
    let kl = |a: f64, b: f64| {
        let (a, b) = (a.clamp(1e-12, 1.0 - 1e-12), b.clamp(1e-12, 1.0 - 1e-12));
        a * (a / b).ln() + (1.0 - a) * ((1.0 - a) / (1.0 - b)).ln()
    };
    before
        .iter()
        .zip(after)
        .map(|(&(p0, q0), &(p1, q1))| {
            let field = if p0 > 0.0 && p1 > 0.0 {
                0.5 * (p1 / p0).ln()
            } else {
                0.0
            };
            field.max(0.0) + kl(q1, q0).max(0.0)
        })
        .filter(|g| g.is_finite())
        .sum()
}

/// A summary of `ev`'s accumulators (own observations `0..covers`) in row chunks. A chunk whose
/// cells have no precision is left out (absorbing it changes no cell: see
/// [`Belief::absorb_summary`]), but for the last, which tells the receiver the summary is over.
fn summary_chunks(ev: &Belief, covers: u64) -> Vec<PeerBody> {
    let (w, h) = (ev.width(), ev.height());
    let (prec, info, evidence) = ev.accumulators();
    let per = wire::rows_per_chunk(w, 32);
    let mut out = Vec::new();
    let mut y0 = 0;
    while y0 < h {
        let y1 = (y0 + per).min(h);
        let span = y0 * w..y1 * w;
        if y1 < h && prec[span.clone()].iter().all(|&p| p == 0) {
            y0 = y1;
            continue;
        }
        out.push(PeerBody::Summary {
            covers,
            rows: [y0 as u32, y1 as u32],
            prec: prec[span.clone()].to_vec(),
            info: info[span.clone()].to_vec(),
            evidence: evidence[span].to_vec(),
        });
        y0 = y1;
    }
    out
}

/// Send the agent's predicted map (and with `full`, variance and responsible map) in row chunks.
/// Agent `id`, built from `prior`, whose grids are then let go: the belief holds what it needs of
/// them, and they are not kept for the agent's lifetime (half a MiB each at 256×256).
fn build(scenario: &Arc<Scenario>, id: u32, model: Option<&TdModel>, prior: &mut Prior) -> Result<Agent, AgentError> {
    let agent = Agent::new(scenario.clone(), id, prior, model)?;
    *prior = Prior {
        mean: Grid::filled(0, 0, 0.0),
        var: Grid::filled(0, 0, 0.0),
    };
    Ok(agent)
}

fn publish_maps<C: Endpoint>(control: &mut C, a: &Agent, tick: u64, full: bool) -> Result<(), AgentError> {
    let w = a.belief.width();
    let h = a.belief.height();
    let per = wire::rows_per_chunk(w, if full { 13 } else { 4 });
    let precision = if full {
        a.belief.reading_precision().into_vec()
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
            agent: a.id,
            tick,
            rows: [y0 as u32, y1 as u32],
            mean: a.predicted.mean.as_slice()[span.clone()].to_vec(),
            var: part(a.predicted.var.as_slice(), span.clone()),
            responsible: if full {
                a.responsible.cells.as_slice()[span.clone()].to_vec()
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

/// The actor loop of one agent: wait for the world's control messages; on each measurement,
/// drain the peers' messages, step, publish the observation, then the action. Returns when the
/// world says stop (after sending the final report) or goes away.
///
/// `control` subscribes to this agent's control topic and publishes on the actions topic;
/// `peers` publishes and subscribes on the peer topic. With `prior = "given"` the world first
/// sends the a-priori map in row chunks. A TD agent starts from `model`, its team entry's.
pub async fn run_agent<C: Endpoint, P: Endpoint>(
    scenario: Arc<Scenario>,
    id: u32,
    model: Option<TdModel>,
    mut control: C,
    mut peers: P,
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
        agent = Some(build(&scenario, id, model.as_ref(), &mut prior)?);
    }
    control.publish(&wire::encode(&Action::Hello {
        version: wire::VERSION,
        agent: id,
    })?)?;
    let mut queue: Vec<Control> = Vec::new();
    let mut last_tick = 0u64;
    loop {
        control.readable().await?;
        control.drain(&mut |_, bytes| {
            // The control topic has one publisher, the world; anything undecodable is ignored.
            if let Ok(c) = wire::decode::<Control>(bytes) {
                queue.push(c);
            }
        })?;
        for c in queue.drain(..) {
            match c {
                Control::Prior { rows, mean, var, .. } => {
                    let (y0, y1) = (rows[0] as usize, rows[1] as usize);
                    if y0 < y1 && y1 <= h && mean.len() == (y1 - y0) * w && var.len() == mean.len() {
                        prior.mean.as_mut_slice()[y0 * w..y1 * w].copy_from_slice(&mean);
                        prior.var.as_mut_slice()[y0 * w..y1 * w].copy_from_slice(&var);
                    }
                }
                Control::Measure {
                    tick,
                    measurement,
                    snapshot,
                    ..
                } => {
                    if agent.is_none() {
                        agent = Some(build(&scenario, id, model.as_ref(), &mut prior)?);
                    }
                    let Some(a) = agent.as_mut() else { continue };
                    last_tick = tick;
                    a.mailbox.at(measurement.pos);
                    {
                        let (mailbox, fused) = (&mut a.mailbox, &a.fused);
                        peers.drain_blocks(&mut |d| match d {
                            Drained::One(origin, head, bytes, memo) => {
                                mailbox.receive_headed(origin, head, bytes, memo, tick, Some(fused))
                            }
                            Drained::Block(block, skip) => mailbox.receive_block(block, skip, tick, Some(fused)),
                        })?;
                    }
                    let inbox = a.mailbox.deliver(tick, measurement.pos);
                    let out = a.step(tick, &measurement, &inbox);
                    for msg in &out.outbox {
                        let bytes = wire::encode_peer(msg)?;
                        a.mailbox.counters.sent += 1;
                        a.mailbox.counters.sent_bytes += bytes.len() as u64;
                        if !matches!(msg.body, PeerBody::Observation(_)) {
                            a.mailbox.counters.repair_bytes += bytes.len() as u64;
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
                        field_hash: snapshot.then(|| a.belief.field_hash()),
                        owned: a.owned_tile_indices(),
                    };
                    control.publish(&wire::encode(&act)?)?;
                }
                Control::Stop { .. } => {
                    if agent.is_none() {
                        agent = Some(build(&scenario, id, model.as_ref(), &mut prior)?);
                    }
                    if let Some(a) = agent.as_mut() {
                        // What peers sent at the last tick is in by now (they publish before they
                        // act, and the world stops after their acts): take it in and count its
                        // drops, so the final counts do not depend on who drained first.
                        let mailbox = &mut a.mailbox;
                        peers.drain_blocks(&mut |d| match d {
                            Drained::One(origin, head, bytes, memo) => {
                                mailbox.receive_headed(origin, head, bytes, memo, last_tick, None)
                            }
                            Drained::Block(block, skip) => mailbox.receive_block(block, skip, last_tick, None),
                        })?;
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::belief::Belief;
    use crate::grid::Rect;
    use crate::world::World;

    fn setup() -> (Arc<Scenario>, World, Prior) {
        setup_with(&["world.width=24", "world.height=24"])
    }

    /// The default scenario with these `--set` overrides, its world and its prior.
    fn setup_with(sets: &[&str]) -> (Arc<Scenario>, World, Prior) {
        let sets: Vec<String> = sets.iter().map(|&x| x.into()).collect();
        let s = Arc::new(Scenario::default_with(&sets).expect("scenario"));
        let w = World::generate(&s.config.world, s.config.seed);
        let b = &s.config.belief;
        let p = w.prior(s.config.world.prior, b.prior_mean, b.prior_var, 0.3, 1);
        (s, w, p)
    }

    fn observation(s: &Scenario, w: &World, sender: u32, seq: u64, tick: u64) -> PeerMessage {
        observation_at(s, w, sender, seq, tick, Pos::new(5, 5))
    }

    /// An observation by `sender` (of the team's kinds, cycling past the team) measured at
    /// (5, 5), with `pos` in its header.
    pub(crate) fn observation_at(s: &Scenario, w: &World, sender: u32, seq: u64, tick: u64, pos: Pos) -> PeerMessage {
        let kind = s.agents[sender as usize % s.team_size()].kind;
        let sensor = Sensor::new(&s.kinds[kind].sensor);
        let m = sensor.measure(
            w,
            Pos::new(5, 5),
            &mut rng::stream(1, Purpose::Test, u64::from(sender), seq, 0),
        );
        PeerMessage {
            header: Header {
                version: wire::VERSION,
                sender,
                seq,
                tick,
                pos,
            },
            body: PeerBody::Observation(
                Observation {
                    agent: sender,
                    kind: kind as u16,
                    number: seq,
                    tick,
                    measurement: m,
                }
                .into(),
            ),
        }
    }

    /// Garbage, truncated, forged, replayed and out-of-range messages are dropped and counted by
    /// cause, and the belief is exactly what it would be without them.
    #[test]
    fn hostile_messages_are_dropped_counted_and_never_touch_the_belief() {
        let (s, w, p) = setup();
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let mut control = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let good = observation(&s, &w, 1, 0, 0);
        let good_bytes = wire::encode_peer(&good).expect("encode");
        for ag in [&mut a, &mut control] {
            ag.mailbox.receive(7, &good_bytes, 1);
        }
        // The hostile ones go to `a` only.
        a.mailbox.receive(9, b"\x00\xffnot a message", 1);
        a.mailbox.receive(7, &good_bytes[..good_bytes.len() / 2], 1);
        let mut forged = observation(&s, &w, 2, 0, 0);
        a.mailbox.receive(7, &wire::encode_peer(&forged).expect("encode"), 1); // id 2 from id 1's origin? no: first sight of 2
        forged.header.seq = 1;
        a.mailbox.receive(99, &wire::encode_peer(&forged).expect("encode"), 1); // id 2 from another origin
        let mut unknown = observation(&s, &w, 1, 1, 0);
        unknown.header.sender = 42;
        a.mailbox.receive(7, &wire::encode_peer(&unknown).expect("encode"), 1);
        let mut nan = observation(&s, &w, 1, 2, 0);
        let PeerBody::Observation(o) = &mut nan.body else {
            panic!("an observation")
        };
        Arc::make_mut(o).measurement.readings[0] = f32::NAN;
        a.mailbox.receive(7, &wire::encode_peer(&nan).expect("encode"), 1);
        let mut outside = observation(&s, &w, 1, 3, 0);
        let PeerBody::Observation(o) = &mut outside.body else {
            panic!("an observation")
        };
        Arc::make_mut(o).measurement.rect = Rect {
            x0: 20,
            y0: 20,
            x1: 40,
            y1: 40,
        };
        a.mailbox.receive(7, &wire::encode_peer(&outside).expect("encode"), 1);
        a.mailbox.receive(7, &good_bytes, 1); // replay
        let mut future = observation(&s, &w, 1, 4, 9);
        future.header.tick = 9;
        a.mailbox.receive(7, &wire::encode_peer(&future).expect("encode"), 1);

        let c = &a.mailbox.counters;
        let count = |k| *c.dropped.get(&k).unwrap_or(&0);
        assert_eq!(count(DropCause::Malformed), 2);
        assert_eq!(count(DropCause::Forged), 1);
        assert_eq!(count(DropCause::UnknownSender), 1);
        assert_eq!(count(DropCause::NonFinite), 1);
        assert_eq!(count(DropCause::KindMismatch), 1);
        assert_eq!(count(DropCause::FromFuture), 1);

        let m =
            Sensor::new(&s.kinds[0].sensor).measure(&w, Pos::new(3, 3), &mut rng::stream(2, Purpose::Test, 0, 0, 0));
        let inbox_a = a.mailbox.deliver(1, m.pos);
        let inbox_c = control.mailbox.deliver(1, m.pos);
        assert_eq!(*a.mailbox.counters.dropped.get(&DropCause::Duplicate).unwrap_or(&0), 1);
        // `a` also got agent 2's single genuine-looking first message; drop it for the comparison.
        let inbox_a: Vec<PeerMessage> = inbox_a.into_iter().filter(|m| m.header.sender == 1).collect();
        assert_eq!(inbox_a, inbox_c);
        a.step(1, &m, &inbox_a);
        control.step(1, &m, &inbox_c);
        assert_eq!(a.belief().hash(), control.belief().hash());
    }

    /// With a finite range, a message out of range by more than one move of the receiver is
    /// dropped on its header (its body is never decoded: a garbage body counts as out of
    /// range, not as malformed); one just beyond the range is still judged at delivery, from
    /// where the receiver then is.
    #[test]
    fn out_of_reach_messages_are_dropped_on_their_header() {
        let (s, w, p) = setup_with(&["world.width=48", "world.height=48", "comms.range=10"]);
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let speed = f64::from(s.kind_of(0).speed);
        let here = Pos::new(5, 5);
        a.mailbox.at(here);
        let at = |x: i32, seq: u64| {
            let mut m = observation(&s, &w, 1, seq, 0);
            m.header.pos = Pos::new(x, 5);
            m
        };
        // Far: 40 cells away. Its body is cut off: only the header is read.
        let far = wire::encode_peer(&at(45, 0)).expect("encode");
        a.mailbox.receive(7, &far[..24], 1);
        // Just beyond the range but within one move: kept until delivery.
        let near_x = 5 + 10 + speed as i32;
        assert!(f64::from(near_x - 5) <= 10.0 + speed * std::f64::consts::SQRT_2);
        a.mailbox
            .receive(7, &wire::encode_peer(&at(near_x, 1)).expect("encode"), 1);
        // In range.
        a.mailbox.receive(7, &wire::encode_peer(&at(8, 2)).expect("encode"), 1);
        let c = &a.mailbox.counters;
        assert_eq!(c.dropped.get(&DropCause::Range), Some(&1));
        assert_eq!(c.dropped.get(&DropCause::Malformed), None);
        // Delivered from where the receiver is: the near one is out of range from (5, 5) ...
        let inbox = a.mailbox.deliver(1, here);
        assert_eq!(inbox.iter().map(|m| m.header.seq).collect::<Vec<_>>(), vec![2]);
        assert_eq!(a.mailbox.counters.dropped.get(&DropCause::Range), Some(&2));
        // ... but in range from a receiver that moved towards it.
        let mut b2 = Agent::new(s.clone(), 0, &p, None).expect("agent");
        b2.mailbox.at(here);
        b2.mailbox
            .receive(7, &wire::encode_peer(&at(near_x, 1)).expect("encode"), 1);
        let inbox = b2.mailbox.deliver(1, Pos::new(5 + speed as i32, 5));
        assert_eq!(inbox.len(), 1);
    }

    /// The step is a pure function of the agent's state and inputs.
    #[test]
    fn step_is_deterministic() {
        let (s, w, p) = setup();
        let mut a = Agent::new(s.clone(), 2, &p, None).expect("agent");
        let mut b = Agent::new(s.clone(), 2, &p, None).expect("agent");
        let sensor = Sensor::new(&s.kinds[1].sensor);
        let mut pos = Pos::new(10, 0);
        for t in 0..30 {
            let m = sensor.measure(&w, pos, &mut rng::stream(3, Purpose::Test, t, 0, 0));
            let inbox = vec![observation(&s, &w, 0, t, t)];
            let oa = a.step(t, &m, &inbox);
            let ob = b.step(t, &m, &inbox);
            assert_eq!(oa, ob);
            pos = oa.mv.apply(pos, 1, 24, 24);
        }
        assert_eq!(a.belief().hash(), b.belief().hash());
    }

    /// A learning policy is told what its own measurements gained: with every reward term but
    /// `td.reward.info` set to zero, a TD agent's reward is the information it gained, positive
    /// from its first look at unvisited cells; without the gain it would stay zero.
    #[test]
    fn a_td_agent_is_rewarded_for_the_information_it_gains() {
        let (s, w, p) = setup_with(&[
            "world.width=24",
            "world.height=24",
            "team[0].policy=\"td\"",
            "td.reward.region=0",
            "td.reward.confirm=0",
            "td.reward.boundary=0",
            "td.reward.step=0",
            "td.reward.info=1",
        ]);
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let sensor = Sensor::new(&s.kinds[a.kind].sensor);
        let mut pos = Pos::new(12, 12);
        for t in 0..6u64 {
            let m = sensor.measure(&w, pos, &mut rng::stream(5, Purpose::Test, 0, t, 0));
            let out = a.step(t, &m, &[]);
            pos = Pos::new(
                (pos.x + i32::from(out.mv.dx)).clamp(0, 23),
                (pos.y + i32::from(out.mv.dy)).clamp(0, 23),
            );
        }
        let learned = a.final_report().learned.expect("the TD policy reports what it learned");
        assert!(learned.reward > 0.0, "reward {}", learned.reward);
    }

    /// A summary of observations the receiver has all fused is delivered with its rows left
    /// out, and absorbing it changes nothing; a summary covering one more observation keeps its
    /// rows, and absorbing them makes the belief more precise. A malformed summary is dropped
    /// as before, whatever the receiver has.
    #[test]
    fn a_summary_the_receiver_has_is_delivered_without_its_rows() {
        let (s, _, p) = setup();
        let (w, h) = (s.config.world.width, s.config.world.height);
        let summary = |seq: u64, covers: u64, rows: usize| PeerMessage {
            header: Header {
                version: wire::VERSION,
                sender: 1,
                seq,
                tick: 0,
                pos: Pos::new(3, 3),
            },
            body: PeerBody::Summary {
                covers,
                rows: [0, h as u32],
                prec: vec![1 << 20; rows * w],
                info: vec![1 << 18; rows * w],
                evidence: vec![0; rows * w],
            },
        };
        let mut fused = SeqSet::new();
        fused.insert_prefix(1, 5);
        let rows_of = |m: &PeerMessage| match &m.body {
            PeerBody::Summary { prec, .. } => prec.len(),
            _ => usize::MAX,
        };
        for (covers, kept) in [(5, false), (3, false), (6, true)] {
            let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
            let bytes = wire::encode_peer(&summary(0, covers, h)).expect("encode");
            let head = &bytes[..bytes.len().min(crate::transport::HEAD)];
            a.mailbox.receive_headed(7, head, &bytes, &Memo::new(), 1, Some(&fused));
            let inbox = a.mailbox.deliver(1, Pos::new(3, 3));
            assert_eq!(inbox.len(), 1, "covers {covers}: delivered");
            assert_eq!(rows_of(&inbox[0]), if kept { w * h } else { 0 }, "covers {covers}");
            let before = a.belief().field_hash();
            let m = Measurement {
                pos: Pos::new(3, 3),
                rect: Rect {
                    x0: 3,
                    y0: 3,
                    x1: 3,
                    y1: 3,
                },
                readings: Vec::new(),
                alarms: Vec::new(),
            };
            a.step(1, &m, &inbox);
            assert_eq!(a.belief().field_hash() != before, kept, "covers {covers}: absorbed");
        }
        // Malformed: rows that do not match the row range. Dropped, even though it is "known".
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let bytes = wire::encode_peer(&summary(1, 5, h - 1)).expect("encode");
        let head = &bytes[..bytes.len().min(crate::transport::HEAD)];
        a.mailbox.receive_headed(7, head, &bytes, &Memo::new(), 1, Some(&fused));
        assert!(a.mailbox.deliver(1, Pos::new(3, 3)).is_empty());
        assert_eq!(a.mailbox.counters.dropped_total(), 1);
    }

    /// A summary leaves out the row chunks its sum never touched, but for the last; absorbing
    /// what it sends changes a belief exactly as absorbing every chunk does.
    #[test]
    fn a_summary_leaves_out_untouched_rows_and_absorbs_the_same() {
        let (s, w, _) = setup_with(&["world.width=40", "world.height=600"]);
        let (gw, gh) = (40usize, 600usize);
        let flat = Prior {
            mean: Grid::filled(gw, gh, 0.5),
            var: Grid::filled(gw, gh, 1.0),
        };
        let mut ev = Belief::new(&flat, 0.5, 0.99);
        let sensor = Sensor::new(&s.kinds[0].sensor);
        let fixed = FixedSensor::new(&sensor);
        for (i, y) in [20, 24, 300].into_iter().enumerate() {
            let m = sensor.measure(&w, Pos::new(10, y), &mut rng::stream(5, Purpose::Test, 0, i as u64, 0));
            ev.apply(&fixed, &m);
        }
        let sent = summary_chunks(&ev, 9);
        let per = wire::rows_per_chunk(gw, 32);
        let all = gh.div_ceil(per);
        assert!(sent.len() < all, "{} of {all} chunks sent", sent.len());
        let rows: Vec<[u32; 2]> = sent
            .iter()
            .map(|b| match b {
                PeerBody::Summary { rows, .. } => *rows,
                _ => [0, 0],
            })
            .collect();
        assert_eq!(rows.last().map(|r| r[1] as usize), Some(gh), "the last chunk is sent");
        let (prec, _, _) = ev.accumulators();
        for y0 in (0..gh).step_by(per) {
            let y1 = (y0 + per).min(gh);
            let touched = prec[y0 * gw..y1 * gw].iter().any(|&p| p != 0);
            let included = rows.contains(&[y0 as u32, y1 as u32]);
            assert_eq!(included, touched || y1 == gh, "rows {y0}..{y1}");
        }
        // Every chunk, as before, against what is sent.
        let mut every = Belief::new(&flat, 0.5, 0.99);
        let mut some = every.clone();
        let (prec, info, evidence) = ev.accumulators();
        for y0 in (0..gh).step_by(per) {
            let span = y0 * gw..(y0 + per).min(gh) * gw;
            every.absorb_summary(y0, &prec[span.clone()], &info[span.clone()], &evidence[span]);
        }
        for b in &sent {
            if let PeerBody::Summary {
                rows,
                prec,
                info,
                evidence,
                ..
            } = b
            {
                some.absorb_summary(rows[0] as usize, prec, info, evidence);
            }
        }
        assert_eq!(some.field_hash(), every.field_hash());
        assert_eq!(
            some.field_hash(),
            ev.field_hash(),
            "a fresh belief takes the summary whole"
        );
    }

    /// The maps an agent refreshes region by region stay equal to recomputing them whole: the
    /// predicted map after every snapshot refresh, the responsible map after every map refresh,
    /// over a walk with its own measurements and peers' observations anywhere on the grid.
    #[test]
    fn maps_refreshed_by_region_equal_whole_recomputes() {
        let (s, w, p) = setup();
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let sensor = Sensor::new(&s.kinds[a.kind].sensor);
        // An agent's map keeps its own kind's rates only.
        let decomposer = Decomposer::new(&s.kinds, &s.config.decompose).keeping(a.kind);
        let every = u64::from(s.config.decompose.every);
        let mut pos = Pos::new(2, 3);
        let mut refreshes = 0;
        for t in 0..45u64 {
            let m = sensor.measure(&w, pos, &mut rng::stream(3, Purpose::Test, 0, t, 0));
            let mut peer = observation(&s, &w, 1 + (t % 3) as u32, t, t.saturating_sub(1));
            if let PeerBody::Observation(o) = &mut peer.body {
                let ks = Sensor::new(&s.kinds[usize::from(o.kind)].sensor);
                let at = Pos::new(((t * 7) % 24) as i32, ((t * 11) % 24) as i32);
                Arc::make_mut(o).measurement = ks.measure(&w, at, &mut rng::stream(4, Purpose::Test, 0, t, 0));
            }
            let out = a.step(t, &m, &[peer]);
            pos = Pos::new(
                (pos.x + i32::from(out.mv.dx)).clamp(0, 23),
                (pos.y + i32::from(out.mv.dy)).clamp(0, 23),
            );
            let whole = a.belief().predict(&a.smoother, &mut PredictScratch::default());
            if t % every == 0 {
                refreshes += 1;
                assert_eq!(a.responsible(), &decomposer.decompose(&whole, a.belief()), "tick {t}");
            }
            a.refresh_predicted();
            assert_eq!(a.predicted(), &whole, "tick {t}");
        }
        assert!(refreshes >= 4);
    }

    proptest::proptest! {
        /// Observations from three origins delivered to an agent in any order, with duplicates,
        /// fresh or as repairs, leave its field belief identical to the centralised fusion of
        /// the distinct observations it received.
        #[test]
        fn any_delivery_order_with_duplicates_equals_the_centralised_fusion(
            picks in proptest::collection::vec((1u32..4, 0u64..12, proptest::bool::ANY), 1..60),
        ) {
            let (s, w, p) = setup();
            let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
            let blind = Measurement { pos: Pos::new(0, 0), rect: Rect { x0: 0, y0: 0, x1: 0, y1: 0 }, readings: vec![], alarms: vec![] };
            let mut central = Belief::new(&p, s.target_prior(), s.config.belief.confirm);
            let sensors: Vec<FixedSensor> = s.kinds.iter().map(|k| FixedSensor::new(&Sensor::new(&k.sensor))).collect();
            let mut seen = std::collections::BTreeSet::new();
            for (t, &(sender, number, as_repair)) in picks.iter().enumerate() {
                let mut msg = observation(&s, &w, sender, number, 0);
                let PeerBody::Observation(o) = msg.body.clone() else { panic!("an observation") };
                if seen.insert((sender, number)) {
                    central.apply(&sensors[usize::from(o.kind)], &o.measurement);
                }
                if as_repair {
                    msg.body = PeerBody::Repair(vec![o]);
                }
                a.step(t as u64 + 1, &blind, &[msg]);
            }
            proptest::prop_assert_eq!(a.belief().field_hash(), central.field_hash());
            proptest::prop_assert_eq!(a.fused().len(), seen.len() as u64);
        }
    }
}
