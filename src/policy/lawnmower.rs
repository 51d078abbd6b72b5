//! Boustrophedon sweep at the kind's footprint width.
//!
//! The grid is cut into horizontal bands, one per agent of the kind (by rank); each agent sweeps
//! its band in lanes one footprint apart, alternating direction, and starts over when done. With
//! owned tiles, it sweeps the rows of its tiles instead.

use super::{Policy, View};
use crate::grid::Pos;
use crate::rng::Rng;
use crate::wire::Move;

/// A boustrophedon sweep.
#[derive(Debug, Clone, Default)]
pub struct Lawnmower {
    waypoints: Vec<Pos>,
    next: usize,
}

impl Lawnmower {
    fn plan(&mut self, view: &View<'_>) {
        let (w, h) = (view.width as i32, view.height as i32);
        let (rank, count) = view.rank;
        let band = (h + count as i32 - 1) / count.max(1) as i32;
        let y0 = (rank as i32 * band).min(h - 1);
        let y1 = ((rank as i32 + 1) * band).min(h);
        let lane = (2 * view.radius + 1).max(1);
        let mut waypoints = Vec::new();
        let mut y = (y0 + view.radius).min(y1 - 1);
        let mut left_to_right = true;
        loop {
            let (a, b) = if left_to_right { (0, w - 1) } else { (w - 1, 0) };
            waypoints.push(Pos::new(a, y));
            waypoints.push(Pos::new(b, y));
            left_to_right = !left_to_right;
            if y >= y1 - 1 {
                break;
            }
            y = (y + lane).min(y1 - 1);
        }
        self.waypoints = waypoints;
        self.next = 0;
    }
}

impl Policy for Lawnmower {
    fn select(&mut self, view: &View<'_>, _rng: &mut Rng) -> Move {
        if self.waypoints.is_empty() {
            self.plan(view);
        }
        let step = view.speed as i32;
        for _ in 0..self.waypoints.len() {
            let wp = self.waypoints[self.next];
            let (dx, dy) = ((wp.x - view.pos.x).abs(), (wp.y - view.pos.y).abs());
            if dx < step.max(1) && dy < step.max(1) {
                self.next = (self.next + 1) % self.waypoints.len();
                continue;
            }
            return Move::toward(view.pos, wp);
        }
        Move::STAY
    }
}
