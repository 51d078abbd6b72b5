use super::*;
use proptest::prelude::*;

fn c(mean: f32, var: f32) -> FieldMap {
    FieldMap::constant(3, 2, mean, var)
}

fn close(a: f32, b: f64, tol: f64) -> bool {
    (f64::from(a) - b).abs() <= tol * b.abs().max(1.0)
}

fn all_close(m: &FieldMap, mean: f64, var: f64) -> bool {
    m.mean.as_slice().iter().all(|&v| close(v, mean, 1e-6)) && m.var.as_slice().iter().all(|&v| close(v, var, 1e-6))
}

/// Two independent Gaussian estimates fuse into the product of Gaussians.
#[test]
fn information_of_two_independent_estimates_is_the_product_of_gaussians() {
    let (a, b) = (c(0.2, 0.04), c(0.6, 0.01));
    let f = Information.fuse(&[&a, &b], &FieldMap::uninformative(3, 2)).unwrap();
    let (la, lb) = (1.0 / 0.04f64, 1.0 / 0.01f64);
    let var = 1.0 / (la + lb);
    let mean = (la * 0.2 + lb * 0.6) * var;
    assert!(all_close(&f, mean, var), "{f:?} vs ({mean}, {var})");
}

/// The fused map counts the shared prior once.
///
/// Each agent's map is the shared prior times its own likelihood; the fused map equals the
/// posterior of the prior and both likelihoods.
#[test]
fn information_counts_the_shared_prior_once() {
    let (m0, v0) = (0.5f64, 0.25f64);
    let prior = c(m0 as f32, v0 as f32);
    let l0 = 1.0 / v0;
    // Agent likelihoods: z_a = 0.3 with precision 10, z_b = 0.8 with precision 30.
    let post = |ls: &[(f64, f64)]| {
        let l = l0 + ls.iter().map(|p| p.1).sum::<f64>();
        let e = l0 * m0 + ls.iter().map(|p| p.0 * p.1).sum::<f64>();
        (e / l, 1.0 / l)
    };
    let (ma, va) = post(&[(0.3, 10.0)]);
    let (mb, vb) = post(&[(0.8, 30.0)]);
    let (a, b) = (c(ma as f32, va as f32), c(mb as f32, vb as f32));
    let f = Information.fuse(&[&a, &b], &prior).unwrap();
    let (m, v) = post(&[(0.3, 10.0), (0.8, 30.0)]);
    assert!(all_close(&f, m, v), "{f:?} vs ({m}, {v})");
    // Fusing the prior with itself, any number of times, is the prior.
    let p = Information.fuse(&[&prior, &prior, &prior], &prior).unwrap();
    assert!(all_close(&p, m0, v0));
    // Without the correction the prior would count twice: the precision would be higher.
    let naive = Information.fuse(&[&a, &b], &FieldMap::uninformative(3, 2)).unwrap();
    assert!(naive.var.as_slice()[0] < f.var.as_slice()[0]);
}

#[test]
fn weighted_average_with_equal_precisions_is_the_mean() {
    let (a, b, d) = (c(0.1, 0.02), c(0.4, 0.02), c(0.9, 0.02));
    let prior = c(0.5, 1.0);
    let w = WeightedAverage.fuse(&[&a, &b, &d], &prior).unwrap();
    let m = Mean.fuse(&[&a, &b, &d], &prior).unwrap();
    assert!(all_close(&w, (0.1 + 0.4 + 0.9) / 3.0, 0.02));
    for i in 0..w.len() {
        assert!((w.mean.as_slice()[i] - m.mean.as_slice()[i]).abs() < 1e-6);
        assert!((w.var.as_slice()[i] - m.var.as_slice()[i]).abs() < 1e-8);
    }
}

#[test]
fn weighted_average_weights_by_precision() {
    // Precisions 1 and 3: weights 1/4 and 3/4.
    let (a, b) = (c(0.0, 1.0), c(1.0, 1.0 / 3.0));
    let w = WeightedAverage.fuse(&[&a, &b], &c(0.5, 1.0)).unwrap();
    assert!(all_close(&w, 0.75, 2.0 / 4.0));
    let m = Mean.fuse(&[&a, &b], &c(0.5, 1.0)).unwrap();
    assert!(all_close(&m, 0.5, (1.0 + 1.0 / 3.0) / 2.0));
}

#[test]
fn no_maps_give_the_prior_and_shapes_are_checked() {
    let prior = c(0.5, 0.1);
    for k in FusionKind::ALL {
        assert_eq!(k.fuse(&[], &prior).unwrap(), prior, "{k}");
        let bad = FieldMap::constant(2, 2, 0.5, 0.1);
        assert!(matches!(
            k.rule().fuse(&[&prior, &bad], &prior),
            Err(FusionError::ShapeMismatch { index: 1, .. })
        ));
    }
}

