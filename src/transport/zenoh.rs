//! Transport between hosts over Eclipse zenoh 1.x (the `zenoh` cargo feature).
//!
//! # Layout
//!
//! Each [`Topic`] of a run is the zenoh key expression [`Topic::service_name`] (e.g.
//! `hetsearch/<run>/peers`). A [`ZenohNetwork`] wraps one zenoh [`Session`] (a peer: zenoh's
//! own TCP links, its batching and its routing); a publishing endpoint owns a zenoh publisher
//! (on the peers topic with congestion control `Drop`: a put waits at most 20 ms on a full link;
//! on the control and actions topics `Block`), a subscribing endpoint a
//! zenoh subscriber whose callback files frames into the endpoint's inbox and wakes it.
//!
//! Messages are the same sealed frames as over iceoryx2 ([`auth`]), so a frame sealed by an
//! agent on one host verifies, unchanged, at a receiver on another: a host's bridge forwards
//! frames without opening them for anyone but itself ([`ZenohEndpoint::publish_frame`],
//! [`ZenohEndpoint::drain_frames`]). The subscriber verifies each frame in zenoh's callback and
//! drops what does not verify (counted as unauthenticated) before it takes any memory beyond the
//! sample itself, so a non-member on the network that publishes on a run's key expressions costs
//! a MAC per message and is never handed over. The inbox keeps at most
//! [`Sizing::per_publisher_backlog`] frames per member; on overflow the oldest frame of that
//! member goes, which the receiver sees as a gap in its sequence numbers (counted as evicted).
//!
//! # Runtimes
//!
//! zenoh runs its own tokio runtimes and refuses (panics) to block inside a current-thread one.
//! [`ZenohNetwork::endpoint`] declares publishers and subscribers synchronously, so it returns
//! [`TransportError::Backend`] when called on a current-thread runtime instead; launchers that
//! use this transport build multi-thread runtimes. Waiting ([`Endpoint::readable`]) is a
//! [`tokio::sync::Notify`], which works under any runtime.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use ::zenoh::qos::CongestionControl;
use ::zenoh::sample::Sample;
use ::zenoh::{Session, Wait as _};

use super::auth::{self, Admit, RunKey, Sequences, TopicKey};
use super::{Endpoint, Member, Message, Network, Origin, Rejected, Sizing, Topic, TransportError};

/// How a zenoh session of a run connects.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SessionSettings {
    /// Endpoints the session listens on, e.g. `tcp/10.77.0.2:7447`.
    pub listen: Vec<String>,
    /// Endpoints the session connects to (retried until they answer).
    pub connect: Vec<String>,
    /// zenoh's lease, in milliseconds: a link silent this long is closed. `None`: zenoh's default
    /// (10 s).
    pub lease_ms: Option<u64>,
    /// The largest message, in bytes, the session takes in (bigger ones close the link).
    pub max_message: usize,
}

/// The zenoh configuration of `settings`: a peer with no multicast scouting.
///
/// Only the endpoints given are listened on and connected to; peers learn of each other's
/// listening endpoints through zenoh's gossip over those links.
pub fn session_config(settings: &SessionSettings) -> Result<::zenoh::Config, TransportError> {
    let mut c = ::zenoh::Config::default();
    let set = |c: &mut ::zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| TransportError::backend("zenoh configuration", format!("{key}: {e}")))
    };
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "listen/endpoints", list(&settings.listen))?;
    set(&mut c, "connect/endpoints", list(&settings.connect))?;
    // Keep trying the configured endpoints: a host that starts late, or comes back after a
    // partition, is connected again.
    set(&mut c, "connect/exit_on_failure", "false".into())?;
    set(&mut c, "connect/timeout_ms", "-1".into())?;
    set(&mut c, "listen/exit_on_failure", "true".into())?;
    // A droppable (peers) message waits up to 20 ms for room before it is dropped: a burst
    // passes, a link that is down (a partition) drops instead of holding the sender up.
    set(
        &mut c,
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
        "20000".into(),
    )?;
    set(
        &mut c,
        "transport/link/tx/queue/congestion_control/drop/max_wait_before_drop_fragments",
        "100000".into(),
    )?;
    // Open returns at once: who is linked to whom is checked with liveliness tokens instead.
    set(&mut c, "open/return_conditions/connect_scouted", "false".into())?;
    if let Some(lease) = settings.lease_ms {
        set(&mut c, "transport/link/tx/lease", lease.to_string())?;
    }
    let max = (settings.max_message + auth::TRAILER + 4096).max(65_536);
    set(&mut c, "transport/link/rx/max_message_size", max.to_string())?;
    // No timestamps, no admin space: nothing of the run but its topics on the wire.
    set(
        &mut c,
        "timestamping/enabled",
        "{ router: false, peer: false, client: false }".into(),
    )?;
    set(&mut c, "adminspace/enabled", "false".into())?;
    Ok(c)
}

