use super::footprint::{add_row, all_below, round_to_i64, small_reading};
use super::*;
use crate::config::SensorConfig;
use crate::sensor::Sensor;
use crate::rng::{self, Purpose};
use crate::world::World;

fn prior(w: usize, h: usize, mean: f32, var: f32) -> Prior {
    Prior {
        mean: Grid::filled(w, h, mean),
        var: Grid::filled(w, h, var),
    }
}

fn sensor(noise: f64) -> Sensor {
    Sensor::new(&SensorConfig {
        radius: 2,
        spread: 1.0,
        noise,
        detect: 0.9,
        false_alarm: 0.01,
        occlusion: 0.0,
        discrimination: 1.0,
    })
}

/// A cell's posterior after n readings has the closed-form precision and mean.
///
/// After n readings z_i of precision λ_i at a cell with prior (μ0, Λ0), the posterior precision is
/// Λ0 + Σλ_i and the mean is (Λ0μ0 + Σλ_i z_i) / (Λ0 + Σλ_i).
#[test]
fn posterior_matches_closed_form() {
    let s = sensor(0.2);
    let fs = FixedSensor::new(&s);
    let (mu0, var0) = (0.5f64, 0.25f64);
    let mut b = Belief::new(&prior(9, 9, mu0 as f32, var0 as f32), 0.01, 0.99);
    let world = World::from_parts(Grid::filled(9, 9, 0.3), Grid::filled(9, 9, 0.5), vec![]);
    let mut r = rng::stream(1, Purpose::Test, 0, 0, 0);
    let mut sum_l = 0.0f64;
    let mut sum_lz = 0.0f64;
    let cell = Pos::new(5, 4);
    for k in 0..25 {
        let at = Pos::new(4 + (k % 3), 3 + (k % 2));
        let m = s.measure(&world, at, &mut r);
        let j = (cell.y - m.rect.y0) as usize * m.rect.width() + (cell.x - m.rect.x0) as usize;
        let o = s.offset_index(at, cell);
        let lam = f64::from(s.precisions()[o]);
        sum_l += lam;
        sum_lz += lam * f64::from(m.readings[j]);
        b.apply(&fs, &m);
    }
    let post = b.posterior(cell);
    let l0 = 1.0 / var0;
    let expect_var = 1.0 / (l0 + sum_l);
    let expect_mean = (l0 * mu0 + sum_lz) / (l0 + sum_l);
    assert!(
        (post.var - expect_var).abs() / expect_var < 1e-5,
        "{} vs {}",
        post.var,
        expect_var
    );
    assert!(
        (post.mean - expect_mean).abs() < 1e-5,
        "{} vs {}",
        post.mean,
        expect_mean
    );
}

/// Fusing the same measurements in any order gives the identical belief.
#[test]
fn fusion_order_does_not_matter() {
    let s = sensor(0.3);
    let fs = FixedSensor::new(&s);
    let world = World::from_parts(
        Grid::filled(12, 12, 0.4),
        Grid::filled(12, 12, 0.5),
        vec![Pos::new(6, 6)],
    );
    let mut r = rng::stream(2, Purpose::Test, 0, 0, 0);
    let ms: Vec<_> = (0..40)
        .map(|k| s.measure(&world, Pos::new(k % 12, (k * 7) % 12), &mut r))
        .collect();
    let mut a = Belief::new(&prior(12, 12, 0.5, 0.1), 0.01, 0.99);
    let mut b = a.clone();
    for m in &ms {
        a.apply(&fs, m);
    }
    for m in ms.iter().rev() {
        b.apply(&fs, m);
    }
    assert_eq!(a.accumulators(), b.accumulators());
    assert_eq!(a.hash(), b.hash());
}

