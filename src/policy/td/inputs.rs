//! The network's input: an egocentric, multi-resolution view of the agent's own maps, per move.
//!
//! For each candidate move the view is taken in the move's own frame, so one network serves all
//! eight directions (what it learns about "ahead" holds for every heading). Around the move's
//! destination it samples [`POINTS`] boxes: the destination's footprint; ahead of it a box of
//! one, two and four footprint widths (nested, each starting at the footprint's edge); and to
//! the left and right (±45°) at two and four widths. Staying has no heading: its directional
//! boxes are the mean over the eight headings. In each box it reads [`CHANNELS`] channels, all
//! from the agent's own state:
//!
//! | channel | what |
//! |---|---|
//! | `rate` | the kind's information-gain rate, over its largest on the grid |
//! | `var` | the predicted variance, over its largest |
//! | `targets` | `1 − e^{−m}`, `m` the expected number of unmarked targets in the box (the belief's target probabilities summed) |
//! | `region` | share of the box where the agent's kind is responsible |
//! | `canopy` | share of the box the agent knows to be under canopy |
//! | `peers_same` / `peers_other` | peers of its kind / of other kinds last heard in the box (0, ½, 1 for 0, 1, ≥2) |
//! | `trail` | its own recent positions in the box, over half the trail's length |
//!
//! and [`EXTRAS`] more: whether the move stays, whether it would leave the grid, closeness of
//! the destination to the border, the largest target probability of an unmarked cell in the
//! destination's footprint (exact, this tick), whether the destination's tile is its own or a
//! peer's, the run's progress (tick over `max_ticks`) and the share of the targets it has
//! marked; and how well the move heads for each of two goals picked at every refresh over the
//! whole grid, `(1 + cos θ)/2` (½ for staying): the cell where its kind gains information
//! fastest, and the cell most likely to hold an unmarked target, each discounted by travel time
//! (a cell `8` ticks away counts half) and damped near peers of its kind. Every input lies in
//! [0, 1].
//!
//! Box sums come from summed-area tables of the map channels, rebuilt when the agent refreshes
//! its maps (every `decompose.every` ticks), so a move costs a few table lookups per box.

use std::collections::VecDeque;

use nalgebra::DMatrix;

use crate::belief::{sigmoid, softplus};
use crate::grid::{Move, Pos, Rect};
use crate::policy::View;

pub use crate::model::{INPUTS, INPUT_SET};

/// Map channels per box.
pub const CHANNELS: usize = 8;
/// Boxes per move.
pub const POINTS: usize = 8;
/// Inputs beyond the boxes.
pub const EXTRAS: usize = 10;
/// Travel-time discount of the goals: a cell this many ticks away counts half.
const GOAL_TAU_TICKS: f64 = 8.0;
/// Damping of a goal cell within a peer of its kind's footprint.
const GOAL_PEER_DAMP: f64 = 0.2;
// The layout the model files name.
const _: () = assert!(INPUTS == POINTS * CHANNELS + EXTRAS);

/// The channels' names, in input order within a box.
pub const CHANNEL_NAMES: [&str; CHANNELS] = [
    "rate",
    "var",
    "targets",
    "region",
    "canopy",
    "peers_same",
    "peers_other",
    "trail",
];

/// Sentinels of a cell's target probability: marked, and without evidence (the prior's).
const MARKED: f64 = -1.0;
const PRIOR: f64 = -2.0;

/// The maps' channels with a summed-area table.
const MAPS: usize = 5;

/// A summed-area table: `s[(y)·(w+1) + x]` is the sum of the cells left of `x` and above `y`.
#[derive(Debug, Clone, Default)]
struct Sat {
    w: usize,
    h: usize,
    s: Vec<f32>,
}

impl Sat {
    fn build(&mut self, w: usize, h: usize, value: impl Fn(usize) -> f32) {
        self.w = w;
        self.h = h;
        self.s.clear();
        self.s.resize((w + 1) * (h + 1), 0.0);
        for y in 0..h {
            let mut row = 0.0f32;
            for x in 0..w {
                row += value(y * w + x);
                self.s[(y + 1) * (w + 1) + x + 1] = self.s[y * (w + 1) + x + 1] + row;
            }
        }
    }

