//! How a receiver takes a peer message in: its header first, then its body, once per copy.
//!
//! [`peek_header`] reads and checks a message's header alone, enough to drop what the link will
//! not carry. A [`Parsed`] message holds what its bytes say, read once and shared by every
//! receiver of the same bytes; [`accept`] checks it against one receiver. [`receive_peer`] is
//! both for a receiver on its own: the outcome of [`decode_peer`] and then [`validate_peer`], but
//! for what a receiver would throw away anyway.

use std::sync::{Arc, OnceLock};

use super::counters::DropCause;
use super::digest::{records_valid, search, VersionVector};
use super::messages::{Header, PeerBody, PeerMessage, MAX_REPAIR};
use super::peer::{decode_peer, index_matches, Reader, DIGEST, HEAD, REPAIR, REPAIR_COVER};
use super::validate::{validate_body, validate_facts, validate_header, validate_peer, ObsFacts};
use super::{MAX_MESSAGE, VERSION};
use crate::config::Scenario;
use crate::sensor::Observation;

/// Decode and check the header at the front of a peer message, without its body.
///
/// The checks are [`validate_peer`]'s of the header: enough to drop a message the link will not
/// carry without paying for its body. `head` is a prefix of `bytes` (a transport's copy of the
/// message's start, as the local transport keeps one beside each entry): the header is read from
/// it, and from `bytes` only when it does not fit in `head`, so the result is the same for any
/// prefix.
pub fn peek_header(head: &[u8], bytes: &[u8], scenario: &Scenario, me: u32, tick: u64) -> Result<Header, DropCause> {
    let h = header_of(head, bytes)?;
    validate_header(&h, scenario, me, tick)?;
    Ok(h)
}

/// The header [`peek_header`] reads, if it is of this protocol's version.
///
/// It is what [`peek_header`] decides about the message apart from its checks of the sender,
/// tick and position.
pub fn versioned_header(head: &[u8], bytes: &[u8]) -> Option<Header> {
    header_of(head, bytes).ok().filter(|h| h.version == VERSION)
}

/// [`peek_header`] but for its checks against the receiver.
fn header_of(head: &[u8], bytes: &[u8]) -> Result<Header, DropCause> {
    debug_assert!(bytes.starts_with(head));
    if bytes.len() > MAX_MESSAGE {
        return Err(DropCause::Oversized);
    }
    read_header(head)
        .or_else(|| {
            if head.len() < bytes.len() {
                read_header(bytes)
            } else {
                None
            }
        })
        .ok_or(DropCause::Malformed)
}

/// The [`Header`] at the front of `bytes`, if it reads.
///
/// A large team with a finite radio range peeks at every message it receives, so this is
/// inlined into its callers.
#[inline(always)]
fn read_header(bytes: &[u8]) -> Option<Header> {
    Reader::new(bytes).header().ok()
}

/// A peer message as a receiver takes it in: [`decode_peer`] and then [`validate_peer`].
///
/// The outcome is theirs for every input (the same drop cause first), except that
///
/// * a digest keeps only the receiver's own record, the one it reads;
/// * a repair leaves out the sender's own observations the receiver already has (`known(agent,
///   number)`), which fusing would skip. They are still checked as
///   [`validate_observation`](super::validate_observation) checks them; an observation of
///   another agent than the sender is always kept, so a forged repair still shows;
/// * a repair whose index lists only observations the receiver has of its sender, at most
///   [`MAX_REPAIR`] of them, is an empty repair once its header checks out: the rest of it is
///   not read, so a flaw there goes unseen by that receiver (and never reaches its belief); a
///   receiver that lacks one of them reads and checks it all.
///
/// It is [`accept`] of the message's [`Parsed`] form.
pub fn receive_peer(
    bytes: &[u8],
    scenario: &Scenario,
    me: u32,
    tick: u64,
    known: &dyn Fn(u32, u64) -> bool,
) -> Result<PeerMessage, DropCause> {
    let head = &bytes[..bytes.len().min(HEAD)];
    accept(&Parsed::new(head, bytes), bytes, scenario, me, tick, known)
}