/// Repeated detections at a target push its posterior past the threshold and mark it once.
#[test]
fn detections_mark_a_target_once() {
    let s = sensor(0.3);
    let fs = FixedSensor::new(&s);
    let t = Pos::new(4, 4);
    let world = World::from_parts(Grid::filled(9, 9, 0.4), Grid::filled(9, 9, 0.5), vec![t]);
    let mut b = Belief::new(&prior(9, 9, 0.5, 0.1), 0.001, 0.99);
    let mut r = rng::stream(3, Purpose::Test, 0, 0, 0);
    let mut marks = Vec::new();
    for _ in 0..20 {
        marks.extend(b.apply(&fs, &s.measure(&world, t, &mut r)));
    }
    assert_eq!(marks, vec![t]);
    assert!(b.target_probability(t) > 0.99);
    assert!(b.target_probability(Pos::new(0, 0)) < 0.01);
}

/// Map error falls as random readings accumulate.
///
/// The predicted map also beats the raw mean on the cells no reading touched.
#[test]
fn map_error_falls_and_prediction_beats_raw_mean() {
    let cfg = crate::config::WorldConfig {
        width: 48,
        height: 48,
        ..Default::default()
    };
    let world = World::generate(&cfg, 21);
    let s = Sensor::new(&SensorConfig {
        radius: 1,
        spread: 1.0,
        noise: 0.05,
        detect: 0.9,
        false_alarm: 0.01,
        occlusion: 0.0,
        discrimination: 1.0,
    });
    let fs = FixedSensor::new(&s);
    let mut b = Belief::new(&prior(48, 48, 0.5, 1.0 / 12.0), 0.003, 0.99);
    let smoother = Smoother::new(2.0);
    let mut scratch = PredictScratch::default();
    let mut r = rng::stream(4, Purpose::Test, 0, 0, 0);
    use rand::Rng as _;
    let mut errors = Vec::new();
    let mut touched = Grid::filled(48, 48, false);
    for step in 0..=200 {
        if step % 50 == 0 {
            errors.push(map_error(&world.field, &b.predict(&smoother, &mut scratch).mean).kl);
        }
        let at = Pos::new(r.random_range(0..48), r.random_range(0..48));
        let m = s.measure(&world, at, &mut r);
        for c in m.rect.cells() {
            touched[c] = true;
        }
        b.apply(&fs, &m);
    }
    assert!(errors.windows(2).all(|w| w[1] < w[0]), "KL should fall: {errors:?}");
    let pred = b.predict(&smoother, &mut scratch).mean;
    let raw = b.mean_grid();
    let (mut ep, mut er, mut n) = (0.0f64, 0.0f64, 0);
    for i in 0..pred.len() {
        if !touched.as_slice()[i] {
            let t = f64::from(world.field.as_slice()[i]);
            ep += (f64::from(pred.as_slice()[i]) - t).powi(2);
            er += (f64::from(raw.as_slice()[i]) - t).powi(2);
            n += 1;
        }
    }
    assert!(n > 100, "enough unvisited cells: {n}");
    assert!(ep < 0.8 * er, "prediction {:.4} vs raw {:.4} (sum of squares)", ep, er);
}

