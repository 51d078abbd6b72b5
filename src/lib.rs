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
//! The modules in stage order. The rule, checked by `tests/layering.rs`: a file uses only
//! files of its own module and of modules listed before it, no two files use each other
//! through any chain, and tokio appears only in `agent`'s actor loop, `transport`, `runtime`,
//! `view` (its server) and the binary. Test code (inline `#[cfg(test)]` modules, `tests.rs` files) may use anything.
//!
//! - [`grid`]: dense grids, cell positions, windows, and the action space (`Move`).
//! - `rng`: named, seeded random streams — the only source of randomness.
//! - `stats`: medians and percentiles, one rule for every figure and table.
//! - `le_block`: vectors sent as one little-endian byte block (readings, digests).
//! - `hint`: CPU hints: prefetching the next footprint to fuse; AVX2 copies of the hot loops.
//! - [`config`]: scenario and agent-kind files, parsed then validated once into a [`config::Scenario`].
//! - `kernel`: separable Gaussian kernels and convolution.
//! - `world`: the ground truth — field, uncertainty map, targets, the agents' prior.
//! - `sensor`: footprints, noisy readings, detections, and the observations they become.
//! - `belief`: an agent's field belief (information form) and target log-odds; map error.
//! - `fusion`: the map-fusion rules the report compared (mean, weighted, information).
//! - `gp`: exact Gaussian-process regression, the reference for the fast predicted map.
//! - `decompose`: the responsible map — which kind gains information fastest where.
//! - `consensus`: the common map as a CRDT of observations; digests, repair, summaries.
//! - `ownership`: tiles of the responsible map negotiated among agents of a kind.
//! - [`model`]: trained TD models and their versioned file format, one file per kind.
//! - [`policy`]: the `Policy` trait and the search strategies, TD learning among them.
//! - `wire`: every message, its bounded encoding and its validation.
//! - [`transport`]: publish/subscribe endpoints (in-process and iceoryx2) and the link model.
//! - `reach`: which of a block of messages a receiver with a radio range can hear, at once.
//! - `agent`: the agent's synchronous `step` and the async actor loop around it.
//! - [`runtime`]: the world's lockstep loop, supervision, tasks and processes modes.
//! - `figures`: PNG figures like a paper's: maps, overlays, line charts.
//! - [`report`]: `results.json`, `timeline.csv` and the run's figures.
//! - [`experiment`]: many runs in parallel — `compare` (policies on held-out seeds) and `sweep`
//!   (resumable parameter sweeps with scaling fits) — on its job pool.
//! - [`train`]: training TD models over episodes of real runs on fresh worlds, on that pool.
//! - [`view`]: the web view (a run replayed from its `replay.bin`, or live) and the report's
//!   click-to-sample tool, served on localhost; animations of a replay.
//!
//! # The API
//!
//! A library user loads a scenario ([`Scenario::load`] or [`Scenario::from_toml`]), runs it
//! ([`run_tasks`] in one process, [`run_processes`] with agents as OS processes) and reads the
//! [`RunRecord`] or its [`Results`]; steps a run from outside, some agents' moves given one
//! decision point at a time ([`runtime::episode::Episode`], what the Python environment drives);
//! writes a search strategy by implementing [`Policy`] over the agent's own [`View`]; plugs in a
//! transport by implementing [`Endpoint`] and [`Network`]; trains TD models ([`train`]) and
//! compares policies or sweeps parameters ([`experiment`]). The modules below the API (the stages'
//! insides: sensor models, consensus, the wire format, ...) are private to the crate.

// Without `internals`, what only the crate's tests, benches and reference implementations (the
// exact GP, the report's fusion rules) use is unused in the build; with it, all of it is public.
#![cfg_attr(not(feature = "internals"), allow(dead_code, unused_imports))]

// The API: modules whose items a library user builds on.
pub mod config;
pub mod experiment;
pub mod grid;
pub mod model;
pub mod policy;
pub mod report;
pub mod runtime;
pub mod train;
pub mod transport;
pub mod view;

// The stages' insides: private to the crate, unless the `internals` feature makes them public
// (hidden from these docs) for the crate's own tests and benches, which turn it on through their
// dev-dependency on the crate itself. A library user never needs it.
macro_rules! internal {
    ($($name:ident),* $(,)?) => {$(
        #[cfg(feature = "internals")]
        #[doc(hidden)]
        pub mod $name;
        #[cfg(not(feature = "internals"))]
        mod $name;
    )*};
}

internal!(
    agent, belief, consensus, decompose, figures, fusion, gp, kernel, le_block, ownership, reach, rng, sensor, stats,
    wire, world,
);

// `hint` exports a macro (`avx2_dispatch!`) that the crate names by its path, which a module
// declared by a macro cannot do.
#[cfg(feature = "internals")]
#[doc(hidden)]
pub mod hint;
#[cfg(not(feature = "internals"))]
mod hint;

/// What an agent's belief holds: its field (information form) and target log-odds.
pub use belief::{Belief, Predicted};
/// A config error: one line naming the key path and the allowed range.
pub use config::ConfigError;
/// The policies a config can name.
pub use config::PolicyKind;
/// A validated scenario: the config, the agent kinds and the team, as every stage trusts it.
pub use config::Scenario;
/// Which kind gains information fastest where.
pub use decompose::ResponsibleMap;
/// Cells, grids and the action space.
pub use grid::{Grid, Move, Pos};
/// A trained TD model of one agent kind.
pub use model::TdModel;
/// A search strategy, what it sees, and what it learns from.
pub use policy::{Feedback, PeerState, PeerTable, Policy, View};
/// The outcome of a run: the world's record, and its `results.json` summary.
pub use report::Results;
/// Run a scenario with agents as OS processes over iceoryx2.
pub use runtime::processes::run as run_processes;
/// Run a scenario with agents as tokio tasks in this process.
pub use runtime::tasks::run as run_tasks;
/// The outcome of a run, as the world recorded it.
pub use runtime::{RunError, RunRecord};
/// A transport: endpoints opened on a run's topics.
pub use transport::{Endpoint, Network, Topic, TransportError};
