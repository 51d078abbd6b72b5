//! In-process transport: agents as tokio tasks in one process.
//!
//! Every subscriber of a topic owns one queue per publisher. Publishing clones an `Arc<[u8]>`
//! (one allocation and copy per publish, shared by every subscriber) into the queue of each
//! current subscriber of the topic, except the publishing endpoint's own subscription, and wakes
//! the subscriber through a [`tokio::sync::Notify`].
//!
//! The semantics deliberately mirror [`super::ipc::IpcNetwork`] (iceoryx2 with safe overflow), so
//! one conformance suite holds for both:
//!
//! * messages larger than [`Sizing::max_message`] are rejected with [`TransportError::TooLarge`];
//! * each (subscriber, publisher) queue holds at most [`Sizing::per_publisher_backlog`]
//!   messages; when it is full the oldest message of that publisher is dropped (publishing never
//!   blocks and never fails because a subscriber is slow);
//! * order is FIFO per publisher; there is no order across publishers;
//! * an endpoint subscribed to the topic it publishes on never receives its own messages;
//! * messages queued before a publisher closed can still be drained.
//!
//! Locks are `std::sync::Mutex`/`RwLock`, not tokio's: every critical section is a few pointer
//! pushes or pops, nothing inside is `.await`ed (the [`Endpoint::readable`] future awaits the
//! `Notify` only after dropping every guard) and the callback of [`Endpoint::drain`] runs after
//! the queue lock is released, so a blocking lock is cheaper and cannot stall the runtime.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock};

use tokio::sync::Notify;

use super::{Endpoint, Network, Origin, Sizing, Topic, TransportError};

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
    /// Per-topic subscriber lists. Only touched when an endpoint is opened or dropped.
    topics: Mutex<HashMap<Topic, Arc<TopicState>>>,
    /// Source of endpoint origins; starts at 1 so 0 is never an origin.
    next_origin: AtomicU64,
}

/// The current subscribers of one topic.
#[derive(Default)]
struct TopicState {
    subscribers: RwLock<Vec<Arc<Inbox>>>,
}

/// The receiving side of one endpoint.
struct Inbox {
    /// Origin of the endpoint owning this inbox: its own publishes are not delivered here.
    owner: Origin,
    /// Capacity of each per-publisher queue.
    backlog: usize,
    queues: Mutex<Queues>,
    /// `Queues::len`, readable without the lock: lets `drain` and `readable` look for messages
    /// without touching the mutex a publisher may be holding (a spinning subscriber would
    /// otherwise contend with every publish).
    queued: AtomicUsize,
    notify: Notify,
}

#[derive(Default)]
struct Queues {
    /// One FIFO per publisher.
    per_publisher: HashMap<Origin, VecDeque<Arc<[u8]>>>,
    /// Messages queued over all publishers.
    len: usize,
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
        lock(&self.inner.topics).entry(topic).or_default().clone()
    }
}

impl Network for LocalNetwork {
    type Endpoint = LocalEndpoint;

    fn endpoint(&self, publish: Option<Topic>, subscribe: Option<Topic>) -> Result<LocalEndpoint, TransportError> {
        let origin = self.inner.next_origin.fetch_add(1, Ordering::Relaxed);
        let publish = publish.map(|t| self.topic(t));
        let subscription = subscribe.map(|t| {
            let topic = self.topic(t);
            let inbox = Arc::new(Inbox {
                owner: origin,
                backlog: self.inner.sizing.per_publisher_backlog.max(1),
                queues: Mutex::new(Queues::default()),
                queued: AtomicUsize::new(0),
                notify: Notify::new(),
            });
            topic
                .subscribers
                .write()
                .unwrap_or_else(PoisonError::into_inner)
                .push(inbox.clone());
            Subscription { topic, inbox }
        });
        Ok(LocalEndpoint {
            origin,
            max_message: self.inner.sizing.max_message,
            publish,
            subscription,
            scratch: Vec::new(),
        })
    }
}

