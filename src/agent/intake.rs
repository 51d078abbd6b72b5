//! How an agent's actor loop takes in what its peer endpoint received.
//!
//! That is an [`Intake`], chosen by the runtime with the transport.
//!
//! Any transport's endpoint hands its messages one by one ([`EachMessage`]). The in-process one
//! can do more, and [`BySegment`] uses it: each message comes with the place its receivers
//! share its parse in, and each full segment of its log comes whole, so that a receiver with a
//! radio range counts most of it out of reach at once (see [`crate::reach`]). Both take in the
//! same messages in the same order, and leave the mailbox in the same state.

use super::mailbox::{Mailbox, PeerSlots};
use crate::consensus::SeqSet;
use crate::transport::local::{Drained, LocalEndpoint};
use crate::transport::{Endpoint, TransportError};

/// A way of taking in what a peer endpoint of type `P` received.
pub trait Intake<P>: Send {
    /// Drain `peers` into `mailbox` at tick `now`, with what the agent has fused, if given.
    ///
    /// See [`Mailbox::receive`]. Returns how many messages were taken in.
    fn take_in(
        &mut self,
        peers: &mut P,
        mailbox: &mut Mailbox,
        now: u64,
        fused: Option<&SeqSet>,
    ) -> Result<usize, TransportError>;
}

/// Every message on its own, through [`Endpoint::drain`]: for any transport.
#[derive(Debug, Clone, Copy, Default)]
pub struct EachMessage;

impl<P: Endpoint> Intake<P> for EachMessage {
    fn take_in(
        &mut self,
        peers: &mut P,
        mailbox: &mut Mailbox,
        now: u64,
        fused: Option<&SeqSet>,
    ) -> Result<usize, TransportError> {
        peers.drain(&mut |m| mailbox.receive(m.into(), now, fused))
    }
}

/// Whole segments where the in-process log hands them, else each message with its shared parse.
///
/// Both come through [`LocalEndpoint::drain_segments`].
#[derive(Debug, Clone, Copy, Default)]
pub struct BySegment;

impl Intake<LocalEndpoint<PeerSlots>> for BySegment {
    fn take_in(
        &mut self,
        peers: &mut LocalEndpoint<PeerSlots>,
        mailbox: &mut Mailbox,
        now: u64,
        fused: Option<&SeqSet>,
    ) -> Result<usize, TransportError> {
        peers.drain_segments(|d| match d {
            Drained::One(e) => mailbox.receive(e.into(), now, fused),
            Drained::Segment(s) => mailbox.receive_segment(&s, now, fused),
        })
    }
}
