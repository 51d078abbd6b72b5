//! TD training and TD runs end to end: models that do not depend on the job count, checkpoints
//! that resume to the same models, the learning curve, frozen and learning agents, the shipped
//! models.

mod common;

use common::{scenario, Scenario};
use hetsearch::model::{self, Architecture, TRAINING_SEED_BASE};
use hetsearch::policy::td::{fresh_network, PRIOR};
use hetsearch::train::{self, TrainOptions};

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

fn opts(episodes: u64, jobs: usize) -> TrainOptions {
    TrainOptions {
        episodes,
        seed: 5,
        batch: 2,
        jobs,
        replicas: 2,
        command: "hetsearch train tiny".into(),
        checkpoint: None,
        resume: false,
    }
}

fn model_bytes(dir: &std::path::Path) -> Vec<Vec<u8>> {
    ["uav.bin", "ugv.bin", "replica-1/uav.bin", "replica-1/ugv.bin"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).expect("model file"))
        .collect()
}

/// One job or two, the same settings give byte-identical models; the curve, its blocks over
/// replicas and its figure are written, and the models record how they were made.
#[test]
fn training_gives_the_same_models_whatever_the_job_count() {
    let s = tiny();
    let mut bytes = Vec::new();
    for jobs in [1, 2] {
        let dir = tempfile::tempdir().expect("tempdir");
        let outcome = train::train(&s, &opts(4, jobs), &mut ()).expect("train");
        assert_eq!(outcome.episodes_run, 8);
        let files = train::write_outputs(dir.path(), &outcome, 2).expect("write");
        assert_eq!(files.len(), 7, "{files:?}");
        let mut curve = csv::Reader::from_path(dir.path().join("learning_curve.csv")).expect("csv");
        let header: Vec<String> = curve.headers().expect("header").iter().map(String::from).collect();
        assert_eq!(header[..4], ["replica", "episode", "world_seed", "ticks"]);
        let rows: Vec<csv::StringRecord> = curve.records().collect::<Result<_, _>>().expect("rows");
        assert_eq!(rows.len(), 8, "{rows:?}");
        assert_eq!(&rows[0][2], (TRAINING_SEED_BASE + 5).to_string().as_str());
        // Replica 1 trains on its own worlds.
        assert_eq!(
            &rows[4][2],
            (TRAINING_SEED_BASE + 5 + train::REPLICA_STRIDE).to_string().as_str()
        );
        let blocks = csv::Reader::from_path(dir.path().join("learning_blocks.csv"))
            .expect("blocks")
            .records()
            .count();
        assert_eq!(blocks, 2);
        assert!(dir.path().join("learning_curve.png").metadata().expect("png").len() > 1000);
        let uav = model::load(&dir.path().join("uav.bin"), "uav", &s.config.td).expect("uav model");
        assert_eq!(uav.meta.episodes, 4);
        assert_eq!(uav.meta.seeds, [TRAINING_SEED_BASE + 5, TRAINING_SEED_BASE + 8]);
        assert_eq!(uav.meta.batch, 2);
        assert_eq!(uav.meta.command, "hetsearch train tiny");
        assert!(!uav.meta.overlaps(1, 20), "training never sees evaluation seeds");
        assert_eq!(uav.arch, Architecture::for_config(&s.config.td));
        let fresh = fresh_network(5, 0, s.config.td.hidden as usize).params();
        assert_ne!(uav.weights, fresh, "training from scratch moved the weights");
        bytes.push(model_bytes(dir.path()));
    }
    assert_eq!(bytes[0], bytes[1], "one job and two: the same model bytes");
    assert_ne!(bytes[0][0], bytes[0][2], "replicas are independent trainings");
}

