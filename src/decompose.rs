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

use crate::belief::{Belief, Predicted};
use crate::config::{DecomposeConfig, KindConfig};
use crate::grid::{Grid, Pos, Rect};
use crate::kernel::{self, Kernel1d, Scratch};
use crate::sensor::LOGODDS_CLAMP;

/// Number of entries of the mutual-information lookup table over log-odds.
const MI_LUT: usize = 1201;

/// One kind's model for the decomposition.
#[derive(Debug, Clone)]
pub struct KindGain {
    /// The kind's name.
    pub name: String,
    /// Cells per tick.
    pub speed: f32,
    footprint: Kernel1d,
    inv_noise2: f32,
    mi: Vec<f32>,
}

impl KindGain {
    /// Build a kind's gain model.
    pub fn new(k: &KindConfig) -> Self {
        let s = &k.sensor;
        let pt = s.detect + (1.0 - s.detect) * s.false_alarm;
        let mi = (0..MI_LUT)
            .map(|i| {
                let l = -f64::from(LOGODDS_CLAMP) + 2.0 * f64::from(LOGODDS_CLAMP) * i as f64 / (MI_LUT - 1) as f64;
                let q = crate::belief::sigmoid(l);
                mutual_information(q, pt, s.false_alarm) as f32
            })
            .collect();
        Self {
            name: k.name.clone(),
            speed: k.speed as f32,
            footprint: Kernel1d::gaussian(s.radius as usize, s.spread),
            inv_noise2: (1.0 / (s.noise * s.noise)) as f32,
            mi,
        }
    }

    /// Mutual information of one centre-weight look at a cell with target log-odds `l`.
    #[inline]
    pub fn target_information(&self, l: f64) -> f32 {
        let c = f64::from(LOGODDS_CLAMP);
        let t = ((l.clamp(-c, c) + c) / (2.0 * c)) * (MI_LUT - 1) as f64;
        let i = (t as usize).min(MI_LUT - 2);
        let f = (t - i as f64) as f32;
        self.mi[i] * (1.0 - f) + self.mi[i + 1] * f
    }

    /// Field information of one centre-weight reading at a cell of precision `lambda`.
    #[inline]
    pub fn field_information(&self, lambda: f32) -> f32 {
        0.5 * ln_1p(self.inv_noise2 / lambda)
    }
}

/// `ln(1 + x)` for `x ≥ 0`, in plain `f32` arithmetic (no libm call: this runs for every cell
/// and kind at every map refresh, and was the largest single cost of a refresh). Relative error
/// below 1e-6; tiny arguments use the series directly.
#[inline]
pub fn ln_1p(x: f32) -> f32 {
    // Both candidates are computed and one is selected, with no early return: the gain loop
    // then vectorises.
    let small = x - 0.5 * x * x;
    let y = 1.0 + x;
    let bits = y.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
                                                                // ln m = 2·atanh(t), t = (m − 1)/(m + 1) ∈ [0, 1/3): a short odd series suffices.
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    let ln_m = 2.0 * t * (1.0 + t2 * (1.0 / 3.0 + t2 * (0.2 + t2 * (1.0 / 7.0 + t2 * (1.0 / 9.0 + t2 / 11.0)))));
    let ln_y = e as f32 * std::f32::consts::LN_2 + ln_m;
    // Goldberg's correction: the rounding of 1 + x cancels out of ln(y) · x / (y − 1).
    let large = ln_y * (x / (y - 1.0));
    // ∞ stays ∞ and NaN stays NaN; tiny (and negative) arguments use the series.
    let large = if x.is_finite() { large } else { x };
    if x <= 1e-4 {
        small
    } else {
        large
    }
}

/// Binary entropy in nats.
fn entropy(p: f64) -> f64 {
    let h = |x: f64| if x > 0.0 { -x * x.ln() } else { 0.0 };
    h(p) + h(1.0 - p)
}

/// I(target; alarm) for prior `q`, P(alarm | target) = `pt`, P(alarm | none) = `pf`, in nats.
pub fn mutual_information(q: f64, pt: f64, pf: f64) -> f64 {
    let pa = q * pt + (1.0 - q) * pf;
    (entropy(pa) - q * entropy(pt) - (1.0 - q) * entropy(pf)).max(0.0)
}

/// The responsible map at cell and tile resolution, with each kind's gain rate.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponsibleMap {
    /// Kind index responsible for each cell.
    pub cells: Grid<u8>,
    /// Kind index responsible for each tile.
    pub tiles: Grid<u8>,
    /// Tile edge, cells.
    pub tile: usize,
    /// Gain rate of each kind per cell (nats per tick). A map refreshed by a decomposer that
    /// keeps one kind ([`Decomposer::keeping`]) holds that kind's rates only; the others are
    /// empty grids. [`ResponsibleMap::rate`] tells the two apart.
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

