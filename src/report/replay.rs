//! A run's replay: `replay.bin`, what the web view plays back ([`Replay`]).
//!
//! Written by a [`Recorder`], the [`Progress`] that turns the world's [`Frame`]s into records:
//!
//! - once, the [`Header`]: the grid, the kinds and agents, the truth and the canopy (as bytes),
//!   the targets and decoys, and the scenario's faults;
//! - per tick, a [`TickRecord`]: every agent's position, its marks, its peer messages sent,
//!   delivered and dropped since the last tick (deltas, so each is a byte or two) and those drops
//!   by cause, the agents lost, and the tick's totals and map error;
//! - every `report.every` ticks (when the sampled agents' maps come in), a [`Snapshot`]: the
//!   common map's mean and variance, its responsible map (kind per cell), the tile owners, and
//!   each sampled agent's own mean with its divergence from the common one.
//!
//! Maps are quantised to a byte per cell: means and probabilities on `[0, 1]`, variances on
//! `[0, Header::var_scale]`. So a replay grows by about 7 bytes per agent and tick plus
//! `(3 + sampled agents)` bytes per cell and sample; `benches/README.md` has the measured figures.
//!
//! The file is the 8 bytes `HSREPLAY`, a little-endian `u16` version ([`REPLAY_VERSION`]), then
//! the [`Replay`] in bincode's standard encoding. [`read`] checks all three and reads at most
//! [`MAX_REPLAY`] bytes: a replay from elsewhere is checked like any outside input.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::Scenario;
use crate::decompose::Decomposer;
use crate::grid::Grid;
use crate::runtime::frame::Frame;
use crate::runtime::Progress;
use crate::wire::{DropCause, DropCounts};
use crate::world::World;

/// The version this build writes and reads.
pub const REPLAY_VERSION: u16 = 2;

/// The file's first bytes.
const MAGIC: &[u8; 8] = b"HSREPLAY";

/// The file name in a run directory.
pub const FILE: &str = "replay.bin";

/// The largest replay [`read`] takes.
pub const MAX_REPLAY: usize = 1 << 30;

/// Below this estimated size, `report.replay` unset records a replay.
pub const AUTO_LIMIT: u64 = 64 << 20;

/// What goes wrong reading a replay: one line each.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not a replay.
    #[error("{0}: not a hetsearch replay (no HSREPLAY header)")]
    Foreign(String),
    /// A replay of another version.
    #[error("{path}: replay version {found}; this build reads version {REPLAY_VERSION} (re-run to record it again)")]
    Version {
        /// The file.
        path: String,
        /// Its version.
        found: u16,
    },
    /// Bytes that do not decode, or a replay that contradicts itself.
    #[error("{0}: a damaged replay ({1})")]
    Damaged(String, String),
    /// Writing failed.
    #[error("writing {0}: {1}")]
    Write(String, String),
}

/// One agent, as the replay names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentInfo {
    /// Index into [`Header::kinds`].
    pub kind: u8,
    /// Its policy's name.
    pub policy: String,
}

/// What a replay holds once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Grid width, cells.
    pub width: u32,
    /// Grid height, cells.
    pub height: u32,
    /// The run's seed.
    pub seed: u64,
    /// The run's last possible tick + 1.
    pub max_ticks: u64,
    /// Ticks between snapshots (`report.every`).
    pub every: u32,
    /// Ownership tile edge, cells.
    pub tile: u32,
    /// Kind names, in the team's kind order.
    pub kinds: Vec<String>,
    /// The agents, by id.
    pub agents: Vec<AgentInfo>,
    /// The truth field, a byte per cell (`255·p`), row-major.
    #[serde(with = "cells")]
    pub truth: Vec<u8>,
    /// The canopy, a byte per cell (`255·c`); empty without canopy.
    #[serde(with = "cells")]
    pub canopy: Vec<u8>,
    /// Target cells.
    pub targets: Vec<[u16; 2]>,
    /// Decoy cells.
    pub decoys: Vec<[u16; 2]>,
    /// Variance of a snapshot byte 255 (the prior variance).
    pub var_scale: f32,
    /// The scenario's faults (`[[faults]]`), as JSON.
    pub faults_json: String,
}

