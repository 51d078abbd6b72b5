use super::*;
use crate::belief::{PredictScratch, Smoother};
use crate::config::{parse_kind, BUILTIN_KINDS};
use crate::world::Prior;

fn kind(name: &str) -> KindConfig {
    let text = BUILTIN_KINDS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .unwrap_or("");
    parse_kind(text).expect("built-in kind")
}

/// The accurate kind gets a sharp blob and the broad, fast kind the plateau it sits on.
///
/// The map is a sharp high-probability blob on a low plateau.
#[test]
fn blob_goes_to_the_accurate_kind_and_plateau_to_the_broad_one() {
    let (w, h) = (64, 64);
    let centre = Pos::new(40, 24);
    let field = Grid::from_fn(w, h, |x, y| {
        let d2 = ((x as i32 - centre.x).pow(2) + (y as i32 - centre.y).pow(2)) as f32;
        (-d2 / (2.0 * 1.0f32.powi(2))).exp().max(0.1)
    });
    // The agents' prior is the field itself, with the flat prior variance of an empty map.
    let prior = Prior {
        mean: field.clone(),
        var: Grid::filled(w, h, 1.0 / 12.0),
    };
    let belief = Belief::new(&prior, 6.0 / 4096.0, 0.99);
    let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
    let kinds = [kind("uav"), kind("ugv")];
    let d = Decomposer::new(&kinds, &DecomposeConfig::default());
    let map = d.decompose(&pred, &belief);
    assert_eq!(map.kind_at(centre), 1, "the blob goes to the accurate ugv");
    for far in [Pos::new(5, 5), Pos::new(10, 50), Pos::new(60, 60)] {
        assert_eq!(map.kind_at(far), 0, "the plateau at {far:?} goes to the broad uav");
    }
    let share_ugv = map.cells.as_slice().iter().filter(|&&k| k == 1).count() as f64 / (w * h) as f64;
    assert!(share_ugv < 0.05, "the accurate kind holds only the blob: {share_ugv}");
    assert_eq!(map.tile_kind(map.tile_of(Pos::new(5, 5))), 0);
}

/// A suspected target (alarms raised its log-odds) pulls the accurate kind.
#[test]
fn suspected_target_goes_to_the_accurate_kind() {
    let kinds = [kind("uav"), kind("ugv")];
    let d = Decomposer::new(&kinds, &DecomposeConfig::default());
    let (uav, ugv) = (&d.kinds()[0], &d.kinds()[1]);
    assert!(ugv.target_information(0.0) > uav.target_information(0.0));
    assert!(
        uav.target_information(-29.0) < 1e-6,
        "nothing to learn where a target is ruled out"
    );
}

/// Reused buffers give the same map as a fresh computation.
///
/// They are from another grid size, or a previous refresh.
#[test]
fn decompose_into_reused_buffers_equals_a_fresh_map() {
    let kinds = [kind("uav"), kind("ugv")];
    let d = Decomposer::new(&kinds, &DecomposeConfig::default());
    let map_for = |w: usize, h: usize, seed: u32| {
        let field = Grid::from_fn(w, h, |x, y| {
            (((x * 7 + y * 13 + seed as usize) % 17) as f32 / 17.0).max(0.1)
        });
        let prior = Prior {
            mean: field,
            var: Grid::filled(w, h, 1.0 / 12.0),
        };
        let belief = Belief::new(&prior, 6.0 / (w * h) as f64, 0.99);
        let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
        (pred, belief)
    };
    let (p1, b1) = map_for(40, 24, 1);
    let (p2, b2) = map_for(64, 64, 2);
    let mut reused = d.decompose(&p1, &b1);
    d.decompose_into(&p2, &b2, &mut reused);
    assert_eq!(reused, d.decompose(&p2, &b2));
    d.decompose_into(&p1, &b1, &mut reused);
    assert_eq!(reused, d.decompose(&p1, &b1));
    let mut pred = b1.predict(&Smoother::new(2.0), &mut PredictScratch::default());
    b2.predict_into(&Smoother::new(2.0), &mut PredictScratch::default(), &mut pred);
    assert_eq!(pred, p2);
}

#[test]
fn ln_1p_matches_the_library() {
    let mut x = 1e-7f32;
    while x < 1e7 {
        let (a, b) = (ln_1p(x), x.ln_1p());
        assert!(
            (a - b).abs() <= 2e-6 * b.abs().max(1e-30),
            "ln_1p({x}) = {a}, library {b}"
        );
        x *= 1.37;
    }
    assert_eq!(ln_1p(0.0), 0.0);
}

