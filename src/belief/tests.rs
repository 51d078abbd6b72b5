use super::footprint::{add_row, all_below, round_to_i64, small_reading};
use super::*;
use crate::config::SensorConfig;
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
