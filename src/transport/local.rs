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
//! Each log entry also holds the message's [`Memo`], handed to every subscriber with the
//! message by [`Endpoint::drain_heads`]: what the first receiver makes of the bytes alone (the
//! agents keep their parse of a peer message there) serves every later one, as the one copy
//! of the bytes does. A full segment is also a [`Block`], with a memo of its own:
//! [`Endpoint::drain_blocks`] hands each full segment a drain reads whole as one block (where
//! the backlog holds nothing of it back), so that a receiver can decide on its 128 messages at
//! once (see [`crate::reach`]).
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
//! nothing inside is `.await`ed, and the callback of [`Endpoint::drain`] runs after the lock is
//! released, so a blocking lock is cheaper and cannot stall the runtime.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError};

use tokio::sync::Notify;

use super::{Block, BlocksFn, Drained, Endpoint, HeadsFn, Memo, Network, Origin, Sizing, Topic, TransportError, HEAD};

/// Messages per log segment: a full segment is one [`Block`].
const SEGMENT: usize = super::BLOCK;

/// An in-process [`Network`]. Cloning is cheap and every clone opens endpoints on the same topics.
#[derive(Clone)]
pub struct LocalNetwork {
    inner: Arc<NetworkInner>,
}

impl std::fmt::Debug for LocalNetwork {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalNetwork")
            .field("sizing", &self.inner.sizing)
            .finish_non_exhaustive()
    }
}

struct NetworkInner {
    sizing: Sizing,
    /// The topics. Only touched when an endpoint is opened.
    topics: Mutex<HashMap<Topic, Arc<TopicState>>>,
    /// Source of endpoint origins; starts at 1 so 0 is never an origin.
    next_origin: AtomicU64,
}

/// One topic: its log, the sequence number of the next message, and the waiters.
struct TopicState {
    log: Mutex<Log>,
    /// Sequence number the next message will get (= messages ever published). Written under
    /// the log lock after the message's slot is filled; read without it.
    end: AtomicU64,
    notify: Notify,
}

struct Log {
    /// The retained segments; `segments[0]` holds sequence numbers `first..first + SEGMENT`.
    segments: VecDeque<Arc<Segment>>,
    first: u64,
    /// Every subscriber's cursor: the sequence number of the next message it will read.
    cursors: Vec<Arc<AtomicU64>>,
    /// Most messages kept for a lagging subscriber.
    cap: u64,
}

/// A fixed run of log slots, each filled once by a publisher under the log lock.
struct Segment {
    slots: Box<[OnceLock<Entry>]>,
    /// Shared by every subscriber once the segment is full: see [`Block::memo`].
    memo: Memo,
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

impl Segment {
    fn new() -> Self {
        Segment {
            slots: (0..SEGMENT).map(|_| OnceLock::new()).collect(),
            memo: Memo::new(),
            origins: OnceLock::new(),
        }
    }

    /// The origins of the segment's messages. Only for a full segment: its slots never change.
    fn origins(&self) -> &Origins {
        self.origins.get_or_init(|| {
            let mut sorted: Vec<Origin> = self.slots.iter().filter_map(|s| s.get()).map(|e| e.origin).collect();
            sorted.sort_unstable();
            let most = sorted.chunk_by(|a, b| a == b).map(<[Origin]>::len).max().unwrap_or(0);
            Origins {
                sorted: sorted.into(),
                most,
            }
        })
    }
}

impl Block for Segment {
    fn len(&self) -> usize {
        self.slots.len()
    }

    fn get(&self, i: usize) -> Option<(Origin, &[u8], &[u8], &Memo)> {
        let e = self.slots.get(i)?.get()?;
        Some((e.origin, e.head(), &e.bytes, &e.memo))
    }

