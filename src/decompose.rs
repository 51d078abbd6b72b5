//! The responsible map: which kind should search where.
//!
//! For each kind, the expected information gain of one of its measurements is computed per cell
//! from the current belief ([`Decomposer::gain`]): the field information `½·ln(1 + 1/(σ0²Λ))`
//! weighted by the predicted field raised to the focus γ (likely areas are worth more), plus the
//! mutual information between target presence and the kind's detection outcome. Convolving it
//! with the kind's footprint (a separable Gaussian) and scaling by its speed gives the kind's
//! gain rate; each cell, and each tile, goes to the kind with the highest rate
//! ([`ResponsibleMap`]). Broad, fast kinds win the low plateaus; accurate kinds win where the
//! field is high or a target is suspected.
//!
//! In a world with canopy or decoys the target term is the information a look's alarm carries
//! about whether a target (not a decoy) is there, from the kind's detection under the cell's
//! cover and its chance of taking a decoy for a target, and the field term uses the reading's
//! precision under cover ([`KindGain::look_information`]). Kinds that canopy hides then leave
//! the covered cells to kinds it does not, and kinds that cannot tell decoys apart leave what
//! they flagged to kinds that can.

use crate::belief::{Belief, Predicted};
use crate::config::{DecomposeConfig, KindConfig};
use crate::grid::{Grid, Pos, Rect};
use crate::kernel::{self, Scratch};
use crate::sensor::LOGODDS_CLAMP;

mod gain;

pub use gain::{ln_1p, mutual_information, KindGain};
use gain::MI_LUT;
#[cfg(test)]
use gain::entropy;

/// The responsible map at cell and tile resolution, with each kind's gain rate.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponsibleMap {
    /// Kind index responsible for each cell.
    pub cells: Grid<u8>,
    /// Kind index responsible for each tile.
    pub tiles: Grid<u8>,
    /// Tile edge, cells.
    pub tile: usize,
    /// Gain rate of each kind per cell (nats per tick).
    ///
    /// A map refreshed by a decomposer that keeps one kind (`Decomposer::keeping`) holds that
    /// kind's rates only; the others are empty grids. [`ResponsibleMap::rate`] tells the two apart.
    pub rates: Vec<Grid<f32>>,
}

impl ResponsibleMap {
    /// Kind `k`'s gain rate per cell, if this map holds it.
    pub fn rate(&self, k: usize) -> Option<&Grid<f32>> {
        self.rates.get(k).filter(|r| !r.is_empty())
    }

    /// The kind responsible for cell `c`.
    pub fn kind_at(&self, c: Pos) -> usize {
        usize::from(self.cells[c])
    }

    /// The tile holding cell `c`.
    pub fn tile_of(&self, c: Pos) -> Pos {
        Pos::new(c.x / self.tile as i32, c.y / self.tile as i32)
    }

    /// The kind responsible for tile `t`.
    pub fn tile_kind(&self, t: Pos) -> usize {
        usize::from(self.tiles[t])
    }

    /// The cells of tile `t`.
    pub fn tile_rect(&self, t: Pos) -> Rect {
        let s = self.tile as i32;
        Rect {
            x0: t.x * s,
            y0: t.y * s,
            x1: ((t.x + 1) * s).min(self.cells.width() as i32),
            y1: ((t.y + 1) * s).min(self.cells.height() as i32),
        }
    }

    /// Tile-grid shape `(columns, rows)`.
    pub fn tile_shape(&self) -> (usize, usize) {
        (self.tiles.width(), self.tiles.height())
    }
}

/// Computes responsible maps for a team's kinds, reusing its buffers.
#[derive(Debug, Clone)]
pub struct Decomposer {
    kinds: Vec<KindGain>,
    focus: f32,
    tile: usize,
    /// The one kind whose rates the maps keep, if not all ([`Decomposer::keeping`]).
    keep: Option<usize>,
}

