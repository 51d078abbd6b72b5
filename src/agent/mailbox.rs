//! The receive side of an agent.
//!
//! A [`Mailbox`] takes in what the peers sent, as bytes, and delivers it, as checked messages, at
//! the tick the link model says.
//!
//! Every received byte string is decoded, validated and bound to the publisher it came from,
//! then the link model (loss, burst loss, delay, jitter, range, partitions, bandwidth) decides
//! whether and when it is delivered; duplicates are dropped; every outcome is counted. Messages
//! come in one at a time as [`Incoming`] ([`Mailbox::receive`]), or a whole segment of the
//! in-process log at a time ([`Mailbox::receive_segment`]), where the receivers share each
//! message's parse and each segment's [`BlockIndex`] in the places the log keeps beside them
//! ([`PeerSlots`]).

use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

use crate::config::Scenario;
use crate::consensus::SeqSet;
use crate::grid::Pos;
use crate::reach::{BlockIndex, BLOCK};
use crate::transport::link::{Bandwidth, LinkModel};
use crate::transport::local::{self, Entry, Segment, Slots};
use crate::transport::{Member, Message, Origin};
use crate::wire::{self, DropCause, DropCounts, MessageCounters, PeerBody, PeerMessage};

// A full segment of the log is indexed whole.
const _: () = assert!(local::SEGMENT <= BLOCK);

/// One received message, as the mailbox takes it in.
#[derive(Clone, Copy)]
pub struct Incoming<'a> {
    /// Who published it, as the transport knows it.
    pub origin: Origin,
    /// Its first bytes: `&bytes[..bytes.len().min(wire::HEAD)]`.
    ///
    /// They may come from a copy the transport keeps apart from the body (see [`Entry::head`]).
    pub head: &'a [u8],
    /// Its bytes.
    pub bytes: &'a [u8],
    /// Where the receivers of this copy of the bytes share its parse.
    ///
    /// Given if the transport keeps one copy for all of them.
    pub parse: Option<&'a SharedParse>,
}

impl std::fmt::Debug for Incoming<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Incoming")
            .field("origin", &self.origin)
            .field("bytes", &self.bytes.len())
            .field("parsed", &self.parse.is_some_and(|p| p.get().is_some()))
            .finish_non_exhaustive()
    }
}

impl<'a> From<Message<'a>> for Incoming<'a> {
    fn from(m: Message<'a>) -> Self {
        Incoming {
            origin: m.origin,
            head: &m.bytes[..m.bytes.len().min(wire::HEAD)],
            bytes: m.bytes,
            parse: None,
        }
    }
}

impl<'a> From<Entry<'a, PeerSlots>> for Incoming<'a> {
    fn from(e: Entry<'a, PeerSlots>) -> Self {
        Incoming {
            origin: e.origin,
            head: e.head,
            bytes: e.bytes,
            parse: Some(e.slot),
        }
    }
}

/// A peer message's parse, shared by the receivers of one copy of its bytes.
///
/// The first receiver that needs it fills it. Boxed, so that the place beside every entry of the
/// log is a pointer and the entries' heads stay close together.
pub type SharedParse = OnceLock<Box<wire::Parsed>>;

/// What the agents keep beside the peer topic's messages in the in-process log.
///
/// It holds each message's parse, and each full segment's [`BlockIndex`]. Both are functions of the
/// bytes (and their origins) and the run alone, as [`Slots`] asks.
#[derive(Debug)]
pub enum PeerSlots {}

impl Slots for PeerSlots {
    type Message = SharedParse;
    type Segment = OnceLock<BlockIndex>;
}

/// Messages received side by side with a place for their [`BlockIndex`].
///
/// [`Mailbox::receive_batch`] takes them in: a full segment of the log, or a test's.
pub(super) trait Batch {
    /// How many messages.
    fn len(&self) -> usize;
    /// Message `i`.
    fn get(&self, i: usize) -> Option<Entry<'_, PeerSlots>>;
    /// Every message, in order, for the index.
    fn entries(&self) -> impl Iterator<Item = Entry<'_, PeerSlots>> {
        (0..self.len()).filter_map(|i| self.get(i))
    }
    /// The receiver's origin: its messages are in the batch but not for it.
    fn own(&self) -> Origin;
    /// The place for the index, shared by every receiver of the batch.
    fn index(&self) -> &OnceLock<BlockIndex>;
}

