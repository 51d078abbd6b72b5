// Over 600 lines: a module doc of iceoryx2 sizing, the network and endpoints over one set of
// services, and the clean-up of dead nodes and runs, which share its configuration helpers.
//! Inter-process transport over iceoryx2 0.10 shared memory: agents as OS processes.
//!
//! # Layout
//!
//! Each [`Topic`] of a run is one iceoryx2 `publish_subscribe::<[u8]>` service named
//! [`Topic::service_name`] (e.g. `hetsearch/<run>/peers`), paired with an iceoryx2 `event` service
//! named `<service>/event`. A publishing endpoint owns a `Publisher` and a `Notifier`; a subscribing
//! endpoint owns a `Subscriber` and a `Listener`. After each send the publisher notifies every
//! listener of the topic except its own endpoint's; [`Endpoint::readable`] awaits the listener's
//! unix-datagram file descriptor through [`tokio::io::unix::AsyncFd`], so waiting never polls.
//! iceoryx2 coalesces notifications: a listener that has not consumed its last wake-up costs the
//! notifier one atomic compare-and-swap, not a syscall.
//!
//! The service type is `ipc_threadsafe` (ports are `Send`, as [`Endpoint`] requires) and every
//! process of a run opens one [`Node`] (per [`IpcNetwork`]) with signal handling disabled: tokio
//! owns the signals.
//!
//! # Isolation and clean-up
//!
//! Every run uses its own iceoryx2 [`Config`] whose file prefix is `iox2_hs_<hash of run id>_`
//! instead of the default `iox2_`. All files of a run (`/dev/shm/<prefix>*`,
//! `/tmp/iceoryx2/**/<prefix>*`) are therefore recognisable, runs cannot collide, and
//! [`remove_run_services`] can remove what a crashed run left behind. When every endpoint and the
//! network of a run are dropped, iceoryx2 itself removes the services, ports and node; the only
//! file it keeps is its per-prefix "global management segment" (a node counter), which
//! [`IpcNetwork`]'s drop removes when it was the last node of the run.
//!
//! # Sizing (service limits and shared memory)
//!
//! All processes of a run must pass the same [`Sizing`]: every open is an `open_or_create` with
//! the same settings, derived by [`IpcLimits::from_sizing`]:
//!
//! * `max_subscribers` and `max_listeners` are exactly the members that read the topic
//!   ([`IpcLimits::readers`]: the team for the peers, one for a control topic or the actions),
//!   so once the members are in no other process can subscribe, hold samples, and drain a
//!   publisher's pool; `max_publishers`, `max_nodes` and `max_notifiers` are `agents + 8`, so a
//!   non-member that opens one takes no member's place;
//! * `subscriber_max_buffer_size` is `per_publisher_backlog`. iceoryx2 keeps one queue per
//!   (publisher, subscriber) connection, so that is one tick's messages *from every publisher*;
//!   on overflow the oldest message of that publisher is dropped (`enable_safe_overflow`), so
//!   publishing never blocks on a slow subscriber;
//! * history 0, `subscriber_max_borrowed_samples` 2, publisher `max_loaned_samples` 2 (both sides
//!   hold at most one sample at a time).
//!
//! A `[u8]` publisher preallocates and zero-fills (so really commits) its data segment at
//! creation. iceoryx2's worst case is `max_subscribers × (buffer + borrowed) + history + loans`
//! samples of `max_message` bytes: for 256 agents, backlog 8 and 16 KiB that is 2,642 samples
//! = 42 MiB per publisher and **10.7 GiB** of `/dev/shm` for the team. That worst case assumes
//! every subscriber holds a *different* full buffer, which cannot happen here: all subscribers
//! receive the same stream, each subscriber queue is a suffix of it no longer than `buffer`, so
//! the queued samples of one publisher are at most its last `buffer` sends; on top of that each
//! subscriber borrows at most one sample, only inside [`Endpoint::drain`]. The publisher
//! therefore overrides the preallocation (`override_sample_preallocation`) with
//! [`IpcLimits::pool_samples`] `= backlog + 2 + min(agents, 32) + loans` (44 samples =
//! 0.7 MiB per publisher, **≈180 MiB** for 256 agents × 16 KiB). If more than 32 subscribers
//! were preempted inside a drain callback on the same publisher's old samples at once, a loan
//! would fail and [`Endpoint::publish`] returns [`TransportError::Backend`] (never a panic).
//! The allocation strategy stays `Static` with `initial_max_slice_len = max_message`: iceoryx2's
//! dynamic strategy grows the *bucket size* by creating a new segment, but growing the *bucket
//! count* on exhaustion would outgrow the per-segment tables sized at creation, so with a reduced
//! preallocation only `Static` is safe.
//!
//! The remaining shared memory is per connection: iceoryx2 creates one small segment for every
//! (publisher, subscriber) pair (one page each), so a 256-agent full mesh on [`Topic::Peers`]
//! adds 65,536 pages = 256 MiB. Every process keeps file descriptors for the connections it is
//! part of: about 5 per (endpoint, peer) pair in a full mesh (benches/README.md, "Transport"),
//! so one process can hold at most about 60 endpoints of a full mesh under a 20,000 fd limit; a
//! 256-agent team needs several processes (see [`raise_fd_limit`]).
//!
//! # Membership
//!
//! Every process of a run holds the run's [`RunKey`]; every sample is a frame sealed with it
//! ([`auth`]): the message, the sender's member id and sequence number, and a MAC. A receiver
//! hands over only frames that verify, with the [`Origin`] of the member that sealed them, and
//! counts the rest ([`Endpoint::take_rejected`]): frames that do not verify, replays (a sequence
//! number already taken in) and evictions (the gap before a sequence number: iceoryx2 dropped the
//! oldest message of a full queue). The launcher creates every service before it starts a member
//! ([`IpcNetwork::create_services`]), so no service of a run was made by another process.
//! iceoryx2 creates its files readable and writable by their owner only, but for the node
//! counter of a file prefix, which the launcher makes its owner's only.