    /// The sum over the clipped window.
    fn sum(&self, r: &Rect) -> f64 {
        let w1 = self.w + 1;
        let (x0, y0, x1, y1) = (r.x0 as usize, r.y0 as usize, r.x1 as usize, r.y1 as usize);
        f64::from(self.s[y1 * w1 + x1] - self.s[y0 * w1 + x1] - self.s[y1 * w1 + x0] + self.s[y0 * w1 + x0])
    }
}

/// The per-agent state behind the inputs: the tables, rebuilt at refreshes.
#[derive(Debug, Clone, Default)]
pub struct Ego {
    maps: [Sat; MAPS],
    built: bool,
    /// Per tile, 1 own, 2 a peer's (row-major over the tile grid).
    tiles: Vec<u8>,
    /// Unmarked target log-odds around the agent this tick (row-major over `patch`).
    local: Vec<f64>,
    max_ticks: f64,
    targets: f64,
    /// The information goal and the target goal of the last refresh.
    goals: [Option<Pos>; 2],
    /// Per cell, the target probability at the last refresh (or a sentinel).
    probs: Vec<f64>,
}

/// One box: its centre and side.
#[derive(Debug, Clone, Copy)]
struct Box2 {
    cx: i32,
    cy: i32,
    side: i32,
}

impl Ego {
    /// The view's state for a run of `max_ticks` with `targets` targets (both from the config).
    pub fn new(max_ticks: u64, targets: usize) -> Ego {
        Ego {
            max_ticks: max_ticks.max(1) as f64,
            targets: targets.max(1) as f64,
            ..Ego::default()
        }
    }

    /// Rebuild the tables at the next call: the maps were refreshed on a tick the inputs were not
    /// computed.
    pub fn invalidate(&mut self) {
        self.built = false;
    }

    fn rebuild(&mut self, view: &View<'_>) {
        let (w, h) = (view.width, view.height);
        let positive = |v: f32| if v.is_finite() && v > 0.0 { v } else { 0.0 };
        let rate = view
            .responsible
            .rate(view.kind)
            .filter(|r| r.width() == w && r.height() == h);
        let rmax = rate.map_or(0.0, |r| r.as_slice().iter().fold(0.0f32, |m, &v| m.max(positive(v))));
        let rs = if rmax > 0.0 { 1.0 / rmax } else { 0.0 };
        let var = view.predicted.var.as_slice();
        let vmax = var.iter().fold(0.0f32, |m, &v| m.max(positive(v)));
        let vs = if vmax > 0.0 { 1.0 / vmax } else { 0.0 };
        let b = view.belief;
        let cover = b.cover();
        let [sr, sv, st, sg, sc] = &mut self.maps;
        match rate {
            Some(r) => sr.build(w, h, |i| positive(r.as_slice()[i]) * rs),
            None => sr.build(w, h, |_| 0.0),
        }
        if var.len() == w * h {
            sv.build(w, h, |i| positive(var[i]) * vs);
        } else {
            sv.build(w, h, |_| 0.0);
        }
        // A cell without evidence has the prior's probability: one sigmoid for all of them.
        let (lt, ev, ld, dv) = b.state_parts();
        let prior = sigmoid(if dv.is_empty() { lt } else { lt - softplus(ld) }) as f32;
        // Marked targets are found: they leave the expected count.
        let mut marked: Vec<usize> = b.marked().iter().map(|c| c.y as usize * w + c.x as usize).collect();
        marked.sort_unstable();
        // Each cell's target probability once, for the table and the target goal: MARKED for a
        // marked cell, PRIOR for one without evidence.
        let probs = &mut self.probs;
        probs.clear();
        probs.extend((0..w * h).map(|i| {
            if marked.binary_search(&i).is_ok() {
                MARKED
            } else if ev[i] == 0 && dv.get(i).is_none_or(|&d| d == 0) {
                PRIOR
            } else {
                sigmoid(b.logodds_at(i))
            }
        }));
        st.build(w, h, |i| match probs[i] {
            MARKED => 0.0,
            PRIOR => prior,
            p => p as f32,
        });
        sg.build(w, h, |i| {
            let c = Pos::new((i % w) as i32, (i / w) as i32);
            if view.responsible.kind_at(c) == view.kind {
                1.0
            } else {
                0.0
            }
        });
        sc.build(w, h, |i| cover.get(i).map_or(0.0, |&c| f32::from(c.min(1))));
        self.goals = goals(view, rate.map(|r| (r.as_slice(), rs)), &self.probs, prior);
        self.built = true;
    }