/// One tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    /// The tick.
    pub tick: u64,
    /// Every agent's position after the tick.
    pub pos: Vec<[u16; 2]>,
    /// The cells marked this tick: `(agent, [x, y])`.
    pub marks: Vec<(u32, [u16; 2])>,
    /// Per agent, peer messages sent, delivered and dropped since the last tick.
    pub messages: Vec<[u32; 3]>,
    /// Those drops by cause: `(agent, cause, count)`, without the zeros, by agent then cause.
    pub dropped_by_cause: Vec<(u32, DropCause, u32)>,
    /// Agents lost this tick.
    pub lost: Vec<u32>,
    /// Targets marked so far.
    pub targets_marked: u32,
    /// Fraction of cells looked at so far.
    pub coverage: f32,
    /// Mean RMSE of the sampled agents' maps to the truth (latest sample).
    pub rmse: Option<f32>,
    /// Largest divergence of a sampled agent from the common map (latest sample).
    pub divergence: Option<f32>,
    /// Tiles claimed by two agents of a kind.
    pub conflicts: u32,
    /// Live agents.
    pub live: u32,
}

/// The maps at a sample tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The tick.
    pub tick: u64,
    /// The common map's predicted mean, a byte per cell.
    #[serde(with = "cells")]
    pub mean: Vec<u8>,
    /// Its predicted variance, a byte per cell (of [`Header::var_scale`]).
    #[serde(with = "cells")]
    pub var: Vec<u8>,
    /// Its responsible map: the kind index per cell.
    #[serde(with = "cells")]
    pub responsible: Vec<u8>,
    /// Per ownership tile (row-major), the agent claiming it, or `u32::MAX`.
    pub owners: Vec<u32>,
    /// Each sampled agent's own predicted mean (a byte per cell) and its RMS divergence from the
    /// common mean.
    #[serde(with = "agent_cells")]
    pub agents: Vec<(u32, Vec<u8>, f32)>,
}

/// One record, as a live view streams them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Record {
    /// A tick.
    Tick(TickRecord),
    /// A snapshot.
    Snapshot(Snapshot),
}

/// A whole replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// What it holds once.
    pub header: Header,
    /// Every tick, in order.
    pub ticks: Vec<TickRecord>,
    /// Every snapshot, in order.
    pub snapshots: Vec<Snapshot>,
}

impl Replay {
    /// The record of tick `t`, if the run had it.
    pub fn tick(&self, t: u64) -> Option<&TickRecord> {
        // Ticks are 0, 1, 2, ... in order.
        self.ticks.get(usize::try_from(t).ok()?).filter(|r| r.tick == t)
    }

    /// The latest snapshot at or before tick `t`.
    pub fn snapshot_at(&self, t: u64) -> Option<&Snapshot> {
        self.snapshots.iter().take_while(|s| s.tick <= t).last()
    }

    /// Checks what the view relies on: grid-sized maps, one entry per agent, ticks in order.
    fn check(&self) -> Result<(), String> {
        let h = &self.header;
        let cells = h.width as usize * h.height as usize;
        let n = h.agents.len();
        if cells == 0 || h.width > 4096 || h.height > 4096 {
            return Err(format!("a grid of {}×{}", h.width, h.height));
        }
        if h.truth.len() != cells || !(h.canopy.is_empty() || h.canopy.len() == cells) {
            return Err("the truth or the canopy is not one byte per cell".into());
        }
        if h.agents.iter().any(|a| a.kind as usize >= h.kinds.len()) {
            return Err("an agent of no kind".into());
        }
        let inside = |p: &[u16; 2]| u32::from(p[0]) < h.width && u32::from(p[1]) < h.height;
        if !h.targets.iter().chain(&h.decoys).all(inside) {
            return Err("a target or decoy off the grid".into());
        }
        for (i, t) in self.ticks.iter().enumerate() {
            let marks_inside = t.marks.iter().all(|(a, p)| (*a as usize) < n && inside(p));
            let causes_ok = t.dropped_by_cause.iter().all(|(a, _, _)| (*a as usize) < n);
            if t.tick != i as u64
                || !causes_ok
                || t.pos.len() != n
                || t.messages.len() != n
                || !t.pos.iter().all(inside)
                || !marks_inside
            {
                return Err(format!("tick record {i}"));
            }
        }
        let tiles = (h.width.div_ceil(h.tile.max(1)) * h.height.div_ceil(h.tile.max(1))) as usize;
        let mut last = None;
        for s in &self.snapshots {
            let sized = s.mean.len() == cells && s.var.len() == cells && s.responsible.len() == cells;
            let agents_ok = s.agents.iter().all(|(a, m, _)| (*a as usize) < n && m.len() == cells);
            if !sized || !agents_ok || s.owners.len() != tiles || last.is_some_and(|l| s.tick <= l) {
                return Err(format!("the snapshot at tick {}", s.tick));
            }
            last = Some(s.tick);
        }
        Ok(())
    }
}