use std::collections::BTreeSet;
use std::os::fd::{AsRawFd, RawFd};
use std::path::{Path as StdPath, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeCleanupFailure, NodeState, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::ReceiveError;
use iceoryx2::prelude::{
    AllocationStrategy, CallbackProgression, FileDescriptorBased, FileName, SemanticString, ServiceName,
    SignalHandlingMode,
};
use iceoryx2::service::ipc_threadsafe;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use tokio::io::unix::AsyncFd;
use tokio::io::Interest;

use super::auth::{self, Admit, RunKey, Sequences, TopicKey};
use super::{Endpoint, Member, Message, Network, Origin, Rejected, Sizing, Topic, TransportError};

/// The iceoryx2 service type: inter-process, with thread-safe (hence `Send`) ports.
type Svc = ipc_threadsafe::Service;

/// Publishers, nodes and notifiers beyond the members'.
///
/// A non-member that opens one takes no member's place. Subscribers and listeners have no spares
/// (see the module docs).
const SPARE_PORTS: usize = 8;
/// Subscribers that may hold one old sample of a publisher at the same time (see module docs).
const BORROW_SLACK: usize = 32;
/// Samples a subscriber may borrow at once (the transport borrows one at a time).
const SUBSCRIBER_BORROWED: usize = 2;
/// Samples a publisher may loan at once (the transport loans one at a time).
const PUBLISHER_LOANS: usize = 2;
/// iceoryx2's default root directory for non-shm files.
const ICEORYX2_ROOT: &str = "/tmp/iceoryx2";
/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";
/// Start of every file prefix used by hetsearch runs.
const PREFIX_START: &str = "iox2_hs_";

/// The iceoryx2 limits every open of a run's services uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IpcLimits {
    /// `max_publishers` and `max_notifiers` of every service: the members and spares.
    pub ports: usize,
    /// Members of the run: the team and the world.
    pub members: usize,
    /// `max_nodes` of every service (one node per process).
    pub nodes: usize,
    /// Queue length per (publisher, subscriber) connection.
    pub buffer: usize,
    /// Largest payload in bytes.
    pub max_message: usize,
    /// Samples each publisher preallocates in its data segment.
    pub pool_samples: usize,
}

impl IpcLimits {
    /// The limits for a run of `sizing`.
    pub fn from_sizing(sizing: &Sizing) -> Self {
        let ports = sizing.agents.max(1) + SPARE_PORTS;
        let buffer = sizing.per_publisher_backlog.max(1);
        IpcLimits {
            ports,
            members: sizing.agents.max(1) + 1,
            nodes: ports,
            buffer,
            max_message: sizing.max_message.max(1),
            pool_samples: buffer + 2 + sizing.agents.clamp(1, BORROW_SLACK) + PUBLISHER_LOANS,
        }
    }

    /// The `max_subscribers` and `max_listeners` of `topic`'s services.
    ///
    /// Exactly the members that read it (every agent the peers, agent `i` its control, the world
    /// the actions), so no other process can subscribe once they have.
    pub fn readers(&self, topic: Topic) -> usize {
        match topic {
            Topic::Peers => self.members - 1,
            Topic::Control(_) | Topic::Actions => 1,
        }
    }

