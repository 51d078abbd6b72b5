//! Whole runs with the coverage policies (`ergodic`, `hedac`) on the default scenario, in tasks
//! mode: each finds every target, and the same seed gives the same run.

mod common;

use common::{comparable, run, scenario_without_figures};

fn assert_marks_every_target(policy: &str) {
    let p0 = format!("team[0].policy=\"{policy}\"");
    let p1 = format!("team[1].policy=\"{policy}\"");
    let r = run(scenario_without_figures(&[&p0, &p1]));
    assert!(
        r.ticks_to_mark_all().is_some(),
        "{policy}: every target marked within max_ticks: {:?}",
        r.marked_at
    );
    assert_eq!(r.false_marks, 0, "{policy}: no false marks");
}

#[test]
fn ergodic_team_marks_every_target() {
    assert_marks_every_target("ergodic");
}

#[test]
fn hedac_team_marks_every_target() {
    assert_marks_every_target("hedac");
}

/// Uavs on ergodic with the kind bands and ugvs on HEDAC: the same seed gives the same run.
#[test]
fn coverage_policies_same_seed_same_run() {
    let s = scenario_without_figures(&[
        "team[0].policy=\"ergodic\"",
        "team[1].policy=\"hedac\"",
        "ergodic.bands=\"kind\"",
        "max_ticks=150",
        "comms.loss=0.2",
    ]);
    let a = comparable(&run(s.clone()));
    let b = comparable(&run(s));
    assert_eq!(a, b, "same seed, same results.json but for wall-clock fields");
}