/// Open a zenoh session with `settings`.
pub async fn open_session(settings: &SessionSettings) -> Result<Session, TransportError> {
    let config = session_config(settings)?;
    ::zenoh::open(config)
        .await
        .map_err(|e| TransportError::backend("open zenoh session", e))
}

/// Whether a run id can name zenoh key expressions: letters, digits, `-` and `_`, 1 to 64.
pub fn valid_run_id(run_id: &str) -> bool {
    (1..=64).contains(&run_id.len())
        && run_id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

fn no_current_thread() -> Result<(), TransportError> {
    if let Ok(h) = tokio::runtime::Handle::try_current() {
        if h.runtime_flavor() == tokio::runtime::RuntimeFlavor::CurrentThread {
            return Err(TransportError::backend(
                "zenoh endpoint",
                "zenoh cannot declare on a current-thread tokio runtime; use a multi-thread one",
            ));
        }
    }
    Ok(())
}

/// How a topic's publisher meets a full link: the peers' messages are dropped (an agent never
/// waits for a slow or cut link, the receivers see the gap), the world's control and the agents'
/// actions wait (the lockstep world needs every one of them).
fn congestion(topic: Topic) -> CongestionControl {
    match topic {
        Topic::Peers => CongestionControl::Drop,
        Topic::Control(_) | Topic::Actions => CongestionControl::Block,
    }
}

/// A run's topics over one zenoh session.
///
/// Cheap to clone; all clones share the session.
#[derive(Clone)]
pub struct ZenohNetwork {
    inner: Arc<Inner>,
}

struct Inner {
    session: Session,
    run_id: String,
    key: RunKey,
    sizing: Sizing,
}

impl std::fmt::Debug for ZenohNetwork {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohNetwork")
            .field("run_id", &self.inner.run_id)
            .field("zid", &self.inner.session.zid())
            .finish_non_exhaustive()
    }
}

impl ZenohNetwork {
    /// Run `run_id`'s topics on `session`, for members holding `key`.
    ///
    /// Fails when the run id cannot name key expressions ([`valid_run_id`]).
    pub fn new(session: Session, run_id: &str, sizing: Sizing, key: RunKey) -> Result<Self, TransportError> {
        if !valid_run_id(run_id) {
            return Err(TransportError::backend(
                "zenoh run id",
                format!("{run_id:?}: allowed 1 to 64 letters, digits, '-' or '_'"),
            ));
        }
        Ok(ZenohNetwork {
            inner: Arc::new(Inner {
                session,
                run_id: run_id.to_owned(),
                key,
                sizing,
            }),
        })
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.inner.session
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.inner.run_id
    }