/// Whether `scenario` records a replay: `report.replay` if set, else whether its estimated size
/// is below [`AUTO_LIMIT`].
pub fn enabled(scenario: &Scenario) -> bool {
    scenario
        .config
        .report
        .replay
        .unwrap_or_else(|| estimated_bytes(scenario) <= AUTO_LIMIT)
}

/// A replay's size, from the scenario alone (every tick run).
pub fn estimated_bytes(scenario: &Scenario) -> u64 {
    let c = &scenario.config;
    let cells = (c.world.width * c.world.height) as u64;
    let n = scenario.team_size() as u64;
    let sampled = crate::runtime::sampled_agents(scenario.team_size()).len() as u64;
    let snapshots = c.max_ticks / u64::from(c.report.every.max(1)) + 1;
    c.max_ticks * n * 8 + snapshots * cells * (3 + sampled)
}

/// A map of bytes: as they are in the file, as one base64 string in JSON (a quarter of the
/// text of a number array, and far faster to write: what a live view sends every sample).
mod cells {
    use base64::Engine as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.serialize_str(&base64::engine::general_purpose::STANDARD.encode(v))
        } else {
            v.serialize(s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        if d.is_human_readable() {
            let text = String::deserialize(d)?;
            base64::engine::general_purpose::STANDARD
                .decode(text)
                .map_err(serde::de::Error::custom)
        } else {
            Vec::deserialize(d)
        }
    }
}

/// [`Snapshot::agents`], each map as [`cells`].
mod agent_cells {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize)]
    struct Out<'a>(u32, #[serde(with = "super::cells")] &'a [u8], f32);

    #[derive(Deserialize)]
    struct In(u32, #[serde(with = "super::cells")] Vec<u8>, f32);

    pub fn serialize<S: Serializer>(v: &[(u32, Vec<u8>, f32)], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|(a, m, d)| Out(*a, m, *d)))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<super::AgentMap>, D::Error> {
        Ok(Vec::<In>::deserialize(d)?
            .into_iter()
            .map(|In(a, m, v)| (a, m, v))
            .collect())
    }
}

fn byte(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn cell(p: crate::grid::Pos) -> [u16; 2] {
    [
        p.x.clamp(0, i32::from(u16::MAX)) as u16,
        p.y.clamp(0, i32::from(u16::MAX)) as u16,
    ]
}

/// A sampled agent's own map in a [`Snapshot`]: its id, a byte per cell, its divergence.
pub type AgentMap = (u32, Vec<u8>, f32);

/// Where a [`Recorder`] also hands its records.
type Sink = Box<dyn FnMut(&Record) + Send>;

/// Records a run's [`Frame`]s as a [`Replay`]; a [`Progress`].
///
/// With a sink ([`Recorder::with_sink`]), every record also goes to it as it is made (the live
/// view).
pub struct Recorder {
    replay: Replay,
    decomposer: Decomposer,
    last: Vec<[u64; 3]>,
    last_dropped: Vec<DropCounts>,
    live: Vec<bool>,
    sink: Option<Sink>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("ticks", &self.replay.ticks.len())
            .field("snapshots", &self.replay.snapshots.len())
            .finish_non_exhaustive()
    }
}

