//! Boustrophedon sweep at the kind's footprint width.
//!
//! The grid is cut into horizontal bands, one per agent of the kind (by rank); each agent sweeps
//! its band in lanes one footprint apart, alternating direction, and starts over when done. With
//! owned tiles, it sweeps its tiles first, and helps in its band once they are done.

use super::{Policy, View};
use crate::grid::Move;
use crate::grid::Pos;
use crate::rng::Rng;

/// A boustrophedon sweep.
#[derive(Debug, Clone, Default)]
pub struct Lawnmower {
    waypoints: Vec<Pos>,
    next: usize,
    /// The owned tiles the current plan sweeps (empty: the agent's band).
    planned_for: Vec<Pos>,
    /// Whether the plan over owned tiles has been swept once (then help in the band).
    tiles_done: bool,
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

impl Lawnmower {
    /// Sweep the owned tiles row by row (serpentine over tiles, lanes one footprint apart).
    fn plan_tiles(&mut self, view: &View<'_>) {
        let mut tiles = view.owned_tiles.to_vec();
        tiles.sort_by_key(|t| (t.y, if t.y % 2 == 0 { t.x } else { -t.x }));
        let lane = (2 * view.radius + 1).max(1);
        let mut waypoints = Vec::new();
        let mut left_to_right = true;
        for t in &tiles {
            let r = view.responsible.tile_rect(*t);
            let mut y = (r.y0 + view.radius).min(r.y1 - 1);
            loop {
                let (a, b) = if left_to_right {
                    (r.x0, r.x1 - 1)
                } else {
                    (r.x1 - 1, r.x0)
                };
                waypoints.push(Pos::new(a, y));
                waypoints.push(Pos::new(b, y));
                left_to_right = !left_to_right;
                if y >= r.y1 - 1 {
                    break;
                }
                y = (y + lane).min(r.y1 - 1);
            }
        }
        self.waypoints = waypoints;
        self.next = 0;
        self.planned_for = view.owned_tiles.to_vec();
        self.tiles_done = false;
    }
}

impl Policy for Lawnmower {
    fn select(&mut self, view: &View<'_>, _rng: &mut Rng) -> Move {
        if !view.owned_tiles.is_empty() && view.owned_tiles != self.planned_for.as_slice() {
            self.plan_tiles(view);
        }
        if self.waypoints.is_empty() {
            self.plan(view);
        }
        let step = view.speed as i32;
        for _ in 0..self.waypoints.len() {
            let wp = self.waypoints[self.next];
            let (dx, dy) = ((wp.x - view.pos.x).abs(), (wp.y - view.pos.y).abs());
            if dx < step.max(1) && dy < step.max(1) {
                self.next += 1;
                if self.next == self.waypoints.len() {
                    self.next = 0;
                    if !self.planned_for.is_empty() && !self.tiles_done {
                        // Own tiles swept: help elsewhere with the band sweep.
                        self.tiles_done = true;
                        self.plan(view);
                    }
                }
                continue;
            }
            return Move::toward(view.pos, wp);
        }
        Move::STAY
    }
}