impl Batch for Segment<'_, PeerSlots> {
    fn len(&self) -> usize {
        Segment::len(self)
    }

    fn get(&self, i: usize) -> Option<Entry<'_, PeerSlots>> {
        Segment::get(self, i)
    }

    fn own(&self) -> Origin {
        Segment::own(self)
    }

    fn index(&self) -> &OnceLock<BlockIndex> {
        self.slot()
    }
}

/// What a mailbox heard from one peer, against what the world said it published.
#[derive(Debug, Clone, Copy, Default)]
struct Heard {
    /// Messages [`Mailbox::receive`] took in from it, whatever became of them.
    got: u64,
    /// Messages given up on ([`Mailbox::give_up`]).
    lost: u64,
    /// Given up on, and nothing heard since: not waited for until it is heard again (a host cut
    /// off costs one wait, not one a tick).
    silent: bool,
}

/// Receive-side state: validation, the sender's membership, link model, delay queue, deduplication.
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
    /// The (sender, seq) pairs delivered or dropped as duplicates so far.
    seen: SeqSet,
    /// Counters.
    pub counters: MessageCounters,
    /// The receiver's position as of its latest measurement, once known (see [`Mailbox::at`]).
    here: Option<Pos>,
    /// Messages dropped on receipt that were sent at the receiving tick or later, with that tick.
    ///
    /// They are counted once their tick is past ([`Mailbox::deliver`]), so that the counts at every
    /// tick do not depend on whether a peer published before or after this agent drained. Each is
    /// (tick, cause, how many).
    early: Vec<(u64, DropCause, u64)>,
    /// Per agent id, what it heard from that agent: see [`Heard`] and [`wire::PeersSent`].
    heard: Vec<Heard>,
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
            seen: SeqSet::new(),
            counters: MessageCounters::default(),
            here: None,
            early: Vec::new(),
            heard: Vec::new(),
        }
    }

    /// Whether, from every peer, it has taken in (or given up on) at least as many messages as
    /// `sent` says that peer published ([`wire::PeersSent`]; empty: nothing to wait for).
    ///
    /// Counts what comes through [`Mailbox::receive`], as from any transport's endpoint, not
    /// whole segments of the in-process log, whose world never sends the counts.
    pub fn heard_all(&self, sent: &[u64]) -> bool {
        let me = self.me as usize;
        sent.iter().enumerate().all(|(j, &n)| {
            let h = self.heard.get(j).copied().unwrap_or_default();
            j == me || h.silent || h.got.saturating_add(h.lost) >= n
        })
    }

    /// Give up on the messages `sent` says peers published that have not come: they were lost
    /// on the way (an inbox overflowed, a host was cut off). A peer given up on is not waited for
    /// again until a message from it comes in. Returns how many messages.
    pub fn give_up(&mut self, sent: &[u64]) -> u64 {
        if self.heard.len() < sent.len() {
            self.heard.resize(sent.len(), Heard::default());
        }
        let mut missing = 0;
        for (j, &n) in sent.iter().enumerate() {
            let h = &mut self.heard[j];
            let short = n.saturating_sub(h.got.saturating_add(h.lost));
            if j != self.me as usize && short > 0 {
                h.lost += short;
                h.silent = true;
                missing += short;
            }
        }
        missing
    }

    /// Count drops another part of the agent made (its control messages), emptying `drops`.
    pub fn count_refused(&mut self, drops: &mut DropCounts) {
        for (cause, n) in std::mem::take(drops).iter() {
            self.counters.dropped.add(cause, n);
        }
    }

    /// Tell the mailbox where its agent is (each tick, before receiving).
    ///
    /// A message received at tick `t` is admitted at `t` or at the next delivery, after at most one
    /// move, so with a finite range a message out of range by more than one move is dropped on
    /// receipt.
    pub fn at(&mut self, pos: Pos) {
        self.here = (self.scenario.config.comms.range > 0).then_some(pos);
    }

    /// Take in a message received at tick `now`, with what the agent has fused, if given.
    ///
    /// Bad bytes are dropped and counted.
    ///
    /// A message dropped on its header is read no further than `head`. One in range is taken
    /// from its [`wire::Parsed`] form, which the first receiver of the same copy of the bytes
    /// leaves in the message's [`Incoming::parse`] for the others (so its observations are
    /// shared, not copied). With `fused`: a repair's observations the agent has are checked but
    /// not kept (see [`wire::receive_peer`]); and a summary of observations the agent has all
    /// fused is checked but its rows are not kept, so it is delivered as an empty summary. A
    /// summary carries every map row its observations touched (up to a whole map of
    /// accumulators), broadcast to every peer in range when one of them lacks what fell out of
    /// the sender's history: in a large range-limited team most receivers have it all, and each
    /// held its own copy of every summary for a tick.
    pub fn receive(&mut self, m: Incoming<'_>, now: u64, fused: Option<&SeqSet>) {
        let Incoming {
            origin,
            head,
            bytes,
            parse,
        } = m;
        let n = self.scenario.team_size();
        if let Some(j) = usize::try_from(origin).ok().and_then(|o| o.checked_sub(1)).filter(|&j| j < n) {
            if self.heard.len() < n {
                self.heard.resize(n, Heard::default());
            }
            let h = &mut self.heard[j];
            h.got += 1;
            h.silent = false;
        }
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
        // already (see `wire::Parsed`).
        let own;
        let parsed: &wire::Parsed = match parse {
            Some(shared) => shared.get_or_init(|| Box::new(wire::Parsed::new(head, bytes))),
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
        // The transport vouches for the publisher; a sender id is taken only from its own member.
        if origin != Member::Agent(sender).origin() {
            return self.counters.drop_one(DropCause::Forged);
        }
        let own = match &msg.body {
            PeerBody::Observation(o) => o.agent == sender,
            PeerBody::Repair(obs) => obs.iter().all(|o| o.agent == sender),
            PeerBody::Claims(b) => b.agent == sender,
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
                decoy,
                ..
            },
            Some(f),
        ) = (&mut msg.body, fused)
        {
            if f.prefix(sender) >= *covers {
                (*prec, *info, *evidence, *decoy) = Default::default();
            }
        }
        self.pending.push(Some((msg, bytes.len() as u64)));
    }

    /// Count `n` drops on receipt at tick `now` of messages sent at `tick`.
    ///
    /// They are counted at once if `tick` is past, else once it is.
    fn drop_sent(&mut self, tick: u64, cause: DropCause, n: u64, now: u64) {
        if tick >= now {
            self.early.push((tick, cause, n));
        } else {
            self.counters.dropped.add(cause, n);
        }
    }

    /// Take in a full segment of the in-process log at tick `now`.
    ///
    /// It takes in, as [`Mailbox::receive`] would, each of the segment's messages whose origin is
    /// not [`Segment::own`], in order, with what the agent has fused.
    ///
    /// With a radio range, the segment's [`BlockIndex`] (made by its first receiver, kept in the
    /// segment's slot) leaves out the messages surely out of range: those are counted as dropped
    /// for range, as they would have been one by one, and only the rest are looked at.
    pub fn receive_segment(&mut self, segment: &Segment<'_, PeerSlots>, now: u64, fused: Option<&SeqSet>) {
        self.receive_batch(segment, now, fused);
    }

    /// [`Mailbox::receive_segment`] of any [`Batch`].
    pub(super) fn receive_batch(&mut self, batch: &impl Batch, now: u64, fused: Option<&SeqSet>) {
        let skip = batch.own();
        let one = |m: &mut Self, i: usize| {
            if let Some(e) = batch.get(i) {
                if e.origin != skip {
                    m.receive(e.into(), now, fused);
                }
            }
        };
        let n = batch.len();
        if n > BLOCK {
            return (0..n).for_each(|i| one(self, i));
        }
        let mut visit = if n == BLOCK { u128::MAX } else { (1u128 << n) - 1 };
        if let (Some(pos), Some(r)) = (self.here, self.link.reach_square()) {
            let scenario = &self.scenario;
            let index = batch.index().get_or_init(|| BlockIndex::new(batch.entries(), scenario));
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
        // messages: each message moves once, into the delay queue or the output (a team's worth
        // of messages a tick, moved through sorts and merges, is a cost of its own).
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
        for (k, &(_, _, i)) in order.iter().enumerate() {
            self.fetch_ahead(&order, k);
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

    /// Ask the memory system for the seen set's slots that the next duplicate checks will read.
    ///
    /// Those are the checks of the messages `AHEAD` after the `k`-th of `order` (and at the start,
    /// of the first `AHEAD`): a large team's senders' slots are far apart and out of cache. Only a
    /// hint.
    #[inline]
    fn fetch_ahead(&self, order: &[(u32, u64, u32)], k: usize) {
        const AHEAD: usize = 8;
        if k == 0 {
            for &(sender, _, _) in order.iter().take(AHEAD) {
                self.seen.prefetch(sender);
            }
        }
        if let Some(&(sender, _, _)) = order.get(k + AHEAD) {
            self.seen.prefetch(sender);
        }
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