    /// Upper bound of the data segment bytes one publisher commits.
    ///
    /// It counts payload only; iceoryx2 adds a small header per sample.
    pub fn publisher_segment_bytes(&self) -> usize {
        self.pool_samples * (self.max_message + auth::TRAILER)
    }
}

/// The iceoryx2 file prefix of a run: `iox2_hs_<16 hex digits of FNV-1a(run_id)>_`.
pub fn run_prefix(run_id: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in run_id.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{PREFIX_START}{h:016x}_")
}

fn prefix_config(prefix: &str) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| TransportError::backend("iceoryx2 file prefix", format!("{e:?}")))?;
    // A node going out of scope would scan the run's nodes for dead ones. At the end of a run
    // the agents' nodes go out of scope together, and one that is half torn down (its details
    // removed, its monitor not yet) looks dead without details; iceoryx2 then cleans it up
    // with its global configuration, under another file prefix, and warns. The launcher
    // cleans up dead nodes itself, at start and at the end of a run.
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    Ok(config)
}

/// The domain of run `run_id` on host `host`: what names that host's files of the run.
pub fn host_domain(run_id: &str, host: &str) -> String {
    format!("{run_id}@{host}")
}

/// The iceoryx2 configuration of a run: iceoryx2's defaults with the run's file prefix.
pub fn run_config(run_id: &str) -> Result<Config, TransportError> {
    prefix_config(&run_prefix(run_id))
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::backend("iceoryx2 service name", e))
}

/// A run's topics over iceoryx2 shared memory.
///
/// Cheap to clone; all clones share one iceoryx2 node.
#[derive(Clone)]
pub struct IpcNetwork {
    inner: Arc<IpcInner>,
}

struct IpcInner {
    run_id: String,
    /// Names the run's files: the run id, or a host's domain of it ([`host_domain`]).
    domain: String,
    key: RunKey,
    config: Config,
    sizing: Sizing,
    limits: IpcLimits,
    /// `Node` is `Send` but not `Sync`; endpoint opening is rare, so a mutex is fine.
    node: Mutex<Option<Node<Svc>>>,
}

impl std::fmt::Debug for IpcNetwork {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IpcNetwork")
            .field("run_id", &self.inner.run_id)
            .field("limits", &self.inner.limits)
            .finish_non_exhaustive()
    }
}

impl IpcNetwork {
    /// Opens the node of this process for run `run_id`, whose members hold `key`.
    ///
    /// Services are created by [`IpcNetwork::create_services`] or on first use by whichever process
    /// comes first; every process of the run must pass the same `sizing`.
    pub fn new(run_id: &str, sizing: Sizing, key: RunKey) -> Result<Self, TransportError> {
        Self::in_domain(run_id, run_id, sizing, key)
    }

