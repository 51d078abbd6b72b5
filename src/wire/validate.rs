//! The checks of a decoded peer message against what only its receiver knows.
//!
//! Decoding ([`decode_peer`](super::decode_peer)) checks the bytes; [`validate_peer`] checks what
//! they say: a known sender that is not the receiver, a tick not in the receiver's future, cells
//! and positions in the grid, footprints that match the sender's kind, finite and bounded
//! values. An observation's checks run on its [`ObsFacts`], which a receiver gets from a whole
//! observation or from its bytes alone.

use super::counters::DropCause;
use super::digest::records_valid;
use super::messages::{Control, Header, PeerBody, PeerMessage, MAX_REPAIR};
use super::VERSION;
use crate::config::Scenario;
use crate::grid::{Pos, Rect};
use crate::sensor::{Measurement, Observation};

/// Largest absolute reading accepted: readings are the field (in \[0, 1\]) plus noise.
pub const MAX_READING: f32 = 1.0e3;

/// Check a decoded peer message against what the receiver knows: the team, the kinds, the grid.
///
/// `me` is the receiver's id; `tick` its current tick.
pub fn validate_peer(msg: &PeerMessage, scenario: &Scenario, me: u32, tick: u64) -> Result<(), DropCause> {
    validate_header(&msg.header, scenario, me, tick)?;
    validate_body(msg, scenario, tick)
}

/// The header checks of [`validate_peer`].
pub(super) fn validate_header(h: &Header, scenario: &Scenario, me: u32, tick: u64) -> Result<(), DropCause> {
    if h.version != VERSION {
        return Err(DropCause::Version);
    }
    let n = scenario.team_size() as u32;
    if h.sender >= n || h.sender == me {
        return Err(DropCause::UnknownSender);
    }
    if h.tick > tick {
        return Err(DropCause::FromFuture);
    }
    let (w, hgt) = (scenario.config.world.width, scenario.config.world.height);
    let in_grid = |p: Pos| p.x >= 0 && p.y >= 0 && (p.x as usize) < w && (p.y as usize) < hgt;
    if !in_grid(h.pos) {
        return Err(DropCause::OutOfRange);
    }
    Ok(())
}

/// [`validate_peer`] past the header, of a message whose header names a sender in the team.
pub(super) fn validate_body(msg: &PeerMessage, scenario: &Scenario, tick: u64) -> Result<(), DropCause> {
    let h = &msg.header;
    let n = scenario.team_size() as u32;
    let (w, hgt) = (scenario.config.world.width, scenario.config.world.height);
    match &msg.body {
        PeerBody::Observation(o) => validate_observation(o, scenario, tick),
        PeerBody::Digest(v) => records_valid(v.records(), n).then_some(()).ok_or(DropCause::OutOfRange),
        PeerBody::Repair(obs) => {
            if obs.is_empty() || obs.len() > MAX_REPAIR {
                return Err(DropCause::OutOfRange);
            }
            obs.iter().try_for_each(|o| validate_observation(o, scenario, tick))
        }
        PeerBody::Summary {
            covers,
            rows,
            prec,
            info,
            evidence,
            decoy,
        } => {
            let (y0, y1) = (rows[0] as usize, rows[1] as usize);
            let cells = y1.saturating_sub(y0) * w;
            // Decoy evidence comes exactly when the world has decoys.
            let decoys = if scenario.config.world.decoys > 0 { cells } else { 0 };
            if y0 >= y1
                || y1 > hgt
                || prec.len() != cells
                || info.len() != cells
                || evidence.len() != cells
                || decoy.len() != decoys
            {
                return Err(DropCause::OutOfRange);
            }
            // No cell can hold more precision than `covers` readings at the most precise centre.
            let kind = &scenario.kinds[scenario.agents[h.sender as usize].kind].sensor;
            let max = (*covers as f64 + 1.0) * crate::belief::FIELD_SCALE / (kind.noise * kind.noise);
            if prec.iter().any(|&p| p < 0 || p as f64 > max) {
                return Err(DropCause::NonFinite);
            }
            Ok(())
        }
        PeerBody::Claims(b) => {
            if b.agent != h.sender {
                return Err(DropCause::Forged);
            }
            if usize::from(b.kind) != scenario.agents[h.sender as usize].kind {
                return Err(DropCause::KindMismatch);
            }
            if b.tick > tick {
                return Err(DropCause::FromFuture);
            }
            let t = scenario.config.decompose.tile;
            let tiles = (w.div_ceil(t) * hgt.div_ceil(t)) as u32;
            let mut last: Option<u32> = None;
            for &(i, v) in &b.tiles {
                if i >= tiles || last.is_some_and(|l| i <= l) || b.tiles.len() > 4096 {
                    return Err(DropCause::OutOfRange);
                }
                if !v.is_finite() || v < 0.0 {
                    return Err(DropCause::NonFinite);
                }
                last = Some(i);
            }
            Ok(())
        }
    }
}

