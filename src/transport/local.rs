// Over 600 lines: the log and the endpoints that read it share private state (tests: local/tests.rs).
//! In-process transport: agents as tokio tasks in one process.
//!
//! Each topic is one append-only log, shared by its subscribers. Publishing appends the message
//! once (one allocation and copy, whatever the number of subscribers) and wakes whoever waits on
//! the topic; each subscriber keeps its own cursor into the log and drains from it. The log is
//! stored in fixed-size segments: a drain clones the few segment handles it needs under a short
//! lock and reads the messages after releasing it, so readers never contend with each other
//! message by message and a publish costs the same for 4 subscribers as for 1,000. A segment
//! is freed once every subscriber's cursor has passed it.
//!
//! Beyond [`Endpoint`], a [`LocalEndpoint`] hands out what the log keeps, by
//! [`LocalEndpoint::drain_segments`]:
//!
//! * each message as an [`Entry`]: its bytes, a copy of its start kept in the log beside its
//!   neighbours' (a receiver that decides on a message's header alone never touches its body's
//!   memory), and its [`Slots::Message`], a place every subscriber of the message is handed, so
//!   that what the first receiver makes of the bytes (the agents keep their parse of a peer
//!   message there) serves every later one, as the one copy of the bytes does;
//! * each full segment a drain reads whole (where the backlog holds nothing of it back) as one
//!   [`Segment`] of [`SEGMENT`] messages with a [`Slots::Segment`] of its own, so that a receiver
//!   can decide on all of them at once (see `crate::reach`).
//!
//! The network's [`Slots`] type says what those places hold; a [`LocalNetwork`] of `()` (the
//! default) keeps nothing beside the bytes. The places belong to the receivers, which fill them:
//! the transport only makes them empty and hands every subscriber the same one.
//!
//! The semantics deliberately mirror [`super::ipc::IpcNetwork`] (iceoryx2 with safe overflow), so
//! one conformance suite holds for both:
//!
//! * messages larger than [`Sizing::max_message`] are rejected with [`TransportError::TooLarge`];
//! * a subscriber receives at most [`Sizing::per_publisher_backlog`] messages of one publisher
//!   per drain: when more arrived since its last drain, the oldest of that publisher are dropped
//!   (publishing never blocks and never fails because a subscriber is slow). The log keeps at most
//!   `per_publisher_backlog × agents` messages (at least one segment) for a lagging subscriber;
//!   older ones are gone for it;
//! * order is FIFO per publisher (the log's order, which is also an order across publishers);
//! * an endpoint subscribed to the topic it publishes on never receives its own messages;
//! * a subscriber receives only what was published after it subscribed; messages published
//!   before a publisher closed can still be drained.
//!
//! Locks are `std::sync::Mutex`, not tokio's: every critical section is a few pointer pushes,
//! nothing inside is `.await`ed, and the callback of a drain runs after the lock is released,
//! so a blocking lock is cheaper and cannot stall the runtime.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError};

use tokio::sync::Notify;

use super::{Endpoint, Member, Message, Network, Origin, Sizing, Topic, TransportError};

/// An origin no member has: what an endpoint that receives everything skips.
const NOBODY: Origin = Origin::MAX;
use crate::wire::HEAD;

/// Messages per log segment: what a [`Segment`] holds.
pub const SEGMENT: usize = 128;

/// What the receivers of a [`LocalNetwork`] keep beside the messages it carries.
///
/// That is a place per message and a place per full log segment, each made empty (`Default`) by the
/// transport and handed to every subscriber that receives the message or reads the segment whole.
///
/// What a receiver keeps there must be a function of the bytes (a segment's: of its messages'
/// bytes and origins) and the run alone, the same whoever made it, so that what any receiver
/// does with a message is the same whether it found the place empty or filled.
pub trait Slots: 'static {
    /// Beside each message (see [`Entry::slot`]).
    type Message: Default + Send + Sync + 'static;
    /// Beside each full log segment (see [`Segment::slot`]).
    type Segment: Default + Send + Sync + 'static;
}