    /// Like [`IpcNetwork::new`], with the files of `domain` instead of the run id's.
    ///
    /// The services' names and keys are the run's, so frames sealed here verify in the run's
    /// other domains; the files (`/dev/shm`, `/tmp/iceoryx2`) are the domain's, so two domains of
    /// one run on one machine (hosts that are network namespaces) never share a service. The
    /// clean-up functions ([`remove_run_services`], [`run_files`]) take the domain.
    pub fn in_domain(run_id: &str, domain: &str, sizing: Sizing, key: RunKey) -> Result<Self, TransportError> {
        let config = run_config(domain)?;
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| TransportError::backend("create iceoryx2 node", e))?;
        Ok(IpcNetwork {
            inner: Arc::new(IpcInner {
                run_id: run_id.to_owned(),
                domain: domain.to_owned(),
                key,
                config,
                sizing,
                limits: IpcLimits::from_sizing(&sizing),
                node: Mutex::new(Some(node)),
            }),
        })
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.inner.run_id
    }

    /// The sizing this network was opened with.
    pub fn sizing(&self) -> Sizing {
        self.inner.sizing
    }

    /// The iceoryx2 limits derived from the sizing.
    pub fn limits(&self) -> IpcLimits {
        self.inner.limits
    }

    fn open_pubsub(
        &self,
        node: &Node<Svc>,
        topic: Topic,
        create: bool,
    ) -> Result<PubSubFactory<Svc, [u8], ()>, TransportError> {
        let l = &self.inner.limits;
        let builder = node
            .service_builder(&service_name(&topic.service_name(&self.inner.run_id))?)
            .publish_subscribe::<[u8]>()
            .max_publishers(l.ports)
            .max_subscribers(l.readers(topic))
            .max_nodes(l.nodes)
            .subscriber_max_buffer_size(l.buffer)
            .subscriber_max_borrowed_samples(SUBSCRIBER_BORROWED)
            .history_size(0)
            .enable_safe_overflow(true);
        if create {
            builder.create().map_err(|e| {
                TransportError::backend(
                    "create publish-subscribe service (does another process hold the name?)",
                    e,
                )
            })
        } else {
            builder
                .open_or_create()
                .map_err(|e| TransportError::backend("open publish-subscribe service", e))
        }
    }

    fn open_event(&self, node: &Node<Svc>, topic: Topic, create: bool) -> Result<EventFactory, TransportError> {
        let l = &self.inner.limits;
        let name = format!("{}/event", topic.service_name(&self.inner.run_id));
        let builder = node
            .service_builder(&service_name(&name)?)
            .event()
            .max_notifiers(l.ports)
            .max_listeners(l.readers(topic))
            .max_nodes(l.nodes);
        if create {
            builder
                .create()
                .map_err(|e| TransportError::backend("create event service (does another process hold the name?)", e))
        } else {
            builder
                .open_or_create()
                .map_err(|e| TransportError::backend("open event service", e))
        }
    }

    /// Create every service of a team of `agents`, failing if any exists already.
    ///
    /// The launcher calls it before it starts any member, so a run's services are never ones
    /// another process made with its own limits. They live as long as the returned value.
    pub fn create_services(&self, agents: u32) -> Result<Services, TransportError> {
        self.create_topics(
            [Topic::Peers, Topic::Actions]
                .into_iter()
                .chain((0..agents).map(Topic::Control)),
        )
    }

    /// Create the services of `topics`, failing if any exists already (see
    /// [`IpcNetwork::create_services`]).
    pub fn create_topics(&self, topics: impl IntoIterator<Item = Topic>) -> Result<Services, TransportError> {
        let guard = self.inner.node.lock().unwrap_or_else(PoisonError::into_inner);
        let node = guard.as_ref().ok_or(TransportError::Closed)?;
        let mut services = Services { held: Vec::new() };
        for t in topics {
            services
                .held
                .push((self.open_pubsub(node, t, true)?, self.open_event(node, t, true)?));
        }
        owner_only(&run_prefix(&self.inner.domain));
        Ok(services)
    }
}

