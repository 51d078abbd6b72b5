//! Processes mode: real OS processes over real iceoryx2 shared memory.
//!
//! Each test uses its own run id, so tests never share services; each checks that nothing of
//! its run is left in `/dev/shm` or `/tmp/iceoryx2` afterwards.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{
    assert_no_files_left, exe, hetsearch, runtime, scenario_without_figures, wait_until, RunRecord, Scenario,
};
use hetsearch::runtime::processes::{self, Launch};
use hetsearch::runtime::RunError;

fn run_processes(s: Scenario, launch: &Launch) -> RunRecord {
    let r = runtime()
        .block_on(processes::run(Arc::new(s), launch, &mut ()))
        .expect("processes run");
    assert_no_files_left(&launch.run_id, "processes run");
    r
}

/// results.json without its wall-clock keys, nor the mode: the same in tasks and processes mode.
fn comparable(r: &RunRecord) -> serde_json::Value {
    let mut v = common::comparable(r);
    if let Some(o) = v.as_object_mut() {
        // The mode itself is the one intended difference.
        o.remove("mode");
        if let Some(c) = o.get_mut("config").and_then(|c| c.as_object_mut()) {
            c.remove("runtime");
        }
    }
    v
}

fn same_results_in_both_modes(set: &[&str]) {
    let s = scenario_without_figures(set);
    let t = comparable(&common::run(s.clone()));
    let p = comparable(&run_processes(s, &Launch::new(exe())));
    assert_eq!(t, p, "tasks and processes modes give the same results.json");
}

#[test]
fn tasks_and_processes_agree_with_4_agents_under_loss_and_delay() {
    same_results_in_both_modes(&["comms.loss=0.3", "comms.delay=2", "comms.jitter=1", "max_ticks=150"]);
}

/// Agents that learn the canopy from readings send their cover runs (wire variants 6 and 7)
/// between real processes as between tasks.
#[test]
fn tasks_and_processes_agree_when_the_canopy_is_learnt() {
    same_results_in_both_modes(&[
        "world.canopy.known=false",
        "comms.loss=0.3",
        "comms.delay=2",
        "max_ticks=150",
    ]);
}

/// TD agents on the shipped models, learning online under loss: each agent process loads its
/// model itself, and the results and every agent's learned weights are the same as in tasks
/// mode.
#[test]
fn tasks_and_processes_agree_with_td_agents_learning_online() {
    let s = common::load(
        "configs/default-td.toml",
        &[
            "comms.loss=0.3",
            "comms.delay=1",
            "max_ticks=120",
            "report.figures=false",
        ],
    );
    let t = common::run(s.clone());
    let p = run_processes(s, &Launch::new(exe()));
    assert_eq!(comparable(&t), comparable(&p), "the same results.json");
    let learned = |r: &hetsearch::RunRecord| -> Vec<Vec<f64>> {
        r.finals
            .iter()
            .map(|f| {
                f.as_ref()
                    .and_then(|f| f.learned.as_ref())
                    .expect("learned")
                    .weights
                    .clone()
            })
            .collect()
    };
    let (lt, lp) = (learned(&t), learned(&p));
    assert_eq!(lt, lp, "the same learned weights");
    assert!(lt.iter().all(|w| w.len() == 2_433), "network weights");
}

#[test]
fn tasks_and_processes_agree_with_16_agents_under_loss_and_delay() {
    same_results_in_both_modes(&[
        "team[0].count=8",
        "team[1].count=8",
        "comms.loss=0.3",
        "comms.delay=2",
        "max_ticks=60",
    ]);
}

/// Region ownership over lossy, delayed links: the claims, the conflicts and hand-overs they
/// make, and every metric derived from them are the same in both modes.
#[test]
fn tasks_and_processes_agree_with_ownership_under_loss_and_delay() {
    same_results_in_both_modes(&[
        "team[0].count=4",
        "team[1].count=4",
        "ownership.enabled=true",
        "comms.loss=0.4",
        "comms.delay=1",
        "max_ticks=120",
    ]);
}

#[test]
fn a_run_of_64_agent_processes_completes() {
    let s = scenario_without_figures(&[
        "team[0].count=32",
        "team[1].count=32",
        "max_ticks=20",
        "world.width=48",
        "world.height=48",
        "consensus.repair=false",
    ]);
    let r = run_processes(s, &Launch::new(exe()));
    assert_eq!(r.ticks, 20);
    assert!(r.lost.iter().all(|l| l.is_none()), "no agent lost: {:?}", r.lost);
    assert_eq!(r.finals.iter().filter(|f| f.is_some()).count(), 64);
    let m = r.messages();
    assert_eq!(m.sent, 64 * 20);
    assert_eq!(
        m.delivered,
        64 * 63 * 19,
        "every observation of ticks 0..19 reached every peer"
    );
}

/// A quiet run of 64 agent processes writes nothing to stderr: in particular, agents whose
/// nodes go out of scope together at the end do not clean up each other's half torn-down
/// nodes with iceoryx2's global configuration (which warns, and names another file prefix).
#[test]
fn a_quiet_run_of_64_agent_processes_prints_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run_id = processes::fresh_run_id();
    for attempt in 0..2 {
        let out = hetsearch()
            .args(["run", "--quiet", "--mode", "processes", "--run-id", &run_id, "--out"])
            .arg(dir.path().join(format!("r{attempt}")))
            .args([
                "--set",
                "team[0].count=32",
                "--set",
                "team[1].count=32",
                "--set",
                "max_ticks=10",
            ])
            .args([
                "--set",
                "world.width=48",
                "--set",
                "world.height=48",
                "--set",
                "report.figures=false",
            ])
            .output()
            .expect("run the launcher");
        assert!(
            out.status.success(),
            "run failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(String::from_utf8_lossy(&out.stderr), "", "stderr of a quiet run");
        assert_no_files_left(&run_id, "quiet run");
    }
}

