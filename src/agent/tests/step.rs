//! Tests of the step.
//!
//! They cover determinism, learning feedback, summaries, map refreshes, and fusion in any delivery
//! order.

use std::sync::Arc;

use super::{observation, setup, setup_with};
use crate::agent::summary::summary_chunks;
use crate::agent::Agent;
use crate::belief::{Belief, FixedSensor, PredictScratch};
use crate::decompose::Decomposer;
use crate::grid::{Grid, Pos, Rect};
use crate::rng::{self, Purpose};
use crate::sensor::{Measurement, Sensor};
use crate::wire::{self, PeerBody};
use crate::world::Prior;

/// The step is a pure function of the agent's state and inputs.
#[test]
fn step_is_deterministic() {
    let (s, w, p) = setup();
    let mut a = Agent::new(s.clone(), 2, &p, None).expect("agent");
    let mut b = Agent::new(s.clone(), 2, &p, None).expect("agent");
    let sensor = Sensor::new(&s.kinds[1].sensor);
    let mut pos = Pos::new(10, 0);
    for t in 0..30 {
        let m = sensor.measure(&w, pos, &mut rng::stream(3, Purpose::Test, t, 0, 0));
        let inbox = vec![observation(&s, &w, 0, t, t)];
        let oa = a.step(t, &m, &inbox);
        let ob = b.step(t, &m, &inbox);
        assert_eq!(oa, ob);
        pos = oa.mv.apply(pos, 1, 24, 24);
    }
    assert_eq!(a.belief().hash(), b.belief().hash());
}

/// A learning policy is told what its own measurements gained.
///
/// With every reward term but `td.reward.info` set to zero, a TD agent's reward is the information
/// it gained, positive from its first look at unvisited cells; without the gain it would stay zero.
#[test]
fn a_td_agent_is_rewarded_for_the_information_it_gains() {
    let (s, w, p) = setup_with(&[
        "world.width=24",
        "world.height=24",
        "team[0].policy=\"td\"",
        "td.reward.region=0",
        "td.reward.confirm=0",
        "td.reward.boundary=0",
        "td.reward.step=0",
        "td.reward.info=1",
    ]);
    let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
    let sensor = Sensor::new(&s.kinds[a.kind].sensor);
    let mut pos = Pos::new(12, 12);
    for t in 0..6u64 {
        let m = sensor.measure(&w, pos, &mut rng::stream(5, Purpose::Test, 0, t, 0));
        let out = a.step(t, &m, &[]);
        pos = Pos::new(
            (pos.x + i32::from(out.mv.dx)).clamp(0, 23),
            (pos.y + i32::from(out.mv.dy)).clamp(0, 23),
        );
    }
    let learned = a.final_report().learned.expect("the TD policy reports what it learned");
    assert!(learned.reward > 0.0, "reward {}", learned.reward);
}

/// A summary leaves out the row chunks its sum never touched, but for the last.
///
/// Absorbing what it sends changes a belief exactly as absorbing every chunk does.
#[test]
fn a_summary_leaves_out_untouched_rows_and_absorbs_the_same() {
    let (s, w, _) = setup_with(&["world.width=40", "world.height=600"]);
    let (gw, gh) = (40usize, 600usize);
    let flat = Prior {
        mean: Grid::filled(gw, gh, 0.5),
        var: Grid::filled(gw, gh, 1.0),
    };
    let mut ev = Belief::new(&flat, 0.5, 0.99);
    let sensor = Sensor::new(&s.kinds[0].sensor);
    let fixed = FixedSensor::new(&sensor);
    for (i, y) in [20, 24, 300].into_iter().enumerate() {
        let m = sensor.measure(&w, Pos::new(10, y), &mut rng::stream(5, Purpose::Test, 0, i as u64, 0));
        ev.apply(&fixed, &m);
    }
    let sent = summary_chunks(&ev, 9);
    let per = wire::rows_per_chunk(gw, 32);
    let all = gh.div_ceil(per);
    assert!(sent.len() < all, "{} of {all} chunks sent", sent.len());
    let rows: Vec<[u32; 2]> = sent
        .iter()
        .map(|b| match b {
            PeerBody::Summary { rows, .. } => *rows,
            _ => [0, 0],
        })
        .collect();
    assert_eq!(rows.last().map(|r| r[1] as usize), Some(gh), "the last chunk is sent");
    let (prec, _, _) = ev.accumulators();
    for y0 in (0..gh).step_by(per) {
        let y1 = (y0 + per).min(gh);
        let touched = prec[y0 * gw..y1 * gw].iter().any(|&p| p != 0);
        let included = rows.contains(&[y0 as u32, y1 as u32]);
        assert_eq!(included, touched || y1 == gh, "rows {y0}..{y1}");
    }
    // Every chunk, as before, against what is sent.
    let mut every = Belief::new(&flat, 0.5, 0.99);
    let mut some = every.clone();
    let (prec, info, evidence) = ev.accumulators();
    for y0 in (0..gh).step_by(per) {
        let span = y0 * gw..(y0 + per).min(gh) * gw;
        every.absorb_summary(y0, &prec[span.clone()], &info[span.clone()], &evidence[span], &[]);
    }
    for b in &sent {
        if let PeerBody::Summary {
            rows,
            prec,
            info,
            evidence,
            ..
        } = b
        {
            some.absorb_summary(rows[0] as usize, prec, info, evidence, &[]);
        }
    }
    assert_eq!(some.field_hash(), every.field_hash());
    assert_eq!(
        some.field_hash(),
        ev.field_hash(),
        "a fresh belief takes the summary whole"
    );
}

