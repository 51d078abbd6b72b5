//! Sensor models: Gaussian footprints, noisy field readings and target detections.
//!
//! A [`Sensor`] is built once from a kind's [`SensorConfig`]. Per cell at offset `d` from the
//! footprint centre the weight is `w = exp(-|d|²/2s²)`; the field reading is `z = p + N(0, σ0²/w)`
//! (noise grows outward); a target there raises an alarm with probability
//! `pd·w + (1 − pd·w)·pfa`, an empty cell with probability `pfa`. [`Sensor::measure`] draws a
//! [`Measurement`] from the world (the only place the truth is read); the belief consumes it
//! through the same sensor's precomputed weights and log-likelihood ratios.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::config::SensorConfig;
use crate::grid::{Pos, Rect};
use crate::rng::{self, Rng};
use crate::world::World;

/// A kind's sensor with its footprint tables precomputed.
#[derive(Debug, Clone)]
pub struct Sensor {
    /// Footprint half-width, cells.
    pub radius: i32,
    /// Footprint std, cells.
    pub spread: f64,
    /// Reading noise std at the centre.
    pub noise: f64,
    /// Detection probability at the centre.
    pub detect: f64,
    /// False-alarm probability per cell.
    pub false_alarm: f64,
    /// How much canopy hides a cell: detection and information scale with `1 − occlusion·c`.
    pub occlusion: f64,
    /// Per look, the probability that a detected decoy is recognised as one.
    pub discrimination: f64,
    side: usize,
    /// Footprint weight `w` per offset, row-major over the full `(2r+1)²` square.
    weight: Vec<f32>,
    /// Reading precision `w/σ0²` per offset.
    precision: Vec<f32>,
    /// P(alarm | target) per offset.
    p_alarm_target: Vec<f64>,
    /// Log-likelihood ratio of an alarm, per offset.
    llr_alarm: Vec<f32>,
    /// Log-likelihood ratio of no alarm, per offset.
    llr_quiet: Vec<f32>,
    /// A decoy's log-likelihood ratios of an alarm and of silence in the open, per offset.
    decoy_alarm: Vec<f32>,
    decoy_quiet: Vec<f32>,
    /// Every table again for a cell under canopy.
    covered: Likelihoods,
}

/// A sensor's per-offset tables for one cover state: reading precision, and the log-likelihood
/// ratios of an alarm and of silence of a target and of a decoy, each against an empty cell.
#[derive(Debug, Clone, Default)]
pub struct Likelihoods {
    /// Reading precision `w·seen/σ0²` per offset.
    pub precision: Vec<f32>,
    /// `ln P(alarm | target) / P(alarm | nothing)` per offset.
    pub target_alarm: Vec<f32>,
    /// `ln P(quiet | target) / P(quiet | nothing)` per offset.
    pub target_quiet: Vec<f32>,
    /// `ln P(alarm | decoy) / P(alarm | nothing)` per offset.
    pub decoy_alarm: Vec<f32>,
    /// `ln P(quiet | decoy) / P(quiet | nothing)` per offset.
    pub decoy_quiet: Vec<f32>,
}

/// One reading of a footprint, as taken at a position.
///
/// Readings and alarms are relative to the clipped footprint `rect`, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Where the agent stood.
    pub pos: Pos,
    /// The footprint clipped to the grid.
    pub rect: Rect,
    /// Field readings `z`, one per cell of `rect`, row-major.
    // One byte block on the wire: every agent decodes every peer's readings each tick.
    #[serde(with = "crate::le_block")]
    pub readings: Vec<f32>,
    /// Indices (row-major within `rect`) of cells that raised an alarm, ascending.
    pub alarms: Vec<u32>,
    /// The cells of `rect` the sensor saw under canopy, as runs of row-major indices: each run's
    /// first index and one past its last, ascending. Empty unless the agents learn the canopy
    /// from readings (`world.canopy.known = false`).
    pub cover: Vec<u32>,
}