/// A refresh's working buffers.
///
/// They hold nothing between refreshes, so one set per thread serves every agent that thread runs
/// (a large team would otherwise hold one set per agent).
#[derive(Debug, Default)]
struct Buffers {
    gain: Vec<f32>,
    lut: LutCoords,
    sums: Vec<f64>,
    acc: Vec<f64>,
    best: Vec<f32>,
    scratch: Scratch,
    /// The rates of the kinds a map does not keep, over the refreshed window only.
    unkept: Vec<Vec<f32>>,
}

thread_local! {
    static BUFFERS: std::cell::RefCell<Buffers> = std::cell::RefCell::new(Buffers::default());
}

impl Decomposer {
    /// A decomposer for `kinds` (in the team's kind order).
    pub fn new(kinds: &[KindConfig], cfg: &DecomposeConfig) -> Self {
        Self {
            kinds: kinds.iter().map(KindGain::new).collect(),
            focus: cfg.focus as f32,
            tile: cfg.tile,
            keep: None,
        }
    }

    /// This decomposer, but the maps it computes keep only kind `k`'s rates.
    ///
    /// The other kinds' rates are computed where a refresh needs them (its window) in a per-thread
    /// buffer, and dropped. Cells, tiles and kind `k`'s rates are bit-identical to a decomposer
    /// that keeps every kind. An agent needs only its own kind's rates; a large team would
    /// otherwise hold every kind's rates for every agent (256 KiB a kind on a 256 × 256 grid).
    pub fn keeping(mut self, k: usize) -> Self {
        self.keep = Some(k);
        self
    }

    fn keeps(&self, k: usize) -> bool {
        self.keep.is_none_or(|j| j == k)
    }

    /// The kinds' gain models.
    pub fn kinds(&self) -> &[KindGain] {
        &self.kinds
    }

    /// Expected information of one measurement of kind `k` per cell, into `out`.
    pub fn gain(&self, k: usize, pred: &Predicted, belief: &Belief, out: &mut Vec<f32>) {
        let mut lut = LutCoords::default();
        lut.load(belief, Rect::full(belief.width(), belief.height()));
        self.gain_with(k, pred, &lut, out);
    }

    /// [`Decomposer::gain`] with the target log-odds already placed on the lookup table.
    ///
    /// The placed log-odds are the same for every kind.
    fn gain_with(&self, k: usize, pred: &Predicted, lut: &LutCoords, out: &mut Vec<f32>) {
        let (w, h) = (pred.mean.width(), pred.mean.height());
        self.gain_window(k, pred, lut, out, Rect::full(w, h));
    }

    /// The gain of the cells in `win` only, into `out`.
    ///
    /// `out` is grid-sized; cells outside `win` are left as they are. `lut` must hold the cells of
    /// `win`.
    fn gain_window(&self, k: usize, pred: &Predicted, lut: &LutCoords, out: &mut Vec<f32>, win: Rect) {
        gain_window(self, k, pred, lut, out, win);
    }

    /// Compute the responsible map from a belief and its predicted map.
    pub fn decompose(&self, pred: &Predicted, belief: &Belief) -> ResponsibleMap {
        let (w, h) = (pred.mean.width(), pred.mean.height());
        let mut out = ResponsibleMap {
            cells: Grid::filled(w, h, 0),
            tiles: Grid::filled(1, 1, 0),
            tile: self.tile,
            rates: Vec::new(),
        };
        self.decompose_into(pred, belief, &mut out);
        out
    }

    /// [`Decomposer::decompose`] into an existing map, reusing its buffers.
    pub fn decompose_into(&self, pred: &Predicted, belief: &Belief, out: &mut ResponsibleMap) {
        let (w, h) = (pred.mean.width(), pred.mean.height());
        self.decompose_window(pred, belief, out, Rect::full(w, h));
    }

    /// How far a change at one cell reaches in the responsible map: the widest kind footprint.
    ///
    /// The change may be of the predicted map or of the target belief.
    pub fn reach(&self) -> usize {
        self.kinds.iter().map(|k| k.footprint.radius()).max().unwrap_or(0)
    }