    /// Open an endpoint of `member` whose subscriber also ignores frames sealed by `skip`.
    ///
    /// A bridge subscribes to the peers it also forwards to: frames of its own host's agents
    /// come back from its own session, and are skipped.
    pub fn endpoint_skipping(
        &self,
        member: Member,
        publish: Option<Topic>,
        subscribe: Option<Topic>,
        skip: BTreeSet<Origin>,
    ) -> Result<ZenohEndpoint, TransportError> {
        no_current_thread()?;
        let session = &self.inner.session;
        let sizing = self.inner.sizing;
        let sub = match subscribe {
            None => None,
            Some(topic) => {
                let name = topic.service_name(&self.inner.run_id);
                let inbox = Arc::new(Inbox {
                    state: Mutex::new(InboxState::default()),
                    notify: tokio::sync::Notify::new(),
                    key: self.inner.key.topic(&name),
                    backlog: sizing.per_publisher_backlog.max(1),
                    max_frame: sizing.max_message + auth::TRAILER,
                    skip: {
                        let mut s = skip;
                        if publish == Some(topic) {
                            s.insert(member.origin());
                        }
                        s
                    },
                });
                let filed = inbox.clone();
                let subscriber = session
                    .declare_subscriber(name)
                    .callback(move |sample: Sample| filed.file(&sample))
                    .wait()
                    .map_err(|e| TransportError::backend("declare zenoh subscriber", e))?;
                Some(SubSide {
                    _subscriber: subscriber,
                    inbox,
                    sequences: Sequences::default(),
                    rejected: Rejected::default(),
                    taken: BTreeMap::new(),
                })
            }
        };
        let publ = match publish {
            None => None,
            Some(topic) => {
                let name = topic.service_name(&self.inner.run_id);
                let publisher = session
                    .declare_publisher(name.clone())
                    .congestion_control(congestion(topic))
                    .wait()
                    .map_err(|e| TransportError::backend("declare zenoh publisher", e))?;
                Some(PubSide {
                    publisher,
                    key: self.inner.key.topic(&name),
                    member,
                    seq: 0,
                })
            }
        };
        Ok(ZenohEndpoint {
            sub,
            publ,
            origin: member.origin(),
            max_message: sizing.max_message,
        })
    }
}

impl Network for ZenohNetwork {
    type Endpoint = ZenohEndpoint;

    fn endpoint(
        &self,
        member: Member,
        publish: Option<Topic>,
        subscribe: Option<Topic>,
    ) -> Result<ZenohEndpoint, TransportError> {
        self.endpoint_skipping(member, publish, subscribe, BTreeSet::new())
    }
}

/// Verified frames waiting for a drain, per member.
struct Inbox {
    state: Mutex<InboxState>,
    notify: tokio::sync::Notify,
    key: TopicKey,
    backlog: usize,
    max_frame: usize,
    skip: BTreeSet<Origin>,
}

#[derive(Default)]
struct InboxState {
    /// Per origin, frames with their sequence numbers, oldest first.
    frames: BTreeMap<Origin, VecDeque<(u64, Vec<u8>)>>,
    /// Samples that did not verify.
    unauthenticated: u64,
}