/// The log-likelihood ratios of an alarm and of silence of an object that alarms with
/// probability `p`, against an empty cell that alarms with `pfa`, clamped as the open tables are.
fn llr_pair(p: f64, pfa: f64) -> (f32, f32) {
    let f = pfa.max(1e-9);
    (
        ((p.max(1e-12) / f).ln() as f32).clamp(-LOGODDS_CLAMP, LOGODDS_CLAMP),
        (((1.0 - p).max(1e-12) / (1.0 - f)).ln() as f32).clamp(-LOGODDS_CLAMP, LOGODDS_CLAMP),
    )
}

/// The least fraction of a cell a sensor sees under full occlusion: its reading is noise of at
/// most ten times the open std, not infinite.
pub const MIN_SEEN: f64 = 0.01;

/// Log-odds are kept within this bound so that no single reading can make a cell certain.
pub const LOGODDS_CLAMP: f32 = 30.0;

impl Sensor {
    /// Build a sensor from a validated config.
    pub fn new(cfg: &SensorConfig) -> Sensor {
        let r = cfg.radius as i32;
        let side = (2 * r + 1) as usize;
        let mut s = Sensor {
            radius: r,
            spread: cfg.spread,
            noise: cfg.noise,
            detect: cfg.detect,
            false_alarm: cfg.false_alarm,
            occlusion: cfg.occlusion,
            discrimination: cfg.discrimination,
            side,
            weight: Vec::with_capacity(side * side),
            precision: Vec::with_capacity(side * side),
            p_alarm_target: Vec::with_capacity(side * side),
            llr_alarm: Vec::with_capacity(side * side),
            llr_quiet: Vec::with_capacity(side * side),
            decoy_alarm: Vec::with_capacity(side * side),
            decoy_quiet: Vec::with_capacity(side * side),
            covered: Likelihoods::default(),
        };
        let pfa = cfg.false_alarm.max(1e-9);
        let seen_covered = 1.0 - cfg.occlusion;
        for dy in -r..=r {
            for dx in -r..=r {
                let d2 = f64::from(dx * dx + dy * dy);
                let w = (-d2 / (2.0 * cfg.spread * cfg.spread)).exp();
                let pt = cfg.detect * w + (1.0 - cfg.detect * w) * cfg.false_alarm;
                s.weight.push(w as f32);
                s.precision.push((w / (cfg.noise * cfg.noise)) as f32);
                s.p_alarm_target.push(pt);
                s.llr_alarm.push(((pt / pfa).ln() as f32).min(LOGODDS_CLAMP));
                s.llr_quiet
                    .push((((1.0 - pt).max(1e-12) / (1.0 - pfa)).ln() as f32).max(-LOGODDS_CLAMP));
                let decoy = 1.0 - cfg.discrimination;
                let hidden = llr_pair(s.p_alarm(w * seen_covered), cfg.false_alarm);
                let hidden_decoy = llr_pair(s.p_alarm(w * seen_covered * decoy), cfg.false_alarm);
                let open_decoy = llr_pair(s.p_alarm(w * decoy), cfg.false_alarm);
                s.decoy_alarm.push(open_decoy.0);
                s.decoy_quiet.push(open_decoy.1);
                let c = &mut s.covered;
                c.precision.push((w * seen_covered.max(MIN_SEEN) / (cfg.noise * cfg.noise)) as f32);
                c.target_alarm.push(hidden.0);
                c.target_quiet.push(hidden.1);
                c.decoy_alarm.push(hidden_decoy.0);
                c.decoy_quiet.push(hidden_decoy.1);
            }
        }
        s
    }

    /// The tables of a cell under canopy.
    pub fn covered(&self) -> &Likelihoods {
        &self.covered
    }

    /// A decoy's log-likelihood ratios of an alarm and of silence in the open, per offset.
    pub fn open_decoy_llrs(&self) -> (&[f32], &[f32]) {
        (&self.decoy_alarm, &self.decoy_quiet)
    }

    /// P(alarm) of a target seen at fraction `seen` of the centre weight, and of a decoy.
    pub fn centre_alarm(&self, seen: f64) -> (f64, f64) {
        (self.p_alarm(seen), self.p_alarm(seen * (1.0 - self.discrimination)))
    }

