//! A kind's expected information from one look at a cell: the model the decomposition ranks
//! kinds by.

use crate::config::KindConfig;
use crate::kernel::Kernel1d;
use crate::sensor::LOGODDS_CLAMP;

/// Number of entries of the mutual-information lookup table over log-odds.
pub(super) const MI_LUT: usize = 1201;

/// One kind's model for the decomposition.
#[derive(Debug, Clone)]
pub struct KindGain {
    /// The kind's name.
    pub name: String,
    /// Cells per tick.
    pub speed: f32,
    pub(super) footprint: Kernel1d,
    inv_noise2: f32,
    pub(super) mi: Vec<f32>,
    /// The kind's look in the open and under canopy, for a belief with decoys or canopy.
    looks: [Look; 2],
    /// [`KindGain::look_information`]'s target term over the belief's two log-odds, per cover
    /// state, built at first use and shared by every decomposer of the same sensor.
    table: std::sync::OnceLock<std::sync::Arc<StateTable>>,
}

/// Steps of the target log-odds axis of [`StateTable`] (every 0.25 nats over ±30).
pub(super) const TABLE_A: usize = 241;
/// Steps of the decoy log-odds axis (every 0.5 nats over ±30).
pub(super) const TABLE_B: usize = 121;

/// A kind's target information over a cell's state, in the open and under canopy.
///
/// The state is `a = ln(π_T/π_N) + e_T` and `b = ln(π_D/π_N) + e_D`, the log-odds of a target
/// and of a decoy against nothing. The table's axes are `x = a − max(b, 0)` and `b`, each
/// clamped to `[−30, 30]`: the probability of a target depends on `x` alone once `b` is large,
/// so clamping loses nothing that matters (clamping `a` and `b` themselves would take a cell
/// whose two log-odds both passed 30 for an even bet between target and decoy). Entry
/// `[cover][ix][ib]` is the information at `x = −30 + 0.25·ix`, `b = −30 + 0.5·ib`. A refresh
/// reads a cell's information from its fixed-point accumulators with one bilinear lookup, no
/// exponential.
#[derive(Debug)]
pub(super) struct StateTable {
    pub(super) values: Vec<f32>,
}

impl StateTable {
    fn new(looks: &[Look; 2]) -> StateTable {
        let mut values = Vec::with_capacity(2 * TABLE_A * TABLE_B);
        for look in looks {
            for ia in 0..TABLE_A {
                let x = -30.0 + 0.25 * ia as f64;
                for ib in 0..TABLE_B {
                    let b: f64 = -30.0 + 0.5 * ib as f64;
                    // Per unit of the larger of nothing's and a decoy's probability: nothing
                    // e^−max(b,0), decoy e^(b − max(b,0)), target e^x.
                    let m = b.max(0.0);
                    let (n, d, t) = ((-m).exp(), (b - m).exp(), x.exp());
                    let q = t / (n + d + t);
                    let r = d / (n + d);
                    values.push(look.target_information(q as f32, r as f32));
                }
            }
        }
        StateTable { values }
    }
}

/// What one centre-weight look of a kind gives at a cell of one cover state.
#[derive(Debug, Clone, Copy)]
struct Look {
    /// Reading precision per unit of the cell's own: `seen/σ0²`.
    inv_noise2: f32,
    /// P(alarm | target), P(alarm | decoy), P(alarm | nothing).
    target: f32,
    decoy: f32,
    nothing: f32,
    /// The binary entropies of `target` and `nothing`, nats.
    h_target: f32,
    h_nothing: f32,
}

impl Look {
    fn new(s: &crate::config::SensorConfig, covered: bool) -> Look {
        let seen = if covered { 1.0 - s.occlusion } else { 1.0 };
        let sensor = crate::sensor::Sensor::new(s);
        let (target, decoy) = sensor.centre_alarm(seen);
        Look {
            inv_noise2: (seen.max(crate::sensor::MIN_SEEN) / (s.noise * s.noise)) as f32,
            target: target as f32,
            decoy: decoy as f32,
            nothing: s.false_alarm as f32,
            h_target: entropy(target) as f32,
            h_nothing: entropy(s.false_alarm) as f32,
        }
    }