impl Inbox {
    /// zenoh's callback: verify, file, wake.
    fn file(&self, sample: &Sample) {
        let payload = sample.payload();
        if payload.len() > self.max_frame {
            self.lock().unauthenticated += 1;
            return;
        }
        let bytes = payload.to_bytes();
        let Some(opened) = self.key.open(&bytes) else {
            self.lock().unauthenticated += 1;
            return;
        };
        if self.skip.contains(&opened.origin) {
            return;
        }
        let (origin, seq) = (opened.origin, opened.seq);
        {
            let mut s = self.lock();
            let q = s.frames.entry(origin).or_default();
            if q.len() >= self.backlog {
                q.pop_front();
            }
            q.push_back((seq, bytes.into_owned()));
        }
        self.notify.notify_one();
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, InboxState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

struct PubSide {
    publisher: ::zenoh::pubsub::Publisher<'static>,
    key: TopicKey,
    member: Member,
    seq: u64,
}

struct SubSide {
    _subscriber: ::zenoh::pubsub::Subscriber<()>,
    inbox: Arc<Inbox>,
    sequences: Sequences,
    rejected: Rejected,
    /// Reused between drains: the frames taken out of the inbox.
    taken: BTreeMap<Origin, VecDeque<(u64, Vec<u8>)>>,
}

impl SubSide {
    /// Take what the inbox holds; hand each fresh frame, with its origin and sequence number.
    fn take(&mut self, f: &mut dyn FnMut(Origin, u64, &[u8])) -> usize {
        {
            let mut s = self.inbox.lock();
            std::mem::swap(&mut s.frames, &mut self.taken);
            self.rejected.unauthenticated += std::mem::take(&mut s.unauthenticated);
        }
        let mut handed = 0;
        for (&origin, q) in &mut self.taken {
            for (seq, frame) in q.drain(..) {
                match self.sequences.admit(origin, seq) {
                    Admit::Replayed => self.rejected.replayed += 1,
                    Admit::Fresh { missed } => {
                        self.rejected.evicted += missed;
                        f(origin, seq, &frame);
                        handed += 1;
                    }
                }
            }
        }
        handed
    }
}

/// An endpoint of a [`ZenohNetwork`]. Dropping it undeclares its publisher and subscriber.
pub struct ZenohEndpoint {
    sub: Option<SubSide>,
    publ: Option<PubSide>,
    origin: Origin,
    max_message: usize,
}

impl std::fmt::Debug for ZenohEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohEndpoint")
            .field("origin", &self.origin)
            .field("publishes", &self.publ.is_some())
            .field("subscribes", &self.sub.is_some())
            .finish()
    }
}

impl ZenohEndpoint {
    /// Publish a frame another member sealed, as it is (a bridge forwarding it).
    ///
    /// The caller has verified it; receivers verify it again.
    pub fn publish_frame(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        let p = self.publ.as_mut().ok_or(TransportError::NotOpened("publisher"))?;
        p.publisher
            .put(frame.to_vec())
            .wait()
            .map_err(|e| TransportError::backend("zenoh put", e))
    }

    /// Hand every verified, fresh frame to `f` with its origin and sequence number.
    ///
    /// Like [`Endpoint::drain`], but with the whole frame, to forward as it is.
    pub fn drain_frames(&mut self, f: &mut dyn FnMut(Origin, u64, &[u8])) -> Result<usize, TransportError> {
        let s = self.sub.as_mut().ok_or(TransportError::NotOpened("subscriber"))?;
        Ok(s.take(f))
    }
}

impl Endpoint for ZenohEndpoint {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        TransportError::check_size(bytes.len(), self.max_message)?;
        let p = self.publ.as_mut().ok_or(TransportError::NotOpened("publisher"))?;
        p.seq += 1;
        let frame = p.key.seal(bytes, p.member, p.seq);
        p.publisher
            .put(frame)
            .wait()
            .map_err(|e| TransportError::backend("zenoh put", e))
    }

    fn drain(&mut self, f: &mut dyn FnMut(Message<'_>)) -> Result<usize, TransportError> {
        self.drain_frames(&mut |origin, _, frame| {
            f(Message {
                origin,
                bytes: &frame[..frame.len() - auth::TRAILER],
            })
        })
    }

    async fn readable(&mut self) -> Result<(), TransportError> {
        let s = self.sub.as_mut().ok_or(TransportError::NotOpened("subscriber"))?;
        loop {
            // A wake-up after this look leaves a permit, so none is lost.
            let notified = s.inbox.notify.notified();
            {
                let st = s.inbox.lock();
                if st.frames.values().any(|q| !q.is_empty()) {
                    return Ok(());
                }
            }
            notified.await;
        }
    }

    fn origin(&self) -> Origin {
        self.origin
    }

    fn take_rejected(&mut self) -> Rejected {
        match self.sub.as_mut() {
            Some(s) => {
                s.rejected.unauthenticated += std::mem::take(&mut s.inbox.lock().unauthenticated);
                std::mem::take(&mut s.rejected)
            }
            None => Rejected::default(),
        }
    }
}
