//! Fusing one footprint into a belief's fixed-point accumulators, exactly.

use super::*;

crate::avx2_dispatch! {
    /// [`Belief::apply`], compiled for AVX2 too: the team's most frequent loop.
    pub(super) fn apply_footprint(b: &mut Belief, sensor: &FixedSensor, m: &Measurement) -> Vec<Pos> {
        let rect = m.rect;
        debug_assert!(rect.x0 >= 0 && rect.y0 >= 0);
        debug_assert!(rect.x1 as usize <= b.width && rect.y1 as usize <= b.height);
        debug_assert_eq!(m.readings.len(), rect.area());
        let rw = rect.width();
        // One pass over the readings instead of one per row over their products: a
        // measurement's readings are almost always far below the bound (a peer's are checked
        // against `MAX_READING`), and when they are not, each row checks its own.
        let small = all_below(&m.readings, sensor.small_reading);
        let decoys = !b.decoy.is_empty();
        // A belief learning the canopy fuses each cell by the cover its reading reports, and
        // records it; one that knows the map fuses by the map.
        let reported = b.cover_from_readings.then(|| crate::sensor::cover_mask(&m.cover, rect.area()));
        if let Some(mask) = &reported {
            for (row, y) in (rect.y0..rect.y1).enumerate() {
                let base = y as usize * b.width + rect.x0 as usize;
                for (c, &r) in b.cover[base..base + rw].iter_mut().zip(&mask[row * rw..(row + 1) * rw]) {
                    *c |= r;
                }
            }
        }
        for (row, y) in (rect.y0..rect.y1).enumerate() {
            let base = y as usize * b.width + rect.x0 as usize;
            let oy = (y - m.pos.y + sensor.radius) as usize * sensor.side;
            let o0 = oy + (rect.x0 - m.pos.x + sensor.radius) as usize;
            let z = &m.readings[row * rw..(row + 1) * rw];
            let cover = match &reported {
                Some(mask) => Some(&mask[row * rw..(row + 1) * rw]),
                None => b.cover.get(base..base + rw),
            }
            .filter(|c| c.iter().any(|&c| c != 0));
            if let Some(cover) = cover {
                // Each run of cells under one cover state is a row of its own, fused with that
                // state's tables by the same vector loop (canopy comes in stands, so a row has few
                // runs). The loop's rounding equals `round_to_i64` bit for bit.
                let t = &sensor.covered;
                let mut j0 = 0;
                while j0 < rw {
                    let c = cover[j0];
                    let j1 = cover[j0..].iter().position(|&x| x != c).map_or(rw, |n| j0 + n);
                    let (i0, i1, oa, ob) = (base + j0, base + j1, o0 + j0, o0 + j1);
                    let (sp, spf, sq, dq) = if c != 0 {
                        (&t.precision[oa..ob], &t.precision_f[oa..ob], &t.llr_quiet[oa..ob], &t.decoy_quiet[oa..ob])
                    } else {
                        (
                            &sensor.precision[oa..ob],
                            &sensor.precision_f[oa..ob],
                            &sensor.llr_quiet[oa..ob],
                            &sensor.decoy_quiet[oa..ob],
                        )
                    };
                    add_row(&mut b.prec[i0..i1], &mut b.info[i0..i1], &mut b.evidence[i0..i1], sp, spf, sq, &z[j0..j1], small);
                    if decoys {
                        for (d, &q) in b.decoy[i0..i1].iter_mut().zip(dq) {
                            *d += q;
                        }
                    }
                    j0 = j1;
                }
                continue;
            }
            let prec = &mut b.prec[base..base + rw];
            let info = &mut b.info[base..base + rw];
            let ev = &mut b.evidence[base..base + rw];
            let sp = &sensor.precision[o0..o0 + rw];
            let spf = &sensor.precision_f[o0..o0 + rw];
            let sq = &sensor.llr_quiet[o0..o0 + rw];
            add_row(prec, info, ev, sp, spf, sq, z, small);
            if decoys {
                for (d, &q) in b.decoy[base..base + rw].iter_mut().zip(&sensor.decoy_quiet[o0..o0 + rw]) {
                    *d += q;
                }
            }
        }
        let mut newly = Vec::new();
        for &j in &m.alarms {
            let j = j as usize;
            let c = Pos::new(rect.x0 + (j % rw) as i32, rect.y0 + (j / rw) as i32);
            let o = (c.y - m.pos.y + sensor.radius) as usize * sensor.side + (c.x - m.pos.x + sensor.radius) as usize;
            let i = c.y as usize * b.width + c.x as usize;
            let covered = match &reported {
                Some(mask) => mask[j] != 0,
                None => b.covered_at(i),
            };
            let (step, decoy_step) = if covered {
                (sensor.covered.llr_alarm_minus_quiet[o], sensor.covered.decoy_alarm_minus_quiet[o])
            } else {
                (sensor.llr_alarm_minus_quiet[o], sensor.decoy_alarm_minus_quiet[o])
            };
            b.evidence[i] += step;
            if decoys {
                b.decoy[i] += decoy_step;
            }
            if b.logodds_at(i) >= b.confirm_logodds && b.marked.insert(c) {
                newly.push(c);
            }
        }
        b.dirty.add(rect);
        b.updates += 1;
        newly
    }
}

