//! The agent: a synchronous, deterministic core and a thin async loop that moves bytes.
//!
//! - [`step`](Agent::step) — the core: an [`Agent`] fuses its own measurement and what peers
//!   sent, refreshes its predicted and responsible maps, asks its policy for a move, and emits
//!   its observation for the peers, from its own state only (`step.rs`).
//! - [`Mailbox`] — the receive side in front of it: every received byte string is decoded,
//!   validated and bound to the publisher it came from, then the link model decides whether and
//!   when it is delivered; duplicates are dropped; every outcome is counted (`mailbox.rs`).
//! - [`Intake`] — how the actor loop hands a peer endpoint's messages to the mailbox: one by one
//!   from any transport ([`EachMessage`]), or a log segment at a time from the in-process one
//!   ([`BySegment`]) (`intake.rs`).
//! - [`run_agent`] — the actor loop over a transport's endpoints, the only async code here; it
//!   runs in tasks or in processes alike (`actor.rs`).

mod actor;
mod gain;
mod intake;
mod mailbox;
mod step;
mod summary;

pub use actor::{run_agent, Command, Decision, Pilot};
pub use intake::{BySegment, EachMessage, Intake};
pub use mailbox::{Incoming, Mailbox, PeerSlots, SharedParse};
pub use step::{Agent, Sensed, StepOutput};

use crate::policy;
use crate::transport::TransportError;
use crate::wire;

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
    /// The pilot of a piloted agent went away.
    #[error("the pilot went away")]
    PilotGone,
}

#[cfg(test)]
mod tests;
