//! TD training and TD runs end to end: reproducible models, the learning curve, the default
//! scenario under the TD policy.

mod common;

use common::{runtime, scenario, Scenario};
use hetsearch::model::{self, FEATURES, TRAINING_SEED_BASE};
use hetsearch::policy::td::PRIOR;
use hetsearch::train;

fn tiny() -> Scenario {
    scenario(&[
        "world.width=24",
        "world.height=24",
        "world.targets=2",
        "max_ticks=120",
        "team[0].policy=\"td\"",
        "team[1].policy=\"td\"",
        "report.figures=false",
    ])
}

/// Training twice from the same seed writes byte-identical models, and the learning curve.
#[test]
fn training_is_reproducible_and_writes_the_curve() {
    let rt = runtime();
    let s = tiny();
    let mut bytes = Vec::new();
    for _ in 0..2 {
        let dir = tempfile::tempdir().expect("tempdir");
        let outcome = rt.block_on(train::train(&s, 2, 5, &mut ())).expect("train");
        let files = train::write_outputs(dir.path(), &outcome).expect("write");
        assert_eq!(files.len(), 4, "{files:?}");
        let mut curve = csv::Reader::from_path(dir.path().join("learning_curve.csv")).expect("csv");
        let header: Vec<String> = curve.headers().expect("header").iter().map(String::from).collect();
        assert_eq!(header[..3], ["episode", "world_seed", "ticks"]);
        let rows: Vec<csv::StringRecord> = curve.records().collect::<Result<_, _>>().expect("rows");
        assert_eq!(rows.len(), 2, "{rows:?}");
        assert_eq!(
            (&rows[0][0], &rows[0][1]),
            ("0", (TRAINING_SEED_BASE + 5).to_string().as_str())
        );
        assert!(dir.path().join("learning_curve.png").metadata().expect("png").len() > 1000);
        let uav = model::load(&dir.path().join("uav.bin"), "uav").expect("uav model");
        assert_eq!(uav.meta.episodes, 2);
        assert_eq!(uav.meta.seeds, [TRAINING_SEED_BASE + 5, TRAINING_SEED_BASE + 6]);
        assert!(!uav.meta.overlaps(1, 20), "training never sees evaluation seeds");
        assert_eq!(uav.weights.len(), FEATURES);
        assert_ne!(uav.weights, PRIOR.to_vec(), "the weights learned something");
        model::load(&dir.path().join("ugv.bin"), "ugv").expect("ugv model");
        bytes.push((
            std::fs::read(dir.path().join("uav.bin")).expect("read"),
            std::fs::read(dir.path().join("ugv.bin")).expect("read"),
        ));
    }
    assert_eq!(bytes[0], bytes[1], "same seed, same model bytes");
}

/// A scenario without TD agents has nothing to train.
#[test]
fn training_without_td_agents_is_an_error() {
    let s = scenario(&[]);
    let err = runtime()
        .block_on(train::train(&s, 1, 0, &mut ()))
        .expect_err("greedy only");
    assert!(matches!(err, train::TrainError::NoTd), "{err}");
}

/// The TD policy, from its hand prior, finds every target of the default scenario; its agents
/// report finite learned weights.
#[test]
fn td_on_the_default_scenario_marks_every_target() {
    let r = common::run(scenario(&[
        "team[0].policy=\"td\"",
        "team[1].policy=\"td\"",
        "report.figures=false",
    ]));
    assert!(r.ticks_to_mark_all().is_some(), "all marked: {:?}", r.marked_at);
    assert!(r.lost.iter().all(|l| l.is_none()));
    for f in r.finals.iter() {
        let l = f.as_ref().and_then(|f| f.learned.as_ref()).expect("learned weights");
        assert_eq!(l.weights.len(), FEATURES);
        assert!(l.updates > 0 && l.weights.iter().all(|w| w.is_finite()));
    }
}