/// A training of two episodes, resumed from its checkpoint to four, ends with the models and
/// the curve of one run of four; a checkpoint of another training is refused.
#[test]
fn a_resumed_training_ends_with_the_models_of_an_uninterrupted_one() {
    let s = tiny();
    let whole = train::train(&s, &opts(4, 2), &mut ()).expect("train");
    let dir = tempfile::tempdir().expect("tempdir");
    let ckpt = dir.path().join("checkpoint.bin");
    let with_ckpt = |episodes: u64, resume: bool| TrainOptions {
        checkpoint: Some(ckpt.clone()),
        resume,
        ..opts(episodes, 1)
    };
    let first = train::train(&s, &with_ckpt(2, false), &mut ()).expect("first half");
    assert_eq!(first.episodes_run, 4);
    let saved = train::Checkpoint::load(&ckpt).expect("readable").expect("saved");
    assert!(saved.replicas.iter().all(|r| r.done == 2));
    let resumed = train::train(&s, &with_ckpt(4, true), &mut ()).expect("resume");
    assert_eq!(resumed.episodes_run, 4, "only the second half runs");
    assert_eq!(resumed.models, whole.models);
    assert_eq!(resumed.curve, whole.curve);
    // Without --resume the checkpoint is ignored and the training starts over.
    let over = train::train(&s, &with_ckpt(2, false), &mut ()).expect("again");
    assert_eq!(over.episodes_run, 4);

    let other = scenario(&[
        "world.width=24",
        "world.height=24",
        "world.targets=3",
        "max_ticks=120",
        "team[0].policy=\"td\"",
        "team[1].policy=\"td\"",
        "report.figures=false",
    ]);
    let err = train::train(&other, &with_ckpt(4, true), &mut ()).expect_err("another scenario");
    assert!(err.to_string().contains("another scenario"), "{err}");
    // A decodable checkpoint whose weights do not fit the network is refused too.
    let mut bad = train::Checkpoint::load(&ckpt).expect("readable").expect("saved");
    for r in &mut bad.replicas {
        for w in r.weights.values_mut() {
            w.pop();
        }
    }
    bad.save(&ckpt).expect("save");
    let err = train::train(&s, &with_ckpt(4, true), &mut ()).expect_err("short weights");
    assert!(err.to_string().contains("do not fit the architecture"), "{err}");
    std::fs::write(&ckpt, b"HSTDCKPT-garbage").expect("write");
    let err = train::train(&s, &with_ckpt(4, true), &mut ()).expect_err("corrupt");
    assert!(err.to_string().starts_with(&format!("{}: ", ckpt.display())), "{err}");
}

/// A scenario without TD agents has nothing to train; zero episodes or batch is refused.
#[test]
fn training_without_td_agents_or_episodes_is_an_error() {
    let err = train::train(&scenario(&[]), &opts(1, 1), &mut ()).expect_err("greedy only");
    assert!(matches!(err, train::TrainError::NoTd), "{err}");
    let err = train::train(&tiny(), &TrainOptions { batch: 0, ..opts(1, 1) }, &mut ()).expect_err("batch 0");
    assert_eq!(err.to_string(), "--batch must be at least 1");
    let err = train::train(&tiny(), &opts(1, 0), &mut ()).expect_err("no jobs");
    assert_eq!(err.to_string(), "--jobs must be at least 1");
}

/// With `td.learn = false` an agent's weights are the ones it started from; learning, they move.
#[test]
fn frozen_td_agents_keep_their_weights_and_learning_ones_do_not() {
    for learn in [false, true] {
        let r = common::run(scenario(&[
            "world.width=24",
            "world.height=24",
            "world.targets=2",
            "max_ticks=80",
            "team[0].policy=\"td\"",
            "team[1].policy=\"td\"",
            &format!("td.learn={learn}"),
            "report.figures=false",
        ]));
        for a in &r.scenario.agents {
            let l = r.finals[a.id as usize]
                .as_ref()
                .and_then(|f| f.learned.as_ref())
                .expect("learned weights");
            let start = fresh_network(r.scenario.config.seed, a.kind, 32).params();
            assert_eq!(l.weights == start, !learn, "agent {} learn {learn}", a.id);
            assert_eq!(l.updates > 0, learn);
        }
    }
}

/// The hand prior (the linear value function without a model) finds every target of the default
/// scenario, and reports finite weights.
#[test]
fn td_with_the_hand_prior_marks_every_target() {
    let r = common::run(scenario(&[
        "team[0].policy=\"td\"",
        "team[1].policy=\"td\"",
        "td.value=\"linear\"",
        "report.figures=false",
    ]));
    assert!(r.ticks_to_mark_all().is_some(), "all marked: {:?}", r.marked_at);
    for f in r.finals.iter() {
        let l = f.as_ref().and_then(|f| f.learned.as_ref()).expect("learned weights");
        assert_eq!(l.weights.len(), PRIOR.len());
        assert!(l.updates > 0 && l.weights.iter().all(|w| w.is_finite()));
    }
}