    fn window(&self, bx: Box2, w: usize, h: usize) -> Rect {
        let x0 = bx.cx - bx.side / 2;
        let y0 = bx.cy - bx.side / 2;
        Rect {
            x0: x0.clamp(0, w as i32),
            y0: y0.clamp(0, h as i32),
            x1: (x0 + bx.side).clamp(0, w as i32),
            y1: (y0 + bx.side).clamp(0, h as i32),
        }
    }

    /// The channels of one box into `out`.
    fn channels(&self, view: &View<'_>, trail: &VecDeque<Pos>, bx: Box2, out: &mut [f64]) {
        let half = (super::TRAIL / 2) as f64;
        let r = self.window(bx, view.width, view.height);
        let area = r.area();
        if area == 0 {
            out.iter_mut().for_each(|v| *v = 0.0);
            return;
        }
        let a = area as f64;
        out[0] = (self.maps[0].sum(&r) / a).clamp(0.0, 1.0);
        out[1] = (self.maps[1].sum(&r) / a).clamp(0.0, 1.0);
        out[2] = 1.0 - (-self.maps[2].sum(&r).max(0.0)).exp();
        out[3] = (self.maps[3].sum(&r) / a).clamp(0.0, 1.0);
        out[4] = (self.maps[4].sum(&r) / a).clamp(0.0, 1.0);
        let (mut same, mut other) = (0u32, 0u32);
        for p in view.peers.values() {
            if r.contains(p.pos) {
                if p.kind == view.kind {
                    same += 1;
                } else {
                    other += 1;
                }
            }
        }
        out[5] = f64::from(same.min(2)) / 2.0;
        out[6] = f64::from(other.min(2)) / 2.0;
        out[7] = (trail.iter().filter(|p| r.contains(**p)).count() as f64 / half).min(1.0);
    }