impl IpcNetwork {
    /// Whether every service of `topics` exists (a host's bridge, or a launcher, created them).
    pub fn topics_exist(&self, topics: &[Topic]) -> Result<bool, TransportError> {
        use iceoryx2::prelude::MessagingPattern;
        use iceoryx2::service::Service as _;
        let fail = |e| TransportError::backend("look up an iceoryx2 service", format!("{e:?}"));
        for t in topics {
            let name = t.service_name(&self.inner.run_id);
            let pubsub = Svc::does_exist(
                &service_name(&name)?,
                &self.inner.config,
                MessagingPattern::PublishSubscribe,
            )
            .map_err(fail)?;
            let event = Svc::does_exist(
                &service_name(&format!("{name}/event"))?,
                &self.inner.config,
                MessagingPattern::Event,
            )
            .map_err(fail)?;
            if !(pubsub && event) {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

/// A run's publish-subscribe service's factory.
type PubSubOf = PubSubFactory<Svc, [u8], ()>;
/// An iceoryx2 event service's factory.
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Svc>;

/// A run's services, held open by the launcher (see [`IpcNetwork::create_services`]).
pub struct Services {
    #[allow(dead_code)] // held, not read: the services live as long as their factories
    held: Vec<(PubSubOf, EventFactory)>,
}

impl std::fmt::Debug for Services {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Services").field("count", &self.held.len()).finish()
    }
}

impl Drop for IpcInner {
    fn drop(&mut self) {
        // Drop the node first, then remove the run's global management segment if no node of
        // the run is left (iceoryx2 keeps that segment forever otherwise).
        let node = self.node.get_mut().unwrap_or_else(PoisonError::into_inner).take();
        drop(node);
        if !any_node_alive(&self.config) {
            // SAFETY: no node of this run's prefix is alive, so no process uses the segment.
            // A process that starts right now recreates it on its next node creation.
            let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(&self.config) };
        }
    }
}

fn any_node_alive(config: &Config) -> bool {
    let mut alive = false;
    let listed = Node::<Svc>::list(config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive = true;
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    // If the nodes cannot be listed, assume someone is alive: never remove what may be in use.
    alive || listed.is_err()
}

impl Network for IpcNetwork {
    type Endpoint = IpcEndpoint;

    fn endpoint(
        &self,
        member: Member,
        publish: Option<Topic>,
        subscribe: Option<Topic>,
    ) -> Result<IpcEndpoint, TransportError> {
        let guard = self.inner.node.lock().unwrap_or_else(PoisonError::into_inner);
        let node = guard.as_ref().ok_or(TransportError::Closed)?;
        let limits = self.inner.limits;

        let sub = match subscribe {
            None => None,
            Some(topic) => {
                let pubsub = self.open_pubsub(node, topic, false)?;
                let event = self.open_event(node, topic, false)?;
                let subscriber = pubsub
                    .subscriber_builder()
                    .buffer_size(limits.buffer)
                    .create()
                    .map_err(|e| {
                        TransportError::backend("create subscriber (is a non-member holding the member's place?)", e)
                    })?;
                let listener = event
                    .listener_builder()
                    .create()
                    .map_err(|e| TransportError::backend("create listener", e))?;
                Some(SubSide {
                    async_fd: None,
                    listener,
                    subscriber,
                    own_publisher: None,
                    max_per_drain: limits.ports * (limits.buffer + 1),
                    key: self.inner.key.topic(&topic.service_name(&self.inner.run_id)),
                    sequences: Sequences::default(),
                    rejected: Rejected::default(),
                })
            }
        };

        let publ = match publish {
            None => None,
            Some(topic) => {
                let pubsub = self.open_pubsub(node, topic, false)?;
                let event = self.open_event(node, topic, false)?;
                let pool = limits.pool_samples;
                let publisher = pubsub
                    .publisher_builder()
                    .initial_max_slice_len(limits.max_message + auth::TRAILER)
                    .allocation_strategy(AllocationStrategy::Static)
                    .max_loaned_samples(PUBLISHER_LOANS)
                    .override_sample_preallocation(move |worst_case| worst_case.min(pool))
                    .create()
                    .map_err(|e| TransportError::backend("create publisher", e))?;
                let notifier = event
                    .notifier_builder()
                    .create()
                    .map_err(|e| TransportError::backend("create notifier", e))?;
                let skip_listener = match (&sub, subscribe == Some(topic)) {
                    (Some(s), true) => Some(s.listener.id()),
                    _ => None,
                };
                Some(PubSide {
                    publisher,
                    notifier,
                    skip_listener,
                    key: self.inner.key.topic(&topic.service_name(&self.inner.run_id)),
                    member,
                    seq: 0,
                    frame: Vec::new(),
                })
            }
        };
        drop(guard);

        let mut sub = sub;
        let origin = member.origin();
        if let (Some(p), Some(s), true) = (&publ, &mut sub, publish == subscribe) {
            s.own_publisher = Some(p.publisher.id().value());
        }
        Ok(IpcEndpoint {
            sub,
            publ,
            origin,
            max_message: limits.max_message,
            _network: self.inner.clone(),
        })
    }
}

struct PubSide {
    publisher: Publisher<Svc, [u8], ()>,
    notifier: Notifier<Svc>,
    /// This endpoint's own listener, when it subscribes to the topic it publishes on.
    skip_listener: Option<iceoryx2::identifiers::UniqueListenerId>,
    /// The topic's key, which seals every frame.
    key: TopicKey,
    /// Who this endpoint speaks for.
    member: Member,
    /// The sequence number of the last frame sent.
    seq: u64,
    /// Reused: the frame being sealed.
    frame: Vec<u8>,
}

struct SubSide {
    /// Declared before `listener`: the fd must leave tokio's reactor before iceoryx2 closes it.
    async_fd: Option<(tokio::runtime::Id, AsyncFd<ListenerFd>)>,
    listener: Listener<Svc>,
    subscriber: Subscriber<Svc, [u8], ()>,
    /// Raw id of this endpoint's own publisher on the same topic; its samples are skipped.
    own_publisher: Option<u128>,
    /// Bound on messages per drain call, so that drain returns even under a constant stream.
    max_per_drain: usize,
    /// The topic's key, which every frame must verify with.
    key: TopicKey,
    /// Each member's last sequence number taken in.
    sequences: Sequences,
    /// What was refused since [`Endpoint::take_rejected`] last asked.
    rejected: Rejected,
}

/// The listener's file descriptor, borrowed (iceoryx2 owns and closes it).
struct ListenerFd(RawFd);

impl AsRawFd for ListenerFd {
    fn as_raw_fd(&self) -> RawFd {
        self.0
    }
}

impl SubSide {
    /// Consumes pending wake-ups without blocking.
    fn consume_events(&self) -> Result<(), TransportError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(|e| TransportError::backend("consume iceoryx2 events", format!("{e:?}")))
    }

    /// The listener fd registered with the current tokio runtime's reactor.
    ///
    /// The registration is redone when the endpoint is awaited under another runtime than before: a
    /// registration belongs to one reactor, and a reactor that is no longer driven never wakes
    /// anybody.
    fn async_fd(&mut self) -> Result<&AsyncFd<ListenerFd>, TransportError> {
        // `register_with_interest` panics outside a tokio runtime; report it instead.
        let runtime = tokio::runtime::Handle::try_current()
            .map_err(|e| TransportError::backend("readable() needs a tokio runtime", e))?
            .id();
        if matches!(&self.async_fd, Some((id, _)) if *id != runtime) {
            self.async_fd = None;
        }
        match &mut self.async_fd {
            Some((_, fd)) => Ok(fd),
            slot @ None => {
                // SAFETY: only the number is read; the listener owns the fd.
                let raw = unsafe { self.listener.file_descriptor().native_handle() };
                // SAFETY: the fd is open and stays the same open file for the whole life of the
                // `AsyncFd`: the listener owning it is declared after `async_fd` in `SubSide`,
                // so it is dropped (and closes the fd) only after the `AsyncFd` deregistered.
                let fd = unsafe { AsyncFd::register_with_interest(ListenerFd(raw), Interest::READABLE) }
                    .map_err(|e| TransportError::backend("register listener fd with tokio", e))?;
                Ok(&slot.insert((runtime, fd)).1)
            }
        }
    }
}

/// An endpoint of an [`IpcNetwork`].
///
/// Dropping it removes its ports; the last port of a service removes the service.
pub struct IpcEndpoint {
    sub: Option<SubSide>,
    publ: Option<PubSide>,
    origin: Origin,
    max_message: usize,
    /// Keeps the node alive (and the global segment in place) while this endpoint exists.
    _network: Arc<IpcInner>,
}

impl std::fmt::Debug for IpcEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IpcEndpoint")
            .field("origin", &self.origin)
            .field("publishes", &self.publ.is_some())
            .field("subscribes", &self.sub.is_some())
            .finish()
    }
}