/// Leave-one-cell-out selection: denser data choose a shorter length scale.
///
/// The selection is from the agent's own readings, and the chosen smoother is close to the best
/// candidate in hindsight.
#[test]
fn selected_length_scale_follows_data_density() {
    let cfg = crate::config::WorldConfig {
        width: 48,
        height: 48,
        ..Default::default()
    };
    let world = World::generate(&cfg, 5);
    let s = Sensor::new(&SensorConfig {
        radius: 0,
        spread: 1.0,
        noise: 0.05,
        detect: 0.9,
        false_alarm: 0.001,
        occlusion: 0.0,
        discrimination: 1.0,
    });
    let fs = FixedSensor::new(&s);
    let empty = Belief::new(&prior(48, 48, 0.5, 1.0 / 12.0), 0.003, 0.99);
    let mut scratch = PredictScratch::default();
    assert_eq!(empty.loo_error(&Smoother::new(1.0), &mut scratch), None);
    assert_eq!(
        empty.select_smoother(&LENGTH_SCALES, &mut scratch).length_scale(),
        LENGTH_SCALES[0]
    );
    use rand::Rng as _;
    let mut r = rng::stream(6, Purpose::Test, 0, 0, 0);
    let mut chosen = Vec::new();
    let mut b = empty.clone();
    for n in [150, 2500] {
        while b.updates() < n {
            let at = Pos::new(r.random_range(0..48), r.random_range(0..48));
            b.apply(&fs, &s.measure(&world, at, &mut r));
        }
        let sel = b.select_smoother(&LENGTH_SCALES, &mut scratch);
        let kl = |sm: &Smoother, sc: &mut PredictScratch| map_error(&world.field, &b.predict(sm, sc).mean).kl;
        let best = LENGTH_SCALES
            .iter()
            .map(|&l| kl(&Smoother::new(l), &mut scratch))
            .fold(f64::MAX, f64::min);
        let got = kl(&sel, &mut scratch);
        let l = sel.length_scale();
        assert!(
            got <= 1.5 * best,
            "n = {n}: selected ℓ = {l} has KL {got:.4}, best {best:.4}"
        );
        chosen.push(sel.length_scale());
    }
    assert!(chosen[1] < chosen[0], "denser data, shorter length scale: {chosen:?}");
}

proptest::proptest! {
    /// The lane conversion gives the bits of `as f64` for any `i64`.
    ///
    /// Checked for small values, near the 2⁵³ where `f64` stops being exact, and anywhere.
    #[test]
    fn lane_conversion_equals_as(
        x in proptest::prop_oneof![
            proptest::num::i64::ANY,
            -(1i64 << 34)..(1i64 << 34),
            proptest::strategy::Strategy::prop_map(-4096i64..4096, |d| (1i64 << 53) + d),
            proptest::strategy::Strategy::prop_map(-4096i64..4096, |d| i64::MIN + 4096 + d),
        ],
    ) {
        proptest::prop_assert_eq!(to_f64(x).to_bits(), (x as f64).to_bits());
        proptest::prop_assert_eq!(to_f64(-x.max(i64::MIN + 1)).to_bits(), (-x.max(i64::MIN + 1) as f64).to_bits());
    }
}

/// The fixed-point rounding equals `f64::round` exactly, halves, huge values and NaN included.
#[test]
fn rounding_matches_f64_round() {
    let mut special = vec![
        0.0,
        -0.0,
        0.5,
        -0.5,
        1.5,
        -1.5,
        2.5,
        -2.5,
        0.49999999999999994,
        -0.49999999999999994,
    ];
    special.extend([
        4503599627370495.5,
        4503599627370497.0,
        -4503599627370495.5,
        9.3e18,
        -9.3e18,
    ]);
    special.push(9.223_372_036_854_776e18);
    special.extend([f64::INFINITY, f64::NEG_INFINITY, f64::NAN, f64::MAX, f64::MIN, 1e-300]);
    let mut r = rng::stream(9, Purpose::Test, 0, 0, 0);
    use rand::Rng as _;
    for _ in 0..200_000 {
        let e = r.random_range(-4..64);
        let x = (r.random::<f64>() - 0.5) * 2f64.powi(e);
        special.push(x);
        special.push((x * 2.0).round() / 2.0); // exact halves
    }
    for &x in &special {
        assert_eq!(round_to_i64(x), x.round() as i64, "{x:e}");
    }
    // The row kernel's rounding, on products of f32 readings and whole-number scales as in
    // a real footprint, and on the plain values (`z = 1`), rows past 2^51 included.
    let scales: Vec<f64> = (0..special.len())
        .map(|_| (r.random::<f64>() * 2f64.powi(r.random_range(0..44))).round())
        .collect();
    for (xs, ks) in special.chunks(37).zip(scales.chunks(37)) {
        for (z, k) in [
            (xs.iter().map(|&x| x as f32).collect::<Vec<f32>>(), ks.to_vec()),
            (vec![1.0; xs.len()], xs.to_vec()),
        ] {
            let n = z.len();
            let zero = vec![0i64; n];
            // Each row checks its products, and then as `apply_footprint` decides it for
            // the whole measurement: from the readings and the sensor's bound.
            let known = all_below(&z, small_reading(&k));
            for known_small in [false, known] {
                let (mut p, mut info, mut e) = (vec![1i64; n], vec![0i64; n], vec![-3i64; n]);
                add_row(&mut p, &mut info, &mut e, &zero, &k, &zero, &z, known_small);
                for i in 0..n {
                    let want = round_to_i64(f64::from(z[i]) * k[i]);
                    assert_eq!(
                        info[i], want,
                        "z = {:e}, scale = {:e}, known small {known_small}",
                        z[i], k[i]
                    );
                }
                assert!(p.iter().all(|&v| v == 1) && e.iter().all(|&v| v == -3));
            }
        }
    }
}