    fn memo(&self) -> &Memo {
        &self.memo
    }
}

/// What a drain hands over: one message, or a whole (full) segment.
enum Run<'a> {
    One(&'a Entry),
    Whole(&'a Segment),
}

struct Entry {
    origin: Origin,
    bytes: Box<[u8]>,
    /// A copy of the message's first `head_len` bytes (`HEAD` or fewer), in the slot itself:
    /// a drain reads the slots in order, so the heads of a segment's messages lie in a few
    /// consecutive cache lines instead of one line per message, wherever its bytes were
    /// allocated.
    head: [u8; HEAD],
    head_len: u8,
    /// Shared by every subscriber: see [`Memo`].
    memo: Memo,
}

impl Entry {
    fn new(origin: Origin, bytes: &[u8]) -> Self {
        let n = bytes.len().min(HEAD);
        let mut head = [0; HEAD];
        head[..n].copy_from_slice(&bytes[..n]);
        Entry {
            origin,
            bytes: bytes.into(),
            head,
            head_len: n as u8,
            memo: Memo::new(),
        }
    }

    fn head(&self) -> &[u8] {
        &self.head[..self.head_len as usize]
    }
}

/// Locks a mutex, recovering the data if a panicking thread poisoned it: every critical section
/// of this module leaves the data consistent, so a poisoned lock carries no broken invariant.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl LocalNetwork {
    /// A new, empty network sized by `sizing`.
    pub fn new(sizing: Sizing) -> Self {
        LocalNetwork {
            inner: Arc::new(NetworkInner {
                sizing,
                topics: Mutex::new(HashMap::new()),
                next_origin: AtomicU64::new(1),
            }),
        }
    }

    /// The sizing this network was created with.
    pub fn sizing(&self) -> Sizing {
        self.inner.sizing
    }

    fn topic(&self, topic: Topic) -> Arc<TopicState> {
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

impl Log {
    /// Room for message `seq`: a new segment when the last one is full, after freeing the
    /// segments every cursor has passed and those beyond the cap.
    fn slot(&mut self, seq: u64) -> &OnceLock<Entry> {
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
            self.segments.push_back(Arc::new(Segment::new()));
        }
        let at = (seq - self.first) as usize;
        &self.segments[at / SEGMENT].slots[at % SEGMENT]
    }
}

impl Network for LocalNetwork {
    type Endpoint = LocalEndpoint;

    fn endpoint(&self, publish: Option<Topic>, subscribe: Option<Topic>) -> Result<LocalEndpoint, TransportError> {
        let origin = self.inner.next_origin.fetch_add(1, Ordering::Relaxed);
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
            max_message: self.inner.sizing.max_message,
            backlog: self.inner.sizing.per_publisher_backlog.max(1),
            publish,
            subscription,
            segments: Vec::new(),
            counts: Vec::new(),
        })
    }
}

struct Subscription {
    topic: Arc<TopicState>,
    cursor: Arc<AtomicU64>,
}

/// An endpoint of a [`LocalNetwork`]. Dropping it removes its subscription.
pub struct LocalEndpoint {
    origin: Origin,
    max_message: usize,
    backlog: usize,
    publish: Option<Arc<TopicState>>,
    subscription: Option<Subscription>,
    /// Reused: the segments one drain reads, cloned under the log lock.
    segments: Vec<Arc<Segment>>,
    /// Reused: per publisher (indexed by origin), its messages in a drain that found more than
    /// the backlog; all zero between drains.
    counts: Vec<usize>,
}

impl std::fmt::Debug for LocalEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalEndpoint")
            .field("origin", &self.origin)
            .field("publishes", &self.publish.is_some())
            .field("subscribes", &self.subscription.is_some())
            .finish()
    }
}