/// A TD agent holds each chosen move `td.hold` ticks: away from the border, every heading
/// lasts a multiple of the hold (the same move may be chosen again).
#[test]
fn td_agents_hold_each_chosen_move() {
    for hold in [1u32, 4] {
        let r = common::run(scenario(&[
            "world.width=32",
            "world.height=32",
            "world.targets=2",
            "max_ticks=120",
            "team[0].policy=\"td\"",
            "team[1].policy=\"td\"",
            "td.epsilon=0.5",
            "td.epsilon_min=0.5",
            &format!("td.hold={hold}"),
            "report.figures=false",
        ]));
        let (w, h) = (32, 32);
        let mut short = 0;
        for (a, traj) in r.trajectories.iter().enumerate() {
            let speed = r.scenario.kinds[r.scenario.agents[a].kind].speed as i32;
            let steps: Vec<(i32, i32)> = traj.windows(2).map(|p| (p[1].x - p[0].x, p[1].y - p[0].y)).collect();
            // Runs of one step vector, and where each ended.
            let mut i = 0;
            while i < steps.len() {
                let mut j = i;
                while j + 1 < steps.len() && steps[j + 1] == steps[i] {
                    j += 1;
                }
                let len = (j - i + 1) as u32;
                let end = traj[j + 1];
                // Near the border a held move may be clipped (and then looks like another
                // step) or would leave the grid: the hold may end there.
                let at_border = end.x < speed || end.y < speed || end.x >= w - speed || end.y >= h - speed;
                // A run shorter than the hold ends at the border or at the end of the run, or
                // is followed by the same move chosen again (runs then are multiples).
                if !len.is_multiple_of(hold) && !at_border && j + 1 < steps.len() {
                    panic!("agent {a}: a heading of {len} ticks with hold {hold} at {end:?}: {steps:?}");
                }
                short += usize::from(len < hold);
                i = j + 1;
            }
        }
        if hold == 1 {
            assert_eq!(short, 0);
        }
    }
}

/// The shipped default models load, find every target of a held-out world, and do it sooner
/// than the untrained network they started from.
#[test]
fn the_shipped_models_find_every_target_sooner_than_a_fresh_network() {
    let config = common::manifest_path("configs/default-td.toml");
    let text = std::fs::read_to_string(&config).expect("config");
    let dir = config.parent().expect("folder");
    let set = ["seed=3".to_string(), "report.figures=false".to_string()];
    let s = Scenario::from_toml(&text, dir, &set).expect("valid");
    let trained = common::run(s)
        .ticks_to_mark_all()
        .expect("the shipped models mark every target");
    // The same scenario without the model lines: the default with TD agents.
    let fresh = common::run(scenario(&[
        "seed=3",
        "team[0].policy=\"td\"",
        "team[1].policy=\"td\"",
        "report.figures=false",
    ]))
    .ticks_to_mark_all();
    assert!(fresh.is_none_or(|t| t > trained), "trained {trained}, fresh {fresh:?}");
}

/// `hetsearch train` from the command line: models, curve and checkpoint; `--resume` runs only
/// the episodes still to do; a model of another width is refused when a run loads it, in one
/// line naming the file and what differs.
#[test]
fn train_command_writes_models_resumes_and_a_mismatched_model_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("m");
    let bin = env!("CARGO_BIN_EXE_hetsearch");
    let config = common::manifest_path("configs/default.toml");
    let args = |episodes: &str| {
        let mut a: Vec<String> = vec![
            "train".into(),
            config.display().to_string(),
            "--episodes".into(),
            episodes.into(),
        ];
        for s in [
            "world.width=24",
            "world.height=24",
            "world.targets=2",
            "max_ticks=100",
            "team[0].policy=\"td\"",
            "team[1].policy=\"td\"",
        ] {
            a.push("--set".into());
            a.push(s.into());
        }
        a.extend(["--batch".into(), "1".into(), "--out".into(), out.display().to_string()]);
        a
    };
    let run = |a: Vec<String>| std::process::Command::new(bin).args(a).output().expect("runs");
    let first = run(args("2"));
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    for f in [
        "uav.bin",
        "ugv.bin",
        "learning_curve.csv",
        "learning_blocks.csv",
        "learning_curve.png",
        "checkpoint.bin",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let mut again = args("3");
    again.push("--resume".into());
    let second = run(again);
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(stdout.starts_with("1 episodes in"), "{stdout}");
    let m = model::decode_model(&std::fs::read(out.join("uav.bin")).expect("read")).expect("decodes");
    assert_eq!(m.meta.episodes, 3);
    assert!(m.meta.command.starts_with("hetsearch train "), "{}", m.meta.command);

    let refused = std::process::Command::new(bin)
        .args(["run", &config.display().to_string(), "-q", "--out"])
        .arg(dir.path().join("run"))
        .args(["--set", "world.width=24", "--set", "world.height=24"])
        .args(["--set", "team[0].policy=\"td\"", "--set", "td.hidden=16"])
        .args(["--set", &format!("team[0].model=\"{}\"", out.join("uav.bin").display())])
        .output()
        .expect("runs");
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("team[0].model:")
            && err.contains("uav.bin")
            && err.contains("32 hidden")
            && err.contains("16 hidden"),
        "{err}"
    );
}