impl PubSide {
    /// Send `frame` (sealed) and wake the subscribers.
    fn send(&mut self, frame: Option<&[u8]>) -> Result<(), TransportError> {
        let frame = frame.unwrap_or(&self.frame);
        let sample = self.publisher.loan_slice_uninit(frame.len()).map_err(|e| {
            TransportError::backend(
                "loan shared-memory sample (every sample of the publisher's pool is held by its subscribers)",
                e,
            )
        })?;
        sample
            .write_from_slice(frame)
            .send()
            .map_err(|e| TransportError::backend("send sample", e))?;
        let p = self;
        // Wake the subscribers. A failed wake-up does not undo the send: the sample is queued and
        // the next wake-up (or a drain) finds it.
        match p.skip_listener {
            None => {
                if let Err(e) = p.notifier.notify() {
                    tracing::debug!("iceoryx2 notify failed: {e}");
                }
            }
            Some(own) => p.notifier.for_each_listener(|listener, details| {
                if details.listener_id != own {
                    if let Err(e) = listener.notify() {
                        tracing::debug!("iceoryx2 notify failed: {e}");
                    }
                }
                CallbackProgression::Continue
            }),
        }
        Ok(())
    }
}

impl IpcEndpoint {
    /// Publish a frame another member sealed, as it is (a bridge forwarding it from another
    /// host). The caller has verified it; receivers verify it again.
    pub fn publish_frame(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        TransportError::check_size(frame.len(), self.max_message + auth::TRAILER)?;
        let p = self.publ.as_mut().ok_or(TransportError::NotOpened("publisher"))?;
        p.send(Some(frame))
    }

    /// Hand every verified, fresh frame to `f` with its origin and sequence number.
    ///
    /// Like [`Endpoint::drain`], but with the whole frame, to forward as it is.
    pub fn drain_frames(&mut self, f: &mut dyn FnMut(Origin, u64, &[u8])) -> Result<usize, TransportError> {
        self.drain_opened(&mut |frame, opened| f(opened.origin, opened.seq, frame))
    }