/// Products `z · precision` below this in magnitude are rounded in vector lanes by [`add_row`].
const ROUNDING_LIMIT: f64 = 2_251_799_813_685_248.0; // 2^51

/// [`FixedSensor`]'s bound on readings, for its fixed-point precisions `precision_f`.
pub(super) fn small_reading(precision_f: &[f64]) -> f64 {
    let max = precision_f.iter().map(|p| p.abs()).fold(0.0, f64::max);
    ROUNDING_LIMIT / max.max(1.0) / 2.0
}

/// Whether every reading in `z` is below `bound` in magnitude.
///
/// One pass, no early exit, so that it vectorises.
pub(super) fn all_below(z: &[f32], bound: f64) -> bool {
    z.iter().fold(true, |ok, &z| ok & (f64::from(z).abs() < bound))
}

/// One footprint row of [`Belief::apply`]: `prec += sp`, `info += round(z·spf)`, `ev += sq`.
///
/// The rounding is done in `f64` lanes, so that the loop vectorises on baseline x86-64 (which
/// has no packed `f64 → i64` conversion): adding `1.5·2⁵²` rounds to the nearest integer (ties
/// to even) and leaves it in the low bits of the sum, and the ties are then moved away from
/// zero. It equals [`round_to_i64`] bit for bit for `|x| < 2⁵¹`; a row with a larger product
/// (only an extreme sensor precision can give one) takes the scalar path.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn add_row(
    prec: &mut [i64],
    info: &mut [i64],
    ev: &mut [i64],
    sp: &[i64],
    spf: &[f64],
    sq: &[i64],
    z: &[f32],
    known_small: bool,
) {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    let n = z.len();
    let (prec, info, ev, sp, spf, sq) = (
        &mut prec[..n],
        &mut info[..n],
        &mut ev[..n],
        &sp[..n],
        &spf[..n],
        &sq[..n],
    );
    for i in 0..n {
        prec[i] += sp[i];
        ev[i] += sq[i];
    }
    let small = known_small || (0..n).fold(true, |ok, i| ok & ((f64::from(z[i]) * spf[i]).abs() < ROUNDING_LIMIT));
    if !small {
        for i in 0..n {
            info[i] += round_to_i64(f64::from(z[i]) * spf[i]);
        }
        return;
    }
    let magic = MAGIC.to_bits() as i64;
    for i in 0..n {
        let x = f64::from(z[i]) * spf[i];
        let y = x + MAGIC;
        let d = x - (y - MAGIC);
        let up = i64::from(d == 0.5 && x > 0.0) - i64::from(d == -0.5 && x < 0.0);
        info[i] += (y.to_bits() as i64 - magic) + up;
    }
}

/// `x.round() as i64` (half away from zero, saturating, NaN to 0), bit for bit.
///
/// It avoids the libm call that `f64::round` becomes on baseline x86-64: it truncates, then steps
/// away from zero if the (exactly computed) fractional part is at least one half.
#[inline]
pub(super) fn round_to_i64(x: f64) -> i64 {
    let t = x as i64;
    let d = x - t as f64;
    t.saturating_add(i64::from(d >= 0.5) - i64::from(d <= -0.5))
}
