//! The AVX2 copies of the hot loops (`hetsearch::avx2_dispatch!`) give the same bits as the
//! baseline ones: whole runs with the baseline copies forced and with the copies the CPU runs
//! write the same results.json, every agent's final map hash included.
//!
//! In a file of its own: forcing the baseline copies is process-wide, and this is the only test
//! in its process that does.

mod common;

/// results.json of a tasks-mode run of the default scenario with `set`, without wall-clock keys.
fn comparable(set: &[&str]) -> serde_json::Value {
    common::comparable(&common::run(common::scenario(set)))
}

#[test]
fn avx2_and_baseline_copies_give_the_same_runs() {
    #[cfg(target_arch = "x86_64")]
    if !hetsearch::hint::avx2() {
        eprintln!("this CPU has no AVX2: both runs take the baseline copies");
    }
    let scenarios: [&[&str]; 3] = [
        // Fusion, the predicted and responsible maps, and the greedy goal over every cell.
        &["report.figures=false", "max_ticks=150"],
        // A grid past 128×128 (the goal scores every other cell), lossy and range-limited.
        &[
            "report.figures=false",
            "max_ticks=60",
            "world.width=160",
            "world.height=136",
            "team[0].count=4",
            "team[1].count=4",
            "comms.loss=0.2",
            "comms.range=40",
        ],
        // HEDAC's heat equation and the ergodic policy beside each other.
        &[
            "report.figures=false",
            "max_ticks=80",
            "team[0].policy=\"hedac\"",
            "team[1].policy=\"ergodic\"",
        ],
    ];
    for set in scenarios {
        hetsearch::hint::set_baseline_only(true);
        let baseline = comparable(set);
        hetsearch::hint::set_baseline_only(false);
        let best = comparable(set);
        assert_eq!(baseline, best, "the same run with either copy: {set:?}");
        assert!(baseline["ticks"].as_u64().is_some_and(|t| t > 0));
    }
}
