//! A run's replay as an animated GIF, for papers and READMEs: `hetsearch view RUN_DIR --gif out.gif`.
//!
//! [`write_gif`] plays a [`Replay`] tick by tick through a painter and encodes what it paints;
//! [`render`] paints one tick as RGB pixels (the same painter, for tests and previews). What a
//! frame shows is a [`GifOptions`]. A frame is `width·scale × height·scale` pixels, cell `(0, 0)`
//! at the bottom-left like the report's maps; from the bottom up:
//!
//! - the layer, from the latest snapshot at or before the tick ([`Replay::snapshot_at`]); cells
//!   under canopy are shaded towards a dark green;
//! - trails: each agent's path up to the tick, in its kind's colour;
//! - targets as rings, filled white once marked; decoys as diamonds, filled red once (falsely)
//!   marked;
//! - while a partition fault holds, each side's agents ringed in the side's colour (blue, then
//!   yellow, as the page draws them) and a dashed blue cut between the two sides' centres;
//! - agents as dots in their kind's colour, black-rimmed; a lost agent grey and crossed;
//! - a thin bar along the bottom edge, white up to the tick's share of the run.
//!
//! Every frame uses one global palette of 256 colours fixed by the options (no quantising):
//! overlay colours, 16 kind colours (kinds beyond 16 repeat them), and the layer in 111 levels
//! or classes plus "no data", each also shaded for canopy. So a frame is painted as palette
//! indices, and after the first each holds only the rectangle that changed, its unchanged pixels
//! transparent; the encoding is fast and the file small.

mod draw;
#[cfg(test)]
mod tests;

use std::borrow::Cow;
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::config::FaultConfig;
use crate::figures::category_color;
use crate::report::replay::{Header, Replay, Snapshot};
use draw::{centre, diamond_depth, disc_depth, ring, Canvas};

/// The most frames [`write_gif`] writes; past it, it raises the step.
pub const MAX_FRAMES: usize = 2000;

/// The largest scale, pixels per cell.
pub const MAX_SCALE: u32 = 16;

/// The most pixels in a frame (4096 × 4096).
pub const MAX_PIXELS: u64 = 1 << 24;

/// The picture under the agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Layer {
    /// The truth field (viridis), from the header.
    Truth,
    /// The common map's predicted mean (viridis).
    Mean,
    /// The common map's predicted variance (magma; bright is uncertain).
    Var,
    /// A sampled agent's own predicted mean (viridis); see [`GifOptions::agent`].
    Agent,
    /// The kind responsible for each cell, in category colours.
    Responsible,
    /// The agent claiming each ownership tile, in category colours; unclaimed tiles grey.
    Owners,
    /// No picture: a light grey ground.
    None,
}

/// What the animation shows.
#[derive(Debug, Clone)]
pub struct GifOptions {
    /// The picture under the agents; default [`Layer::Mean`].
    pub layer: Layer,
    /// For [`Layer::Agent`], whose own map: a sampled agent's id; when the snapshot did not
    /// sample it, the snapshot's first sampled agent. Default 0.
    pub agent: u32,
    /// Shade the cells under canopy; default true.
    pub canopy: bool,
    /// Draw targets and decoys; default true.
    pub targets: bool,
    /// Draw each agent's trajectory up to the frame's tick; default true.
    pub trails: bool,
    /// While a partition fault holds, ring each side's agents and draw the cut; default true.
    pub partitions: bool,
    /// Pixels per cell, `1..=16`; default 4.
    pub scale: u32,
    /// Ticks per frame, at least 1; default 1. [`write_gif`] raises it to keep at most
    /// [`MAX_FRAMES`] frames.
    pub step: u32,
    /// Display time of a frame, milliseconds; default 40. GIFs count in hundredths of a second,
    /// so it is rounded to 10 ms, and kept at least 20 ms (browsers show shorter frames for 100).
    pub delay_ms: u32,
}

impl Default for GifOptions {
    fn default() -> Self {
        Self {
            layer: Layer::Mean,
            agent: 0,
            canopy: true,
            targets: true,
            trails: true,
            partitions: true,
            scale: 4,
            step: 1,
            delay_ms: 40,
        }
    }
}