/// Check a control message from the world to agent `me`.
///
/// The agent's last measurement was at tick `last` (if any). The world's bytes are checked like a
/// peer's.
///
/// A measurement's tick must follow the last one; its footprint is the receiver's sensor around
/// a position on the grid (or, when the run is blind, the empty one at that position), with one
/// bounded reading per cell and alarms inside it. A prior's rows must lie in the grid, with one
/// finite mean and one finite, positive variance per cell. Peer counts are none or one per agent.
pub fn validate_control(c: &Control, scenario: &Scenario, me: u32, last: Option<u64>) -> Result<(), DropCause> {
    let version = match c {
        Control::Prior { version, .. } | Control::Measure { version, .. } | Control::Stop { version, .. } => *version,
    };
    if version != VERSION {
        return Err(DropCause::Version);
    }
    // Peer counts: none, or one per agent of the team.
    if let Control::Measure { peers_sent, .. } | Control::Stop { peers_sent, .. } = c {
        if !peers_sent.is_empty() && peers_sent.len() != scenario.team_size() {
            return Err(DropCause::OutOfRange);
        }
    }
    let (w, h) = (scenario.config.world.width, scenario.config.world.height);
    match c {
        Control::Stop { .. } => Ok(()),
        Control::Prior { rows, mean, var, .. } => {
            let (y0, y1) = (rows[0] as usize, rows[1] as usize);
            if !(y0 < y1 && y1 <= h && mean.len() == (y1 - y0) * w && var.len() == mean.len()) {
                return Err(DropCause::OutOfRange);
            }
            if !mean.iter().chain(var).all(|v| v.is_finite()) || !var.iter().all(|&v| v > 0.0) {
                return Err(DropCause::NonFinite);
            }
            Ok(())
        }
        Control::Measure { tick, measurement, .. } => {
            if last.is_some_and(|l| *tick <= l) {
                return Err(DropCause::Replayed);
            }
            let Some(agent) = scenario.agents.get(me as usize) else {
                return Err(DropCause::UnknownSender);
            };
            if is_blind(measurement) {
                let p = measurement.pos;
                return if p.x >= 0 && p.y >= 0 && (p.x as usize) < w && (p.y as usize) < h {
                    Ok(())
                } else {
                    Err(DropCause::OutOfRange)
                };
            }
            let facts = ObsFacts::of_measurement(me, agent.kind as u16, *tick, measurement);
            validate_facts(&facts, scenario, *tick)
        }
    }
}

/// Whether a measurement is the world's blind one.
///
/// The blind one is an empty footprint at the position, with nothing read.
fn is_blind(m: &Measurement) -> bool {
    let (p, r) = (m.pos, m.rect);
    (r.x0, r.y0, r.x1, r.y1) == (p.x, p.y, p.x, p.y) && m.readings.is_empty() && m.alarms.is_empty() && m.cover.is_empty()
}

/// Check one observation (fresh, or relayed by another agent).
pub fn validate_observation(o: &Observation, scenario: &Scenario, tick: u64) -> Result<(), DropCause> {
    validate_facts(&ObsFacts::of(o), scenario, tick)
}

/// What [`validate_observation`] checks of an observation, apart from the observation.
///
/// Its fields, how many readings it has and whether they are all in bounds, and its alarms'
/// order: a receiver gets these from a whole observation or from its bytes alone.
pub(super) struct ObsFacts {
    /// The observing agent.
    pub(super) agent: u32,
    kind: u16,
    /// The observation's number.
    pub(super) number: u64,
    tick: u64,
    pos: Pos,
    rect: Rect,
    readings: usize,
    readings_in_bounds: bool,
    alarms: Alarms,
    /// The cover runs' boundaries, checked as alarms are, and how many there are.
    cover: Alarms,
    cover_len: usize,
}