#[test]
fn mutual_information_bounds() {
    for &q in &[0.001, 0.1, 0.5, 0.9] {
        let mi = mutual_information(q, 0.9, 0.01);
        assert!(mi > 0.0 && mi <= entropy(q) + 1e-12);
    }
    assert!(
        mutual_information(0.3, 0.5, 0.5) < 1e-12,
        "an uninformative sensor gives nothing"
    );
}

proptest::proptest! {
    /// The table position in lane arithmetic has the plain conversions' bits.
    ///
    /// This holds for evidence anywhere in `i64` and near the table's ends and entries.
    #[test]
    fn lut_position_matches_the_plain_conversions(
        prior in -25.0f64..25.0,
        e in proptest::prop_oneof![
            proptest::num::i64::ANY,
            -(1i64 << 30)..(1i64 << 30),
            proptest::strategy::Strategy::prop_map(-31i64..31, |k| k << 24),
            proptest::strategy::Strategy::prop_map(-1200i64..1200, |k| (k << 24) / 20),
        ],
    ) {
        let scale = (MI_LUT - 1) as f64 / (2.0 * f64::from(LOGODDS_CLAMP));
        let (j, f) = lut_position(prior, e, scale);
        let (rj, rf) = lut_position_reference(prior, e, scale);
        proptest::prop_assert_eq!((j, f.to_bits()), (rj, rf.to_bits()));
    }

    /// Tiles added side by side sum bit for bit as one running sum per tile, cells left to right.
    ///
    /// This holds on rows of any length and tiles of any width, the last tile cut short or not.
    #[test]
    fn tile_rows_add_as_running_sums(
        t in 1usize..12,
        row in proptest::collection::vec(-1e6f32..1e6, 0..100),
        start in proptest::collection::vec(-1e3f64..1e3, 10),
    ) {
        let tiles = row.len().div_ceil(t).min(start.len());
        let row = &row[..row.len().min(tiles * t)];
        let mut acc = start[..tiles].to_vec();
        add_tile_row(row, t, &mut acc);
        for (j, &a) in acc.iter().enumerate() {
            let mut s = start[j];
            for &v in &row[j * t..((j + 1) * t).min(row.len())] {
                s += f64::from(v);
            }
            proptest::prop_assert_eq!(a.to_bits(), s.to_bits());
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]
    /// Refreshing only the region a belief changed in gives maps bit-identical to whole ones.
    ///
    /// The region is grown by the smoother's radius, as an agent does. The predicted and
    /// responsible maps are bit-identical to recomputing both whole, over several rounds of
    /// measurements anywhere on grids of any shape and tiling; and so is each map that keeps one
    /// kind's rates only ([`Decomposer::keeping`]), for its cells, its tiles and the kind it keeps,
    /// and it holds no other kind's rates.
    #[test]
    fn windowed_refresh_is_bit_identical_to_a_whole_recompute(
        seed in 0u64..10_000,
        w in 9usize..70,
        h in 9usize..50,
        tile in 1usize..12,
        length in 0.5f64..3.0,
        rounds in proptest::collection::vec(proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0usize..2), 0..5), 1..5),
    ) {
        use crate::grid::Pos;
        use crate::sensor::Sensor;
        let kinds = [kind("uav"), kind("ugv")];
        let d = Decomposer::new(&kinds, &DecomposeConfig { tile, ..Default::default() });
        let cfg = crate::config::WorldConfig { width: w, height: h, ..Default::default() };
        let world = crate::world::World::generate(&cfg, seed);
        let sensors: Vec<Sensor> = kinds.iter().map(|k| Sensor::new(&k.sensor)).collect();
        let fixed: Vec<crate::belief::FixedSensor> = sensors.iter().map(crate::belief::FixedSensor::new).collect();
        let prior = Prior { mean: Grid::filled(w, h, 0.5), var: Grid::filled(w, h, 1.0 / 12.0) };
        let smoother = Smoother::new(length);
        let mut scratch = PredictScratch::default();
        let mut belief = Belief::new(&prior, 6.0 / (w * h) as f64, 0.99);
        let mut pred = belief.predict(&smoother, &mut scratch);
        let mut resp = d.decompose(&pred, &belief);
        let keeping: Vec<Decomposer> = (0..kinds.len()).map(|k| d.clone().keeping(k)).collect();
        let mut kept: Vec<ResponsibleMap> = keeping.iter().map(|dk| dk.decompose(&pred, &belief)).collect();
        for (r, round) in rounds.iter().enumerate() {
            for (i, &(fx, fy, k)) in round.iter().enumerate() {
                let at = Pos::new((fx * w as f64) as i32, (fy * h as f64) as i32);
                let mut rng = crate::rng::stream(seed, crate::rng::Purpose::Test, r as u64, i as u64, 0);
                let m = sensors[k].measure(&world, at, &mut rng);
                belief.apply(&fixed[k], &m);
            }
            // As an agent refreshes: every window's predicted map first, then the decompositions.
            let wins = belief.take_dirty().grown(smoother.radius() as i32, w, h);
            for &win in &wins {
                belief.predict_window(&smoother, &mut scratch, &mut pred, win);
            }
            for &win in &wins {
                d.decompose_window(&pred, &belief, &mut resp, win);
                for (dk, map) in keeping.iter().zip(kept.iter_mut()) {
                    dk.decompose_window(&pred, &belief, map, win);
                }
            }
            let whole_pred = belief.predict(&smoother, &mut PredictScratch::default());
            let whole = d.decompose(&whole_pred, &belief);
            let bits = |g: &Grid<f32>| g.as_slice().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            proptest::prop_assert_eq!(bits(&pred.mean), bits(&whole_pred.mean));
            proptest::prop_assert_eq!(bits(&pred.var), bits(&whole_pred.var));
            proptest::prop_assert_eq!(resp.rates.len(), whole.rates.len());
            for (a, b) in resp.rates.iter().zip(&whole.rates) {
                proptest::prop_assert_eq!(bits(a), bits(b));
            }
            proptest::prop_assert_eq!(&resp.cells, &whole.cells);
            proptest::prop_assert_eq!(&resp.tiles, &whole.tiles);
            for (k, map) in kept.iter().enumerate() {
                for j in 0..kinds.len() {
                    match map.rate(j) {
                        Some(rate) if j == k => proptest::prop_assert_eq!(bits(rate), bits(&whole.rates[k])),
                        Some(_) => proptest::prop_assert!(false, "a map keeping kind {} holds kind {}'s rates", k, j),
                        None => proptest::prop_assert!(j != k, "a map keeping kind {} lost its rates", k),
                    }
                }
                proptest::prop_assert_eq!(&map.cells, &whole.cells);
                proptest::prop_assert_eq!(&map.tiles, &whole.tiles);
            }
        }
    }
}

