//! The messages of a run: peer messages between agents, control and actions with the world.
//!
//! A [`PeerMessage`] is a [`Header`] and a [`PeerBody`]; it travels in the crate's own layout
//! (`wire/peer.rs`). [`Control`] (world to agent) and [`Action`] (agent to world, ending with a
//! [`FinalReport`]) are few a tick and travel through bincode ([`encode`](super::encode)).

use serde::{Deserialize, Serialize};
use std::sync::Arc;

use super::counters::{DropCounts, MessageCounters};
use super::digest::VersionVector;
use crate::grid::{Move, Pos};
use crate::ownership::Claims;
use crate::policy::Learned;
use crate::sensor::{Measurement, Observation};

/// Most observations one repair message may carry.
pub const MAX_REPAIR: usize = 64;

/// The header every peer message carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Must equal [`VERSION`](super::VERSION).
    pub version: u8,
    /// The sending agent's id.
    pub sender: u32,
    /// Per-sender sequence number, from 0, one per message.
    pub seq: u64,
    /// Tick at which it was sent.
    pub tick: u64,
    /// The sender's position when it sent (for the range model).
    pub pos: Pos,
}

/// What a peer message carries.
#[derive(Debug, Clone, PartialEq)]
pub enum PeerBody {
    /// A fresh observation.
    ///
    /// Shared, not copied, by the receivers of one parse ([`Parsed`](super::Parsed)) and by the
    /// sender's history.
    Observation(Arc<Observation>),
    /// The sender's version vector.
    ///
    /// For each origin agent, how many of its observations (all numbers from 0) the sender has
    /// fused. Sorted by agent, no duplicates.
    Digest(VersionVector),
    /// The sender's own observations, retransmitted because a digest showed them missing.
    ///
    /// On the wire it opens with their numbers (the repair index), so that a receiver that has
    /// them all reads no further.
    Repair(Vec<Arc<Observation>>),
    /// The sender's claims on tiles (region ownership), re-announced every bid round.
    Claims(Claims),
    /// A conservative summary of the sender's own observations that fell out of its history.
    ///
    /// It covers observations `0..covers`, rows `rows[0]..rows[1]` of the sender's fixed-point
    /// accumulators.
    Summary {
        /// One past the last observation number covered.
        covers: u64,
        /// First row and one past the last.
        rows: [u32; 2],
        /// Precision, fixed point, row-major over the rows.
        prec: Vec<i64>,
        /// Information, fixed point.
        info: Vec<i64>,
        /// Target log-likelihood evidence, fixed point.
        evidence: Vec<i64>,
        /// Decoy log-likelihood evidence, fixed point; empty in a world without decoys.
        decoy: Vec<i64>,
    },
}

/// A message from one agent to the others.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerMessage {
    /// The header.
    pub header: Header,
    /// The body.
    pub body: PeerBody,
}

/// A message from the world to one agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Rows `rows[0]..rows[1]` of the a-priori map (with `prior = "given"`), before tick 0.
    Prior {
        /// Protocol version.
        version: u8,
        /// First row and one past the last.
        rows: [u32; 2],
        /// Prior mean, row-major over the rows.
        #[serde(with = "crate::le_block")]
        mean: Vec<f32>,
        /// Prior variance, row-major over the rows.
        #[serde(with = "crate::le_block")]
        var: Vec<f32>,
    },
    /// Tick `tick`: here is your measurement; act.
    Measure {
        /// Protocol version.
        version: u8,
        /// The tick.
        tick: u64,
        /// The measurement at the agent's position.
        measurement: Measurement,
        /// Whether to send the predicted map (as [`Action::MapRows`]) before the action.
        snapshot: bool,
        /// How many peer messages each agent had published by its last action, indexed by agent
        /// id; empty where the transport delivers a peer message before its sender's action can
        /// reach the world (tasks and processes modes). See [`PeersSent`].
        peers_sent: PeersSent,
    },
    /// The run is over: send the final report and exit.
    Stop {
        /// Protocol version.
        version: u8,
        /// As in [`Control::Measure`], at the last tick.
        peers_sent: PeersSent,
    },
}

/// Peer messages published per agent, as the world last heard from each in its action.
///
/// In hosts mode a peer message and its sender's action travel different paths (host to host,
/// and host to world to host), so the world's next control message can overtake it. An agent
/// given these counts first takes in, from each peer, at least as many messages as that peer
/// had published (or waits a bounded time), so that it acts on what it would have had in a
/// single host, and a lossless run is the same run in every mode.
pub type PeersSent = Vec<u64>;

/// An agent's final report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalReport {
    /// Hash of the agent's whole final belief.
    pub belief_hash: u64,
    /// Hash of its field accumulators only ([`crate::belief::Belief::field_hash`]).
    pub field_hash: u64,
    /// Observations it has fused.
    pub observations_fused: u64,
    /// Its message counters.
    pub messages: MessageCounters,
    /// What a learning policy learned (the TD policy's weights); `None` for other policies.
    pub learned: Option<Learned>,
    /// Ticks it acted.
    pub ticks_acted: u64,
    /// Of those, the ticks it stood where its own responsible map gives its kind.
    pub ticks_in_region: u64,
}

/// A message from an agent to the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// The agent is connected and listening.
    Hello {
        /// Protocol version.
        version: u8,
        /// The agent.
        agent: u32,
    },
    /// Rows of the agent's maps: a snapshot for the report when asked, and its final maps.
    MapRows {
        /// Protocol version.
        version: u8,
        /// The agent.
        agent: u32,
        /// The tick of the snapshot.
        tick: u64,
        /// First row and one past the last.
        rows: [u32; 2],
        /// Predicted mean, row-major over the rows.
        #[serde(with = "crate::le_block")]
        mean: Vec<f32>,
        /// Predicted variance (final maps only; empty otherwise).
        #[serde(with = "crate::le_block")]
        var: Vec<f32>,
        /// Responsible kind per cell (final maps only; empty otherwise).
        #[serde(with = "crate::le_block")]
        responsible: Vec<u8>,
        /// Precision added by readings, raw (final maps only; empty otherwise).
        #[serde(with = "crate::le_block")]
        precision: Vec<f32>,
    },
    /// The agent's decision for `tick`.
    Act {
        /// Protocol version.
        version: u8,
        /// The acting agent.
        agent: u32,
        /// The tick acted on.
        tick: u64,
        /// The move.
        mv: Move,
        /// Cells it newly confirmed as targets.
        marks: Vec<Pos>,
        /// Its cumulative counts: messages sent, delivered to it, dropped at it; repair bytes.
        ///
        /// Peer messages sent, delivered to it and dropped at it, and the bytes of repair
        /// traffic (digests and retransmissions) it sent.
        counters: [u64; 4],
        /// Its cumulative drops by cause (their total is `counters[2]`).
        dropped: DropCounts,
        /// Hash of its field belief's accumulators, with snapshots.
        field_hash: Option<u64>,
        /// Tiles it owns (row-major tile indices), with ownership negotiation on.
        owned: Vec<u32>,
    },
    /// The agent's report after [`Control::Stop`].
    Final {
        /// Protocol version.
        version: u8,
        /// The reporting agent.
        agent: u32,
        /// The report.
        report: Box<FinalReport>,
    },
}