/// What a receiver reads of a peer message from its bytes alone, shared by all its receivers.
///
/// Nothing of the receiver's own (who it is, its tick, what it has fused) goes into it, so it is
/// the same for every receiver of the same bytes. The local transport hands every subscriber
/// of a message the same slot to keep it (`transport::local::Slots::Message`): a message that all the
/// peers in range take in is then parsed once instead of by each, and each receiver only checks
/// it against itself ([`accept`]). The agents make it only once a message has passed its
/// header's checks and the range (most receivers drop a message on its header, read from the
/// transport's copy of its start), so its header and its body's shape are read by the first
/// receiver in range, and its body when that receiver first needs it.
pub struct Parsed {
    /// The header, as [`peek_header`] reads it, before its checks against the receiver.
    header: Result<Header, DropCause>,
    shape: Shape,
    body: OnceLock<Result<Body, DropCause>>,
}

/// How a message's body is read, from its header and variant read off the whole message.
enum Shape {
    /// A digest, read apart from the other bodies: a receiver keeps only its own record.
    Digest,
    /// A repair, its index (or why the index does not read), and whether its observations
    /// carry cover runs.
    Repair(Result<Vec<u64>, DropCause>, bool),
    /// Any other body, and any message whose header or variant does not read: [`decode_peer`].
    Other,
}

/// A message's body, read and checked as far as the bytes alone allow.
enum Body {
    /// A digest's header, records, and whether they are valid for the team.
    Digest {
        header: Header,
        records: Vec<u8>,
        valid: bool,
    },
    /// A repair's header and observations, each with what its validation needs.
    Repair {
        header: Header,
        obs: Vec<(Arc<Observation>, ObsFacts)>,
    },
    /// Any other message, with what its checks need that the bytes alone give.
    ///
    /// That is what an observation's validation needs, and a summary's verdict past its
    /// header (its checks depend on nothing of the receiver's).
    Other {
        msg: PeerMessage,
        facts: Option<ObsFacts>,
        summary: Option<Result<(), DropCause>>,
    },
}

impl Parsed {
    /// Read the header of the message `bytes`, and how its body reads.
    ///
    /// `head` is the first bytes of `bytes`, as for [`peek_header`].
    pub fn new(head: &[u8], bytes: &[u8]) -> Self {
        let header = header_of(head, bytes);
        let mut shape = Shape::Other;
        if bytes.len() <= MAX_MESSAGE {
            let mut r = Reader::new(bytes);
            if r.header().is_ok() {
                match r.variant() {
                    Ok(DIGEST) => shape = Shape::Digest,
                    Ok(REPAIR) => shape = Shape::Repair(r.repair_index(), false),
                    Ok(REPAIR_COVER) => shape = Shape::Repair(r.repair_index(), true),
                    _ => {}
                }
            }
        }
        Parsed {
            header,
            shape,
            body: OnceLock::new(),
        }
    }

    fn body(&self, bytes: &[u8], scenario: &Scenario) -> &Result<Body, DropCause> {
        self.body.get_or_init(|| read_body(&self.shape, bytes, scenario))
    }
}