impl LocalEndpoint {
    /// The messages a drain hands over, each as its log entry, or (if `blocks`) as the full
    /// segments that hold them where nothing in a segment is held back.
    fn drain_entries(&mut self, blocks: bool, mut f: impl FnMut(Run<'_>)) -> Result<usize, TransportError> {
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
            self.drain_counted(first, start, end, |e| f(Run::One(e)))
        } else {
            let mut handed = 0;
            for (k, seg) in self.segments.iter().enumerate() {
                let at = first + (k * SEGMENT) as u64;
                let (lo, hi) = (start.max(at), end.min(at + SEGMENT as u64));
                if blocks && (lo, hi) == (at, at + SEGMENT as u64) {
                    let o = &seg.origins().sorted;
                    let own = o.partition_point(|&x| x <= self.origin) - o.partition_point(|&x| x < self.origin);
                    handed += SEGMENT - own;
                    f(Run::Whole(seg));
                    continue;
                }
                for seq in lo..hi {
                    if let Some(e) = seg.slots[(seq - at) as usize].get() {
                        if e.origin != self.origin {
                            f(Run::One(e));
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

    /// The messages `start..end` of the segments (the first of which starts at `first`), of each
    /// publisher only its newest `backlog`, counting them by publisher.
    fn drain_counted(&mut self, first: u64, start: u64, end: u64, mut f: impl FnMut(&Entry)) -> usize {
        let segments = &self.segments;
        let entries = (start..end).filter_map(|seq| {
            let at = (seq - first) as usize;
            segments.get(at / SEGMENT)?.slots[at % SEGMENT].get()
        });
        // Origins are small dense integers: the counts are a vector indexed by origin, zero
        // between drains (every count this drain raises, its handing-over loop lowers to zero).
        for e in entries.clone() {
            if e.origin != self.origin {
                let o = e.origin as usize;
                if o >= self.counts.len() {
                    self.counts.resize(o + 1, 0);
                }
                self.counts[o] += 1;
            }
        }
        let mut handed = 0;
        for e in entries {
            if e.origin == self.origin {
                continue;
            }
            // Of `n` messages from this publisher, the first `n − backlog` are skipped.
            let n = &mut self.counts[e.origin as usize];
            if *n > self.backlog {
                *n -= 1;
                continue;
            }
            *n = 0;
            f(e);
            handed += 1;
        }
        handed
    }
}

/// Whether no publisher has more than `limit` of the messages `start..end` of `segments` (the
/// first of which starts at `first`): the sum of every segment's most messages of one publisher
/// is at most `limit`. A full segment's most is kept with it; a part of one is counted, in
/// `counts` (all zero before and after).
fn at_most(segments: &[Arc<Segment>], first: u64, start: u64, end: u64, limit: usize, counts: &mut Vec<usize>) -> bool {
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
            let part = || (lo..hi).filter_map(|seq| seg.slots[(seq - at) as usize].get());
            let mut most = 0;
            for e in part() {
                let o = e.origin as usize;
                if o >= counts.len() {
                    counts.resize(o + 1, 0);
                }
                counts[o] += 1;
                most = most.max(counts[o]);
            }
            for e in part() {
                counts[e.origin as usize] = 0;
            }
            most
        };
        if sum > limit {
            return false;
        }
    }
    true
}

impl Endpoint for LocalEndpoint {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if bytes.len() > self.max_message {
            return Err(TransportError::TooLarge {
                size: bytes.len(),
                limit: self.max_message,
            });
        }
        let topic = self.publish.as_ref().ok_or(TransportError::NotOpened("publisher"))?;
        let entry = Entry::new(self.origin, bytes);
        {
            let mut log = lock(&topic.log);
            let seq = topic.end.load(Ordering::Relaxed);
            // The slot is fresh: only this critical section ever fills slot `seq`.
            let _ = log.slot(seq).set(entry);
            topic.end.store(seq + 1, Ordering::Release);
        }
        topic.notify.notify_waiters();
        Ok(())
    }

    fn drain(&mut self, f: &mut dyn FnMut(Origin, &[u8])) -> Result<usize, TransportError> {
        self.drain_entries(false, |run| {
            if let Run::One(e) = run {
                f(e.origin, &e.bytes)
            }
        })
    }

    fn drain_heads(&mut self, f: &mut HeadsFn<'_>) -> Result<usize, TransportError> {
        self.drain_entries(false, |run| {
            if let Run::One(e) = run {
                f(e.origin, e.head(), &e.bytes, &e.memo)
            }
        })
    }

    fn drain_blocks(&mut self, f: &mut BlocksFn<'_>) -> Result<usize, TransportError> {
        let origin = self.origin;
        self.drain_entries(true, |run| match run {
            Run::One(e) => f(Drained::One(e.origin, e.head(), &e.bytes, &e.memo)),
            Run::Whole(seg) => f(Drained::Block(seg, origin)),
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

impl Drop for LocalEndpoint {
    fn drop(&mut self) {
        if let Some(sub) = self.subscription.take() {
            lock(&sub.topic.log).cursors.retain(|c| !Arc::ptr_eq(c, &sub.cursor));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sizing() -> Sizing {
        Sizing {
            agents: 4,
            max_message: 64,
            per_publisher_backlog: 4,
        }
    }

    #[test]
    fn own_messages_are_not_delivered() -> Result<(), Box<dyn std::error::Error>> {
        let net = LocalNetwork::new(sizing());
        let mut a = net.endpoint(Some(Topic::Peers), Some(Topic::Peers))?;
        let mut b = net.endpoint(Some(Topic::Peers), Some(Topic::Peers))?;
        a.publish(b"from a")?;
        let mut got = Vec::new();
        assert_eq!(a.drain(&mut |o, m| got.push((o, m.to_vec())))?, 0);
        assert_eq!(b.drain(&mut |o, m| got.push((o, m.to_vec())))?, 1);
        assert_eq!(got, vec![(a.origin(), b"from a".to_vec())]);
        Ok(())
    }

    /// Every subscriber of a message gets the same memo with it: what the first leaves there,
    /// the next finds.
    #[test]
    fn subscribers_of_a_message_share_its_memo() -> Result<(), Box<dyn std::error::Error>> {
        let net = LocalNetwork::new(sizing());
        let mut p = net.endpoint(Some(Topic::Peers), None)?;
        let mut a = net.endpoint(None, Some(Topic::Peers))?;
        let mut b = net.endpoint(None, Some(Topic::Peers))?;
        p.publish(b"one")?;
        p.publish(b"two")?;
        a.drain_heads(&mut |_, _, bytes, memo| {
            memo.get_or_init(|| Box::new(bytes.len() * 10));
        })?;
        let mut seen = Vec::new();
        b.drain_heads(&mut |_, _, bytes, memo| {
            seen.push((
                bytes.to_vec(),
                memo.get().and_then(|m| m.downcast_ref::<usize>()).copied(),
            ));
        })?;
        assert_eq!(seen, vec![(b"one".to_vec(), Some(30)), (b"two".to_vec(), Some(30))]);
        Ok(())
    }

    proptest::proptest! {
        /// A drain by blocks hands over what a drain one by one does, in the same order and
        /// with the same counts, backlog overflow included, and hands whole segments as blocks
        /// when nothing in them is held back.
        #[test]
        fn drains_by_blocks_hand_over_what_drains_one_by_one_do(
            steps in proptest::collection::vec((0usize..4, 0usize..80, proptest::bool::ANY), 1..40),
        ) {
            let net = LocalNetwork::new(Sizing {
                agents: 4,
                max_message: 64,
                per_publisher_backlog: 40,
            });
            let mut eps = Vec::new();
            for _ in 0..4 {
                eps.push(net.endpoint(Some(Topic::Peers), Some(Topic::Peers)).expect("endpoint"));
            }
            // Endpoints 0 and 1 publish alike and receive alike: 0 by blocks, 1 one by one.
            let mut n = 0u32;
            for (who, count, drain) in steps {
                for _ in 0..count {
                    eps[who].publish(&n.to_le_bytes()).expect("publish");
                    n += 1;
                }
                if drain {
                    let (mut by_block, mut one_by_one) = (Vec::new(), Vec::new());
                    let skip = eps[1].origin();
                    // The receiver by blocks skips its own messages, as the one by one skips
                    // the other's: both then see the other two endpoints' and each other's.
                    let a = eps[0].drain_blocks(&mut |d| match d {
                        Drained::One(o, head, bytes, _) => {
                            assert_eq!(head, &bytes[..bytes.len().min(HEAD)]);
                            by_block.push((o, bytes.to_vec()));
                        }
                        Drained::Block(b, own) => {
                            for i in 0..b.len() {
                                let (o, head, bytes, _) = b.get(i).expect("a full block");
                                assert_eq!(head, &bytes[..bytes.len().min(HEAD)]);
                                if o != own {
                                    by_block.push((o, bytes.to_vec()));
                                }
                            }
                        }
                    }).expect("drain");
                    let b = eps[1].drain_heads(&mut |o, _, bytes, _| one_by_one.push((o, bytes.to_vec()))).expect("drain");
                    proptest::prop_assert_eq!(a, by_block.len());
                    proptest::prop_assert_eq!(b, one_by_one.len());
                    let strip = |v: Vec<(Origin, Vec<u8>)>, not: Origin| -> Vec<(Origin, Vec<u8>)> {
                        v.into_iter().filter(|m| m.0 != not).collect()
                    };
                    proptest::prop_assert_eq!(strip(by_block, skip), strip(one_by_one, eps[0].origin()));
                }
            }
        }
    }

    /// A drain by blocks hands each full segment it reads whole as one block, once the
    /// subscriber keeps up; a lagging one that has more of a publisher than its backlog gets
    /// them one by one, only the newest of that publisher.
    #[test]
    fn full_segments_are_handed_as_blocks_unless_the_backlog_overflows() -> Result<(), Box<dyn std::error::Error>> {
        let net = LocalNetwork::new(Sizing {
            agents: 4,
            max_message: 64,
            per_publisher_backlog: 400,
        });
        let mut p = net.endpoint(Some(Topic::Peers), None)?;
        let mut s = net.endpoint(None, Some(Topic::Peers))?;
        // Segment 0 in part, segments 1 and 2 whole, segment 3 in part.
        for i in 0..(SEGMENT / 2) as u32 {
            p.publish(&i.to_le_bytes())?;
        }
        s.drain(&mut |_, _| {})?;
        for i in 0..(SEGMENT * 3) as u32 {
            p.publish(&i.to_le_bytes())?;
        }
        let (mut ones, mut blocks) = (0, 0);
        let handed = s.drain_blocks(&mut |d| match d {
            Drained::One(..) => ones += 1,
            Drained::Block(b, _) => blocks += b.len(),
        })?;
        assert_eq!((handed, ones, blocks), (SEGMENT * 3, SEGMENT, SEGMENT * 2));
        // 500 of one publisher against a backlog of 400: one by one, the newest 400.
        for i in 0..500u32 {
            p.publish(&i.to_le_bytes())?;
        }
        let mut got = Vec::new();
        s.drain_blocks(&mut |d| match d {
            Drained::One(_, _, bytes, _) => got.push(u32::from_le_bytes(bytes.try_into().unwrap_or_default())),
            Drained::Block(..) => panic!("a block despite the overflow"),
        })?;
        assert_eq!(got, (100..500).collect::<Vec<u32>>());
        Ok(())
    }

    #[test]
    fn overflow_drops_oldest_per_publisher() -> Result<(), Box<dyn std::error::Error>> {
        let net = LocalNetwork::new(sizing());
        let mut p = net.endpoint(Some(Topic::Actions), None)?;
        let mut q = net.endpoint(Some(Topic::Actions), None)?;
        let mut s = net.endpoint(None, Some(Topic::Actions))?;
        for i in 0..10u8 {
            p.publish(&[i])?;
        }
        q.publish(&[100])?;
        let mut got = Vec::new();
        s.drain(&mut |o, m| got.push((o, m[0])))?;
        let from_p: Vec<u8> = got.iter().filter(|(o, _)| *o == p.origin()).map(|x| x.1).collect();
        assert_eq!(from_p, vec![6, 7, 8, 9]);
        assert!(got.contains(&(q.origin(), 100)));
        Ok(())
    }

    #[test]
    fn dropped_subscriber_is_removed() -> Result<(), Box<dyn std::error::Error>> {
        let net = LocalNetwork::new(sizing());
        let mut p = net.endpoint(Some(Topic::Control(1)), None)?;
        let s = net.endpoint(None, Some(Topic::Control(1)))?;
        assert_eq!(lock(&net.topic(Topic::Control(1)).log).cursors.len(), 1);
        drop(s);
        assert_eq!(lock(&net.topic(Topic::Control(1)).log).cursors.len(), 0);
        p.publish(b"nobody listens")?;
        Ok(())
    }

    /// Messages spanning many segments arrive complete and in order, segments every cursor
    /// passed are freed, and a subscriber lagging past the cap still gets the newest messages.
    #[test]
    fn log_spans_segments_and_is_trimmed() -> Result<(), Box<dyn std::error::Error>> {
        let net = LocalNetwork::new(Sizing {
            agents: 2,
            max_message: 64,
            per_publisher_backlog: 100,
        });
        let mut p = net.endpoint(Some(Topic::Peers), None)?;
        let mut fast = net.endpoint(None, Some(Topic::Peers))?;
        let mut slow = net.endpoint(None, Some(Topic::Peers))?;
        let mut got = Vec::new();
        for i in 0..10 * SEGMENT as u32 {
            p.publish(&i.to_le_bytes())?;
            if i % 7 == 0 {
                fast.drain(&mut |_, m| got.push(u32::from_le_bytes([m[0], m[1], m[2], m[3]])))?;
            }
        }
        fast.drain(&mut |_, m| got.push(u32::from_le_bytes([m[0], m[1], m[2], m[3]])))?;
        assert_eq!(got, (0..10 * SEGMENT as u32).collect::<Vec<_>>());
        // The cap is 200 messages (backlog × agents): the slow subscriber pins at most that.
        let held = lock(&net.topic(Topic::Peers).log).segments.len();
        assert!(held * SEGMENT <= 200 + 2 * SEGMENT, "{held} segments held");
        let mut late = Vec::new();
        slow.drain(&mut |_, m| late.push(u32::from_le_bytes([m[0], m[1], m[2], m[3]])))?;
        // The newest `backlog` of the one publisher, in order.
        assert_eq!(
            late,
            (10 * SEGMENT as u32 - 100..10 * SEGMENT as u32).collect::<Vec<_>>()
        );
        drop(slow);
        for i in 0..2 * SEGMENT as u32 {
            p.publish(&i.to_le_bytes())?;
        }
        fast.drain(&mut |_, _| {})?;
        p.publish(b"next")?;
        assert!(lock(&net.topic(Topic::Peers).log).segments.len() <= 2);
        Ok(())
    }
}