    /// [`Decomposer::decompose_into`] of the region a change confined to `changed` can reach.
    ///
    /// That region is `changed` grown by [`Decomposer::reach`] and widened to whole tiles. Every
    /// cell, rate and tile there is bit-identical to a whole-map decomposition of the same inputs;
    /// the rest of `out` is left as it is, which is correct when `out` was computed from inputs
    /// that differ from these only inside `changed`. Returns the region recomputed.
    pub fn decompose_window(&self, pred: &Predicted, belief: &Belief, out: &mut ResponsibleMap, changed: Rect) -> Rect {
        BUFFERS.with_borrow_mut(|b| self.decompose_with(pred, belief, out, b, changed))
    }

    fn decompose_with(
        &self,
        pred: &Predicted,
        belief: &Belief,
        out: &mut ResponsibleMap,
        b: &mut Buffers,
        changed: Rect,
    ) -> Rect {
        let (w, h) = (pred.mean.width(), pred.mean.height());
        let nk = self.kinds.len();
        let t = self.tile;
        let (tw, th) = (w.div_ceil(t), h.div_ceil(t));
        // A map of another shape or tiling is recomputed whole.
        let fresh = out.rates.len() != nk
            || out
                .rates
                .iter()
                .enumerate()
                .any(|(k, r)| self.keeps(k) && (r.width() != w || r.height() != h))
            || out.cells.width() != w
            || out.cells.height() != h
            || out.tiles.width() != tw
            || out.tiles.height() != th
            || out.tile != t;
        let win = if fresh {
            Rect::full(w, h)
        } else {
            Rect {
                x0: changed.x0.max(0),
                y0: changed.y0.max(0),
                x1: changed.x1.min(w as i32),
                y1: changed.y1.min(h as i32),
            }
        };
        if win.is_empty() {
            return win;
        }
        let win = win.grow(self.reach() as i32, w, h).align(t, w, h);
        let Buffers {
            gain,
            lut,
            sums,
            acc,
            best,
            scratch,
            unkept,
        } = b;
        let reach = win.grow(self.reach() as i32, w, h);
        lut.load(belief, reach);
        out.rates.truncate(nk);
        while out.rates.len() < nk {
            out.rates.push(Grid::filled(0, 0, 0.0));
        }
        unkept.resize(nk, Vec::new());
        for (k, (rate, buffer)) in out.rates.iter_mut().zip(unkept.iter_mut()).enumerate() {
            let rate = if self.keeps(k) {
                if rate.width() != w || rate.height() != h {
                    *rate = Grid::filled(w, h, 0.0);
                }
                rate.as_mut_slice()
            } else {
                *rate = Grid::filled(0, 0, 0.0);
                buffer.resize(w * h, 0.0);
                buffer.as_mut_slice()
            };
            let fp = &self.kinds[k].footprint;
            self.gain_window(k, pred, lut, gain, win.grow(fp.radius() as i32, w, h));
            kernel::convolve_window(gain, w, h, fp, win.cols(), win.rows(), scratch, rate);
            let speed = self.kinds[k].speed;
            for y in win.rows() {
                rate[y * w + win.x0 as usize..y * w + win.x1 as usize]
                    .iter_mut()
                    .for_each(|r| *r *= speed);
            }
        }
        // Every kind's rates, kept or not: the loops below read them inside the window only.
        let rates: Vec<&[f32]> = (0..nk)
            .map(|k| {
                if self.keeps(k) {
                    out.rates[k].as_slice()
                } else {
                    unkept[k].as_slice()
                }
            })
            .collect();
        if out.cells.width() != w || out.cells.height() != h {
            out.cells = Grid::filled(w, h, 0);
        }
        // Ties go to the lowest kind index, as in `argmax`.
        let cells = out.cells.as_mut_slice();
        for y in win.rows() {
            let span = y * w + win.x0 as usize..y * w + win.x1 as usize;
            let cells = &mut cells[span.clone()];
            cells.fill(0);
            best.clear();
            best.extend_from_slice(&rates[0][span.clone()]);
            for (k, r) in rates.iter().enumerate().skip(1) {
                for ((c, b), &v) in cells.iter_mut().zip(best.iter_mut()).zip(&r[span.clone()]) {
                    if v > *b {
                        *b = v;
                        *c = k as u8;
                    }
                }
            }
        }
        // Tile sums over the window's whole tiles, each summed row by row as a whole-map pass does.
        let (tx0, tx1) = (win.x0 as usize / t, (win.x1 as usize).div_ceil(t));
        let (ty0, ty1) = (win.y0 as usize / t, (win.y1 as usize).div_ceil(t));
        sums.resize(tw * th * nk, 0.0);
        for ty in ty0..ty1 {
            sums[(ty * tw + tx0) * nk..(ty * tw + tx1) * nk].fill(0.0);
        }
        // Each tile's sum is a chain of additions in row-major order; the tiles of a row are
        // independent, so they are added side by side (one cell of every tile, then the next),
        // not one tile's chain after another's, and each sum stays in a register meanwhile.
        for (k, r) in rates.iter().enumerate() {
            for y in win.rows() {
                let row = &r[y * w + tx0 * t..y * w + win.x1 as usize];
                let tile_row = &mut sums[(y / t) * tw * nk..];
                acc.clear();
                acc.extend((tx0..tx1).map(|tx| tile_row[tx * nk + k]));
                add_tile_row(row, t, acc);
                for (j, &a) in acc.iter().enumerate() {
                    tile_row[(tx0 + j) * nk + k] = a;
                }
            }
        }
        if out.tiles.width() != tw || out.tiles.height() != th {
            out.tiles = Grid::filled(tw, th, 0);
        }
        let tiles = out.tiles.as_mut_slice();
        for ty in ty0..ty1 {
            for tx in tx0..tx1 {
                let j = ty * tw + tx;
                let i = j * nk;
                tiles[j] = argmax(sums[i..i + nk].iter().map(|&s| s as f32)) as u8;
            }
        }
        out.tile = t;
        win
    }
}

