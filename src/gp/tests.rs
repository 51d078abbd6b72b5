use super::*;

fn params(l: f64, sf2: f64, m0: f64) -> GpParams {
    GpParams {
        length_scale: l,
        signal_var: sf2,
        prior_mean: m0,
    }
}

/// Two samples, solved by hand with the 2×2 inverse.
#[test]
fn two_sample_posterior_matches_the_closed_form() {
    let p = params(1.5, 0.3, 0.5);
    let (a, b) = (Pos::new(1, 1), Pos::new(2, 3));
    let (za, zb, va, vb) = (0.9, 0.2, 0.01, 0.04);
    let gp = ExactGp::fit(&[(a, za, va), (b, zb, vb)], p).unwrap();
    let k = |x: Pos, y: Pos| 0.3 * (-(x.distance(y).powi(2)) / (2.0 * 1.5 * 1.5)).exp();
    let (k11, k22, k12) = (0.3 + va, 0.3 + vb, k(a, b));
    let det = k11 * k22 - k12 * k12;
    let inv = [[k22 / det, -k12 / det], [-k12 / det, k11 / det]];
    let r = [za - 0.5, zb - 0.5];
    let g = Predicted::clone(&gp.predict_grid(5, 6));
    for c in [a, b, Pos::new(0, 0), Pos::new(4, 5), Pos::new(1, 2)] {
        let ks = [k(c, a), k(c, b)];
        let alpha = [inv[0][0] * r[0] + inv[0][1] * r[1], inv[1][0] * r[0] + inv[1][1] * r[1]];
        let mean = 0.5 + ks[0] * alpha[0] + ks[1] * alpha[1];
        let quad = ks[0] * (inv[0][0] * ks[0] + inv[0][1] * ks[1]) + ks[1] * (inv[1][0] * ks[0] + inv[1][1] * ks[1]);
        let var = 0.3 - quad;
        let (m1, v1) = gp.predict(c);
        assert!(
            (m1 - mean).abs() < 1e-12 && (v1 - var).abs() < 1e-12,
            "{c:?}: ({m1}, {v1}) vs ({mean}, {var})"
        );
        assert!((f64::from(g.mean[c]) - mean).abs() < 1e-6, "grid mean at {c:?}");
        assert!((f64::from(g.var[c]) - var).abs() < 1e-6, "grid var at {c:?}");
    }
    assert_eq!(gp.jitter(), 0.0);
}

