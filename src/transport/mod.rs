//! Publish/subscribe transports and the link model.
//!
//! A [`Network`] opens [`Endpoint`]s on named [`Topic`]s of one run. An endpoint publishes bytes
//! on at most one topic and receives what was published on at most one other; it never blocks on
//! publish, hands received bytes to a callback without copying ([`Endpoint::drain`]), and can be
//! awaited until something may be drained ([`Endpoint::readable`]).
//!
//! Two networks implement the trait: [`local::LocalNetwork`] (in one process; agents as tokio
//! tasks) and [`ipc::IpcNetwork`] (iceoryx2 shared memory; agents as OS processes). One
//! conformance suite (`tests/transport_conformance.rs`) runs against both.
//!
//! The [`link`] model (loss, burst loss, delay, jitter, range, bandwidth) is applied by the
//! receiver after decoding, so it is the same whatever carried the bytes.

pub mod ipc;
pub mod link;
pub mod local;

use std::future::Future;

/// A named stream of messages within one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Agent-to-agent traffic: observations and consensus messages. Every agent publishes and
    /// subscribes.
    Peers,
    /// World-to-agent control for one agent: measurements, stop. The world publishes, agent `i`
    /// subscribes.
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
    /// A backend failure with context.
    pub fn backend(context: &'static str, detail: impl std::fmt::Display) -> Self {
        TransportError::Backend {
            context,
            detail: detail.to_string(),
        }
    }
}

/// Who published a received message, as the transport knows it. This is the transport's identity
/// of the publishing endpoint, not a claim made inside the message; receivers use it to detect
/// forged sender ids.
pub type Origin = u64;

pub use crate::wire::HEAD;

/// A place beside a received message for what its receivers make of its bytes alone, handed
/// with the message by [`Endpoint::drain_heads`].
///
/// A transport that keeps one copy of a message for all its subscribers (the local one) hands
/// them all the same place, so the first receiver's work serves the others; any other hands an
/// empty one with each message. What a receiver keeps there must be a function of the bytes and
/// the run alone (the same whoever made it), so that what any receiver does with a message is
/// the same whether it found the place empty or filled.
pub type Memo = std::sync::OnceLock<Box<dyn std::any::Any + Send + Sync>>;

/// What [`Endpoint::drain_heads`] hands each message to: `(origin, head, bytes, memo)`.
pub type HeadsFn<'a> = dyn FnMut(Origin, &[u8], &[u8], &Memo) + 'a;

/// Most messages in one [`Block`].
pub const BLOCK: usize = 128;

/// A run of at most [`BLOCK`] consecutive messages of one topic, as a transport that keeps them
/// together (the local one, in its log's segments) hands them by [`Endpoint::drain_blocks`].
pub trait Block {
    /// How many messages, at most [`BLOCK`].
    fn len(&self) -> usize;

    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Message `i` (below [`Block::len`]): `(origin, head, bytes, memo)`, as
    /// [`Endpoint::drain_heads`] hands one.
    fn get(&self, i: usize) -> Option<(Origin, &[u8], &[u8], &Memo)>;

    /// A place beside the block for what its receivers make of all its messages together, on
    /// the same terms as each message's [`Memo`]: a function of the messages (their bytes and
    /// origins) and the run alone, the same whoever made it.
    fn memo(&self) -> &Memo;
}

/// What [`Endpoint::drain_blocks`] hands over.
pub enum Drained<'a> {
    /// One message: `(origin, head, bytes, memo)`, as [`Endpoint::drain_heads`] hands it.
    One(Origin, &'a [u8], &'a [u8], &'a Memo),
    /// Every message of the block whose origin is not the second field.
    Block(&'a dyn Block, Origin),
}

/// What [`Endpoint::drain_blocks`] hands to.
pub type BlocksFn<'a> = dyn FnMut(Drained<'_>) + 'a;

/// One side of a run's pub/sub: publishes on one topic, receives on another.
pub trait Endpoint: Send + 'static {
    /// Publish `bytes` to every current subscriber of the publishing topic. Never blocks.
    fn publish(&mut self, bytes: &[u8]) -> Result<(), TransportError>;

    /// Hand every message that has arrived to `f` (origin, bytes), oldest first per publisher.
    /// Never blocks. Returns how many messages were handed over.
    fn drain(&mut self, f: &mut dyn FnMut(Origin, &[u8])) -> Result<usize, TransportError>;

    /// [`Endpoint::drain`], handing each message's start beside the whole, and its [`Memo`]:
    /// `f(origin, head, bytes, memo)`, where `head` is `bytes[..bytes.len().min(HEAD)]`. A
    /// receiver that can decide on a message's start alone (a header out of radio range) reads
    /// only `head`; a transport that keeps each message's start apart from its body (the local
    /// one, beside its log's entries) then never has the body's memory touched. Handing out the
    /// same messages as `drain`.
    fn drain_heads(&mut self, f: &mut HeadsFn<'_>) -> Result<usize, TransportError> {
        self.drain(&mut |origin, bytes| f(origin, &bytes[..bytes.len().min(HEAD)], bytes, &Memo::new()))
    }

    /// [`Endpoint::drain_heads`], handing a run of consecutive messages as one [`Block`] where
    /// the transport keeps them together: `f(Drained::One(..))` per message, or
    /// `f(Drained::Block(block, skip))` for every message of `block` whose origin is not `skip`
    /// (the endpoint's own, which it never receives), in order. Handing out the same messages,
    /// in the same order, as `drain_heads`. A receiver that decides on many messages at once
    /// (a radio range that rules out most of a block) does so once per block, with what it keeps
    /// in the block's [`Block::memo`], instead of once per message.
    fn drain_blocks(&mut self, f: &mut BlocksFn<'_>) -> Result<usize, TransportError> {
        self.drain_heads(&mut |origin, head, bytes, memo| f(Drained::One(origin, head, bytes, memo)))
    }

    /// Wait until a message may be ready to drain. Spurious wake-ups are allowed; waiting never
    /// busy-polls.
    fn readable(&mut self) -> impl Future<Output = Result<(), TransportError>> + Send;

    /// This endpoint's own origin id, as receivers see it.
    fn origin(&self) -> Origin;
}

/// A run's set of topics, from which endpoints are opened.
pub trait Network: Send + Sync + 'static {
    /// The endpoint type.
    type Endpoint: Endpoint;

    /// Open an endpoint publishing on `publish` and subscribed to `subscribe` (either optional).
    fn endpoint(&self, publish: Option<Topic>, subscribe: Option<Topic>) -> Result<Self::Endpoint, TransportError>;
}