/// The body of `bytes`, read as `shape` says.
///
/// The order of checks is [`decode_peer`]'s and then [`validate_peer`]'s, but for what depends
/// on the receiver ([`accept`] checks that).
fn read_body(shape: &Shape, bytes: &[u8], scenario: &Scenario) -> Result<Body, DropCause> {
    let mut r = Reader::new(bytes);
    match shape {
        Shape::Digest => {
            let header = r.header()?;
            r.variant()?;
            let records = r.version_vector_block()?;
            r.finish()?;
            Ok(Body::Digest {
                header,
                records: records.to_vec(),
                valid: records_valid(records, scenario.team_size() as u32),
            })
        }
        Shape::Repair(index, cover) => {
            let header = r.header()?;
            r.variant()?;
            let index_read = r.repair_index()?;
            debug_assert_eq!(index.as_ref().ok(), Some(&index_read));
            let n = r.observations_len()?;
            let mut obs = Vec::with_capacity(n.min(MAX_REPAIR + 1));
            for _ in 0..n {
                let o = r.observation(*cover)?;
                let f = ObsFacts::of(&o);
                obs.push((Arc::new(o), f));
            }
            if !index_matches(&index_read, obs.iter().map(|(o, _)| o.number)) {
                return Err(DropCause::Malformed);
            }
            r.finish()?;
            Ok(Body::Repair { header, obs })
        }
        Shape::Other => {
            let msg = decode_peer(bytes)?;
            let facts = match &msg.body {
                PeerBody::Observation(o) => Some(ObsFacts::of(o)),
                _ => None,
            };
            // A summary's checks past its header depend on nothing of the receiver's (not on its
            // tick either), so they are made once, for a sender in the team; for another, the
            // header's checks fail first.
            let summary = (matches!(msg.body, PeerBody::Summary { .. })
                && msg.header.sender < scenario.team_size() as u32)
                .then(|| validate_body(&msg, scenario, 0));
            Ok(Body::Other { msg, facts, summary })
        }
    }
}

/// [`receive_peer`] of a message already [`Parsed`], perhaps by another of its receivers.
///
/// These are the checks against this receiver — who it is (`me`), its `tick`, and what it has
/// (`known`) — and its own copy of what it keeps.
pub fn accept(
    parsed: &Parsed,
    bytes: &[u8],
    scenario: &Scenario,
    me: u32,
    tick: u64,
    known: &dyn Fn(u32, u64) -> bool,
) -> Result<PeerMessage, DropCause> {
    if let Shape::Repair(index, _) = &parsed.shape {
        let index = index.as_ref().map_err(|&c| c)?;
        if let Ok(header) = parsed.header {
            if (1..=MAX_REPAIR).contains(&index.len()) && index.iter().all(|&number| known(header.sender, number)) {
                // Nothing in it the receiver lacks: the rest is not read.
                validate_header(&header, scenario, me, tick)?;
                return Ok(PeerMessage {
                    header,
                    body: PeerBody::Repair(Vec::new()),
                });
            }
        }
    }
    match parsed.body(bytes, scenario).as_ref().map_err(|&c| c)? {
        Body::Digest { header, records, valid } => {
            validate_header(header, scenario, me, tick)?;
            if !valid {
                return Err(DropCause::OutOfRange);
            }
            let own: Vec<(u32, u64)> = search(records, me).map(|p| (me, p)).into_iter().collect();
            Ok(PeerMessage {
                header: *header,
                body: PeerBody::Digest(VersionVector::from_pairs(&own)),
            })
        }
        Body::Repair { header, obs } => {
            validate_header(header, scenario, me, tick)?;
            if obs.is_empty() || obs.len() > MAX_REPAIR {
                return Err(DropCause::OutOfRange);
            }
            obs.iter().try_for_each(|(_, f)| validate_facts(f, scenario, tick))?;
            // Decided on the facts, which lie side by side, rather than on the shared
            // observations, each a cache miss of its own.
            let kept = obs
                .iter()
                .filter(|(_, f)| !(f.agent == header.sender && known(f.agent, f.number)))
                .map(|(o, _)| o.clone())
                .collect();
            Ok(PeerMessage {
                header: *header,
                body: PeerBody::Repair(kept),
            })
        }
        Body::Other { msg, facts, summary } => {
            match (facts, summary) {
                (Some(f), _) => {
                    validate_header(&msg.header, scenario, me, tick)?;
                    validate_facts(f, scenario, tick)?;
                }
                (None, Some(verdict)) => {
                    validate_header(&msg.header, scenario, me, tick)?;
                    (*verdict)?;
                }
                (None, None) => validate_peer(msg, scenario, me, tick)?,
            }
            Ok(msg.clone())
        }
    }
}