/// The maps an agent refreshes region by region stay equal to recomputing them whole.
///
/// That holds for the predicted map after every snapshot refresh and the responsible map after
/// every map refresh, over a walk with its own measurements and peers' observations anywhere on the
/// grid.
#[test]
fn maps_refreshed_by_region_equal_whole_recomputes() {
    let (s, w, p) = setup();
    let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
    let sensor = Sensor::new(&s.kinds[a.kind].sensor);
    // An agent's map keeps its own kind's rates only.
    let decomposer = Decomposer::new(&s.kinds, &s.config.decompose).keeping(a.kind);
    let every = u64::from(s.config.decompose.every);
    let mut pos = Pos::new(2, 3);
    let mut refreshes = 0;
    for t in 0..45u64 {
        let m = sensor.measure(&w, pos, &mut rng::stream(3, Purpose::Test, 0, t, 0));
        let mut peer = observation(&s, &w, 1 + (t % 3) as u32, t, t.saturating_sub(1));
        if let PeerBody::Observation(o) = &mut peer.body {
            let ks = Sensor::new(&s.kinds[usize::from(o.kind)].sensor);
            let at = Pos::new(((t * 7) % 24) as i32, ((t * 11) % 24) as i32);
            Arc::make_mut(o).measurement = ks.measure(&w, at, &mut rng::stream(4, Purpose::Test, 0, t, 0));
        }
        let out = a.step(t, &m, &[peer]);
        pos = Pos::new(
            (pos.x + i32::from(out.mv.dx)).clamp(0, 23),
            (pos.y + i32::from(out.mv.dy)).clamp(0, 23),
        );
        let whole = a.belief().predict(&a.smoother, &mut PredictScratch::default());
        if t % every == 0 {
            refreshes += 1;
            assert_eq!(a.responsible(), &decomposer.decompose(&whole, a.belief()), "tick {t}");
        }
        a.refresh_predicted();
        assert_eq!(a.predicted(), &whole, "tick {t}");
    }
    assert!(refreshes >= 4);
}

proptest::proptest! {
    /// An agent's field belief is the centralised fusion's, whatever the delivery order.
    ///
    /// Observations from three origins delivered to an agent in any order, with duplicates, fresh
    /// or as repairs, leave its field belief identical to the centralised fusion of the distinct
    /// observations it received.
    #[test]
    fn any_delivery_order_with_duplicates_equals_the_centralised_fusion(
        picks in proptest::collection::vec((1u32..4, 0u64..12, proptest::bool::ANY), 1..60),
    ) {
        let (s, w, p) = setup();
        let mut a = Agent::new(s.clone(), 0, &p, None).expect("agent");
        let blind = Measurement { pos: Pos::new(0, 0), rect: Rect { x0: 0, y0: 0, x1: 0, y1: 0 }, readings: vec![], alarms: vec![], cover: vec![] };
        let mut central = Belief::for_scenario(&s, &p);
        let sensors: Vec<FixedSensor> = s.kinds.iter().map(|k| FixedSensor::new(&Sensor::new(&k.sensor))).collect();
        let mut seen = std::collections::BTreeSet::new();
        for (t, &(sender, number, as_repair)) in picks.iter().enumerate() {
            let mut msg = observation(&s, &w, sender, number, 0);
            let PeerBody::Observation(o) = msg.body.clone() else { panic!("an observation") };
            if seen.insert((sender, number)) {
                central.apply(&sensors[usize::from(o.kind)], &o.measurement);
            }
            if as_repair {
                msg.body = PeerBody::Repair(vec![o]);
            }
            a.step(t as u64 + 1, &blind, &[msg]);
        }
        proptest::prop_assert_eq!(a.belief().field_hash(), central.field_hash());
        proptest::prop_assert_eq!(a.fused().len(), seen.len() as u64);
    }
}