/// Canopy and decoys split the map as the sensors warrant.
///
/// The drone, which canopy hides, leaves the covered half to the ground vehicle and keeps the
/// open plateau; where its own alarms flagged something it cannot tell from a decoy, the ground
/// vehicle, which can, gains more from a look.
#[test]
fn canopy_and_flags_go_to_the_kind_that_sees_them() {
    let (w, h) = (64, 64);
    let prior = Prior {
        mean: Grid::filled(w, h, 0.2),
        var: Grid::filled(w, h, 1.0 / 12.0),
    };
    let canopy = Grid::from_fn(w, h, |x, _| if x < 32 { 1.0 } else { 0.0 });
    let mut belief = Belief::new(&prior, 6.0 / 4096.0, 0.99)
        .with_decoys(6.0 / 4096.0, 6.0 / 4096.0)
        .with_canopy(&canopy);
    let kinds = [kind("uav"), kind("ugv")];
    let d = Decomposer::new(&kinds, &DecomposeConfig::default());
    let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
    let map = d.decompose(&pred, &belief);
    let share = |x0: usize, x1: usize, k: u8| {
        let cells: Vec<u8> = (0..h).flat_map(|y| (x0..x1).map(move |x| (x, y))).map(|(x, y)| map.cells[Pos::new(x as i32, y as i32)]).collect();
        cells.iter().filter(|&&c| c == k).count() as f64 / cells.len() as f64
    };
    assert!(share(0, 24, 1) > 0.95, "the covered half goes to the ugv: {}", share(0, 24, 1));
    assert!(share(40, 64, 0) > 0.95, "the open half to the uav: {}", share(40, 64, 0));
    // The drone's alarms at an open cell: a target or a decoy, it cannot say which.
    let flag = Pos::new(48, 30);
    let uav = crate::sensor::Sensor::new(&kinds[0].sensor);
    let fs = crate::belief::FixedSensor::new(&uav);
    let rect = uav.footprint(flag, w, h);
    let j = ((flag.y - rect.y0) as usize * rect.width() + (flag.x - rect.x0) as usize) as u32;
    for _ in 0..4 {
        let m = crate::sensor::Measurement { pos: flag, rect, readings: vec![0.2; rect.area()], alarms: vec![j], cover: vec![] };
        belief.apply(&fs, &m);
    }
    let [nothing, decoy, target] = belief.state_probabilities(flag);
    assert!(nothing < 0.1 && decoy > 0.2 && target > 0.2, "flagged: {nothing} {decoy} {target}");
    let (ku, kg) = (&d.kinds()[0], &d.kinds()[1]);
    let q = target as f32;
    let r = (decoy / (decoy + nothing)) as f32;
    let (_, from_uav) = ku.look_information(q, r, 12.0, false);
    let (_, from_ugv) = kg.look_information(q, r, 12.0, false);
    assert!(from_ugv > 3.0 * from_uav, "a ground look tells more: {from_ugv} vs {from_uav}");
    let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
    let map = d.decompose(&pred, &belief);
    assert_eq!(map.kind_at(flag), 1, "the flag goes to the ugv");
    // Under canopy the drone learns less of the field from a reading than in the open.
    assert!(ku.look_information(0.0, 0.0, 12.0, true).0 < 0.2 * ku.look_information(0.0, 0.0, 12.0, false).0);
}