    fn drain_opened(&mut self, f: &mut dyn FnMut(&[u8], auth::Opened<'_>)) -> Result<usize, TransportError> {
        let s = self.sub.as_mut().ok_or(TransportError::NotOpened("subscriber"))?;
        let mut handed = 0;
        // iceoryx2 hands out the first connection's samples while it has any, so a publisher
        // that floods would keep a drain from the members' samples behind it. A refused sample is
        // held to the end of the drain instead of let go: once a connection's borrow limit is
        // held, iceoryx2 passes it over, and the members' connections are drained in full.
        let mut held = Vec::new();
        for _ in 0..s.max_per_drain {
            let sample = match s.subscriber.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) | Err(ReceiveError::ExceedsMaxBorrows) => break,
                Err(e) => return Err(TransportError::backend("receive sample", e)),
            };
            if Some(sample.origin().value()) == s.own_publisher {
                continue;
            }
            let Some(frame) = s.key.open(sample.payload()) else {
                s.rejected.unauthenticated += 1;
                held.push(sample);
                continue;
            };
            match s.sequences.admit(frame.origin, frame.seq) {
                Admit::Replayed => {
                    s.rejected.replayed += 1;
                    held.push(sample);
                    continue;
                }
                Admit::Fresh { missed } => s.rejected.evicted += missed,
            }
            f(sample.payload(), frame);
            handed += 1;
        }
        Ok(handed)
    }
}

impl Endpoint for IpcEndpoint {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        TransportError::check_size(bytes.len(), self.max_message)?;
        let p = self.publ.as_mut().ok_or(TransportError::NotOpened("publisher"))?;
        p.seq += 1;
        p.frame.resize(bytes.len() + auth::TRAILER, 0);
        p.key.seal_into(bytes, p.member, p.seq, &mut p.frame);
        p.send(None)
    }

    fn drain(&mut self, f: &mut dyn FnMut(Message<'_>)) -> Result<usize, TransportError> {
        self.drain_opened(&mut |_, opened| {
            f(Message {
                origin: opened.origin,
                bytes: opened.bytes,
            })
        })
    }

    async fn readable(&mut self) -> Result<(), TransportError> {
        let s = self.sub.as_mut().ok_or(TransportError::NotOpened("subscriber"))?;
        loop {
            // Consume wake-ups first, then look: a publish after the look notifies a listener
            // whose wake-up state is idle, which makes the fd readable.
            s.consume_events()?;
            let has = s
                .subscriber
                .has_samples()
                .map_err(|e| TransportError::backend("check for samples", e))?;
            if has {
                return Ok(());
            }
            let fd = s.async_fd()?;
            let mut guard = fd
                .readable()
                .await
                .map_err(|e| TransportError::backend("await listener fd", e))?;
            guard.clear_ready();
        }
    }

    fn origin(&self) -> Origin {
        self.origin
    }

    fn take_rejected(&mut self) -> Rejected {
        self.sub
            .as_mut()
            .map(|s| std::mem::take(&mut s.rejected))
            .unwrap_or_default()
    }
}

/// Removes the stale resources of every dead iceoryx2 node, e.g. after a `kill -9`.
///
/// The nodes are those of any hetsearch run and of the default iceoryx2 prefix. Meant to be called
/// by a launcher at start. Returns how many dead nodes were cleaned up.
pub fn cleanup_dead_nodes() -> usize {
    let mut prefixes: BTreeSet<String> = run_prefixes_on_disk();
    prefixes.insert("iox2_".to_owned());
    prefixes
        .iter()
        .filter_map(|p| prefix_config(p).ok())
        .map(|c| cleanup_dead_nodes_of(&c))
        .sum()
}

/// Removes the stale resources of the dead iceoryx2 nodes of run `run_id`.
///
/// Returns how many dead nodes were cleaned up.
pub fn cleanup_dead_nodes_of_run(run_id: &str) -> Result<usize, TransportError> {
    Ok(cleanup_dead_nodes_of(&run_config(run_id)?))
}

fn cleanup_dead_nodes_of(config: &Config) -> usize {
    let mut dead = Vec::new();
    let _ = Node::<Svc>::list(config, |state| {
        // A dead node without details is half torn down (or half created): iceoryx2 would
        // clean it up with its global configuration, not this one. Its files go with the run's.
        match state {
            NodeState::Dead(view) if view.details().is_some() => dead.push(view),
            _ => {}
        }
        CallbackProgression::Continue
    });
    dead.into_iter()
        .filter(|view| {
            let id = *view.id();
            match view.clone().try_remove_stale_resources() {
                Ok(()) => true,
                // Another process of the run (a peer, or the launcher) got there first.
                Err(
                    NodeCleanupFailure::ResourcesAlreadyCleanedUp
                    | NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode,
                ) => false,
                Err(e) => {
                    tracing::warn!("cannot clean up dead iceoryx2 node {id:?}: {e:?}");
                    false
                }
            }
        })
        .count()
}