    /// The inputs of all nine moves ([`Move::ALL`] order) as the columns of `x` (resized to
    /// [`INPUTS`] × 9).
    pub fn inputs(&mut self, view: &View<'_>, trail: &VecDeque<Pos>, x: &mut DMatrix<f64>) {
        if view.refreshed || !self.built {
            self.rebuild(view);
        }
        let (w, h) = (view.width, view.height);
        if x.nrows() != INPUTS || x.ncols() != 9 {
            *x = DMatrix::zeros(INPUTS, 9);
        }
        let r = view.radius.max(0);
        let w0 = 2 * r + 1;
        let speed = view.speed.max(1) as i32;
        self.tile_table(view);
        let patch = Rect::around(view.pos, r + speed, w, h);
        self.local_logodds(view, patch);
        let marked = view.belief.marked().len() as f64 / self.targets;
        let mut col = [0.0f64; INPUTS];
        for (m, mv) in Move::ALL.iter().enumerate() {
            let dest = mv.apply(view.pos, view.speed, w, h);
            let boxes = |k: usize, out: &mut [f64; INPUTS], this: &Ego, scale: f64| {
                let d = Move::ALL[1 + k];
                let left = Move::ALL[1 + (k + 1) % 8];
                let right = Move::ALL[1 + (k + 7) % 8];
                let at = |dir: Move, mult: i32| {
                    let side = w0 * mult;
                    let off = (w0 + side) / 2;
                    Box2 {
                        cx: dest.x + i32::from(dir.dx) * off,
                        cy: dest.y + i32::from(dir.dy) * off,
                        side,
                    }
                };
                let pts = [
                    at(d, 1),
                    at(d, 2),
                    at(left, 2),
                    at(right, 2),
                    at(d, 4),
                    at(left, 4),
                    at(right, 4),
                ];
                let mut tmp = [0.0f64; CHANNELS];
                for (p, bx) in pts.iter().enumerate() {
                    this.channels(view, trail, *bx, &mut tmp);
                    for (c, v) in tmp.iter().enumerate() {
                        out[(p + 1) * CHANNELS + c] += scale * v;
                    }
                }
            };
            col.iter_mut().for_each(|v| *v = 0.0);
            let centre = Box2 {
                cx: dest.x,
                cy: dest.y,
                side: w0,
            };
            let mut tmp = [0.0f64; CHANNELS];
            self.channels(view, trail, centre, &mut tmp);
            col[..CHANNELS].copy_from_slice(&tmp);
            if m == 0 {
                for k in 0..8 {
                    boxes(k, &mut col, self, 1.0 / 8.0);
                }
            } else {
                boxes(m - 1, &mut col, self, 1.0);
            }
            let e = POINTS * CHANNELS;
            col[e] = if m == 0 { 1.0 } else { 0.0 };
            col[e + 1] = f64::from(u8::from(mv.leaves_grid(view.pos, view.speed, w, h)));
            let edge = dest.x.min(dest.y).min(w as i32 - 1 - dest.x).min(h as i32 - 1 - dest.y);
            col[e + 2] = 1.0 - f64::from(edge.clamp(0, r + 1)) / f64::from(r + 1);
            col[e + 3] = self.local_target(Rect::around(dest, r, w, h), patch);
            let tile = view.responsible.tile_of(dest);
            let (tw, _) = view.responsible.tile_shape();
            let t = self
                .tiles
                .get(tile.y.max(0) as usize * tw + tile.x.max(0) as usize)
                .copied()
                .unwrap_or(0);
            col[e + 4] = f64::from(u8::from(t == 1));
            col[e + 5] = f64::from(u8::from(t == 2));
            col[e + 6] = (view.tick as f64 / self.max_ticks).min(1.0);
            col[e + 7] = marked.min(1.0);
            for (g, goal) in self.goals.iter().enumerate() {
                col[e + 8 + g] = heading(view.pos, *mv, *goal);
            }
            x.column_mut(m).copy_from_slice(&col);
        }
    }

    fn tile_table(&mut self, view: &View<'_>) {
        let (tw, th) = view.responsible.tile_shape();
        self.tiles.clear();
        self.tiles.resize(tw * th, 0);
        for (tiles, v) in [(view.owned_tiles, 1u8), (view.peer_tiles, 2u8)] {
            for t in tiles {
                if t.x >= 0 && t.y >= 0 && (t.x as usize) < tw && (t.y as usize) < th {
                    self.tiles[t.y as usize * tw + t.x as usize] = v;
                }
            }
        }
    }

    /// The target log-odds of the cells of `patch`, marked cells at −∞.
    fn local_logodds(&mut self, view: &View<'_>, patch: Rect) {
        let b = view.belief;
        self.local.clear();
        for y in patch.y0..patch.y1 {
            for x in patch.x0..patch.x1 {
                self.local.push(b.logodds_at(y as usize * view.width + x as usize));
            }
        }
        let pw = patch.width();
        for c in b.marked() {
            if patch.contains(*c) {
                self.local[(c.y - patch.y0) as usize * pw + (c.x - patch.x0) as usize] = f64::NEG_INFINITY;
            }
        }
    }

    /// The largest target probability over `fp` (inside `patch`).
    fn local_target(&self, fp: Rect, patch: Rect) -> f64 {
        let pw = patch.width();
        let mut best = f64::NEG_INFINITY;
        for y in fp.y0.max(patch.y0)..fp.y1.min(patch.y1) {
            let row = (y - patch.y0) as usize * pw;
            for x in fp.x0.max(patch.x0)..fp.x1.min(patch.x1) {
                best = best.max(self.local[row + (x - patch.x0) as usize]);
            }
        }
        if best == f64::NEG_INFINITY {
            0.0
        } else {
            sigmoid(best)
        }
    }
}