/// The header of `scenario`'s replay: its world drawn again from the seed.
pub fn header(scenario: &Scenario) -> Header {
    let c = &scenario.config;
    let world = World::generate(&c.world, c.seed);
    let has_canopy = c.world.canopy.cover > 0.0;
    Header {
        width: c.world.width as u32,
        height: c.world.height as u32,
        seed: c.seed,
        max_ticks: c.max_ticks,
        every: c.report.every,
        tile: c.decompose.tile as u32,
        kinds: scenario.kinds.iter().map(|k| k.name.clone()).collect(),
        agents: scenario
            .agents
            .iter()
            .map(|a| AgentInfo {
                kind: a.kind as u8,
                policy: <&str>::from(a.policy).to_owned(),
            })
            .collect(),
        truth: world.field.as_slice().iter().map(|&v| byte(v)).collect(),
        canopy: if has_canopy {
            world.canopy.as_slice().iter().map(|&v| byte(v)).collect()
        } else {
            Vec::new()
        },
        targets: world.targets.iter().map(|&p| cell(p)).collect(),
        decoys: world.decoys.iter().map(|&p| cell(p)).collect(),
        var_scale: c.belief.prior_var as f32,
        faults_json: serde_json::to_string(&c.faults).unwrap_or_else(|_| "[]".into()),
    }
}

impl Recorder {
    /// A recorder for a run of `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        let n = scenario.team_size();
        Self {
            replay: Replay {
                header: header(scenario),
                ticks: Vec::new(),
                snapshots: Vec::new(),
            },
            decomposer: Decomposer::new(&scenario.kinds, &scenario.config.decompose),
            last: vec![[0; 3]; n],
            last_dropped: vec![DropCounts::default(); n],
            live: vec![true; n],
            sink: None,
        }
    }

    /// Also hand every record to `sink` as it is made.
    pub fn with_sink(mut self, sink: impl FnMut(&Record) + Send + 'static) -> Self {
        self.sink = Some(Box::new(sink));
        self
    }

    /// The replay's header.
    pub fn header(&self) -> &Header {
        &self.replay.header
    }

    /// The replay so far.
    pub fn finish(self) -> Replay {
        self.replay
    }

    fn emit(&mut self, r: Record) {
        if let Some(s) = self.sink.as_mut() {
            s(&r);
        }
        match r {
            Record::Tick(t) => self.replay.ticks.push(t),
            Record::Snapshot(s) => self.replay.snapshots.push(s),
        }
    }
}

impl Progress for Recorder {
    fn wants_frames(&self) -> bool {
        true
    }

    fn frame(&mut self, f: &Frame<'_>) {
        let n = self.last.len();
        let mut messages = Vec::with_capacity(n);
        for (a, c) in f.counters.iter().enumerate().take(n) {
            let l = &mut self.last[a];
            let d = |now: u64, was: u64| u32::try_from(now.saturating_sub(was)).unwrap_or(u32::MAX);
            messages.push([d(c[0], l[0]), d(c[1], l[1]), d(c[2], l[2])]);
            *l = [c[0], c[1], c[2]];
        }
        let mut dropped_by_cause = Vec::new();
        for (a, now) in f.dropped.iter().enumerate().take(n) {
            let was = &mut self.last_dropped[a];
            for cause in DropCause::ALL {
                let d = now.count(cause).saturating_sub(was.count(cause));
                if d > 0 {
                    dropped_by_cause.push((a as u32, cause, u32::try_from(d).unwrap_or(u32::MAX)));
                }
            }
            was.clone_from(now);
        }
        let mut lost = Vec::new();
        for (a, was) in self.live.iter_mut().enumerate() {
            let now = f.live.contains(&(a as u32));
            if *was && !now {
                lost.push(a as u32);
            }
            *was = now;
        }
        let r = f.row;
        let tick = TickRecord {
            tick: f.tick,
            pos: f.positions.iter().map(|&p| cell(p)).collect(),
            marks: f
                .marks
                .iter()
                .flat_map(|(&a, m)| m.iter().map(move |&p| (a, cell(p))))
                .collect(),
            messages,
            dropped_by_cause,
            lost,
            targets_marked: r.targets_marked as u32,
            coverage: r.coverage as f32,
            rmse: r.rmse.map(|v| v as f32),
            divergence: r.divergence.map(|v| v as f32),
            conflicts: r.conflicts as u32,
            live: r.live as u32,
        };
        self.emit(Record::Tick(tick));
        if let Some(c) = f.common {
            let h = &self.replay.header;
            let scale = h.var_scale.max(f32::MIN_POSITIVE);
            let resp = self.decomposer.decompose(c.predicted, c.belief);
            let (tw, th) = (
                h.width.div_ceil(h.tile.max(1)) as usize,
                h.height.div_ceil(h.tile.max(1)) as usize,
            );
            let mut owners = vec![u32::MAX; tw * th];
            for (&a, tiles) in f.claims {
                if !f.live.contains(&a) {
                    continue;
                }
                for &t in tiles {
                    if let Some(o) = owners.get_mut(t as usize) {
                        *o = (*o).min(a);
                    }
                }
            }
            let snap = Snapshot {
                tick: f.tick,
                mean: c.predicted.mean.as_slice().iter().map(|&v| byte(v)).collect(),
                var: c.predicted.var.as_slice().iter().map(|&v| byte(v / scale)).collect(),
                responsible: resp.cells.as_slice().to_vec(),
                owners,
                agents: c
                    .agents
                    .iter()
                    .map(|(a, g, d)| (*a, g.as_slice().iter().map(|&v| byte(v)).collect(), *d as f32))
                    .collect(),
            };
            self.emit(Record::Snapshot(snap));
        }
    }
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_REPLAY>()
}

