//! Publish/subscribe transports and the link model.
//!
//! A [`Network`] opens [`Endpoint`]s on named [`Topic`]s of one run. An endpoint publishes bytes
//! on at most one topic and receives what was published on at most one other; it never blocks on
//! publish, hands received bytes to a callback without copying ([`Endpoint::drain`]), and can be
//! awaited until something may be drained ([`Endpoint::readable`]).
//!
//! Three networks implement the traits: `local::LocalNetwork` (in one process; agents as tokio
//! tasks), `ipc::IpcNetwork` (iceoryx2 shared memory; agents as OS processes) and, with the
//! `zenoh` feature, `zenoh::ZenohNetwork` (between hosts). One conformance suite
//! (`tests/transport_conformance.rs`) runs against all three. A new transport
//! implements [`Network::endpoint`] and the four methods of [`Endpoint`] — publish, drain, wait,
//! say who it is — and passes that suite; nothing else in the crate asks more of it. A transport
//! between processes also vouches for who published each message (see [`Origin`]), and reports
//! what it refused through [`Endpoint::take_rejected`]; [`auth`] has the frames and keys for it.
//!
//! What makes tasks mode fast stays with the in-process transport, as its own API: one copy of a
//! message for all its subscribers, with places beside it that the receivers fill once for all
//! (typed by [`local::Slots`]), and whole log segments handed at once
//! ([`local::LocalEndpoint::drain_segments`]).
//!
//! The [`link`] model (loss, burst loss, delay, jitter, range, bandwidth) is applied by the
//! receiver after decoding, so it is the same whatever carried the bytes.

pub mod auth;
pub mod ipc;
pub mod link;
pub mod local;
#[cfg(feature = "zenoh")]
pub mod zenoh;

use std::future::Future;

use crate::wire::{DropCause, DropCounts};

/// A named stream of messages within one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Agent-to-agent traffic: observations and consensus messages.
    ///
    /// Every agent publishes and subscribes.
    Peers,
    /// World-to-agent control for one agent: measurements, stop.
    ///
    /// The world publishes, agent `i` subscribes.
    Control(u32),
    /// Agent-to-world actions: moves, marks, reports. Every agent publishes, the world subscribes.
    Actions,
}

impl Topic {
    /// The topic's name under a run, e.g. `hetsearch/<run>/peers`.
    pub fn service_name(&self, run_id: &str) -> String {
        match self {
            Topic::Peers => format!("hetsearch/{run_id}/peers"),
            Topic::Control(i) => format!("hetsearch/{run_id}/control/{i}"),
            Topic::Actions => format!("hetsearch/{run_id}/actions"),
        }
    }
}

/// How large a run's topics must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sizing {
    /// Number of agents in the team (publishers and subscribers of [`Topic::Peers`]).
    pub agents: usize,
    /// Largest message, in bytes, any endpoint may publish.
    pub max_message: usize,
    /// Messages one subscriber must be able to hold between two drains (per publisher).
    pub per_publisher_backlog: usize,
}

/// Errors of a transport.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A message larger than the topic allows.
    #[error("message of {size} bytes exceeds the limit of {limit} bytes")]
    TooLarge {
        /// The message's size.
        size: usize,
        /// The topic's limit.
        limit: usize,
    },
    /// Every subscriber of the topic has gone, or the network was closed.
    #[error("transport closed")]
    Closed,
    /// The endpoint was opened without a publisher or a subscriber for this operation.
    #[error("endpoint has no {0}")]
    NotOpened(&'static str),
    /// The underlying transport failed.
    #[error("{context}: {detail}")]
    Backend {
        /// What was being done.
        context: &'static str,
        /// The backend's message.
        detail: String,
    },
}

impl TransportError {
    /// `TooLarge` when `size` bytes exceed `limit`.
    pub fn check_size(size: usize, limit: usize) -> Result<(), TransportError> {
        if size > limit {
            Err(TransportError::TooLarge { size, limit })
        } else {
            Ok(())
        }
    }