    /// I(target; alarm) at a cell whose target probability is `q`, and where, if there is no
    /// target, a decoy has probability `r`: a decoy's alarm then counts as a false one.
    #[inline]
    fn target_information(&self, q: f32, r: f32) -> f32 {
        let other = self.nothing + r * (self.decoy - self.nothing);
        let h_other = if r == 0.0 { self.h_nothing } else { entropy_f32(other) };
        let alarm = q * self.target + (1.0 - q) * other;
        (entropy_f32(alarm) - q * self.h_target - (1.0 - q) * h_other).max(0.0)
    }
}

/// Binary entropy in nats, in plain `f32` arithmetic ([`ln_1p`]), for the gain loop.
#[inline]
fn entropy_f32(p: f32) -> f32 {
    let p = p.clamp(1e-7, 1.0 - 1e-7);
    p * ln_1p(1.0 / p - 1.0) + (1.0 - p) * ln_1p(1.0 / (1.0 - p) - 1.0)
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
            looks: [Look::new(s, false), Look::new(s, true)],
            table: std::sync::OnceLock::new(),
        }
    }

    /// The state table, built at first use; decomposers of the same sensor share it.
    pub(super) fn table(&self) -> &StateTable {
        self.table.get_or_init(|| {
            type Key = [u32; 8];
            type Built = Vec<(Key, std::sync::Arc<StateTable>)>;
            static BUILT: std::sync::Mutex<Built> = std::sync::Mutex::new(Vec::new());
            let l = &self.looks;
            let key = [
                l[0].target, l[0].decoy, l[0].nothing, l[0].inv_noise2, l[1].target, l[1].decoy, l[1].nothing, l[1].inv_noise2,
            ]
            .map(f32::to_bits);
            let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((_, t)) = built.iter().find(|(k, _)| *k == key) {
                return t.clone();
            }
            let t = std::sync::Arc::new(StateTable::new(&self.looks));
            built.push((key, t.clone()));
            t
        })
    }

    /// Reading precision per unit of the cell's own, in the open and under canopy.
    #[inline]
    pub(super) fn inv_noise2_by_cover(&self) -> [f32; 2] {
        [self.looks[0].inv_noise2, self.looks[1].inv_noise2]
    }

    /// Information of one centre-weight look at a cell, from the cell's state: target
    /// probability `q`, decoy probability given no target `r`, field precision `lambda`, and
    /// whether it is under canopy.
    ///
    /// The target term is the information the look's alarm carries about whether a target is
    /// there, with a decoy that the sensor cannot tell apart counted as a false alarm; the field
    /// term is [`KindGain::field_information`] with the reading's precision under canopy.
    #[inline]
    pub fn look_information(&self, q: f32, r: f32, lambda: f32, covered: bool) -> (f32, f32) {
        let look = &self.looks[usize::from(covered)];
        (0.5 * ln_1p(look.inv_noise2 / lambda), look.target_information(q, r))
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

/// `ln(1 + x)` for `x ≥ 0`, in plain `f32` arithmetic.
///
/// No libm call: this runs for every cell and kind at every map refresh, where a libm call would
/// dominate the refresh. Relative error below 1e-6; tiny arguments use the series directly.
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
pub(super) fn entropy(p: f64) -> f64 {
    let h = |x: f64| if x > 0.0 { -x * x.ln() } else { 0.0 };
    h(p) + h(1.0 - p)
}

/// I(target; alarm) for prior `q`, P(alarm | target) = `pt`, P(alarm | none) = `pf`, in nats.
pub fn mutual_information(q: f64, pt: f64, pf: f64) -> f64 {
    let pa = q * pt + (1.0 - q) * pf;
    (entropy(pa) - q * entropy(pt) - (1.0 - q) * entropy(pf)).max(0.0)
}