#[test]
fn kl_is_zero_for_the_truth_itself() {
    let g = Grid::from_fn(8, 8, |x, y| 0.1 + (x * y) as f32 / 64.0);
    let e = map_error(&g, &g);
    assert!(e.kl.abs() < 1e-12 && e.rmse == 0.0);
    let flat = Grid::filled(8, 8, 0.5f32);
    assert!(map_error(&g, &flat).kl > 0.01);
}

/// A sensor that canopy hides (occlusion 0.8) and that recognises one decoy in four.
fn hidden_sensor() -> Sensor {
    Sensor::new(&SensorConfig {
        radius: 2,
        spread: 1.2,
        noise: 0.2,
        detect: 0.8,
        false_alarm: 0.05,
        occlusion: 0.8,
        discrimination: 0.25,
    })
}

/// A 9 × 9 world with canopy over columns 5 and up, a target in the open at (3, 4), a target
/// under canopy at (6, 2) and a decoy under canopy at (6, 6).
fn covered_world() -> World {
    let canopy = Grid::from_fn(9, 9, |x, _| if x >= 5 { 1.0 } else { 0.0 });
    World::from_parts(Grid::filled(9, 9, 0.4), Grid::filled(9, 9, 0.5), vec![Pos::new(3, 4), Pos::new(6, 2)])
        .with_cover(canopy, vec![Pos::new(6, 6)])
}

/// With canopy and decoys each cell's posterior over {nothing, decoy, target} is Bayes' rule on
/// the readings' likelihoods, and its field precision the sum of the covered precisions.
///
/// Per look at a cell of footprint weight `w`, seen at `s = 1 − occlusion·c`: an alarm has
/// probability `pd·w·s + (1 − pd·w·s)·pfa` under a target, the same at `w·s·(1 − discrimination)`
/// under a decoy, and `pfa` under nothing. The closed form is computed here in `f64` from those
/// probabilities, apart from the belief's tables.
#[test]
fn three_state_posterior_matches_closed_form() {
    let s = hidden_sensor();
    let fs = FixedSensor::new(&s);
    let world = covered_world();
    let (pt, pd) = (0.01, 0.02);
    let mut b = Belief::new(&prior(9, 9, 0.5, 0.25), pt, 0.999)
        .with_decoys(pt, pd)
        .with_canopy(&world.canopy);
    let mut r = rng::stream(9, Purpose::Test, 0, 0, 0);
    let cells = [Pos::new(3, 4), Pos::new(6, 2), Pos::new(6, 6), Pos::new(2, 2), Pos::new(7, 4)];
    // Per cell: log-likelihood of the looks under nothing, decoy, target; and summed precision.
    let mut ll = [[0.0f64; 3]; 5];
    let mut lam = [0.0f64; 5];
    let p = |x: f64| 0.8 * x + (1.0 - 0.8 * x) * 0.05;
    for k in 0..30 {
        let at = Pos::new(2 + (k * 5) % 6, 1 + (k * 3) % 7);
        let m = s.measure(&world, at, &mut r);
        for (n, &c) in cells.iter().enumerate() {
            if !m.rect.contains(c) {
                continue;
            }
            let j = ((c.y - m.rect.y0) as usize * m.rect.width() + (c.x - m.rect.x0) as usize) as u32;
            let alarm = m.alarms.contains(&j);
            let w = f64::from(s.weights()[s.offset_index(at, c)]);
            let seen = 1.0 - 0.8 * f64::from(world.canopy[c]);
            lam[n] += w * seen / 0.04;
            for (h, q) in [0.05, p(w * seen * 0.75), p(w * seen)].into_iter().enumerate() {
                ll[n][h] += if alarm { q.ln() } else { (1.0 - q).ln() };
            }
        }
        b.apply(&fs, &m);
    }
    for (n, &c) in cells.iter().enumerate() {
        let un = [(1.0 - pt - pd).ln() + ll[n][0], pd.ln() + ll[n][1], pt.ln() + ll[n][2]];
        let top = un.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = un.iter().map(|u| (u - top).exp()).sum();
        let want: Vec<f64> = un.iter().map(|u| (u - top).exp() / z).collect();
        let got = b.state_probabilities(c);
        for h in 0..3 {
            assert!((got[h] - want[h]).abs() < 1e-4, "{c:?} state {h}: {} vs {}", got[h], want[h]);
        }
        let prec = 1.0 / b.posterior(c).var - 4.0;
        assert!((prec - lam[n]).abs() / lam[n] < 1e-5, "{c:?} precision {prec} vs {}", lam[n]);
    }
    assert!(lam[1] < lam[3], "a covered cell gathers less precision than an open one looked at as often");
}