    /// A backend failure with context.
    pub fn backend(context: &'static str, detail: impl std::fmt::Display) -> Self {
        TransportError::Backend {
            context,
            detail: detail.to_string(),
        }
    }
}

/// Who published a received message: the [`Member`] the transport vouches for.
///
/// The number is the one [`Member::origin`] gives that member. It is the transport's knowledge of
/// the publisher (the in-process transport's own bookkeeping, a verified MAC between processes),
/// never a claim read from the message; receivers accept a sender id only from its own member's
/// origin.
pub type Origin = u64;

/// A member of a run: the world (the launcher) or one agent. Every endpoint is opened for one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Member {
    /// The world: the only publisher of control messages, the only reader of actions.
    World,
    /// Agent `i` of the team.
    Agent(u32),
}

impl Member {
    /// The member's [`Origin`]: [`WORLD`] for the world, one more than its id for an agent.
    ///
    /// Origins are small and dense, so receivers index by them.
    pub const fn origin(self) -> Origin {
        match self {
            Member::World => WORLD,
            Member::Agent(i) => i as Origin + 1,
        }
    }
}

/// The world's [`Origin`].
pub const WORLD: Origin = 0;

/// What a transport dropped before handing messages over, since it was last asked.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejected {
    /// Bytes that did not verify as a member's: no key, a wrong key, altered, another topic's.
    pub unauthenticated: u64,
    /// A member's frame again, or an older one: a replay.
    pub replayed: u64,
    /// A member's frames that never arrived: the transport evicted them from a full queue.
    pub evicted: u64,
}

impl Rejected {
    /// Add these to a receiver's drops, each under its own cause.
    pub fn count_into(self, drops: &mut DropCounts) {
        drops.add(DropCause::Unauthenticated, self.unauthenticated);
        drops.add(DropCause::Replayed, self.replayed);
        drops.add(DropCause::Evicted, self.evicted);
    }
}

/// A received message, as [`Endpoint::drain`] hands it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Message<'a> {
    /// Who published it.
    pub origin: Origin,
    /// Its bytes, as published.
    pub bytes: &'a [u8],
}

/// One side of a run's pub/sub: publishes on one topic, receives on another.
pub trait Endpoint: Send + 'static {
    /// Publish `bytes` to every current subscriber of the publishing topic. Never blocks.
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError>;

    /// Hand every message that has arrived to `f`, oldest first per publisher.
    ///
    /// Never blocks. Returns how many messages were handed over.
    fn drain(&mut self, f: &mut dyn FnMut(Message<'_>)) -> Result<usize, TransportError>;

    /// Wait until a message may be ready to drain.
    ///
    /// Spurious wake-ups are allowed; waiting never busy-polls.
    fn readable(&mut self) -> impl Future<Output = Result<(), TransportError>> + Send;

    /// This endpoint's own origin id, as receivers see it.
    fn origin(&self) -> Origin;

    /// What the transport dropped before [`Endpoint::drain`] handed messages over.
    ///
    /// It covers the time since the last call. A transport that carries messages only inside one
    /// process, where nothing can be forged, replayed or evicted, keeps the default: nothing.
    fn take_rejected(&mut self) -> Rejected {
        Rejected::default()
    }
}

/// A run's set of topics, from which endpoints are opened.
pub trait Network: Send + Sync + 'static {
    /// The endpoint type.
    type Endpoint: Endpoint;

    /// Open an endpoint of `member`, publishing on `publish` and subscribed to `subscribe`.
    ///
    /// Either is optional. What it publishes reaches receivers with `member`'s origin. A member
    /// publishes on a topic through at most one endpoint.
    fn endpoint(
        &self,
        member: Member,
        publish: Option<Topic>,
        subscribe: Option<Topic>,
    ) -> Result<Self::Endpoint, TransportError>;
}