/// `(1 + cos θ)/2` between move `mv` from `pos` and the direction to `goal`; ½ for staying, for
/// no goal, or at the goal.
fn heading(pos: Pos, mv: Move, goal: Option<Pos>) -> f64 {
    let Some(g) = goal else { return 0.5 };
    let (gx, gy) = (f64::from(g.x - pos.x), f64::from(g.y - pos.y));
    let (mx, my) = (f64::from(mv.dx), f64::from(mv.dy));
    let (ng, nm) = (gx.hypot(gy), mx.hypot(my));
    if ng == 0.0 || nm == 0.0 {
        return 0.5;
    }
    (1.0 + (gx * mx + gy * my) / (ng * nm)) / 2.0
}

/// The refresh's two goals: the best travel-discounted information-gain cell, and the best
/// travel-discounted unmarked-target cell, both damped within a peer of its kind's footprint.
fn goals(view: &View<'_>, rate: Option<(&[f32], f32)>, probs: &[f64], prior: f32) -> [Option<Pos>; 2] {
    let (w, h) = (view.width, view.height);
    let speed = f64::from(view.speed.max(1));
    let r = view.radius.max(1);
    let near: Vec<Rect> = view
        .peers
        .values()
        .filter(|p| p.kind == view.kind)
        .map(|p| Rect::around(p.pos, r, w, h))
        .collect();
    // Large grids: every other cell; a goal only needs to be roughly right.
    let stride = if w * h > 128 * 128 { 2 } else { 1 };
    let mut best = [(0.0f64, None); 2];
    for y in (0..h).step_by(stride) {
        for x in (0..w).step_by(stride) {
            let c = Pos::new(x as i32, y as i32);
            let i = y * w + x;
            let d = f64::from(c.chebyshev(view.pos));
            let mut disc = 1.0 / (1.0 + d / (speed * GOAL_TAU_TICKS));
            if near.iter().any(|n| n.contains(c)) {
                disc *= GOAL_PEER_DAMP;
            }
            if let Some((rate, scale)) = rate {
                let v = rate[i];
                let v = if v.is_finite() && v > 0.0 {
                    f64::from(v * scale)
                } else {
                    0.0
                };
                if v * disc > best[0].0 {
                    best[0] = (v * disc, Some(c));
                }
            }
            // Unmarked cells with evidence only (the sentinels are negative).
            let p = probs[i];
            if p >= 0.0 && p > f64::from(prior) && p * disc > best[1].0 {
                best[1] = (p * disc, Some(c));
            }
        }
    }
    [best[0].1, best[1].1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summed_area_tables_sum_windows() {
        let (w, h) = (7usize, 5usize);
        let mut s = Sat::default();
        s.build(w, h, |i| i as f32);
        let r = Rect {
            x0: 2,
            y0: 1,
            x1: 5,
            y1: 4,
        };
        let mut want = 0.0;
        for y in 1..4 {
            for x in 2..5 {
                want += (y * w + x) as f64;
            }
        }
        assert_eq!(s.sum(&r), want);
        let all = Rect {
            x0: 0,
            y0: 0,
            x1: w as i32,
            y1: h as i32,
        };
        assert_eq!(s.sum(&all), (0..w * h).sum::<usize>() as f64);
    }

    #[test]
    fn neighbouring_headings_are_45_degrees_apart() {
        for k in 0..8 {
            let (d, l) = (Move::ALL[1 + k], Move::ALL[1 + (k + 1) % 8]);
            let (a, b) = (
                f64::from(d.dy).atan2(f64::from(d.dx)),
                f64::from(l.dy).atan2(f64::from(l.dx)),
            );
            let turn = (b - a).rem_euclid(std::f64::consts::TAU);
            assert!((turn - std::f64::consts::FRAC_PI_4).abs() < 1e-9, "{k}: {turn}");
        }
    }
}