/// Why an animation could not be written: one line each.
#[derive(Debug, thiserror::Error)]
pub enum GifError {
    /// A scale outside `1..=16`.
    #[error("--scale {0}: must be in 1..={MAX_SCALE}")]
    Scale(u32),
    /// A step of 0.
    #[error("--step 0: must be at least 1")]
    Step,
    /// A replay without a tick.
    #[error("no ticks in the replay")]
    NoTicks,
    /// Frames wider or taller than a GIF holds, or more pixels than [`MAX_PIXELS`].
    #[error("a frame of {0}×{1} px is too large (at most 65535 px a side, {MAX_PIXELS} px in all); lower --scale")]
    TooLarge(u64, u64),
    /// The output file or its folder could not be created.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the file system said.
        #[source]
        source: std::io::Error,
    },
    /// Encoding or writing a frame failed.
    #[error("writing {path}: {source}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// What the encoder said.
        #[source]
        source: ::gif::EncodingError,
    },
}

/// Write the animation of `replay` to `path`; returns the number of frames.
///
/// One frame every `opts.step` ticks from tick 0, and one at the last tick; if that would be
/// more than [`MAX_FRAMES`], the step is raised until it is not. The animation loops forever.
/// The folder of `path` is created when missing.
pub fn write_gif(replay: &Replay, opts: &GifOptions, path: &Path) -> Result<usize, GifError> {
    let mut painter = Painter::new(replay, opts)?;
    let last = replay.ticks.last().map_or(0, |r| r.tick);
    let mut ticks = frame_ticks(last, opts.step);
    // A replay read from a file has every tick; one built by hand may not.
    ticks.retain(|&t| replay.tick(t).is_some());
    if ticks.is_empty() {
        return Err(GifError::NoTicks);
    }
    let io = |p: &Path| {
        let path = p.to_path_buf();
        move |source| GifError::Io { path, source }
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let file = std::io::BufWriter::new(std::fs::File::create(path).map_err(io(path))?);
    let encode = |source| GifError::Encode {
        path: path.to_path_buf(),
        source,
    };
    let pw = painter.w;
    let mut enc =
        ::gif::Encoder::new(file, pw as u16, painter.h as u16, &colors(opts.layer).concat()).map_err(encode)?;
    enc.set_repeat(::gif::Repeat::Infinite).map_err(encode)?;
    let delay = (opts.delay_ms.saturating_add(5) / 10).clamp(2, u32::from(u16::MAX)) as u16;
    let (mut prev, mut crop) = (Vec::new(), Vec::new());
    for &t in &ticks {
        let cur = painter.paint(t).unwrap_or(&[]);
        // After the first frame, only what changed, the rest transparent: the previous frame
        // shows through.
        let [left, top, width, height] = delta(&prev, cur, pw, &mut crop).map(|v| v as u16);
        let frame = ::gif::Frame {
            delay,
            left,
            top,
            width,
            height,
            transparent: Some(CLEAR),
            buffer: Cow::Borrowed(&crop),
            ..::gif::Frame::default()
        };
        enc.write_frame(&frame).map_err(encode)?;
        prev.clear();
        prev.extend_from_slice(cur);
    }
    enc.into_inner().and_then(|mut f| f.flush()).map_err(io(path))?;
    Ok(ticks.len())
}

/// One frame's RGB pixels at tick `t`: `(width, height, pixels)`, `width·scale × height·scale`,
/// row-major, 3 bytes a pixel.
///
/// `None` when the replay has no tick `t` or the options are refused (see [`GifError`]).
pub fn render(replay: &Replay, opts: &GifOptions, t: u64) -> Option<(u32, u32, Vec<u8>)> {
    let mut painter = Painter::new(replay, opts).ok()?;
    let (w, h, colors) = (painter.w as u32, painter.h as u32, colors(opts.layer));
    let rgb = painter.paint(t)?.iter().flat_map(|&i| colors[usize::from(i)]).collect();
    Some((w, h, rgb))
}

/// The ticks with a frame: every `step` from 0, and `last`; the step raised until they are at
/// most [`MAX_FRAMES`].
fn frame_ticks(last: u64, step: u32) -> Vec<u64> {
    // floor(last / step) + 1 multiples, and `last`: at most MAX_FRAMES for step >= last / 1998.
    let step = u64::from(step.max(1)).max(last.div_ceil(MAX_FRAMES as u64 - 2));
    let mut ticks: Vec<u64> = (0..=last).step_by(step as usize).collect();
    if ticks.last() != Some(&last) {
        ticks.push(last);
    }
    ticks
}

/// The rectangle `[left, top, width, height]` of the pixels of `cur` that differ from `prev`,
/// into `crop` with the unchanged ones `CLEAR`; all of `cur` when `prev` is no frame of its size.
/// With no change, one transparent pixel (a GIF frame has at least one).
fn delta(prev: &[u8], cur: &[u8], w: usize, crop: &mut Vec<u8>) -> [usize; 4] {
    crop.clear();
    if prev.len() != cur.len() {
        crop.extend_from_slice(cur);
        return [0, 0, w, cur.len() / w.max(1)];
    }
    let rows = |y: &usize| prev[y * w..(y + 1) * w] != cur[y * w..(y + 1) * w];
    let h = cur.len() / w.max(1);
    let (y0, y1) = (0..h)
        .find(rows)
        .map_or((0, 0), |y0| (y0, (y0..h).rev().find(rows).unwrap_or(y0)));
    let cols = |x: &usize| (y0..=y1).any(|y| prev[y * w + x] != cur[y * w + x]);
    let (x0, x1) = (0..w)
        .find(cols)
        .map_or((0, 0), |x0| (x0, (x0..w).rev().find(cols).unwrap_or(x0)));
    for y in y0..=y1 {
        let (p, c) = (&prev[y * w + x0..=y * w + x1], &cur[y * w + x0..=y * w + x1]);
        crop.extend(p.iter().zip(c).map(|(p, c)| if p == c { CLEAR } else { *c }));
    }
    [x0, y0, x1 - x0 + 1, y1 - y0 + 1]
}

// The palette: overlay colours, kind colours, the layer's levels, and those shaded for canopy.
const BLACK: u8 = 0;
const WHITE: u8 = 1;
const LOST: u8 = 2;
const RED: u8 = 3;
const BAR: u8 = 4;
/// The two sides of a partition.
const SIDE: [u8; 2] = [5, 6];
/// Never painted: a frame's transparent index, and the trail buffer's "no trail".
const CLEAR: u8 = 15;
const KIND0: u8 = 16;
const KINDS: usize = 16;
const LAYER0: u8 = 32;
/// Levels (or classes) of a layer, the last being "no data".
const LEVELS: usize = 112;
const NO_DATA: u8 = LEVELS as u8 - 1;
const SHADED0: u8 = LAYER0 + LEVELS as u8;

#[rustfmt::skip]
const OVERLAY_RGB: [[u8; 3]; 7] = [
    [0, 0, 0], [255, 255, 255], [150, 150, 150], [215, 40, 40], [50, 50, 50],
    [66, 165, 245], [255, 238, 88],
];
/// What a canopy cell is mixed with, and how much: a dark green, as the figures hatch it.
const CANOPY: ([u8; 3], f32) = ([20, 60, 25], 0.35);
/// The ground of [`Layer::None`].
const GROUND_RGB: [u8; 3] = [245, 245, 245];
/// A cell without data: before the first snapshot, or of a tile no one claims.
const NO_DATA_RGB: [u8; 3] = [215, 215, 215];
/// How much category colours are lightened (as the report's category maps do).
const CATEGORY_TINT: f32 = 0.45;

/// Matplotlib's viridis and magma at every 32nd entry, the palettes of the report's maps; the
/// figures keep their tables to themselves.
#[rustfmt::skip]
const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84], [71, 45, 123], [59, 82, 139], [44, 114, 142], [33, 145, 140],
    [40, 174, 128], [94, 201, 98], [173, 220, 48], [253, 231, 37],
];
#[rustfmt::skip]
const MAGMA: [[u8; 3]; 9] = [
    [0, 0, 4], [29, 17, 71], [81, 18, 124], [131, 38, 129], [183, 55, 121],
    [231, 82, 99], [252, 137, 97], [254, 196, 136], [252, 253, 191],
];