/// Fusing the same readings in any order, with canopy and decoys, gives bit-identical beliefs,
/// and a summary carries the decoy evidence whole; one of the wrong shape changes nothing.
#[test]
fn three_state_fusion_is_exact_and_order_free_and_summaries_carry_it() {
    let s = hidden_sensor();
    let fs = FixedSensor::new(&s);
    let world = covered_world();
    let fresh = || {
        Belief::new(&prior(9, 9, 0.5, 0.25), 0.01, 0.99)
            .with_decoys(0.01, 0.02)
            .with_canopy(&world.canopy)
    };
    let mut r = rng::stream(10, Purpose::Test, 0, 0, 0);
    let ms: Vec<Measurement> = (0..40)
        .map(|k| s.measure(&world, Pos::new((k * 7) % 9, (k * 4) % 9), &mut r))
        .collect();
    let (mut a, mut b) = (fresh(), fresh());
    for m in &ms {
        a.apply(&fs, m);
    }
    for m in ms.iter().rev() {
        b.apply(&fs, m);
    }
    assert_eq!(a.field_hash(), b.field_hash());
    assert!(a.decoy_evidence().iter().any(|&e| e != 0));
    let (prec, info, ev) = a.accumulators();
    let mut c = fresh();
    assert_eq!(c.absorb_summary(0, prec, info, ev, &[]), 0, "a summary without decoy evidence is refused");
    assert_eq!(c.absorb_summary(0, prec, info, ev, &a.decoy_evidence()[1..]), 0);
    assert!(c.absorb_summary(0, prec, info, ev, a.decoy_evidence()) > 0);
    assert_eq!(c.field_hash(), a.field_hash());
    // Without decoys the accumulators and hash are the two-state belief's.
    let plain = Belief::new(&prior(9, 9, 0.5, 0.25), 0.01, 0.99).with_decoys(0.01, 0.0);
    assert!(!plain.has_decoys());
    assert_eq!(plain.field_hash(), Belief::new(&prior(9, 9, 0.5, 0.25), 0.01, 0.99).field_hash());
}