    /// Footprint side, `2r + 1` cells.
    pub fn side(&self) -> usize {
        self.side
    }

    /// Offset table index of cell `c` in a footprint centred at `centre`.
    #[inline]
    pub fn offset_index(&self, centre: Pos, c: Pos) -> usize {
        let dx = c.x - centre.x + self.radius;
        let dy = c.y - centre.y + self.radius;
        debug_assert!(dx >= 0 && dy >= 0 && (dx as usize) < self.side && (dy as usize) < self.side);
        dy as usize * self.side + dx as usize
    }

    /// Footprint weight per offset, row-major over the `(2r+1)²` square.
    pub fn weights(&self) -> &[f32] {
        &self.weight
    }

    /// Reading precision `w/σ0²` per offset.
    pub fn precisions(&self) -> &[f32] {
        &self.precision
    }

    /// Log-likelihood ratios of an alarm and of silence, per offset.
    pub fn llrs(&self) -> (&[f32], &[f32]) {
        (&self.llr_alarm, &self.llr_quiet)
    }

    /// The footprint at `pos`, clipped to a `width × height` grid.
    pub fn footprint(&self, pos: Pos, width: usize, height: usize) -> Rect {
        Rect::around(pos, self.radius, width, height)
    }

    /// P(alarm) of a cell with an object seen at effective weight `w`: `pd·w + (1 − pd·w)·pfa`.
    fn p_alarm(&self, w: f64) -> f64 {
        self.detect * w + (1.0 - self.detect * w) * self.false_alarm
    }

    /// Take a measurement of the world at `pos`, drawing noise and alarms from `rng`.
    ///
    /// Under canopy `c` a cell is seen at `1 − occlusion·c` of its footprint weight: its reading's
    /// noise variance and a target's detection scale with it. A decoy is detected as a target
    /// would be and, unless recognised (probability `discrimination`), raises an alarm. Every
    /// cell draws one reading and one alarm, canopy or not, so the stream stays aligned.
    pub fn measure(&self, world: &World, pos: Pos, rng: &mut Rng) -> Measurement {
        let rect = self.footprint(pos, world.width(), world.height());
        let mut readings = Vec::with_capacity(rect.area());
        let mut alarms = Vec::new();
        for (j, c) in rect.cells().enumerate() {
            let o = self.offset_index(pos, c);
            let w = f64::from(self.weight[o]);
            let p = f64::from(world.field[c]);
            let seen = 1.0 - self.occlusion * f64::from(world.canopy[c]);
            let std = if seen == 1.0 {
                self.noise / w.sqrt()
            } else {
                self.noise / (w * seen.max(MIN_SEEN)).sqrt()
            };
            readings.push((p + std * rng::normal(rng)) as f32);
            let pa = if world.has_target[c] {
                if seen == 1.0 {
                    self.p_alarm_target[o]
                } else {
                    self.p_alarm(w * seen)
                }
            } else if world.has_decoy[c] {
                self.p_alarm(w * seen * (1.0 - self.discrimination))
            } else {
                self.false_alarm
            };
            if rng.random::<f64>() < pa {
                alarms.push(j as u32);
            }
        }
        let cover = if world.cover_in_readings {
            cover_runs(rect.cells().map(|c| world.canopy[c] >= 0.5))
        } else {
            Vec::new()
        };
        Measurement {
            pos,
            rect,
            readings,
            alarms,
            cover,
        }
    }
}

/// The runs of `true` in a sequence, as boundaries: each run's first index and one past its last.
pub fn cover_runs(covered: impl Iterator<Item = bool>) -> Vec<u32> {
    let mut runs = Vec::new();
    let mut inside = false;
    let mut n = 0u32;
    for (j, c) in covered.enumerate() {
        if c != inside {
            runs.push(j as u32);
            inside = c;
        }
        n = j as u32 + 1;
    }
    if inside {
        runs.push(n);
    }
    runs
}