fn ramp(knots: &[[u8; 3]; 9], v: f32) -> [u8; 3] {
    let x = v.clamp(0.0, 1.0) * 8.0;
    let k = (x as usize).min(7);
    mix(knots[k], knots[k + 1], x - k as f32)
}

fn mix(a: [u8; 3], b: [u8; 3], amount: f32) -> [u8; 3] {
    let m = |c: usize| (f32::from(a[c]) * (1.0 - amount) + f32::from(b[c]) * amount).round() as u8;
    [m(0), m(1), m(2)]
}

/// The colour of level (or class) `i` of `layer`.
fn level_rgb(layer: Layer, i: usize) -> [u8; 3] {
    let v = i as f32 / (LEVELS - 2) as f32;
    match layer {
        Layer::None => GROUND_RGB,
        _ if i == usize::from(NO_DATA) => NO_DATA_RGB,
        Layer::Truth | Layer::Mean | Layer::Agent => ramp(&VIRIDIS, v),
        Layer::Var => ramp(&MAGMA, v),
        Layer::Responsible | Layer::Owners => {
            let (r, g, b) = category_color(i);
            mix([r, g, b], [255; 3], CATEGORY_TINT)
        }
    }
}

/// The 256 colours of an animation of `layer`.
fn colors(layer: Layer) -> Vec<[u8; 3]> {
    let mut pal = vec![[0u8; 3]; 256];
    pal[..OVERLAY_RGB.len()].copy_from_slice(&OVERLAY_RGB);
    pal[usize::from(CLEAR)] = [255, 0, 255];
    for k in 0..KINDS {
        let (r, g, b) = category_color(k);
        pal[usize::from(KIND0) + k] = [r, g, b];
    }
    for i in 0..LEVELS {
        let c = level_rgb(layer, i);
        pal[usize::from(LAYER0) + i] = c;
        pal[usize::from(SHADED0) + i] = mix(c, CANOPY.0, CANOPY.1);
    }
    pal
}