/// Add a row of cells to the sums of the tiles it crosses.
///
/// `row` starts at a tile's first column and holds `acc.len()` tiles of `t` cells, the last perhaps
/// cut short. Each sum adds its cells left to right, as one running sum per tile would.
#[inline]
fn add_tile_row(row: &[f32], t: usize, acc: &mut [f64]) {
    let full = (row.len() / t).min(acc.len());
    for i in 0..t {
        for (j, a) in acc[..full].iter_mut().enumerate() {
            *a += f64::from(row[j * t + i]);
        }
    }
    if let Some(a) = acc.get_mut(full) {
        for &v in &row[full * t..] {
            *a += f64::from(v);
        }
    }
}

crate::avx2_dispatch! {
    /// [`Decomposer::gain_window`], compiled for AVX2 too: every map refresh runs it per kind.
    fn gain_window(d: &Decomposer, k: usize, pred: &Predicted, lut: &LutCoords, out: &mut Vec<f32>, win: Rect) {
        let kind = &d.kinds[k];
        let w = pred.mean.width();
        out.resize(pred.mean.len(), 0.0);
        let focus = d.focus;
        // An integer focus (the default is 2) needs no `powf`.
        let int_focus = (focus.fract() == 0.0 && (0.0..=16.0).contains(&focus)).then_some(focus as i32);
        let mi = &kind.mi;
        if lut.rich {
            let table = &kind.table().values;
            let inv = kind.inv_noise2_by_cover();
            const B: usize = gain::TABLE_B;
            for y in win.rows() {
                let span = y * w + win.x0 as usize..y * w + win.x1 as usize;
                for i in span {
                    let m = pred.mean.as_slice()[i].clamp(0.0, 1.0);
                    let value = match int_focus {
                        Some(p) => m.powi(p),
                        None => m.powf(focus),
                    };
                    let lambda = 1.0 / pred.var.as_slice()[i].max(1e-9);
                    let field = 0.5 * ln_1p(inv[usize::from(lut.cover[i])] / lambda);
                    let (j, fa, fb) = (lut.state[i] as usize, lut.frac_a[i], lut.frac_b[i]);
                    let (t00, t01, t10, t11) = (table[j], table[j + 1], table[j + B], table[j + B + 1]);
                    let target = (t00 * (1.0 - fb) + t01 * fb) * (1.0 - fa) + (t10 * (1.0 - fb) + t11 * fb) * fa;
                    out[i] = value * field + target;
                }
            }
            return;
        }
        for y in win.rows() {
            let span = y * w + win.x0 as usize..y * w + win.x1 as usize;
            let out = &mut out[span.clone()];
            let mean = &pred.mean.as_slice()[span.clone()];
            let var = &pred.var.as_slice()[span.clone()];
            // The field term first, in a loop of plain arithmetic that vectorises.
            match int_focus {
                Some(0) => field_term(kind, mean, var, out, |_| 1.0),
                Some(1) => field_term(kind, mean, var, out, |v| v),
                Some(2) => field_term(kind, mean, var, out, |v| v * v),
                Some(p) => field_term(kind, mean, var, out, |v| v.powi(p)),
                None => field_term(kind, mean, var, out, |v| v.powf(focus)),
            }
            // Then the target term, a table lookup per cell.
            for ((o, &i), &f) in out.iter_mut().zip(&lut.index[span.clone()]).zip(&lut.frac[span]) {
                let i = i as usize;
                *o += mi[i] * (1.0 - f) + mi[i + 1] * f;
            }
        }
    }
}

