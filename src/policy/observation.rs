//! What a policy outside the crate is shown: an egocentric window of the agent's own maps and a
//! small vector, as flat `f32` arrays of a shape fixed by the scenario.
//!
//! [`ObsLayout`] names the shape; [`observe`] fills it from the agent's [`View`], its own belief
//! only. The Python environment hands these arrays to a learner; nothing in them is the truth.

use super::View;
use crate::config::Scenario;
use crate::grid::Pos;

/// One channel of the window, in the order [`ObsLayout::channels`] lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// The belief's probability that the cell holds a target (not a decoy), 0..=1.
    Target,
    /// The predicted map's variance of the field, ≥ 0.
    Variance,
    /// The agent's kind's information gain rate there, nats per tick, ≥ 0.
    GainRate,
    /// 1 where the responsible map gives the cell to the agent's kind, else 0.
    Responsible,
    /// 1 on a tile the agent owns, else 0 (always 0 with ownership off).
    Owned,
    /// 1 where the agent knows the cell to be under canopy, else 0 (only in a world with canopy).
    Canopy,
    /// How many peers were last heard of at the cell.
    Peers,
    /// 1 inside the grid, 0 beyond its edge (where every other channel is 0).
    Inside,
}

impl Channel {
    /// Its name, as the Python environment documents it.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Target => "target",
            Channel::Variance => "variance",
            Channel::GainRate => "gain_rate",
            Channel::Responsible => "responsible",
            Channel::Owned => "owned",
            Channel::Canopy => "canopy",
            Channel::Peers => "peers",
            Channel::Inside => "inside",
        }
    }

    /// The largest value it takes (`f32::INFINITY` when unbounded).
    pub fn high(self, team: usize) -> f32 {
        match self {
            Channel::Variance | Channel::GainRate => f32::INFINITY,
            Channel::Peers => team.saturating_sub(1) as f32,
            _ => 1.0,
        }
    }
}

/// Bounds on the window's side, cells.
pub const WINDOW_SIDES: std::ops::RangeInclusive<usize> = 3..=255;

/// The shape of an observation.
///
/// The window is `channels × side × side`, row-major, centred on the agent: element
/// `[c][j][i]` is cell `(x − r + i, y − r + j)` with `r = side / 2`. The vector is the agent's
/// `x / (width − 1)`, `y / (height − 1)`, `tick / max_ticks`, then its kind one-hot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObsLayout {
    /// Window side, cells (odd).
    pub side: usize,
    /// The window's channels, in order.
    pub channels: Vec<Channel>,
    /// Number of agent kinds (the one-hot's length).
    pub kinds: usize,
    /// The scenario's `max_ticks`.
    pub max_ticks: u64,
}

impl ObsLayout {
    /// The layout for `scenario` with a window of `side` cells: the canopy channel only in a world
    /// with canopy. `None` unless `side` is odd and in [`WINDOW_SIDES`].
    pub fn new(scenario: &Scenario, side: usize) -> Option<ObsLayout> {
        if side.is_multiple_of(2) || !WINDOW_SIDES.contains(&side) {
            return None;
        }
        let mut channels = vec![
            Channel::Target,
            Channel::Variance,
            Channel::GainRate,
            Channel::Responsible,
            Channel::Owned,
        ];
        if scenario.config.world.canopy.cover > 0.0 {
            channels.push(Channel::Canopy);
        }
        channels.extend([Channel::Peers, Channel::Inside]);
        Some(ObsLayout {
            side,
            channels,
            kinds: scenario.kinds.len(),
            max_ticks: scenario.config.max_ticks.max(1),
        })
    }

    /// Elements of the window.
    pub fn window_len(&self) -> usize {
        self.channels.len() * self.side * self.side
    }

    /// Elements of the vector.
    pub fn vector_len(&self) -> usize {
        3 + self.kinds
    }
}

/// Fill `window` and `vector` (of [`ObsLayout::window_len`] and [`ObsLayout::vector_len`]) from
/// the agent's own view.
pub fn observe(layout: &ObsLayout, view: &View<'_>, window: &mut [f32], vector: &mut [f32]) {
    let side = layout.side;
    let plane = side * side;
    debug_assert_eq!(window.len(), layout.window_len());
    debug_assert_eq!(vector.len(), layout.vector_len());
    window.fill(0.0);
    let (w, h) = (view.width as i32, view.height as i32);
    let r = (side / 2) as i32;
    let rate = view.responsible.rate(view.kind);
    let cover = view.belief.cover();
    // The window's part inside the grid, in grid cells.
    let (x0, x1) = ((view.pos.x - r).max(0), (view.pos.x + r).min(w - 1));
    let (y0, y1) = ((view.pos.y - r).max(0), (view.pos.y + r).min(h - 1));
    if x0 <= x1 && y0 <= y1 {
        let (wx0, wx1) = (x0 as usize, x1 as usize + 1);
        let at = (x0 - view.pos.x + r) as usize;
        for (ci, &ch) in layout.channels.iter().enumerate() {
            let out = &mut window[ci * plane..(ci + 1) * plane];
            for y in y0..=y1 {
                let row = ((y - view.pos.y + r) as usize) * side + at;
                let out = &mut out[row..row + (wx1 - wx0)];
                let map = y as usize * view.width;
                let span = map + wx0..map + wx1;
                match ch {
                    Channel::Target => {
                        for (o, x) in out.iter_mut().zip(wx0..wx1) {
                            *o = view.belief.target_probability(Pos { x: x as i32, y }) as f32;
                        }
                    }
                    Channel::Variance => out.copy_from_slice(&view.predicted.var.as_slice()[span]),
                    Channel::GainRate => {
                        if let Some(g) = rate {
                            for (o, &v) in out.iter_mut().zip(&g.as_slice()[span]) {
                                *o = v.max(0.0);
                            }
                        }
                    }
                    Channel::Responsible => {
                        for (o, &k) in out.iter_mut().zip(&view.responsible.cells.as_slice()[span]) {
                            *o = f32::from(usize::from(k) == view.kind);
                        }
                    }
                    Channel::Canopy => {
                        if let Some(c) = cover.get(span) {
                            for (o, &v) in out.iter_mut().zip(c) {
                                *o = f32::from(v);
                            }
                        }
                    }
                    Channel::Inside => out.fill(1.0),
                    Channel::Peers | Channel::Owned => {}
                }
            }
        }
    }
    let local = |p: Pos| {
        let (i, j) = (p.x - view.pos.x + r, p.y - view.pos.y + r);
        (i >= 0 && j >= 0 && i < side as i32 && j < side as i32).then(|| j as usize * side + i as usize)
    };
    if let Some(ci) = layout.channels.iter().position(|&c| c == Channel::Peers) {
        for p in view.peers.values() {
            if let Some(k) = local(p.pos) {
                window[ci * plane + k] += 1.0;
            }
        }
    }
    if let Some(ci) = layout.channels.iter().position(|&c| c == Channel::Owned) {
        for &t in view.owned_tiles {
            let rect = view.responsible.tile_rect(t);
            for c in rect.cells() {
                if let Some(k) = local(c) {
                    window[ci * plane + k] = 1.0;
                }
            }
        }
    }
    vector.fill(0.0);
    vector[0] = view.pos.x as f32 / (w - 1).max(1) as f32;
    vector[1] = view.pos.y as f32 / (h - 1).max(1) as f32;
    vector[2] = (view.tick as f64 / layout.max_ticks as f64).min(1.0) as f32;
    if let Some(k) = vector.get_mut(3 + view.kind) {
        *k = 1.0;
    }
}

#[cfg(test)]
mod tests;