/// A byte map's level: `0..=LEVELS - 2`.
fn level(b: u8) -> u8 {
    ((u32::from(b) * (LEVELS as u32 - 2) + 127) / 255) as u8
}

/// Paints a replay's frames as palette indices, keeping what grows tick by tick (trails, marks,
/// losses) so that frames painted in order cost a frame each, not a replay each.
struct Painter<'r> {
    replay: &'r Replay,
    opts: GifOptions,
    /// Frame size, pixels, and the scale.
    w: usize,
    h: usize,
    s: usize,
    /// The layer's pixels, and the snapshot (by index) it was painted from.
    base: Vec<u8>,
    base_of: Option<Option<usize>>,
    /// Trail pixels (`CLEAR` where none), drawn up to tick `next - 1`.
    trails: Vec<u8>,
    marked: BTreeSet<[u16; 2]>,
    lost: Vec<bool>,
    next: u64,
    frame: Vec<u8>,
    /// The replay's partition faults: each side's agents (those in the team), from, to.
    cuts: Vec<([Vec<usize>; 2], u64, u64)>,
}

/// The partition faults of a replay's scenario, each side kept to agents in the team.
///
/// The faults are JSON from a file: ones that do not parse are not drawn (as on the page).
fn partitions(hd: &Header) -> Vec<([Vec<usize>; 2], u64, u64)> {
    let faults: Vec<FaultConfig> = serde_json::from_str(&hd.faults_json).unwrap_or_default();
    let team = hd.agents.len();
    let within = |g: Vec<usize>| g.into_iter().filter(|&a| a < team).collect();
    faults
        .into_iter()
        .filter_map(|f| match f {
            FaultConfig::Partition { groups, from, to } => Some((groups.map(within), from, to)),
            _ => None,
        })
        .collect()
}

impl<'r> Painter<'r> {
    fn new(replay: &'r Replay, opts: &GifOptions) -> Result<Self, GifError> {
        if !(1..=MAX_SCALE).contains(&opts.scale) {
            return Err(GifError::Scale(opts.scale));
        }
        if opts.step == 0 {
            return Err(GifError::Step);
        }
        if replay.ticks.is_empty() {
            return Err(GifError::NoTicks);
        }
        let (s, hd) = (u64::from(opts.scale), &replay.header);
        let (width, height) = (u64::from(hd.width) * s, u64::from(hd.height) * s);
        if width == 0 || height == 0 || width > 65535 || height > 65535 || width * height > MAX_PIXELS {
            return Err(GifError::TooLarge(width, height));
        }
        let n = (width * height) as usize;
        Ok(Self {
            replay,
            opts: opts.clone(),
            w: width as usize,
            h: height as usize,
            s: s as usize,
            base: vec![0; n],
            base_of: None,
            trails: if opts.trails { vec![CLEAR; n] } else { Vec::new() },
            marked: BTreeSet::new(),
            lost: vec![false; hd.agents.len()],
            next: 0,
            frame: vec![0; n],
            cuts: if opts.partitions { partitions(hd) } else { Vec::new() },
        })
    }

