//! Uniformly random moves: the floor every other policy must beat.

use rand::Rng as _;

use super::{Policy, View};
use crate::grid::Move;
use crate::rng::Rng;

/// A random walk over the nine moves.
#[derive(Debug, Clone, Copy, Default)]
pub struct RandomWalk;

impl Policy for RandomWalk {
    fn select(&mut self, _view: &View<'_>, rng: &mut Rng) -> Move {
        Move::ALL[rng.random_range(0..Move::ALL.len())]
    }
}