/// Nothing beside the bytes.
impl Slots for () {
    type Message = ();
    type Segment = ();
}

/// A received message as the log keeps it, handed by [`LocalEndpoint::drain_segments`].
pub struct Entry<'a, S: Slots> {
    /// Who published it.
    pub origin: Origin,
    /// Its first `HEAD` bytes (all of a shorter message): `&bytes[..bytes.len().min(HEAD)]`.
    ///
    /// They are read from the log's copy beside its neighbours' rather than from `bytes`.
    pub head: &'a [u8],
    /// Its bytes, as published.
    pub bytes: &'a [u8],
    /// The message's place, the same for every subscriber.
    pub slot: &'a S::Message,
}

impl<S: Slots> Clone for Entry<'_, S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S: Slots> Copy for Entry<'_, S> {}

impl<'a, S: Slots> From<Entry<'a, S>> for Message<'a> {
    fn from(e: Entry<'a, S>) -> Self {
        Message {
            origin: e.origin,
            bytes: e.bytes,
        }
    }
}

/// A full segment of the log that one drain reads whole.
///
/// It is [`SEGMENT`] consecutive messages of the topic, handed by
/// [`LocalEndpoint::drain_segments`].
///
/// It holds every message of the segment, the receiver's own among them (the segment is the
/// same for every subscriber): the receiver takes in those whose origin is not
/// [`Segment::own`].
pub struct Segment<'a, S: Slots> {
    segment: &'a LogSegment<S>,
    own: Origin,
}

impl<S: Slots> Clone for Segment<'_, S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S: Slots> Copy for Segment<'_, S> {}

impl<'a, S: Slots> Segment<'a, S> {
    /// How many messages: [`SEGMENT`].
    pub fn len(&self) -> usize {
        self.segment.records.len()
    }

    /// Whether there are none (never, for a full segment).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Message `i` of the segment, in log order (`None` only past [`Segment::len`]).
    pub fn get(&self, i: usize) -> Option<Entry<'a, S>> {
        self.segment.records.get(i)?.get().map(Record::entry)
    }

    /// Every message of the segment, in log order.
    pub fn entries(&self) -> impl Iterator<Item = Entry<'a, S>> + 'a {
        self.segment.records.iter().filter_map(|r| r.get().map(Record::entry))
    }

    /// The receiving endpoint's origin: its messages are in the segment but not for it.
    pub fn own(&self) -> Origin {
        self.own
    }

    /// The segment's place, the same for every subscriber that reads it whole.
    pub fn slot(&self) -> &'a S::Segment {
        &self.segment.slot
    }
}

/// What [`LocalEndpoint::drain_segments`] hands over.
pub enum Drained<'a, S: Slots> {
    /// One message.
    One(Entry<'a, S>),
    /// A full segment read whole: every message of it whose origin is not [`Segment::own`].
    Segment(Segment<'a, S>),
}

/// An in-process [`Network`] whose receivers keep `S` beside its messages.
///
/// Cloning is cheap and every clone opens endpoints on the same topics.
pub struct LocalNetwork<S: Slots = ()> {
    inner: Arc<NetworkInner<S>>,
}

impl<S: Slots> Clone for LocalNetwork<S> {
    fn clone(&self) -> Self {
        LocalNetwork {
            inner: self.inner.clone(),
        }
    }
}

impl<S: Slots> std::fmt::Debug for LocalNetwork<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalNetwork")
            .field("sizing", &self.inner.sizing)
            .finish_non_exhaustive()
    }
}

struct NetworkInner<S: Slots> {
    sizing: Sizing,
    /// The topics. Only touched when an endpoint is opened.
    topics: Mutex<HashMap<Topic, Arc<TopicState<S>>>>,
}

/// One topic: its log, the sequence number of the next message, and the waiters.
struct TopicState<S: Slots> {
    log: Mutex<Log<S>>,
    /// Sequence number the next message will get (= messages ever published).
    ///
    /// Written under the log lock after the message's record is filled; read without it.
    end: AtomicU64,
    notify: Notify,
}