/// The bytes of `replay` as a file.
pub fn to_bytes(replay: &Replay) -> Result<Vec<u8>, ReplayError> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&REPLAY_VERSION.to_le_bytes());
    let body =
        bincode::serde::encode_to_vec(replay, config()).map_err(|e| ReplayError::Write(FILE.into(), e.to_string()))?;
    out.extend_from_slice(&body);
    Ok(out)
}

/// A replay from its file's bytes; `name` names it in errors.
pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Replay, ReplayError> {
    if bytes.len() < MAGIC.len() + 2 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ReplayError::Foreign(name.into()));
    }
    let found = u16::from_le_bytes([bytes[8], bytes[9]]);
    if found != REPLAY_VERSION {
        return Err(ReplayError::Version {
            path: name.into(),
            found,
        });
    }
    let (replay, used): (Replay, usize) = bincode::serde::decode_from_slice(&bytes[10..], config())
        .map_err(|e| ReplayError::Damaged(name.into(), e.to_string()))?;
    if used != bytes.len() - 10 {
        return Err(ReplayError::Damaged(name.into(), "bytes after the end".into()));
    }
    replay.check().map_err(|e| ReplayError::Damaged(name.into(), e))?;
    Ok(replay)
}

/// Write `replay` to `dir/replay.bin`; returns its size in bytes.
pub fn write(dir: &Path, replay: &Replay) -> Result<u64, ReplayError> {
    let path = dir.join(FILE);
    let bytes = to_bytes(replay)?;
    std::fs::write(&path, &bytes).map_err(|e| ReplayError::Write(path.display().to_string(), e.to_string()))?;
    Ok(bytes.len() as u64)
}

/// Read the replay at `path`.
pub fn read(path: &Path) -> Result<Replay, ReplayError> {
    let name = path.display().to_string();
    let io = |source| ReplayError::Io {
        path: name.clone(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_REPLAY as u64 {
        return Err(ReplayError::Damaged(
            name,
            format!("{len} bytes, more than {MAX_REPLAY}"),
        ));
    }
    let bytes = std::fs::read(path).map_err(io)?;
    from_bytes(&bytes, &name)
}

/// A map of bytes as a grid of `[0, 1]` values (for figures).
pub fn unit_grid(width: u32, height: u32, bytes: &[u8]) -> Option<Grid<f32>> {
    Grid::from_vec(
        width as usize,
        height as usize,
        bytes.iter().map(|&b| f32::from(b) / 255.0).collect(),
    )
}

#[cfg(test)]
pub(crate) mod tests;