/// The cells of a footprint of `area` cells that `runs` (as [`cover_runs`] gives) covers, 1 each.
///
/// Runs must be validated first: boundaries increasing, an even number of them, none past `area`.
pub fn cover_mask(runs: &[u32], area: usize) -> Vec<u8> {
    let mut mask = vec![0u8; area];
    for pair in runs.chunks_exact(2) {
        let (a, b) = (pair[0] as usize, (pair[1] as usize).min(area));
        if a < b {
            mask[a..b].fill(1);
        }
    }
    mask
}

/// One agent's observation: a measurement it took, to be fused by its peers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The agent that took it.
    pub agent: u32,
    /// Index of the agent's kind in the scenario.
    pub kind: u16,
    /// The agent's observation counter: (agent, number) identifies an observation uniquely.
    pub number: u64,
    /// Tick at which it was taken.
    pub tick: u64,
    /// The measurement.
    pub measurement: Measurement,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::rng::Purpose;

    fn sensor() -> Sensor {
        Sensor::new(&SensorConfig {
            radius: 3,
            spread: 1.5,
            noise: 0.1,
            detect: 0.9,
            false_alarm: 0.01,
            occlusion: 0.0,
            discrimination: 1.0,
        })
    }

    #[test]
    fn footprint_is_clipped_at_borders() {
        let s = sensor();
        let world = World::from_parts(Grid::filled(10, 6, 0.5), Grid::filled(10, 6, 0.5), vec![]);
        let m = s.measure(&world, Pos::new(0, 5), &mut rng::stream(1, Purpose::Test, 0, 0, 0));
        assert_eq!(
            m.rect,
            Rect {
                x0: 0,
                y0: 2,
                x1: 4,
                y1: 6
            }
        );
        assert_eq!(m.readings.len(), 16);
    }

    /// Reading noise grows outward.
    ///
    /// The empirical variance at the centre is σ0², at offset d it is σ0²/w(d).
    #[test]
    fn noise_grows_outward() {
        let s = sensor();
        let world = World::from_parts(Grid::filled(7, 7, 0.5), Grid::filled(7, 7, 0.5), vec![]);
        let mut r = rng::stream(2, Purpose::Test, 0, 0, 0);
        let (mut c, mut e) = (Vec::new(), Vec::new());
        for _ in 0..4000 {
            let m = s.measure(&world, Pos::new(3, 3), &mut r);
            c.push(f64::from(m.readings[3 * 7 + 3]) - 0.5);
            e.push(f64::from(m.readings[3 * 7 + 6]) - 0.5); // offset (3, 0)
        }
        let var = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64;
        let w_edge = (-9.0f64 / (2.0 * 1.5 * 1.5)).exp();
        assert!((var(&c) / 0.01 - 1.0).abs() < 0.1, "centre var {}", var(&c));
        assert!((var(&e) / (0.01 / w_edge) - 1.0).abs() < 0.1, "edge var {}", var(&e));
    }

    #[test]
    fn detections_follow_pd_w_and_false_alarms_pfa() {
        let s = sensor();
        let world = World::from_parts(Grid::filled(7, 7, 0.5), Grid::filled(7, 7, 0.5), vec![Pos::new(3, 3)]);
        let mut r = rng::stream(3, Purpose::Test, 0, 0, 0);
        let n = 20_000;
        let (mut hit, mut fa) = (0usize, 0usize);
        for _ in 0..n {
            let m = s.measure(&world, Pos::new(3, 3), &mut r);
            hit += m.alarms.contains(&(3 * 7 + 3)) as usize;
            fa += m.alarms.iter().filter(|&&j| j != 24).count();
        }
        let p_hit = hit as f64 / n as f64;
        let p_fa = fa as f64 / (n as f64 * 48.0);
        let expect_hit = 0.9 + 0.1 * 0.01;
        assert!((p_hit - expect_hit).abs() < 0.01, "hit {p_hit}");
        assert!((p_fa - 0.01).abs() < 0.002, "false alarm {p_fa}");
    }

    /// Readings travel as one byte block.
    ///
    /// The block round-trips bit for bit through the wire codec and JSON, and a block that is not
    /// whole `f32`s is refused.
    #[test]
    fn readings_round_trip_as_a_byte_block() {
        let s = sensor();
        let world = World::from_parts(Grid::filled(7, 7, 0.5), Grid::filled(7, 7, 0.5), vec![Pos::new(3, 3)]);
        let mut r = rng::stream(4, Purpose::Test, 0, 0, 0);
        let mut m = s.measure(&world, Pos::new(2, 3), &mut r);
        m.readings[0] = -0.0;
        m.readings[1] = f32::MIN_POSITIVE;
        let bytes = crate::wire::encode(&m).expect("encodes");
        let back: Measurement = crate::wire::decode(&bytes).expect("decodes");
        assert_eq!(back.readings.len(), m.readings.len());
        assert!(back
            .readings
            .iter()
            .zip(&m.readings)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        let json = serde_json::to_string(&m).expect("json");
        let back: Measurement = serde_json::from_str(&json).expect("json back");
        assert_eq!(back, m);
        let odd = serde_json::to_string(&m)
            .expect("json")
            .replacen("\"readings\":[", "\"readings\":[7,", 1);
        assert!(
            serde_json::from_str::<Measurement>(&odd).is_err(),
            "a partial f32 is refused"
        );
    }

    /// Under full canopy a sensor with occlusion 0.9 sees a tenth of a target: it alarms as
    /// `pd·w·0.1 + (1 − pd·w·0.1)·pfa`, and its reading's variance is ten times the open one. A
    /// decoy alarms as a target does when nothing is recognised, and as an empty cell when
    /// everything is.
    #[test]
    fn canopy_hides_and_decoys_deceive_as_configured() {
        let with = |occlusion: f64, discrimination: f64| {
            Sensor::new(&SensorConfig {
                occlusion,
                discrimination,
                ..SensorConfig {
                    radius: 0,
                    spread: 1.0,
                    noise: 0.1,
                    detect: 0.9,
                    false_alarm: 0.01,
                    occlusion: 0.0,
                    discrimination: 1.0,
                }
            })
        };
        let at = Pos::new(2, 2);
        let world = |canopy: f32, target: bool| {
            let w = World::from_parts(Grid::filled(5, 5, 0.5), Grid::filled(5, 5, 0.5), if target { vec![at] } else { vec![] });
            let decoys = if target { vec![] } else { vec![at] };
            w.with_cover(Grid::filled(5, 5, canopy), decoys)
        };
        let looks = 40_000;
        let stats = |s: &Sensor, w: &World| {
            let mut r = rng::stream(3, Purpose::Test, 0, 0, 0);
            let (mut alarms, mut sq) = (0usize, 0.0f64);
            for _ in 0..looks {
                let m = s.measure(w, at, &mut r);
                alarms += m.alarms.len();
                sq += (f64::from(m.readings[0]) - 0.5).powi(2);
            }
            (alarms as f64 / looks as f64, sq / looks as f64)
        };
        let p = |x: f64| 0.9 * x + (1.0 - 0.9 * x) * 0.01;
        let close = |got: f64, want: f64, tol: f64| assert!((got - want).abs() < tol, "{got} vs {want}");
        let (open_rate, open_var) = stats(&with(0.9, 1.0), &world(0.0, true));
        close(open_rate, p(1.0), 0.01);
        close(open_var, 0.01, 0.001);
        let (hidden_rate, hidden_var) = stats(&with(0.9, 1.0), &world(1.0, true));
        close(hidden_rate, p(0.1), 0.01);
        close(hidden_var, 0.1, 0.01);
        let (blind_decoy, _) = stats(&with(0.0, 0.0), &world(0.0, false));
        close(blind_decoy, p(1.0), 0.01);
        let (sharp_decoy, _) = stats(&with(0.0, 1.0), &world(0.0, false));
        close(sharp_decoy, 0.01, 0.005);
        let (half, _) = stats(&with(0.0, 0.5), &world(0.0, false));
        close(half, p(0.5), 0.01);
    }
}