struct Log<S: Slots> {
    /// The retained segments; `segments[0]` holds sequence numbers `first..first + SEGMENT`.
    segments: VecDeque<Arc<LogSegment<S>>>,
    first: u64,
    /// Every subscriber's cursor: the sequence number of the next message it will read.
    cursors: Vec<Arc<AtomicU64>>,
    /// Most messages kept for a lagging subscriber.
    cap: u64,
}

/// A fixed run of log records, each filled once by a publisher under the log lock.
struct LogSegment<S: Slots> {
    records: Box<[OnceLock<Record<S>>]>,
    /// Shared by every subscriber that reads the segment whole: see [`Segment::slot`].
    slot: S::Segment,
    /// Who published in the segment, once it is full.
    origins: OnceLock<Origins>,
}

/// The origins of a full segment's messages.
struct Origins {
    /// Sorted.
    sorted: Box<[Origin]>,
    /// The most messages of any one origin.
    most: usize,
}

impl<S: Slots> LogSegment<S> {
    fn new() -> Self {
        LogSegment {
            records: (0..SEGMENT).map(|_| OnceLock::new()).collect(),
            slot: S::Segment::default(),
            origins: OnceLock::new(),
        }
    }

    /// The origins of the segment's messages. Only for a full segment: its records never change.
    fn origins(&self) -> &Origins {
        self.origins.get_or_init(|| {
            let mut sorted: Vec<Origin> = self.records.iter().filter_map(|s| s.get()).map(|e| e.origin).collect();
            sorted.sort_unstable();
            let most = sorted.chunk_by(|a, b| a == b).map(<[Origin]>::len).max().unwrap_or(0);
            Origins {
                sorted: sorted.into(),
                most,
            }
        })
    }
}

/// What a drain hands over: one message, or a whole (full) segment.
enum Run<'a, S: Slots> {
    One(&'a Record<S>),
    Whole(&'a LogSegment<S>),
}

/// One message in the log.
struct Record<S: Slots> {
    origin: Origin,
    bytes: Box<[u8]>,
    /// A copy of the message's first `head_len` bytes (`HEAD` or fewer), in the record itself.
    ///
    /// A drain reads the records in order, so the heads of a segment's messages lie in a few
    /// consecutive cache lines instead of one line per message, wherever its bytes were allocated.
    head: [u8; HEAD],
    head_len: u8,
    /// Shared by every subscriber: see [`Entry::slot`].
    slot: S::Message,
}

impl<S: Slots> Record<S> {
    fn new(origin: Origin, bytes: &[u8]) -> Self {
        let n = bytes.len().min(HEAD);
        let mut head = [0; HEAD];
        head[..n].copy_from_slice(&bytes[..n]);
        Record {
            origin,
            bytes: bytes.into(),
            head,
            head_len: n as u8,
            slot: S::Message::default(),
        }
    }

    fn entry(&self) -> Entry<'_, S> {
        Entry {
            origin: self.origin,
            head: &self.head[..self.head_len as usize],
            bytes: &self.bytes,
            slot: &self.slot,
        }
    }
}

/// Locks a mutex, recovering the data if a panicking thread poisoned it.
///
/// Every critical section of this module leaves the data consistent, so a poisoned lock carries no
/// broken invariant.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl LocalNetwork {
    /// A new, empty network sized by `sizing`, keeping nothing beside the bytes.
    pub fn new(sizing: Sizing) -> Self {
        Self::with_slots(sizing)
    }
}

impl<S: Slots> LocalNetwork<S> {
    /// A new, empty network sized by `sizing`, whose receivers keep `S` beside its messages.
    pub fn with_slots(sizing: Sizing) -> Self {
        LocalNetwork {
            inner: Arc::new(NetworkInner {
                sizing,
                topics: Mutex::new(HashMap::new()),
            }),
        }
    }

    /// The sizing this network was created with.
    pub fn sizing(&self) -> Sizing {
        self.inner.sizing
    }