/// A refresh's working buffers. They hold nothing between refreshes, so one set per thread
/// serves every agent that thread runs (a large team would otherwise hold one set per agent).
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

    /// This decomposer, but the maps it computes keep only kind `k`'s rates: the other kinds'
    /// rates are computed where a refresh needs them (its window) in a per-thread buffer, and
    /// dropped. Cells, tiles and kind `k`'s rates are bit-identical to a decomposer that keeps
    /// every kind. An agent needs only its own kind's rates; a large team would otherwise hold
    /// every kind's rates for every agent (256 KiB a kind on a 256 × 256 grid).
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

    /// [`Decomposer::gain`] with the target log-odds already placed on the lookup table (they
    /// are the same for every kind).
    fn gain_with(&self, k: usize, pred: &Predicted, lut: &LutCoords, out: &mut Vec<f32>) {
        let (w, h) = (pred.mean.width(), pred.mean.height());
        self.gain_window(k, pred, lut, out, Rect::full(w, h));
    }

    /// The gain of the cells in `win` only, into `out` (grid-sized; cells outside `win` are left
    /// as they are). `lut` must hold the cells of `win`.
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

    /// How far a change of the predicted map or the target belief at one cell reaches in the
    /// responsible map: the widest kind footprint.
    pub fn reach(&self) -> usize {
        self.kinds.iter().map(|k| k.footprint.radius()).max().unwrap_or(0)
    }

    /// [`Decomposer::decompose_into`] of the region a change confined to `changed` can reach:
    /// `changed` grown by [`Decomposer::reach`] and widened to whole tiles. Every cell, rate and
    /// tile there is bit-identical to a whole-map decomposition of the same inputs; the rest of
    /// `out` is left as it is, which is correct when `out` was computed from inputs that differ
    /// from these only inside `changed`. Returns the region recomputed.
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

/// Add a row of cells to the sums of the tiles it crosses: `row` starts at a tile's first column
/// and holds `acc.len()` tiles of `t` cells, the last perhaps cut short. Each sum adds its cells
/// left to right, as one running sum per tile would.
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

/// Every cell's target log-odds as a position on the mutual-information table: the entry below
/// and the fraction towards the next.
#[derive(Debug, Clone, Default)]
struct LutCoords {
    index: Vec<u32>,
    frac: Vec<f32>,
}