/// A target is marked when it, not a decoy, passes the threshold.
///
/// A sensor that cannot tell decoys apart raises a decoy's and a target's odds against nothing
/// alike, and marks neither: which of the two it is stays open. One that tells them apart marks
/// the target and never the decoy.
#[test]
fn only_a_target_that_is_not_a_decoy_is_marked() {
    let at = Pos::new(2, 2);
    let looks = |discrimination: f64, target: bool| {
        let s = Sensor::new(&SensorConfig {
            radius: 0,
            spread: 1.0,
            noise: 0.2,
            detect: 0.9,
            false_alarm: 0.01,
            occlusion: 0.0,
            discrimination,
        });
        let fs = FixedSensor::new(&s);
        let (targets, decoys) = if target { (vec![at], vec![]) } else { (vec![], vec![at]) };
        let world = World::from_parts(Grid::filled(5, 5, 0.5), Grid::filled(5, 5, 0.5), targets)
            .with_cover(Grid::filled(5, 5, 0.0), decoys);
        let mut b = Belief::new(&prior(5, 5, 0.5, 0.25), 0.01, 0.99).with_decoys(0.01, 0.01);
        let mut r = rng::stream(11, Purpose::Test, u64::from(target), 0, 0);
        for _ in 0..40 {
            b.apply(&fs, &s.measure(&world, at, &mut r));
        }
        (b.is_confirmed(at), b.state_probabilities(at))
    };
    let (marked, [nothing, _, _]) = looks(0.0, true);
    assert!(!marked && nothing < 1e-6, "blind: something is there ({nothing}) but not which");
    let (marked, [nothing, _, _]) = looks(0.0, false);
    assert!(!marked && nothing < 1e-6, "blind: the decoy is not marked");
    let (marked, [_, _, target]) = looks(1.0, true);
    assert!(marked && target > 0.99, "sharp: the target is marked ({target})");
    let (marked, [_, decoy, _]) = looks(1.0, false);
    assert!(!marked, "sharp: the decoy is not marked ({decoy})");
}

/// A belief that learns the canopy from the cover its readings report fuses them exactly as one
/// that knows the map, and ends up knowing the covered cells it has seen.
#[test]
fn learning_the_canopy_from_readings_equals_knowing_it() {
    let s = hidden_sensor();
    let fs = FixedSensor::new(&s);
    let mut world = covered_world();
    world.cover_in_readings = true;
    let base = || Belief::new(&prior(9, 9, 0.5, 0.25), 0.01, 0.99).with_decoys(0.01, 0.02);
    let (mut knows, mut learns) = (base().with_canopy(&world.canopy), base().learning_canopy());
    let mut r = rng::stream(12, Purpose::Test, 0, 0, 0);
    for k in 0..30 {
        let m = s.measure(&world, Pos::new((k * 7) % 9, (k * 4) % 9), &mut r);
        assert_eq!(m.cover.len() % 2, 0);
        knows.apply(&fs, &m);
        learns.apply(&fs, &m);
    }
    assert_eq!(knows.field_hash(), learns.field_hash());
    assert_eq!(knows.cover(), learns.cover(), "every cell was seen, so the whole map is learnt");
    // Without the cover a reading of covered cells would be fused as open ones: another belief.
    let mut blind = base().learning_canopy();
    let mut r = rng::stream(12, Purpose::Test, 0, 0, 0);
    for k in 0..30 {
        let mut m = s.measure(&world, Pos::new((k * 7) % 9, (k * 4) % 9), &mut r);
        m.cover.clear();
        blind.apply(&fs, &m);
    }
    assert_ne!(blind.field_hash(), learns.field_hash());
}

/// Cover runs: boundaries of the runs of covered cells, and back.
#[test]
fn cover_runs_round_trip_through_their_mask() {
    let cells = [false, true, true, false, false, true, false, true];
    let runs = crate::sensor::cover_runs(cells.iter().copied());
    assert_eq!(runs, vec![1, 3, 5, 6, 7, 8]);
    let mask: Vec<bool> = crate::sensor::cover_mask(&runs, cells.len()).iter().map(|&c| c == 1).collect();
    assert_eq!(mask, cells);
    assert!(crate::sensor::cover_runs([false, false].into_iter()).is_empty());
}