    fn topic(&self, topic: Topic) -> Arc<TopicState<S>> {
        let s = self.inner.sizing;
        let cap = (s.per_publisher_backlog.max(1) * s.agents.max(1)).max(SEGMENT) as u64;
        lock(&self.inner.topics)
            .entry(topic)
            .or_insert_with(|| {
                Arc::new(TopicState {
                    log: Mutex::new(Log {
                        segments: VecDeque::new(),
                        first: 0,
                        cursors: Vec::new(),
                        cap,
                    }),
                    end: AtomicU64::new(0),
                    notify: Notify::new(),
                })
            })
            .clone()
    }
}

impl<S: Slots> Log<S> {
    /// Room for message `seq`.
    ///
    /// When the last segment is full, this makes a new one, after freeing the segments every cursor
    /// has passed and those beyond the cap.
    fn record(&mut self, seq: u64) -> &OnceLock<Record<S>> {
        let held = self.segments.len() as u64 * SEGMENT as u64;
        if seq >= self.first + held {
            let oldest = self
                .cursors
                .iter()
                .map(|c| c.load(Ordering::Acquire))
                .min()
                .unwrap_or(seq);
            while !self.segments.is_empty() {
                let passed = self.first + SEGMENT as u64 <= oldest;
                let over_cap = seq - self.first > self.cap;
                if !(passed || over_cap) {
                    break;
                }
                self.segments.pop_front();
                self.first += SEGMENT as u64;
            }
            if self.segments.is_empty() {
                // Keep `first` a multiple of SEGMENT below `seq`.
                self.first = seq - seq % SEGMENT as u64;
            }
            self.segments.push_back(Arc::new(LogSegment::new()));
        }
        let at = (seq - self.first) as usize;
        &self.segments[at / SEGMENT].records[at % SEGMENT]
    }
}

impl<S: Slots> Network for LocalNetwork<S> {
    type Endpoint = LocalEndpoint<S>;

    fn endpoint(
        &self,
        member: Member,
        publish: Option<Topic>,
        subscribe: Option<Topic>,
    ) -> Result<LocalEndpoint<S>, TransportError> {
        // In one process, the member an endpoint is opened for is who it is. An endpoint skips
        // its own messages, where it subscribes to the topic it publishes on.
        let origin = member.origin();
        let skip = if publish.is_some() && publish == subscribe {
            origin
        } else {
            NOBODY
        };
        let publish = publish.map(|t| self.topic(t));
        let subscription = subscribe.map(|t| {
            let topic = self.topic(t);
            let cursor = {
                let mut log = lock(&topic.log);
                let c = Arc::new(AtomicU64::new(topic.end.load(Ordering::Acquire)));
                log.cursors.push(c.clone());
                c
            };
            Subscription { topic, cursor }
        });
        Ok(LocalEndpoint {
            origin,
            skip,
            max_message: self.inner.sizing.max_message,
            backlog: self.inner.sizing.per_publisher_backlog.max(1),
            publish,
            subscription,
            segments: Vec::new(),
            counts: Vec::new(),
        })
    }
}

struct Subscription<S: Slots> {
    topic: Arc<TopicState<S>>,
    cursor: Arc<AtomicU64>,
}

/// An endpoint of a [`LocalNetwork`]. Dropping it removes its subscription.
pub struct LocalEndpoint<S: Slots = ()> {
    origin: Origin,
    /// The origin whose messages this endpoint does not receive: its own, or [`NOBODY`].
    skip: Origin,
    max_message: usize,
    backlog: usize,
    publish: Option<Arc<TopicState<S>>>,
    subscription: Option<Subscription<S>>,
    /// Reused: the segments one drain reads, cloned under the log lock.
    segments: Vec<Arc<LogSegment<S>>>,
    /// Per publisher (indexed by origin), its messages in a drain that found more than the backlog.
    ///
    /// Reused; all zero between drains.
    counts: Vec<usize>,
}