/// The state table's lookup gives the information computed from the cell's probabilities.
///
/// At a handful of states across the table, in the open and under canopy, within 0.01 nats.
#[test]
fn the_state_table_matches_the_direct_information() {
    let ugv = KindGain::new(&kind("ugv"));
    let uav = KindGain::new(&kind("uav"));
    for k in [&ugv, &uav] {
        let table = &k.table().values;
        // (a, b): a target's and a decoy's log-odds against nothing; the last two are past the
        // table's range, and a target far more likely than a decoy there.
        for (a, b) in [(-6.5, -6.5), (0.0, 0.0), (1.3, 2.2), (-2.0, 5.0), (4.1, -3.7), (-29.0, -29.0), (60.0, 29.0), (45.0, 40.0)] {
            for covered in [false, true] {
                let x: f64 = a - f64::max(b, 0.0);
                let (ia, ib) = (((x.clamp(-30.0, 29.9) + 30.0) / 0.25) as usize, ((b.clamp(-30.0, 29.9) + 30.0) / 0.5) as usize);
                let (fa, fb) = (((x.clamp(-30.0, 29.9) + 30.0) / 0.25 - ia as f64) as f32, ((b.clamp(-30.0, 29.9) + 30.0) / 0.5 - ib as f64) as f32);
                let j = (usize::from(covered) * gain::TABLE_A + ia) * gain::TABLE_B + ib;
                let b_ = gain::TABLE_B;
                let got = (table[j] * (1.0 - fb) + table[j + 1] * fb) * (1.0 - fa) + (table[j + b_] * (1.0 - fb) + table[j + b_ + 1] * fb) * fa;
                let m = f64::max(b, 0.0);
                let (n, d, t) = ((-m).exp(), (b - m).exp(), x.exp());
                let (q, r) = (t / (n + d + t), d / (n + d));
                let (_, want) = k.look_information(q as f32, r as f32, 1.0, covered);
                assert!((got - want).abs() < 0.01, "a {a} b {b} covered {covered}: {got} vs {want}");
            }
        }
    }
}

/// A target the ground vehicle has confirmed many times over holds nothing more for it, though
/// its look raised the decoy's odds past the table's range too.
///
/// Through the whole refresh: the accumulators placed on the table, and the gain read there.
#[test]
fn a_target_confirmed_past_the_tables_range_is_worth_nothing_more() {
    let (w, h) = (32, 32);
    let prior = Prior {
        mean: Grid::filled(w, h, 0.2),
        var: Grid::filled(w, h, 1.0 / 12.0),
    };
    let mut belief = Belief::new(&prior, 6.0 / 1024.0, 0.99).with_decoys(6.0 / 1024.0, 6.0 / 1024.0);
    let kinds = [kind("uav"), kind("ugv")];
    let ugv = crate::sensor::Sensor::new(&kinds[1].sensor);
    let fs = crate::belief::FixedSensor::new(&ugv);
    let at = Pos::new(16, 16);
    let rect = ugv.footprint(at, w, h);
    let j = ((at.y - rect.y0) as usize * rect.width() + (at.x - rect.x0) as usize) as u32;
    for _ in 0..30 {
        let m = crate::sensor::Measurement { pos: at, rect, readings: vec![0.2; rect.area()], alarms: vec![j], cover: vec![] };
        belief.apply(&fs, &m);
    }
    let i = at.y as usize * w + at.x as usize;
    assert!(belief.decoy_logodds_at(i) > 30.0 && belief.logodds_at(i) > 30.0);
    let d = Decomposer::new(&kinds, &DecomposeConfig::default());
    let pred = belief.predict(&Smoother::new(2.0), &mut PredictScratch::default());
    let mut gain = Vec::new();
    d.gain(1, &pred, &belief, &mut gain);
    assert!(gain[i] < 0.05, "a confirmed target's gain: {}", gain[i]);
}
