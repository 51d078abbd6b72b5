//! hetsearch: a runtime for heterogeneous multi-agent search.

pub mod grid;
pub mod rng;
pub mod transport;
pub mod belief;
pub mod config;
pub mod kernel;
pub mod sensor;
pub mod world;
pub mod decompose;
pub mod wire;
pub mod policy;
pub mod agent;
pub mod runtime;
