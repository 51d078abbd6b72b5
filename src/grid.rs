//! Dense row-major 2-D grids and cell positions.
//!
//! A [`Grid`] is the storage for every per-cell quantity in the crate (ground truth, belief
//! precision and information, target log-odds, responsible maps). A [`Pos`] is a cell coordinate;
//! a [`Rect`] is a clipped window, used for sensor footprints and dirty regions.

use serde::{Deserialize, Serialize};

/// A cell coordinate: `x` is the column in `0..width`, `y` the row in `0..height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default)]
pub struct Pos {
    /// Column, in cells.
    pub x: i32,
    /// Row, in cells.
    pub y: i32,
}

impl Pos {
    /// A position from its column and row.
    pub const fn new(x: i32, y: i32) -> Self {
        Self { x, y }
    }

    /// Chebyshev distance: the number of king moves between two cells.
    pub fn chebyshev(self, other: Pos) -> i32 {
        (self.x - other.x).abs().max((self.y - other.y).abs())
    }

    /// Euclidean distance, in cells.
    pub fn distance(self, other: Pos) -> f64 {
        self.distance_squared(other).sqrt()
    }

    /// The square of [`Pos::distance`], as it computes it.
    ///
    /// So `distance_squared().sqrt()` is `distance()` exactly.
    pub fn distance_squared(self, other: Pos) -> f64 {
        let dx = f64::from(self.x - other.x);
        let dy = f64::from(self.y - other.y);
        dx * dx + dy * dy
    }
}

/// A region as a few windows: what a belief changed since its maps were last refreshed.
///
/// A window added is merged with every one it overlaps or touches; past [`Patches::MAX`]
/// windows, with the one whose union grows least. So agents far apart leave a window each, where
/// one bounding window would cover the map between them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Patches {
    rects: Vec<Rect>,
}

impl Patches {
    /// Most windows kept apart.
    pub const MAX: usize = 16;

    /// No cell.
    pub fn new() -> Patches {
        Patches::default()
    }

    /// Add window `r`.
    pub fn add(&mut self, r: Rect) {
        if r.is_empty() {
            return;
        }
        let mut r = r;
        while let Some(i) = self.rects.iter().position(|q| q.touches(&r)) {
            r = r.union(&self.rects.swap_remove(i));
        }
        if self.rects.len() == Self::MAX {
            let growth = |q: &Rect| q.union(&r).area() - q.area();
            if let Some(i) = (0..self.rects.len()).min_by_key(|&i| growth(&self.rects[i])) {
                let q = self.rects.swap_remove(i);
                return self.add(r.union(&q));
            }
        }
        self.rects.push(r);
    }

    /// Whether the region holds no cell.
    pub fn is_empty(&self) -> bool {
        self.rects.is_empty()
    }

    /// Its windows.
    pub fn rects(&self) -> &[Rect] {
        &self.rects
    }

    /// The smallest window holding the region.
    pub fn bounds(&self) -> Rect {
        self.rects.iter().fold(Rect::default(), |a, r| a.union(r))
    }

    /// Its windows grown by `r` cells on every side (clipped to the grid), with any two merged
    /// whose union is no larger than both apart: the windows a change's reach needs recomputed,
    /// without computing a cell twice where one larger window costs no more.
    pub fn grown(&self, r: i32, width: usize, height: usize) -> Vec<Rect> {
        let mut out: Vec<Rect> = self.rects.iter().map(|q| q.grow(r, width, height)).collect();
        'merge: loop {
            for i in 0..out.len() {
                for j in i + 1..out.len() {
                    let u = out[i].union(&out[j]);
                    if u.area() <= out[i].area() + out[j].area() {
                        out[i] = u;
                        out.swap_remove(j);
                        continue 'merge;
                    }
                }
            }
            return out;
        }
    }
}

/// An axis-aligned window of cells `[x0, x1) × [y0, y1)`; the default holds no cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Rect {
    /// First column.
    pub x0: i32,
    /// First row.
    pub y0: i32,
    /// One past the last column.
    pub x1: i32,
    /// One past the last row.
    pub y1: i32,
}

impl Rect {
    /// The square of half-width `r` around `c`, clipped to a `width × height` grid.
    pub fn around(c: Pos, r: i32, width: usize, height: usize) -> Rect {
        Rect {
            x0: (c.x - r).max(0),
            y0: (c.y - r).max(0),
            x1: (c.x + r + 1).min(width as i32),
            y1: (c.y + r + 1).min(height as i32),
        }
    }

    /// Number of columns (0 when empty).
    pub fn width(&self) -> usize {
        (self.x1 - self.x0).max(0) as usize
    }

    /// Number of rows (0 when empty).
    pub fn height(&self) -> usize {
        (self.y1 - self.y0).max(0) as usize
    }

    /// Number of cells.
    pub fn area(&self) -> usize {
        self.width() * self.height()
    }

    /// Whether the window holds no cell.
    pub fn is_empty(&self) -> bool {
        self.area() == 0
    }