/// Many dense, accurate samples of a smooth field reproduce it.
#[test]
fn dense_accurate_samples_reproduce_a_smooth_field() {
    let (w, h) = (30, 30);
    let field = Grid::from_fn(w, h, |x, y| {
        let g = |cx: f64, cy: f64, s: f64| (-((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / (2.0 * s * s)).exp();
        (0.1 + 0.8 * g(10.0, 12.0, 5.0) + 0.5 * g(22.0, 20.0, 4.0)) as f32
    });
    // Every other cell, on a lattice, plus every cell of one row; noise std 0.01.
    let mut samples = Vec::new();
    for c in field.rect().cells() {
        if (c.x + c.y) % 2 == 0 || c.y == 7 {
            samples.push((c, f64::from(field[c]), 1e-4));
        }
    }
    let gp = ExactGp::fit(&samples, params(3.0, 0.1, 0.5)).unwrap();
    let pred = gp.predict_grid(w, h);
    let e = crate::belief::map_error(&field, &pred.mean);
    assert!(e.kl < 1e-4 && e.rmse < 0.01, "{e:?}");
    let flat = crate::belief::map_error(&field, &Grid::filled(w, h, 0.5));
    assert!(e.kl < flat.kl / 100.0);
    // The mean-only path agrees.
    let mean = gp.predict_mean_grid(w, h);
    assert!(mean
        .as_slice()
        .iter()
        .zip(pred.mean.as_slice())
        .all(|(a, b)| (a - b).abs() < 1e-6));
}

/// At a sample the predictive variance is at most its noise variance.
///
/// Far away it is the prior variance, and the mean the prior mean.
#[test]
fn variance_is_below_the_noise_at_samples_and_the_prior_far_away() {
    let p = params(2.0, 0.08, 0.5);
    let samples: Vec<Sample> = (0..12)
        .map(|i| {
            (
                Pos::new(i % 4, i / 4),
                0.2 + 0.05 * f64::from(i),
                0.001 + 0.002 * f64::from(i % 3),
            )
        })
        .collect();
    let gp = ExactGp::fit(&samples, p).unwrap();
    let g = gp.predict_grid(40, 40);
    for &(c, _, v) in &samples {
        assert!(f64::from(g.var[c]) <= v * (1.0 + 1e-5), "{c:?}: {} > {v}", g.var[c]);
    }
    let far = Pos::new(39, 39);
    assert!((f64::from(g.var[far]) - 0.08).abs() < 1e-6);
    assert!((f64::from(g.mean[far]) - 0.5).abs() < 1e-6);
    // In between, variance grows with distance from the data.
    assert!(g.var[Pos::new(6, 2)] < g.var[Pos::new(10, 2)]);
}

/// Repeated readings of one cell act as one reading of the combined precision.
///
/// Zero-noise duplicates need jitter but still fit.
#[test]
fn duplicate_positions_do_not_break_it() {
    let p = params(2.0, 0.1, 0.5);
    let c = Pos::new(3, 3);
    let dup = [
        (c, 0.7, 0.02),
        (c, 0.9, 0.02),
        (c, 0.8, 0.01),
        (Pos::new(6, 3), 0.4, 0.01),
    ];
    let gp = ExactGp::fit(&dup, p).unwrap();
    assert_eq!(gp.jitter(), 0.0);
    // Combined: precision 50 + 50 + 100 = 200, mean (35 + 45 + 80) / 200 = 0.8.
    let one = ExactGp::fit(&[(c, 0.8, 1.0 / 200.0), (Pos::new(6, 3), 0.4, 0.01)], p).unwrap();
    for q in [c, Pos::new(0, 0), Pos::new(5, 4)] {
        let (a, b) = (gp.predict(q), one.predict(q));
        assert!(
            (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
            "{q:?}: {a:?} vs {b:?}"
        );
    }
    let exact = [(c, 0.5, 0.0), (c, 0.5, 0.0), (Pos::new(4, 3), 0.6, 0.0)];
    let gp = ExactGp::fit(&exact, p).unwrap();
    assert!(gp.jitter() > 0.0);
    let (m, v) = gp.predict(c);
    assert!((m - 0.5).abs() < 1e-3 && (0.0..1e-3).contains(&v), "({m}, {v})");
}

#[test]
fn no_samples_give_the_prior_and_bad_input_is_an_error() {
    let p = params(2.0, 0.1, 0.4);
    let g = ExactGp::fit(&[], p).unwrap().predict_grid(3, 3);
    assert!(g.mean.as_slice().iter().all(|&m| (m - 0.4).abs() < 1e-7));
    assert!(g.var.as_slice().iter().all(|&v| (v - 0.1).abs() < 1e-7));
    assert!(matches!(
        ExactGp::fit(&[], params(0.0, 0.1, 0.4)),
        Err(GpError::InvalidParams { .. })
    ));
    assert!(matches!(
        ExactGp::fit(&[(Pos::new(0, 0), 0.5, -1.0)], p),
        Err(GpError::InvalidSample { index: 0, .. })
    ));
    assert!(matches!(
        ExactGp::fit(&[(Pos::new(0, 0), f64::NAN, 0.1)], p),
        Err(GpError::InvalidSample { index: 0, .. })
    ));
}

/// The blocked solve crosses block boundaries correctly.
///
/// A GP with more samples than one solve block and more cells than one cell block agrees with the
/// per-cell prediction.
#[test]
fn blocked_grid_prediction_matches_per_cell() {
    let p = params(2.5, 0.1, 0.5);
    let samples: Vec<Sample> = (0..300)
        .map(|i: i32| {
            let c = Pos::new((i * 7) % 23, (i * 11) % 19);
            (
                c,
                0.5 + 0.3 * (f64::from(i) * 0.37).sin(),
                0.001 + 0.001 * f64::from(i % 5),
            )
        })
        .collect();
    let gp = ExactGp::fit(&samples, p).unwrap();
    let g = gp.predict_grid(23, 19);
    for c in [
        Pos::new(0, 0),
        Pos::new(22, 18),
        Pos::new(11, 9),
        Pos::new(5, 17),
        Pos::new(20, 3),
    ] {
        let (m, v) = gp.predict(c);
        assert!((f64::from(g.mean[c]) - m).abs() < 1e-5, "mean at {c:?}");
        assert!(
            (f64::from(g.var[c]) - v).abs() < 1e-6,
            "var at {c:?}: {} vs {v}",
            g.var[c]
        );
    }
}

/// The blocked factorisation equals nalgebra's on a matrix spanning several blocks.
#[test]
fn blocked_cholesky_matches_nalgebra() {
    let n = 2 * CHOL_BLOCK + 37;
    let pos: Vec<Pos> = (0..n as i32).map(|i| Pos::new((i * 13) % 41, (i * 7) % 29)).collect();
    let axis = AxisKernel::new(3.0);
    let a = DMatrix::from_fn(n, n, |i, j| {
        let k = axis.at(pos[i].x - pos[j].x) * axis.at(pos[i].y - pos[j].y);
        if i == j {
            k + 0.01
        } else {
            k
        }
    });
    let l = cholesky(a.clone()).unwrap();
    let reference = nalgebra::linalg::Cholesky::new(a.clone()).unwrap().unpack();
    assert!((&l - &reference).amax() < 1e-9, "{}", (&l - &reference).amax());
    assert!((&l * l.transpose() - &a).amax() < 1e-9);
    let mut bad = a;
    bad[(n - 1, n - 1)] = -1.0;
    assert!(cholesky(bad).is_none());
}