#[test]
fn killing_one_of_four_agents_mid_run() {
    let s = scenario_without_figures(&["faults=[{ kind = \"kill\", agent = 1, tick = 30 }]"]);
    let r = run_processes(s, &Launch::new(exe()));
    let lost = r.lost[1].as_ref().expect("agent 1 reported lost");
    assert!(lost.0 >= 30 && lost.0 <= 31, "lost at tick {}", lost.0);
    assert!(r.lost.iter().enumerate().all(|(i, l)| i == 1 || l.is_none()));
    assert!(
        r.ticks_to_mark_all().is_some(),
        "the survivors finish the search: {:?}",
        r.marked_at
    );
    assert!(r.finals[1].is_none() && r.finals.iter().filter(|f| f.is_some()).count() == 3);
}

fn agents_of_run(run_id: &str) -> usize {
    let Ok(dir) = std::fs::read_dir("/proc") else { return 0 };
    dir.flatten()
        .filter(|e| {
            std::fs::read(e.path().join("cmdline"))
                .map(|c| {
                    let c = String::from_utf8_lossy(&c).replace('\0', " ");
                    c.contains(" agent ") && c.contains(run_id)
                })
                .unwrap_or(false)
        })
        .count()
}

fn spawn_long_run(run_id: &str, out: &std::path::Path) -> std::process::Child {
    hetsearch()
        .args(["run", "--quiet", "--mode", "processes", "--run-id", run_id, "--out"])
        .arg(out)
        .args([
            "--set",
            "max_ticks=10000000",
            "--set",
            "world.width=256",
            "--set",
            "world.height=256",
        ])
        .args([
            "--set",
            "team[0].policy=random",
            "--set",
            "team[1].policy=random",
            "--set",
            "report.figures=false",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn launcher")
}

/// SIGTERM stops the whole run cleanly; after a `kill -9` of the launcher its agents die with it,
/// the next run still starts, and its dead-node cleanup removes what the killed run left.
#[test]
fn sigterm_and_kill_9_of_the_launcher() {
    let dir = tempfile::tempdir().expect("tempdir");
    let term_id = processes::fresh_run_id();
    let mut child = spawn_long_run(&term_id, &dir.path().join("a"));
    wait_until("agents running", 60, || agents_of_run(&term_id) == 4);
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let status = child.wait().expect("wait");
    assert!(!status.success(), "an interrupted run reports failure");
    wait_until("agents gone after SIGTERM", 30, || agents_of_run(&term_id) == 0);
    assert_no_files_left(&term_id, "SIGTERM leaves nothing");

    let kill_id = processes::fresh_run_id();
    let mut child = spawn_long_run(&kill_id, &dir.path().join("b"));
    wait_until("agents running", 60, || agents_of_run(&kill_id) == 4);
    std::thread::sleep(Duration::from_millis(300));
    child.kill().expect("kill -9");
    child.wait().expect("reap");
    wait_until("agents die with the launcher", 30, || agents_of_run(&kill_id) == 0);
    // The launcher's dead-node cleanup leaves alone files younger than 2 s (a run starting up).
    std::thread::sleep(Duration::from_millis(2500));
    let r = run_processes(scenario_without_figures(&["max_ticks=20"]), &Launch::new(exe()));
    assert_eq!(r.ticks, 20, "a run after kill -9 still starts and completes");
    assert_no_files_left(&kill_id, "stale resources cleaned");
}

/// An agent that exits before the first tick (here: its process, through a wrapper that fails
/// for agent 2) fails the run, naming it, and leaves nothing behind; with
/// `runtime.allow_lost_at_start` the others run without it.
#[test]
fn an_agent_lost_before_the_first_tick_fails_the_run_unless_allowed() {
    use std::os::unix::fs::PermissionsExt as _;
    let dir = tempfile::tempdir().expect("tempdir");
    let wrapper = dir.path().join("agent-2-fails");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\ncase \" $* \" in *\" --id 2 \"*) exit 3 ;; esac\nexec '{}' \"$@\"\n",
            exe().display()
        ),
    )
    .expect("write the wrapper");
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let launch = Launch::new(wrapper.clone());
    let s = scenario_without_figures(&["max_ticks=40"]);
    let err = runtime()
        .block_on(processes::run(Arc::new(s), &launch, &mut ()))
        .expect_err("a run without agent 2 fails");
    assert_no_files_left(&launch.run_id, "run that lost an agent at start");
    match err {
        RunError::LostAtStart(who) => assert_eq!(who, "agent 2 (exited before the first tick)"),
        other => panic!("not a lost-at-start error: {other}"),
    }
    let s = scenario_without_figures(&["max_ticks=40", "runtime.allow_lost_at_start=true"]);
    let r = run_processes(s, &Launch::new(wrapper));
    assert_eq!(r.lost[2], Some((0, "exited before the first tick".to_string())));
    assert!(
        r.lost.iter().enumerate().all(|(i, l)| i == 2 || l.is_none()),
        "{:?}",
        r.lost
    );
    assert!(r.finals[2].is_none() && r.finals.iter().flatten().count() == 3);
}