    /// The frame at tick `t`, as palette indices; `None` when the replay has no tick `t`.
    fn paint(&mut self, t: u64) -> Option<&[u8]> {
        let replay = self.replay;
        let now = replay.tick(t)?;
        if t < self.next {
            self.trails.fill(CLEAR);
            self.marked.clear();
            self.lost.fill(false);
            self.next = 0;
        }
        for i in self.next..=t {
            self.advance(i);
        }
        self.next = t + 1;
        let snap = replay.snapshots.iter().rposition(|s| s.tick <= t);
        if self.base_of != Some(snap) {
            self.paint_base(snap.map(|i| &replay.snapshots[i]));
            self.base_of = Some(snap);
        }
        self.frame.copy_from_slice(&self.base);
        let trails = self.frame.iter_mut().zip(&self.trails);
        trails.filter(|(_, &p)| p != CLEAR).for_each(|(f, &p)| *f = p);
        let (s, hd) = (self.s as i32, &replay.header);
        let mut canvas = Canvas::over(&mut self.frame, self.w);
        let bw = (s as f32 / 4.0).max(1.0);
        if self.opts.targets {
            let r = (s * 5 / 4).max(3);
            for p in &hd.targets {
                let filled = self.marked.contains(p);
                canvas.stamp(centre(hd.height, s, *p), r, |dx, dy| {
                    ring(disc_depth(r, dx, dy), bw, filled, WHITE)
                });
            }
            let r = r + 1;
            for p in &hd.decoys {
                let filled = self.marked.contains(p);
                canvas.stamp(centre(hd.height, s, *p), r, |dx, dy| {
                    ring(diamond_depth(r, dx, dy), bw, filled, RED)
                });
            }
        }
        let r = s.max(2);
        for (sides, ..) in self.cuts.iter().filter(|(_, from, to)| (*from..*to).contains(&t)) {
            let at: [Vec<(i32, i32)>; 2] = sides.clone().map(|g| {
                g.iter()
                    .filter_map(|&a| now.pos.get(a))
                    .map(|p| centre(hd.height, s, *p))
                    .collect()
            });
            if let (Some(c0), Some(c1)) = (mean_point(&at[0]), mean_point(&at[1])) {
                // The perpendicular bisector of the two centres, across the frame.
                let (mx, my, dx, dy) = ((c0.0 + c1.0) / 2.0, (c0.1 + c1.1) / 2.0, c1.0 - c0.0, c1.1 - c0.1);
                let k = (self.w.max(self.h) as f32) / dx.hypot(dy).max(1e-3);
                let end = |sign: f32| ((mx - sign * dy * k) as i32, (my + sign * dx * k) as i32);
                canvas.dashed(end(1.0), end(-1.0), (s / 4).max(1), 3 * s.max(2), SIDE[0]);
            }
            for (side, points) in at.iter().enumerate() {
                for &c in points {
                    canvas.stamp(c, r + 1 + 2 * bw.ceil() as i32, |dx, dy| {
                        let d = disc_depth(r + 1 + 2 * bw.ceil() as i32, dx, dy);
                        (d > 0.0 && d < 1.5 * bw).then_some(SIDE[side])
                    });
                }
            }
        }
        for (a, p) in now.pos.iter().enumerate() {
            let lost = self.lost.get(a) == Some(&true);
            let fill = if lost { LOST } else { kind_color(hd, a) };
            canvas.stamp(centre(hd.height, s, *p), r + 1, |dx, dy| {
                let crossed = lost && (((dx.abs() - dy.abs()).abs() as f32) < bw);
                let d = disc_depth(r, dx, dy);
                (d > 0.0 || crossed).then_some(if d < bw || crossed { BLACK } else { fill })
            });
        }
        let last = replay.ticks.last().map_or(0, |r| r.tick).max(1);
        let done = (self.w as u64 * t.min(last) / last) as usize;
        let bar = (self.s / 2).max(1);
        for y in self.h - bar..self.h {
            let row = &mut self.frame[y * self.w..(y + 1) * self.w];
            row[..done].fill(WHITE);
            row[done..].fill(BAR);
        }
        Some(&self.frame)
    }

