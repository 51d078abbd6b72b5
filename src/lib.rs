//! hetsearch: a runtime for heterogeneous multi-agent search.

pub mod grid;
pub mod rng;
pub mod transport;
