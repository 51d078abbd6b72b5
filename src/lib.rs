//! hetsearch: a runtime for heterogeneous multi-agent search.

pub mod belief;
pub mod config;
pub mod decompose;
pub mod fusion;
pub mod gp;
pub mod grid;
pub mod kernel;
pub mod rng;
pub mod sensor;
pub mod transport;
pub mod world;