    /// Take tick `i`'s marks, losses and trail segments.
    fn advance(&mut self, i: u64) {
        let Some(rec) = self.replay.tick(i) else { return };
        self.marked.extend(rec.marks.iter().map(|(_, p)| *p));
        let prev = i.checked_sub(1).and_then(|p| self.replay.tick(p));
        if let (Some(prev), true) = (prev, self.opts.trails) {
            let (hd, s) = (&self.replay.header, self.s as i32);
            let at = |p: &[u16; 2]| centre(hd.height, s, *p);
            let mut canvas = Canvas::over(&mut self.trails, self.w);
            for (a, (p, q)) in prev.pos.iter().zip(&rec.pos).enumerate() {
                if self.lost.get(a) != Some(&true) {
                    canvas.line(at(p), at(q), (s / 4).max(1), kind_color(hd, a));
                }
            }
        }
        for &a in &rec.lost {
            if let Some(l) = self.lost.get_mut(a as usize) {
                *l = true;
            }
        }
    }

    /// Paint the layer from `snap` (and the header), shaded under canopy, into `base`.
    fn paint_base(&mut self, snap: Option<&Snapshot>) {
        let (hd, layer) = (&self.replay.header, self.opts.layer);
        let (gw, gh) = (hd.width as usize, hd.height as usize);
        let agent = snap.and_then(|s| {
            let sampled = s.agents.iter().find(|(a, ..)| *a == self.opts.agent);
            sampled.or(s.agents.first()).map(|(_, m, _)| m)
        });
        let bytes = match layer {
            Layer::Truth => Some(&hd.truth),
            Layer::Mean => snap.map(|s| &s.mean),
            Layer::Var => snap.map(|s| &s.var),
            Layer::Agent => agent.or(snap.map(|s| &s.mean)),
            Layer::Responsible | Layer::Owners | Layer::None => None,
        };
        let tile = hd.tile.max(1) as usize;
        let class = |c: Option<u32>| {
            c.filter(|&c| c != u32::MAX)
                .map_or(NO_DATA, |c| (c % (LEVELS as u32 - 1)) as u8)
        };
        let cell = |i: usize| match layer {
            Layer::None => 0,
            Layer::Responsible => class(snap.and_then(|s| s.responsible.get(i)).map(|&k| u32::from(k))),
            Layer::Owners => {
                let tile_of = (i / gw / tile) * gw.div_ceil(tile) + (i % gw) / tile;
                class(snap.and_then(|s| s.owners.get(tile_of)).copied())
            }
            _ => bytes.and_then(|m| m.get(i)).map_or(NO_DATA, |&b| level(b)),
        };
        let s = self.s;
        let mut row = vec![0u8; self.w];
        for y in 0..gh {
            for x in 0..gw {
                let i = y * gw + x;
                let shaded = self.opts.canopy && hd.canopy.get(i).is_some_and(|&c| c >= 128);
                let index = cell(i) + if shaded { SHADED0 } else { LAYER0 };
                row[x * s..(x + 1) * s].fill(index);
            }
            // Row 0 at the bottom.
            let top = (gh - 1 - y) * s;
            for py in top..top + s {
                self.base[py * self.w..(py + 1) * self.w].copy_from_slice(&row);
            }
        }
    }
}

/// The mean of `points`; `None` for none.
fn mean_point(points: &[(i32, i32)]) -> Option<(f32, f32)> {
    let n = points.len() as f32;
    let (x, y) = points
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.0 as f32, y + p.1 as f32));
    (!points.is_empty()).then(|| (x / n, y / n))
}

/// The colour (index) of agent `a`'s kind.
fn kind_color(hd: &Header, a: usize) -> u8 {
    KIND0 + (hd.agents.get(a).map_or(0, |i| usize::from(i.kind)) % KINDS) as u8
}
