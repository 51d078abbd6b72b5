//! hetsearch: a runtime for heterogeneous multi-agent search.
//!
//! A team of agents of different kinds (fast and broad, slow and accurate, ...) searches a grid
//! for static targets. One tick, one agent:
//!
//! ```text
//! world ──measurement──▶ belief ──▶ decompose ──▶ policy ──move──▶ world
//!                          ▲  │ observation
//!         peers' observations  ▼
//!                      transport + link model
//! ```
//!
//! # Layout
//!
//! Stages import only earlier stages; tokio appears only in `agent`'s loop, `transport` and
//! `runtime`.
//!
//! - [`grid`]: dense grids, cell positions, windows.
//! - [`hint`]: CPU hints: prefetching the next footprint to fuse; AVX2 copies of the hot loops.
//! - [`le_block`]: vectors sent as one little-endian byte block (readings, digests).
//! - [`rng`]: named, seeded random streams — the only source of randomness.
//! - [`config`]: scenario and agent-kind files, parsed then validated once into a [`config::Scenario`].
//! - [`kernel`]: separable Gaussian kernels and convolution.
//! - [`world`]: the ground truth — field, uncertainty map, targets, the agents' prior.
//! - [`sensor`]: footprints, noisy readings, detections; the only reader of the truth.
//! - [`belief`]: an agent's field belief (information form) and target log-odds; map error.
//! - [`fusion`]: the map-fusion rules the report compared (mean, weighted, information).
//! - [`gp`]: exact Gaussian-process regression, the reference for the fast predicted map.
//! - [`decompose`]: the responsible map — which kind gains information fastest where.
//! - [`consensus`]: the common map as a CRDT of observations; digests, repair, summaries.
//! - [`ownership`]: tiles of the responsible map negotiated among agents of a kind.
//! - [`policy`]: the `Policy` trait and the search strategies, TD learning among them.
//! - [`model`]: trained TD models, one versioned file per kind.
//! - [`wire`]: every message, its bounded encoding and its validation.
//! - [`transport`]: publish/subscribe endpoints (in-process and iceoryx2) and the link model.
//! - [`reach`]: which of a block of messages a receiver with a radio range can hear, at once.
//! - [`agent`]: the agent's synchronous `step` and the async actor loop around it.
//! - [`runtime`]: the world's lockstep loop, supervision, tasks and processes modes.
//! - [`train`]: training TD models over episodes of real runs on fresh worlds.
//! - [`report`]: `results.json`, `timeline.csv` and the figures ([`figures`]).
//! - [`experiment`]: many runs in parallel — `compare` (policies on held-out seeds) and `sweep`
//!   (resumable parameter sweeps with scaling fits).

pub mod agent;
pub mod belief;
pub mod config;
pub mod consensus;
pub mod decompose;
pub mod experiment;
pub mod figures;
pub mod fusion;
pub mod gp;
pub mod grid;
pub mod hint;
pub mod kernel;
pub mod le_block;
pub mod model;
pub mod ownership;
pub mod policy;
pub mod reach;
pub mod report;
pub mod rng;
pub mod runtime;
pub mod sensor;
pub mod stats;
pub mod train;
pub mod transport;
pub mod wire;
pub mod world;