    /// Whether the two windows share a cell or an edge.
    pub fn touches(&self, other: &Rect) -> bool {
        !self.is_empty()
            && !other.is_empty()
            && self.x0 <= other.x1
            && other.x0 <= self.x1
            && self.y0 <= other.y1
            && other.y0 <= self.y1
    }

    /// The smallest window holding both.
    pub fn union(&self, other: &Rect) -> Rect {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        Rect {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// This window grown by `r` cells on every side, clipped to the grid.
    pub fn grow(&self, r: i32, width: usize, height: usize) -> Rect {
        Rect {
            x0: (self.x0 - r).max(0),
            y0: (self.y0 - r).max(0),
            x1: (self.x1 + r).min(width as i32),
            y1: (self.y1 + r).min(height as i32),
        }
    }

    /// The whole `width × height` grid.
    pub fn full(width: usize, height: usize) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: width as i32,
            y1: height as i32,
        }
    }

    /// The smallest window of whole `tile × tile` tiles holding this one, clipped to the grid.
    pub fn align(&self, tile: usize, width: usize, height: usize) -> Rect {
        let t = tile.max(1) as i32;
        Rect {
            x0: self.x0.div_euclid(t) * t,
            y0: self.y0.div_euclid(t) * t,
            x1: ((self.x1 + t - 1).div_euclid(t) * t).min(width as i32),
            y1: ((self.y1 + t - 1).div_euclid(t) * t).min(height as i32),
        }
    }

    /// Columns as a range of indices (empty when the window is).
    pub fn cols(&self) -> std::ops::Range<usize> {
        self.x0.max(0) as usize..self.x1.max(self.x0).max(0) as usize
    }

    /// Rows as a range of indices (empty when the window is).
    pub fn rows(&self) -> std::ops::Range<usize> {
        self.y0.max(0) as usize..self.y1.max(self.y0).max(0) as usize
    }

    /// Whether `p` lies inside.
    pub fn contains(&self, p: Pos) -> bool {
        p.x >= self.x0 && p.x < self.x1 && p.y >= self.y0 && p.y < self.y1
    }

    /// The cells, row by row.
    pub fn cells(&self) -> impl Iterator<Item = Pos> + '_ {
        (self.y0..self.y1).flat_map(move |y| (self.x0..self.x1).map(move |x| Pos::new(x, y)))
    }
}

/// A dense `width × height` grid stored row by row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A grid with every cell set to `value`.
    pub fn filled(width: usize, height: usize, value: T) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }
}

impl<T> Grid<T> {
    /// A grid from row-major data; `None` if the length does not match.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Option<Self> {
        (data.len() == width * height).then_some(Self { width, height, data })
    }

    /// A grid whose cell `(x, y)` is `f(x, y)`.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self { width, height, data }
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the grid has no cell.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Whether `p` is a cell of this grid.
    pub fn in_bounds(&self, p: Pos) -> bool {
        p.x >= 0 && p.y >= 0 && (p.x as usize) < self.width && (p.y as usize) < self.height
    }

    /// Row-major index of `p`; callers check bounds first.
    #[inline]
    pub fn index(&self, p: Pos) -> usize {
        debug_assert!(self.in_bounds(p));
        p.y as usize * self.width + p.x as usize
    }

    /// The cell at a row-major index.
    #[inline]
    pub fn pos_of(&self, i: usize) -> Pos {
        Pos::new((i % self.width) as i32, (i / self.width) as i32)
    }

    /// The value at `p`, or `None` outside the grid.
    pub fn get(&self, p: Pos) -> Option<&T> {
        self.in_bounds(p).then(|| &self.data[self.index(p)])
    }

    /// The whole grid as a row-major slice.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// The whole grid as a mutable row-major slice.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Row `y` as a slice.
    pub fn row(&self, y: usize) -> &[T] {
        &self.data[y * self.width..(y + 1) * self.width]
    }

    /// The full-grid window.
    pub fn rect(&self) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: self.width as i32,
            y1: self.height as i32,
        }
    }

    /// A grid of the same shape with `f` applied to every value.
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Grid<U> {
        Grid {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(f).collect(),
        }
    }

    /// Consume the grid, returning its row-major data.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }
}

impl<T> std::ops::Index<Pos> for Grid<T> {
    type Output = T;
    fn index(&self, p: Pos) -> &T {
        &self.data[Grid::index(self, p)]
    }
}

impl<T> std::ops::IndexMut<Pos> for Grid<T> {
    fn index_mut(&mut self, p: Pos) -> &mut T {
        let i = Grid::index(self, p);
        &mut self.data[i]
    }
}

impl Grid<f32> {
    /// Largest value (`f32::MIN` for an empty grid).
    pub fn max_value(&self) -> f32 {
        self.data.iter().copied().fold(f32::MIN, f32::max)
    }