struct Subscription {
    topic: Arc<TopicState>,
    inbox: Arc<Inbox>,
}

/// An endpoint of a [`LocalNetwork`]. Dropping it removes its subscription.
pub struct LocalEndpoint {
    origin: Origin,
    max_message: usize,
    publish: Option<Arc<TopicState>>,
    subscription: Option<Subscription>,
    /// Reused buffer: messages are moved here under the queue lock and handed to the drain
    /// callback after the lock is released.
    scratch: Vec<(Origin, Arc<[u8]>)>,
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

impl Endpoint for LocalEndpoint {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if bytes.len() > self.max_message {
            return Err(TransportError::TooLarge {
                size: bytes.len(),
                limit: self.max_message,
            });
        }
        let topic = self.publish.as_ref().ok_or(TransportError::NotOpened("publisher"))?;
        let message: Arc<[u8]> = Arc::from(bytes);
        let subscribers = topic.subscribers.read().unwrap_or_else(PoisonError::into_inner);
        for inbox in subscribers.iter().filter(|i| i.owner != self.origin) {
            {
                let mut queues = lock(&inbox.queues);
                let queues = &mut *queues;
                let queue = queues.per_publisher.entry(self.origin).or_default();
                if queue.len() >= inbox.backlog {
                    // Safe overflow, as iceoryx2 does: the oldest message of this publisher goes.
                    queue.pop_front();
                } else {
                    queues.len += 1;
                }
                queue.push_back(message.clone());
                inbox.queued.store(queues.len, Ordering::Release);
            }
            inbox.notify.notify_one();
        }
        Ok(())
    }

    fn drain(&mut self, f: &mut dyn FnMut(Origin, &[u8])) -> Result<usize, TransportError> {
        let sub = self
            .subscription
            .as_ref()
            .ok_or(TransportError::NotOpened("subscriber"))?;
        if sub.inbox.queued.load(Ordering::Acquire) == 0 {
            return Ok(0);
        }
        {
            let mut queues = lock(&sub.inbox.queues);
            let queues = &mut *queues;
            for (&origin, queue) in queues.per_publisher.iter_mut() {
                self.scratch.extend(queue.drain(..).map(|m| (origin, m)));
            }
            queues.len = 0;
            sub.inbox.queued.store(0, Ordering::Release);
            // Forget queues of publishers that went away long ago (bounded bookkeeping).
            if queues.per_publisher.len() > 64 {
                queues.per_publisher.clear();
            }
        }
        let n = self.scratch.len();
        for (origin, message) in self.scratch.drain(..) {
            f(origin, &message);
        }
        Ok(n)
    }

    async fn readable(&mut self) -> Result<(), TransportError> {
        let sub = self
            .subscription
            .as_ref()
            .ok_or(TransportError::NotOpened("subscriber"))?;
        loop {
            if sub.inbox.queued.load(Ordering::Acquire) > 0 {
                return Ok(());
            }
            // `notify_one` stores a permit when nobody waits, so a publish between the check
            // above and this await is not lost.
            sub.inbox.notify.notified().await;
        }
    }

    fn origin(&self) -> Origin {
        self.origin
    }
}

impl Drop for LocalEndpoint {
    fn drop(&mut self) {
        if let Some(sub) = self.subscription.take() {
            sub.topic
                .subscribers
                .write()
                .unwrap_or_else(PoisonError::into_inner)
                .retain(|i| !Arc::ptr_eq(i, &sub.inbox));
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
        assert_eq!(
            net.topic(Topic::Control(1))
                .subscribers
                .read()
                .map_err(|_| "poisoned")?
                .len(),
            1
        );
        drop(s);
        assert_eq!(
            net.topic(Topic::Control(1))
                .subscribers
                .read()
                .map_err(|_| "poisoned")?
                .len(),
            0
        );
        p.publish(b"nobody listens")?;
        Ok(())
    }
}