/// Removes everything run `run_id` left in `/dev/shm` and `/tmp/iceoryx2`.
///
/// For a launcher after a run, it removes dead nodes' resources, services and the global management
/// segment. Refuses (returns `Err`) while a node of the run is still alive. Returns how many files
/// were removed.
pub fn remove_run_services(run_id: &str) -> Result<usize, TransportError> {
    let config = run_config(run_id)?;
    cleanup_dead_nodes_of(&config);
    if any_node_alive(&config) {
        return Err(TransportError::backend(
            "remove run services",
            format!("a node of run {run_id:?} is still alive"),
        ));
    }
    Ok(run_files_with_prefix(&run_prefix(run_id))
        .into_iter()
        .filter(|f| std::fs::remove_file(f).is_ok())
        .count())
}

/// Removes every file of every hetsearch run none of whose nodes is alive.
///
/// Those are runs whose processes were all killed; their dead nodes are cleaned up first. For
/// launchers and CI hygiene; runs with a live node are left alone. Returns how many files were
/// removed.
pub fn remove_dead_runs() -> usize {
    let mut removed = 0;
    for prefix in run_prefixes_on_disk() {
        let Ok(config) = prefix_config(&prefix) else {
            continue;
        };
        cleanup_dead_nodes_of(&config);
        let files = run_files_with_prefix(&prefix);
        // Files only seconds old belong to a run still starting up in another process, whose
        // node may not be registered yet: leave them.
        if any_node_alive(&config) || recently_created(&files) {
            continue;
        }
        removed += files.into_iter().filter(|f| std::fs::remove_file(f).is_ok()).count();
    }
    removed
}

/// Whether the oldest of `files` was modified less than two seconds ago.
fn recently_created(files: &[PathBuf]) -> bool {
    let oldest = files
        .iter()
        .filter_map(|f| std::fs::metadata(f).and_then(|m| m.modified()).ok())
        .min();
    oldest.is_some_and(|t| t.elapsed().map_or(true, |age| age < std::time::Duration::from_secs(2)))
}

/// Takes group and other permissions off the run's files that have them.
///
/// iceoryx2 makes its per-prefix node counter (the global management segment) readable and writable
/// by all.
fn owner_only(prefix: &str) {
    use std::os::unix::fs::PermissionsExt as _;
    for f in run_files_with_prefix(prefix) {
        if let Ok(m) = std::fs::metadata(&f) {
            let mode = m.permissions().mode();
            if mode & 0o077 != 0 {
                if let Err(e) = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(mode & 0o700)) {
                    tracing::warn!("cannot make {} its owner's only: {e}", f.display());
                }
            }
        }
    }
}

/// Every file of run `run_id` in `/dev/shm` and under `/tmp/iceoryx2` (for tests and launchers).
pub fn run_files(run_id: &str) -> Vec<PathBuf> {
    run_files_with_prefix(&run_prefix(run_id))
}

fn run_files_with_prefix(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    collect_files(StdPath::new(SHM_DIR), prefix, false, &mut out);
    collect_files(StdPath::new(ICEORYX2_ROOT), prefix, true, &mut out);
    out
}

fn collect_files(dir: &StdPath, prefix: &str, recurse: bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let is_dir = entry.file_type().map(|t| t.is_dir()).unwrap_or(false);
        if is_dir {
            if recurse {
                collect_files(&path, prefix, recurse, out);
            }
        } else if entry.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
}

/// Distinct hetsearch run prefixes found among the files on disk.
fn run_prefixes_on_disk() -> BTreeSet<String> {
    let mut files = Vec::new();
    collect_files(StdPath::new(SHM_DIR), PREFIX_START, false, &mut files);
    collect_files(StdPath::new(ICEORYX2_ROOT), PREFIX_START, true, &mut files);
    files
        .iter()
        .filter_map(|p| p.file_name())
        .filter_map(|n| {
            let n = n.to_string_lossy();
            let len = PREFIX_START.len() + 17; // 16 hex digits and '_'
            n.get(..len).map(str::to_owned)
        })
        .filter(|p| p.ends_with('_'))
        .collect()
}

/// Raises this process's soft limit of open files to the hard limit and returns the new soft limit.
///
/// iceoryx2 keeps a file descriptor per connection, so a process holding many endpoints of a large
/// team (or a test opening a team in one process) needs more than the usual 1,024.
pub fn raise_fd_limit() -> std::io::Result<u64> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid, writable rlimit.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    if lim.rlim_cur < lim.rlim_max {
        lim.rlim_cur = lim.rlim_max;
        // SAFETY: `lim` is a valid rlimit.
        if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &lim) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(lim.rlim_cur)
}

#[cfg(test)]
mod tests;