/// The field term `p̂^γ · ½ln(1 + 1/(σ0²Λ))` of every cell, into `out`.
#[inline(always)]
fn field_term(kind: &KindGain, mean: &[f32], var: &[f32], out: &mut [f32], value: impl Fn(f32) -> f32) {
    for ((o, &m), &v) in out.iter_mut().zip(mean).zip(var) {
        *o = value(m.clamp(0.0, 1.0)) * kind.field_information(1.0 / v.max(1e-9));
    }
}

/// Every cell's target log-odds as a position on the mutual-information table.
///
/// A position is the entry below and the fraction towards the next.
#[derive(Debug, Clone, Default)]
struct LutCoords {
    index: Vec<u32>,
    frac: Vec<f32>,
    /// A belief with decoys or canopy: positions on the kinds' state tables instead.
    rich: bool,
    /// Per cell, the entry of the state table below its log-odds (`[ia][ib]` flattened, with
    /// the table offset of its cover state), and the fractions towards the next on each axis.
    state: Vec<u32>,
    frac_a: Vec<f32>,
    frac_b: Vec<f32>,
    /// Per cell, 1 under canopy.
    cover: Vec<u8>,
}

impl LutCoords {
    /// The cells of `win` (the rest is left as it is).
    // One index walks the accumulators and five outputs alike.
    #[allow(clippy::needless_range_loop)]
    fn load(&mut self, belief: &Belief, win: Rect) {
        self.rich = belief.has_decoys() || !belief.cover().is_empty();
        if !self.rich {
            lut_load(self, belief, win);
            return;
        }
        let w = belief.width();
        let n = w * belief.height();
        self.state.resize(n, 0);
        self.frac_a.resize(n, 0.0);
        self.frac_b.resize(n, 0.0);
        self.cover.resize(n, 0);
        let (ta, target, tb, decoy) = belief.state_parts();
        let scale = 1.0 / crate::belief::LLR_SCALE;
        // The position of log-odds `l` on an axis of `step` nats from −30: index and fraction.
        let place = |l: f64, step: f64, steps: usize| {
            let t = (l.clamp(-30.0, 30.0) + 30.0) / step;
            let i = (t as usize).min(steps - 2);
            (i, (t - i as f64) as f32)
        };
        for y in win.rows() {
            for i in y * w + win.x0 as usize..y * w + win.x1 as usize {
                let a = ta + crate::belief::to_f64(target[i]) * scale;
                let b = decoy.get(i).map_or(-30.0, |&e| tb + crate::belief::to_f64(e) * scale);
                let (ia, fa) = place(a - b.max(0.0), 0.25, gain::TABLE_A);
                let (ib, fb) = place(b, 0.5, gain::TABLE_B);
                let c = usize::from(belief.covered_at(i));
                self.state[i] = ((c * gain::TABLE_A + ia) * gain::TABLE_B + ib) as u32;
                self.frac_a[i] = fa;
                self.frac_b[i] = fb;
                self.cover[i] = c as u8;
            }
        }
    }
}