#[test]
fn kinds_have_lowercase_names() {
    #[derive(Deserialize, Serialize)]
    struct T {
        fusion: FusionKind,
    }
    for (k, s) in FusionKind::ALL.into_iter().zip(["mean", "weighted", "information"]) {
        assert_eq!(serde_json::to_string(&k).unwrap(), format!("\"{s}\""));
        let t: T = toml::from_str(&format!("fusion = \"{s}\"")).unwrap();
        assert_eq!(t.fusion, k);
        assert_eq!(s.parse::<FusionKind>().unwrap(), k);
        assert_eq!(k.rule().name(), s);
    }
    assert!(toml::from_str::<T>("fusion = \"kalman\"").is_err());
}

/// A user-supplied rule goes through the same trait.
#[test]
fn users_can_supply_their_own_rule() {
    struct TakeFirst;
    impl FusionRule for TakeFirst {
        fn name(&self) -> &str {
            "first"
        }
        fn fuse(&self, maps: &[&FieldMap], prior: &FieldMap) -> Result<FieldMap, FusionError> {
            Ok(maps.first().map_or_else(|| prior.clone(), |m| (*m).clone()))
        }
    }
    let rules: Vec<Box<dyn FusionRule>> = vec![Box::new(TakeFirst), Box::new(Information)];
    let (a, b) = (c(0.2, 0.1), c(0.3, 0.1));
    assert_eq!(rules[0].fuse(&[&a, &b], &c(0.5, 1.0)).unwrap(), a);
}

/// Maps of a 2×2 grid whose precision is at least the prior's (as every agent's map is).
fn map_strategy() -> impl Strategy<Value = FieldMap> {
    prop::collection::vec((0.0f32..1.0, 0.001f32..1.0), 4).prop_map(|cells| {
        let mean = Grid::from_vec(2, 2, cells.iter().map(|c| c.0).collect()).unwrap();
        let var = Grid::from_vec(2, 2, cells.iter().map(|c| c.1).collect()).unwrap();
        FieldMap { mean, var }
    })
}

fn prior_strategy() -> impl Strategy<Value = FieldMap> {
    (0.0f32..1.0, 1.0f32..10.0).prop_map(|(m, v)| FieldMap::constant(2, 2, m, v))
}

fn assert_maps_close(a: &FieldMap, b: &FieldMap) -> Result<(), TestCaseError> {
    for i in 0..a.len() {
        let (ma, mb) = (f64::from(a.mean.as_slice()[i]), f64::from(b.mean.as_slice()[i]));
        let (la, lb) = (a.precision_at(i), b.precision_at(i));
        prop_assert!((ma - mb).abs() <= 1e-4 * ma.abs().max(1.0), "mean {ma} vs {mb}");
        prop_assert!((la - lb).abs() <= 1e-4 * la.abs().max(1.0), "precision {la} vs {lb}");
    }
    Ok(())
}

proptest! {
    #[test]
    fn information_is_commutative(a in map_strategy(), b in map_strategy(), d in map_strategy(), p in prior_strategy()) {
        let x = Information.fuse(&[&a, &b, &d], &p).unwrap();
        let y = Information.fuse(&[&d, &a, &b], &p).unwrap();
        let z = Information.fuse(&[&b, &d, &a], &p).unwrap();
        assert_maps_close(&x, &y)?;
        assert_maps_close(&x, &z)?;
    }

    #[test]
    fn information_is_associative(a in map_strategy(), b in map_strategy(), d in map_strategy(), p in prior_strategy()) {
        let ab = Information.fuse(&[&a, &b], &p).unwrap();
        let bd = Information.fuse(&[&b, &d], &p).unwrap();
        let left = Information.fuse(&[&ab, &d], &p).unwrap();
        let right = Information.fuse(&[&a, &bd], &p).unwrap();
        let flat = Information.fuse(&[&a, &b, &d], &p).unwrap();
        assert_maps_close(&left, &right)?;
        assert_maps_close(&left, &flat)?;
    }

    /// The fused precision is at least every input's.
    ///
    /// This holds also for inputs less certain than the prior at some cells.
    #[test]
    fn information_never_loses_precision(
        maps in prop::collection::vec(map_strategy(), 1..5),
        pm in 0.0f32..1.0,
        pv in 0.0005f32..10.0,
    ) {
        let p = FieldMap::constant(2, 2, pm, pv);
        let refs: Vec<&FieldMap> = maps.iter().collect();
        let f = Information.fuse(&refs, &p).unwrap();
        for i in 0..f.len() {
            let lf = f.precision_at(i);
            prop_assert!(lf >= p.precision_at(i) * (1.0 - 1e-6));
            for m in &maps {
                prop_assert!(lf >= m.precision_at(i) * (1.0 - 1e-6), "{lf} < {}", m.precision_at(i));
            }
        }
    }
}
