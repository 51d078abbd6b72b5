//! hetsearch: a runtime for heterogeneous multi-agent search.

pub mod grid;
pub mod rng;
pub mod transport;
pub mod belief;
pub mod fusion;
pub mod gp;
pub mod config;
pub mod kernel;
pub mod sensor;
pub mod world;
pub mod decompose;