crate::avx2_dispatch! {
    /// [`LutCoords::load`], compiled for AVX2 too.
    fn lut_load(l: &mut LutCoords, belief: &Belief, win: Rect) {
        let w = belief.width();
        let n = w * belief.height();
        l.index.resize(n, 0);
        l.frac.resize(n, 0.0);
        let c = f64::from(LOGODDS_CLAMP);
        let scale = (MI_LUT - 1) as f64 / (2.0 * c);
        // Loaded only for a belief without decoys, whose log-odds are `prior + evidence`.
        let (prior, evidence, _, _) = belief.state_parts();
        for y in win.rows() {
            let span = y * w + win.x0 as usize..y * w + win.x1 as usize;
            for ((idx, fr), &e) in l.index[span.clone()]
                .iter_mut()
                .zip(l.frac[span.clone()].iter_mut())
                .zip(&evidence[span])
            {
                (*idx, *fr) = lut_position(prior, e, scale);
            }
        }
    }
}

/// Where target log-odds `prior + e / LLR_SCALE` falls on the mutual-information table.
///
/// The table has `scale` entries per unit above `-LOGODDS_CLAMP`; the position is the entry below
/// and the fraction towards the next.
///
/// In plain lane arithmetic, so that a loop over cells vectorises (baseline x86-64 has no
/// packed conversion between `i64` or `usize` and `f64`), with the bits of
/// [`lut_position_reference`]:
/// * `e` converted by [`crate::belief::to_f64`];
/// * `t` (in `0..=MI_LUT - 1`) rounded to an integer by adding and removing 1.5·2⁵², then one
///   down where that rounded up: `t`'s floor, which `as usize` gives.
#[inline(always)]
fn lut_position(prior: f64, e: i64, scale: f64) -> (u32, f32) {
    let c = f64::from(LOGODDS_CLAMP);
    let l = prior + crate::belief::to_f64(e) * (1.0 / crate::belief::LLR_SCALE);
    let t = (l.clamp(-c, c) + c) * scale;
    let r = (t + ROUNDER) - ROUNDER;
    let j = if r > t { r - 1.0 } else { r }.min((MI_LUT - 2) as f64);
    ((j + ROUNDER).to_bits() as u32, (t - j) as f32)
}

/// [`lut_position`] written plainly.
#[cfg(test)]
fn lut_position_reference(prior: f64, e: i64, scale: f64) -> (u32, f32) {
    let c = f64::from(LOGODDS_CLAMP);
    let l = prior + e as f64 * (1.0 / crate::belief::LLR_SCALE);
    let t = (l.clamp(-c, c) + c) * scale;
    let j = (t as usize).min(MI_LUT - 2);
    (j as u32, (t - j as f64) as f32)
}

/// 1.5·2⁵²: the addend that rounds an `f64` to an integer.
///
/// Added to an `f64` of magnitude below 2⁵¹, it leaves the value rounded to an integer in the low
/// bits of the sum's mantissa.
const ROUNDER: f64 = 6_755_399_441_055_744.0;

/// Index of the largest value; ties go to the lowest index.
fn argmax(it: impl Iterator<Item = f32>) -> usize {
    let mut best = (0usize, f32::NEG_INFINITY);
    for (i, v) in it.enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    best.0
}

#[cfg(test)]
mod tests;