impl<S: Slots> std::fmt::Debug for LocalEndpoint<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalEndpoint")
            .field("origin", &self.origin)
            .field("publishes", &self.publish.is_some())
            .field("subscribes", &self.subscription.is_some())
            .finish()
    }
}

impl<S: Slots> LocalEndpoint<S> {
    /// [`Endpoint::drain`], handing messages one by one or a whole segment at a time.
    ///
    /// Each message is handed as the log keeps it ([`Drained::One`]), or a full segment the drain
    /// reads whole as one [`Drained::Segment`]: the same messages, in the same order, as `drain`.
    /// Returns how many messages were handed over.
    ///
    /// A segment is read whole where nothing in it is held back: where every message of it is
    /// new to the subscriber and no publisher has more messages since its last drain than the
    /// backlog keeps.
    pub fn drain_segments(&mut self, mut f: impl FnMut(Drained<'_, S>)) -> Result<usize, TransportError> {
        let own = self.skip;
        self.drain_runs(true, |run| match run {
            Run::One(r) => f(Drained::One(r.entry())),
            Run::Whole(segment) => f(Drained::Segment(Segment { segment, own })),
        })
    }

    /// The messages a drain hands over, each as its log record or (if `whole`) by segment.
    ///
    /// With `whole`, they come as the full segments that hold them, where nothing in a segment is
    /// held back.
    fn drain_runs(&mut self, whole: bool, mut f: impl FnMut(Run<'_, S>)) -> Result<usize, TransportError> {
        let sub = self
            .subscription
            .as_ref()
            .ok_or(TransportError::NotOpened("subscriber"))?;
        let cursor = sub.cursor.load(Ordering::Relaxed);
        let end = sub.topic.end.load(Ordering::Acquire);
        if cursor >= end {
            return Ok(0);
        }
        let first = {
            let log = lock(&sub.topic.log);
            let start = cursor.max(log.first);
            let skip = ((start - log.first) / SEGMENT as u64) as usize;
            self.segments.extend(log.segments.iter().skip(skip).cloned());
            log.first + (skip * SEGMENT) as u64
        };
        sub.cursor.store(end, Ordering::Release);
        let start = cursor.max(first);
        // More than the backlog since the last drain: of a publisher with more than `backlog`
        // messages among them, only the newest `backlog` are handed over, as a bounded queue per
        // publisher would have kept. That needs counting them unless no publisher can have that
        // many, by a bound from each segment's most messages of one publisher.
        let counting = end - start > self.backlog as u64
            && !at_most(&self.segments, first, start, end, self.backlog, &mut self.counts);
        let handed = if counting {
            self.drain_counted(first, start, end, |r| f(Run::One(r)))
        } else {
            let mut handed = 0;
            for (k, seg) in self.segments.iter().enumerate() {
                let at = first + (k * SEGMENT) as u64;
                let (lo, hi) = (start.max(at), end.min(at + SEGMENT as u64));
                if whole && (lo, hi) == (at, at + SEGMENT as u64) {
                    let o = &seg.origins().sorted;
                    let own = o.partition_point(|&x| x <= self.skip) - o.partition_point(|&x| x < self.skip);
                    handed += SEGMENT - own;
                    f(Run::Whole(seg));
                    continue;
                }
                for seq in lo..hi {
                    if let Some(r) = seg.records[(seq - at) as usize].get() {
                        if r.origin != self.skip {
                            f(Run::One(r));
                            handed += 1;
                        }
                    }
                }
            }
            handed
        };
        self.segments.clear();
        Ok(handed)
    }

    /// The messages `start..end` of the segments, of each publisher only its newest `backlog`.
    ///
    /// The first segment starts at `first`; the messages are counted by publisher.
    fn drain_counted(&mut self, first: u64, start: u64, end: u64, mut f: impl FnMut(&Record<S>)) -> usize {
        let segments = &self.segments;
        let records = (start..end).filter_map(|seq| {
            let at = (seq - first) as usize;
            segments.get(at / SEGMENT)?.records[at % SEGMENT].get()
        });
        // Origins are small dense integers: the counts are a vector indexed by origin, zero
        // between drains (every count this drain raises, its handing-over loop lowers to zero).
        for r in records.clone() {
            if r.origin != self.skip {
                let o = r.origin as usize;
                if o >= self.counts.len() {
                    self.counts.resize(o + 1, 0);
                }
                self.counts[o] += 1;
            }
        }
        let mut handed = 0;
        for r in records {
            if r.origin == self.skip {
                continue;
            }
            // Of `n` messages from this publisher, the first `n − backlog` are skipped.
            let n = &mut self.counts[r.origin as usize];
            if *n > self.backlog {
                *n -= 1;
                continue;
            }
            *n = 0;
            f(r);
            handed += 1;
        }
        handed
    }
}

/// Whether no publisher has more than `limit` of the messages `start..end` of `segments`.
///
/// The first of `segments` starts at `first`. The check is that the sum of every segment's most
/// messages of one publisher is at most `limit`. A full segment's most is kept with it; a part of
/// one is counted, in `counts` (all zero before and after).
fn at_most<S: Slots>(
    segments: &[Arc<LogSegment<S>>],
    first: u64,
    start: u64,
    end: u64,
    limit: usize,
    counts: &mut Vec<usize>,
) -> bool {
    let mut sum = 0;
    for (k, seg) in segments.iter().enumerate() {
        let at = first + (k * SEGMENT) as u64;
        let (lo, hi) = (start.max(at), end.min(at + SEGMENT as u64));
        if lo >= hi {
            continue;
        }
        sum += if (lo, hi) == (at, at + SEGMENT as u64) {
            seg.origins().most
        } else {
            let part = || (lo..hi).filter_map(|seq| seg.records[(seq - at) as usize].get());
            let mut most = 0;
            for r in part() {
                let o = r.origin as usize;
                if o >= counts.len() {
                    counts.resize(o + 1, 0);
                }
                counts[o] += 1;
                most = most.max(counts[o]);
            }
            for r in part() {
                counts[r.origin as usize] = 0;
            }
            most
        };
        if sum > limit {
            return false;
        }
    }
    true
}

impl<S: Slots> Endpoint for LocalEndpoint<S> {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        TransportError::check_size(bytes.len(), self.max_message)?;
        let topic = self.publish.as_ref().ok_or(TransportError::NotOpened("publisher"))?;
        let record = Record::new(self.origin, bytes);
        {
            let mut log = lock(&topic.log);
            let seq = topic.end.load(Ordering::Relaxed);
            // The record is fresh: only this critical section ever fills record `seq`.
            let _ = log.record(seq).set(record);
            topic.end.store(seq + 1, Ordering::Release);
        }
        topic.notify.notify_waiters();
        Ok(())
    }

    fn drain(&mut self, f: &mut dyn FnMut(Message<'_>)) -> Result<usize, TransportError> {
        self.drain_runs(false, |run| {
            if let Run::One(r) = run {
                f(Message {
                    origin: r.origin,
                    bytes: &r.bytes,
                })
            }
        })
    }

    async fn readable(&mut self) -> Result<(), TransportError> {
        let sub = self
            .subscription
            .as_ref()
            .ok_or(TransportError::NotOpened("subscriber"))?;
        loop {
            let notified = sub.topic.notify.notified();
            tokio::pin!(notified);
            // Registered before the check: a publish between the check and the await still
            // wakes this waiter.
            notified.as_mut().enable();
            if sub.topic.end.load(Ordering::Acquire) > sub.cursor.load(Ordering::Relaxed) {
                return Ok(());
            }
            notified.await;
        }
    }

    fn origin(&self) -> Origin {
        self.origin
    }
}

impl<S: Slots> Drop for LocalEndpoint<S> {
    fn drop(&mut self) {
        if let Some(sub) = self.subscription.take() {
            lock(&sub.topic.log).cursors.retain(|c| !Arc::ptr_eq(c, &sub.cursor));
        }
    }
}

#[cfg(test)]
mod tests;