    /// Smallest value (`f32::MAX` for an empty grid).
    pub fn min_value(&self) -> f32 {
        self.data.iter().copied().fold(f32::MAX, f32::min)
    }

    /// Sum of all values, accumulated in `f64` in row-major order.
    pub fn sum(&self) -> f64 {
        self.data.iter().map(|&v| f64::from(v)).sum()
    }
}

/// A move: one of the 8 neighbours or stay, scaled by the kind's speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Move {
    /// −1, 0 or 1.
    pub dx: i8,
    /// −1, 0 or 1.
    pub dy: i8,
}

impl Move {
    /// Stay in place.
    pub const STAY: Move = Move { dx: 0, dy: 0 };

    /// The nine moves, stay first.
    pub const ALL: [Move; 9] = [
        Move { dx: 0, dy: 0 },
        Move { dx: 1, dy: 0 },
        Move { dx: 1, dy: 1 },
        Move { dx: 0, dy: 1 },
        Move { dx: -1, dy: 1 },
        Move { dx: -1, dy: 0 },
        Move { dx: -1, dy: -1 },
        Move { dx: 0, dy: -1 },
        Move { dx: 1, dy: -1 },
    ];

    /// Where this move takes an agent of `speed` from `pos`, clipped to the grid.
    pub fn apply(self, pos: Pos, speed: u32, width: usize, height: usize) -> Pos {
        let s = speed as i32;
        Pos::new(
            (pos.x + i32::from(self.dx.signum()) * s).clamp(0, width as i32 - 1),
            (pos.y + i32::from(self.dy.signum()) * s).clamp(0, height as i32 - 1),
        )
    }

    /// Whether this move at `speed` from `pos` would leave the grid (and so is clipped).
    pub fn leaves_grid(self, pos: Pos, speed: u32, width: usize, height: usize) -> bool {
        let s = speed as i32;
        let x = pos.x + i32::from(self.dx.signum()) * s;
        let y = pos.y + i32::from(self.dy.signum()) * s;
        x < 0 || y < 0 || x >= width as i32 || y >= height as i32
    }

    /// The move from `from` toward `to` (sign of the difference).
    pub fn toward(from: Pos, to: Pos) -> Move {
        Move {
            dx: (to.x - from.x).signum() as i8,
            dy: (to.y - from.y).signum() as i8,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: i32, y0: i32, x1: i32, y1: i32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }

    #[test]
    fn patches_keep_windows_far_apart_and_merge_those_that_touch() {
        let mut p = Patches::new();
        p.add(rect(0, 0, 4, 4));
        p.add(rect(20, 20, 24, 24));
        p.add(Rect::default());
        assert_eq!(p.rects(), &[rect(0, 0, 4, 4), rect(20, 20, 24, 24)]);
        // Touching the first (a shared edge) and then bridging to the second: one window.
        p.add(rect(4, 0, 6, 2));
        assert_eq!(p.rects().len(), 2);
        p.add(rect(5, 1, 21, 21));
        assert_eq!(p.rects(), &[rect(0, 0, 24, 24)]);
        assert_eq!(p.bounds(), rect(0, 0, 24, 24));
    }

    #[test]
    fn patches_past_the_cap_merge_where_the_union_grows_least_and_cover_every_cell() {
        let mut p = Patches::new();
        let added: Vec<Rect> = (0..40)
            .map(|i| rect(3 * i, 5 * (i % 7), 3 * i + 2, 5 * (i % 7) + 2))
            .collect();
        for &r in &added {
            p.add(r);
        }
        assert!(p.rects().len() <= Patches::MAX);
        for r in &added {
            for c in r.cells() {
                assert!(p.rects().iter().any(|q| q.contains(c)), "cell {c:?} lost");
            }
        }
    }

    #[test]
    fn grown_patches_merge_only_where_one_window_costs_no_more() {
        let mut p = Patches::new();
        p.add(rect(10, 10, 12, 12));
        p.add(rect(14, 10, 16, 12));
        p.add(rect(50, 50, 52, 52));
        // Grown by 3, the first two overlap almost whole and merge; the third stays apart.
        let g = p.grown(3, 64, 64);
        assert_eq!(g.len(), 2);
        assert!(g.contains(&rect(7, 7, 19, 15)));
        assert!(g.contains(&rect(47, 47, 55, 55)));
        assert!(Patches::new().grown(3, 64, 64).is_empty());
    }

    #[test]
    fn rect_around_clips_at_borders() {
        let r = Rect::around(Pos::new(0, 9), 2, 10, 10);
        assert_eq!(
            r,
            Rect {
                x0: 0,
                y0: 7,
                x1: 3,
                y1: 10
            }
        );
        assert_eq!(r.area(), 9);
        assert_eq!(r.cells().count(), 9);
    }

    #[test]
    fn index_and_pos_round_trip() {
        let g = Grid::filled(7, 3, 0u8);
        for i in 0..g.len() {
            assert_eq!(g.index(g.pos_of(i)), i);
        }
    }
}