impl ObsFacts {
    /// The facts of `o`.
    pub(super) fn of(o: &Observation) -> Self {
        Self::of_measurement(o.agent, o.kind, o.tick, &o.measurement).numbered(o.number)
    }

    /// The facts of a measurement `agent` (of `kind`) took at `tick`.
    fn of_measurement(agent: u32, kind: u16, tick: u64, m: &Measurement) -> Self {
        let mut alarms = Alarms::new();
        for &a in &m.alarms {
            alarms.add(a);
        }
        let mut cover = Alarms::new();
        for &c in &m.cover {
            cover.add(c);
        }
        ObsFacts {
            agent,
            kind,
            number: 0,
            tick,
            pos: m.pos,
            rect: m.rect,
            readings: m.readings.len(),
            readings_in_bounds: readings_in_bounds(m.readings.iter().copied()),
            alarms,
            cover,
            cover_len: m.cover.len(),
        }
    }

    fn numbered(self, number: u64) -> Self {
        ObsFacts { number, ..self }
    }
}

/// Whether every reading is at most [`MAX_READING`] in size.
///
/// `|z| ≤ MAX_READING` is false for NaN and ±∞ too. Folded without short-circuit, the check
/// vectorises (every agent checks every peer's footprint).
#[inline]
fn readings_in_bounds(z: impl Iterator<Item = f32>) -> bool {
    z.fold(true, |ok, z| ok & (z.abs() <= MAX_READING))
}

/// Whether alarm cells, added in turn, are strictly increasing, and the last one.
///
/// They are all within a footprint exactly when they increase and the last is below its area.
/// (The area is computed only once the footprint is known to be sane: a hostile rectangle's
/// would overflow.)
struct Alarms {
    last: Option<u32>,
    increasing: bool,
}

impl Alarms {
    fn new() -> Self {
        Alarms {
            last: None,
            increasing: true,
        }
    }

    fn add(&mut self, a: u32) {
        self.increasing &= self.last.is_none_or(|l| a > l);
        self.last = Some(a);
    }

    fn within(&self, area: usize) -> bool {
        self.increasing && self.last.is_none_or(|a| (a as usize) < area)
    }
}

/// The checks of [`validate_observation`], on an observation's facts.
pub(super) fn validate_facts(f: &ObsFacts, scenario: &Scenario, tick: u64) -> Result<(), DropCause> {
    let n = scenario.team_size() as u32;
    if f.agent >= n {
        return Err(DropCause::UnknownSender);
    }
    if f.tick > tick {
        return Err(DropCause::FromFuture);
    }
    let kind = scenario.agents[f.agent as usize].kind;
    if usize::from(f.kind) != kind {
        return Err(DropCause::KindMismatch);
    }
    let (w, hgt) = (scenario.config.world.width, scenario.config.world.height);
    let p = f.pos;
    if !(p.x >= 0 && p.y >= 0 && (p.x as usize) < w && (p.y as usize) < hgt) {
        return Err(DropCause::OutOfRange);
    }
    let radius = scenario.kinds[kind].sensor.radius as i32;
    if f.rect != Rect::around(p, radius, w, hgt) {
        return Err(DropCause::KindMismatch);
    }
    if f.readings != f.rect.area() {
        return Err(DropCause::OutOfRange);
    }
    if !f.readings_in_bounds {
        return Err(DropCause::NonFinite);
    }
    if !f.alarms.within(f.readings) {
        return Err(DropCause::OutOfRange);
    }
    // Cover runs come only where the agents learn the canopy from readings: whole runs (an
    // even number of increasing boundaries), the last at most one past the footprint.
    if f.cover_len > 0 {
        let canopy = &scenario.config.world.canopy;
        let learning = canopy.cover > 0.0 && !canopy.known;
        if !learning || !f.cover_len.is_multiple_of(2) || !f.cover.within(f.readings + 1) {
            return Err(DropCause::OutOfRange);
        }
    }
    Ok(())
}