impl LutCoords {
    /// The cells of `win` (the rest is left as it is).
    fn load(&mut self, belief: &Belief, win: Rect) {
        lut_load(self, belief, win);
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
        let (prior, evidence) = belief.logodds_parts();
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

/// Where target log-odds `prior + e / LLR_SCALE` falls on the mutual-information table
/// (`scale` entries per unit above `-LOGODDS_CLAMP`): the entry below and the fraction towards
/// the next.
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

/// 1.5·2⁵²: added to an `f64` of magnitude below 2⁵¹, it leaves the value rounded to an integer
/// in the low bits of the sum's mantissa.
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
mod tests {
    use super::*;
    use crate::belief::{PredictScratch, Smoother};
    use crate::config::{parse_kind, BUILTIN_KINDS};
    use crate::world::Prior;

    fn kind(name: &str) -> KindConfig {
        let text = BUILTIN_KINDS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .unwrap_or("");
        parse_kind(text).expect("built-in kind")
    }

    /// A sharp high-probability blob on a low plateau: the accurate kind gets the blob, the
    /// broad, fast kind gets the plateau.
    #[test]
    fn blob_goes_to_the_accurate_kind_and_plateau_to_the_broad_one() {
        let (w, h) = (64, 64);
        let centre = Pos::new(40, 24);
        let field = Grid::from_fn(w, h, |x, y| {
            let d2 = ((x as i32 - centre.x).pow(2) + (y as i32 - centre.y).pow(2)) as f32;
            (-d2 / (2.0 * 1.0f32.powi(2))).exp().max(0.1)
        });
        // The agents' prior is the field itself, with the flat prior variance of an empty map.
        let prior = Prior {
            mean: field.clone(),
            var: Grid::filled(w, h, 1.0 / 12.0),
        };
        let belief = Belief::new(&prior, 6.0 / 4096.0, 0.99);
        let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
        let kinds = [kind("uav"), kind("ugv")];
        let d = Decomposer::new(&kinds, &DecomposeConfig::default());
        let map = d.decompose(&pred, &belief);
        assert_eq!(map.kind_at(centre), 1, "the blob goes to the accurate ugv");
        for far in [Pos::new(5, 5), Pos::new(10, 50), Pos::new(60, 60)] {
            assert_eq!(map.kind_at(far), 0, "the plateau at {far:?} goes to the broad uav");
        }
        let share_ugv = map.cells.as_slice().iter().filter(|&&k| k == 1).count() as f64 / (w * h) as f64;
        assert!(share_ugv < 0.05, "the accurate kind holds only the blob: {share_ugv}");
        assert_eq!(map.tile_kind(map.tile_of(Pos::new(5, 5))), 0);
    }

    /// A suspected target (alarms raised its log-odds) pulls the accurate kind.
    #[test]
    fn suspected_target_goes_to_the_accurate_kind() {
        let kinds = [kind("uav"), kind("ugv")];
        let d = Decomposer::new(&kinds, &DecomposeConfig::default());
        let (uav, ugv) = (&d.kinds()[0], &d.kinds()[1]);
        assert!(ugv.target_information(0.0) > uav.target_information(0.0));
        assert!(
            uav.target_information(-29.0) < 1e-6,
            "nothing to learn where a target is ruled out"
        );
    }

    /// Reused buffers (from another grid size, or a previous refresh) give the same map as a
    /// fresh computation.
    #[test]
    fn decompose_into_reused_buffers_equals_a_fresh_map() {
        let kinds = [kind("uav"), kind("ugv")];
        let d = Decomposer::new(&kinds, &DecomposeConfig::default());
        let map_for = |w: usize, h: usize, seed: u32| {
            let field = Grid::from_fn(w, h, |x, y| {
                (((x * 7 + y * 13 + seed as usize) % 17) as f32 / 17.0).max(0.1)
            });
            let prior = Prior {
                mean: field,
                var: Grid::filled(w, h, 1.0 / 12.0),
            };
            let belief = Belief::new(&prior, 6.0 / (w * h) as f64, 0.99);
            let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
            (pred, belief)
        };
        let (p1, b1) = map_for(40, 24, 1);
        let (p2, b2) = map_for(64, 64, 2);
        let mut reused = d.decompose(&p1, &b1);
        d.decompose_into(&p2, &b2, &mut reused);
        assert_eq!(reused, d.decompose(&p2, &b2));
        d.decompose_into(&p1, &b1, &mut reused);
        assert_eq!(reused, d.decompose(&p1, &b1));
        let mut pred = b1.predict(&Smoother::new(2.0), &mut PredictScratch::default());
        b2.predict_into(&Smoother::new(2.0), &mut PredictScratch::default(), &mut pred);
        assert_eq!(pred, p2);
    }

    #[test]
    fn ln_1p_matches_the_library() {
        let mut x = 1e-7f32;
        while x < 1e7 {
            let (a, b) = (ln_1p(x), x.ln_1p());
            assert!(
                (a - b).abs() <= 2e-6 * b.abs().max(1e-30),
                "ln_1p({x}) = {a}, library {b}"
            );
            x *= 1.37;
        }
        assert_eq!(ln_1p(0.0), 0.0);
    }

    #[test]
    fn mutual_information_bounds() {
        for &q in &[0.001, 0.1, 0.5, 0.9] {
            let mi = mutual_information(q, 0.9, 0.01);
            assert!(mi > 0.0 && mi <= entropy(q) + 1e-12);
        }
        assert!(
            mutual_information(0.3, 0.5, 0.5) < 1e-12,
            "an uninformative sensor gives nothing"
        );
    }

    proptest::proptest! {
        /// The table position in lane arithmetic has the plain conversions' bits, for evidence
        /// anywhere in `i64` and near the table's ends and entries.
        #[test]
        fn lut_position_matches_the_plain_conversions(
            prior in -25.0f64..25.0,
            e in proptest::prop_oneof![
                proptest::num::i64::ANY,
                -(1i64 << 30)..(1i64 << 30),
                proptest::strategy::Strategy::prop_map(-31i64..31, |k| k << 24),
                proptest::strategy::Strategy::prop_map(-1200i64..1200, |k| (k << 24) / 20),
            ],
        ) {
            let scale = (MI_LUT - 1) as f64 / (2.0 * f64::from(LOGODDS_CLAMP));
            let (j, f) = lut_position(prior, e, scale);
            let (rj, rf) = lut_position_reference(prior, e, scale);
            proptest::prop_assert_eq!((j, f.to_bits()), (rj, rf.to_bits()));
        }

        /// Tiles added side by side sum bit for bit as one running sum per tile, cells left to
        /// right, on rows of any length and tiles of any width, the last tile cut short or not.
        #[test]
        fn tile_rows_add_as_running_sums(
            t in 1usize..12,
            row in proptest::collection::vec(-1e6f32..1e6, 0..100),
            start in proptest::collection::vec(-1e3f64..1e3, 10),
        ) {
            let tiles = row.len().div_ceil(t).min(start.len());
            let row = &row[..row.len().min(tiles * t)];
            let mut acc = start[..tiles].to_vec();
            add_tile_row(row, t, &mut acc);
            for (j, &a) in acc.iter().enumerate() {
                let mut s = start[j];
                for &v in &row[j * t..((j + 1) * t).min(row.len())] {
                    s += f64::from(v);
                }
                proptest::prop_assert_eq!(a.to_bits(), s.to_bits());
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]
        /// Refreshing only the region a belief changed in (grown by the smoother's radius), as an
        /// agent does, gives predicted and responsible maps bit-identical to recomputing both
        /// whole, over several rounds of measurements anywhere on grids of any shape and tiling;
        /// and so does each map that keeps one kind's rates only ([`Decomposer::keeping`]), for
        /// its cells, its tiles and the kind it keeps, and it holds no other kind's rates.
        #[test]
        fn windowed_refresh_is_bit_identical_to_a_whole_recompute(
            seed in 0u64..10_000,
            w in 9usize..70,
            h in 9usize..50,
            tile in 1usize..12,
            length in 0.5f64..3.0,
            rounds in proptest::collection::vec(proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0usize..2), 0..5), 1..5),
        ) {
            use crate::grid::Pos;
            use crate::sensor::Sensor;
            let kinds = [kind("uav"), kind("ugv")];
            let d = Decomposer::new(&kinds, &DecomposeConfig { tile, ..Default::default() });
            let cfg = crate::config::WorldConfig { width: w, height: h, ..Default::default() };
            let world = crate::world::World::generate(&cfg, seed);
            let sensors: Vec<Sensor> = kinds.iter().map(|k| Sensor::new(&k.sensor)).collect();
            let fixed: Vec<crate::belief::FixedSensor> = sensors.iter().map(crate::belief::FixedSensor::new).collect();
            let prior = Prior { mean: Grid::filled(w, h, 0.5), var: Grid::filled(w, h, 1.0 / 12.0) };
            let smoother = Smoother::new(length);
            let mut scratch = PredictScratch::default();
            let mut belief = Belief::new(&prior, 6.0 / (w * h) as f64, 0.99);
            let mut pred = belief.predict(&smoother, &mut scratch);
            let mut resp = d.decompose(&pred, &belief);
            let keeping: Vec<Decomposer> = (0..kinds.len()).map(|k| d.clone().keeping(k)).collect();
            let mut kept: Vec<ResponsibleMap> = keeping.iter().map(|dk| dk.decompose(&pred, &belief)).collect();
            for (r, round) in rounds.iter().enumerate() {
                for (i, &(fx, fy, k)) in round.iter().enumerate() {
                    let at = Pos::new((fx * w as f64) as i32, (fy * h as f64) as i32);
                    let mut rng = crate::rng::stream(seed, crate::rng::Purpose::Test, r as u64, i as u64, 0);
                    let m = sensors[k].measure(&world, at, &mut rng);
                    belief.apply(&fixed[k], &m);
                }
                let changed = belief.take_dirty();
                if !changed.is_empty() {
                    let win = changed.grow(smoother.radius() as i32, w, h);
                    belief.predict_window(&smoother, &mut scratch, &mut pred, win);
                    d.decompose_window(&pred, &belief, &mut resp, win);
                    for (dk, map) in keeping.iter().zip(kept.iter_mut()) {
                        dk.decompose_window(&pred, &belief, map, win);
                    }
                }
                let whole_pred = belief.predict(&smoother, &mut PredictScratch::default());
                let whole = d.decompose(&whole_pred, &belief);
                let bits = |g: &Grid<f32>| g.as_slice().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                proptest::prop_assert_eq!(bits(&pred.mean), bits(&whole_pred.mean));
                proptest::prop_assert_eq!(bits(&pred.var), bits(&whole_pred.var));
                proptest::prop_assert_eq!(resp.rates.len(), whole.rates.len());
                for (a, b) in resp.rates.iter().zip(&whole.rates) {
                    proptest::prop_assert_eq!(bits(a), bits(b));
                }
                proptest::prop_assert_eq!(&resp.cells, &whole.cells);
                proptest::prop_assert_eq!(&resp.tiles, &whole.tiles);
                for (k, map) in kept.iter().enumerate() {
                    for j in 0..kinds.len() {
                        match map.rate(j) {
                            Some(rate) if j == k => proptest::prop_assert_eq!(bits(rate), bits(&whole.rates[k])),
                            Some(_) => proptest::prop_assert!(false, "a map keeping kind {} holds kind {}'s rates", k, j),
                            None => proptest::prop_assert!(j != k, "a map keeping kind {} lost its rates", k),
                        }
                    }
                    proptest::prop_assert_eq!(&map.cells, &whole.cells);
                    proptest::prop_assert_eq!(&map.tiles, &whole.tiles);
                }
            }
        }
    }
}
