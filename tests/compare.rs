//! `hetsearch compare` end to end on a tiny scenario: the table's rows, the per-run CSV against
//! single runs of the same scenario and seed, homogeneous teams, and policies this build lacks.

mod common;

use std::path::Path;
use std::process::Output;

use common::{assert_png, assert_success, csv, hetsearch, read_json};
use hetsearch::config::PolicyKind;

const TINY: [&str; 8] = [
    "--set",
    "world.width=16",
    "--set",
    "world.height=16",
    "--set",
    "world.targets=2",
    "--set",
    "max_ticks=150",
];

fn compare(out: &Path, extra: &[&str]) -> Output {
    hetsearch()
        .arg("compare")
        .args(TINY)
        .args(["--seeds", "2", "--jobs", "2", "--quiet", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("spawn")
}

#[test]
fn greedy_and_random_on_two_seeds_give_the_table_and_runs_of_single_runs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("cmp");
    let o = compare(&out, &["--policies", "greedy,random"]);
    assert_success(&o, "compare");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("| mixed | greedy |") && stdout.contains("| mixed | random |"),
        "{stdout}"
    );

    let md = std::fs::read_to_string(out.join("compare.md")).expect("compare.md");
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| mixed |")).collect();
    assert_eq!(rows.len(), 2, "{md}");
    assert!(rows[0].starts_with("| mixed | greedy | ") && rows[1].starts_with("| mixed | random | "));
    assert!(md.contains("marked@25") && md.contains("KL@200"));

    let (h, runs) = csv(&out.join("runs.csv"));
    let keys: Vec<(&str, &str, &str)> = runs
        .iter()
        .map(|r| (r[h["point"]].as_str(), r[h["policy"]].as_str(), r[h["seed"]].as_str()))
        .collect();
    assert_eq!(
        keys,
        vec![
            ("mixed-greedy", "greedy", "1"),
            ("mixed-greedy", "greedy", "2"),
            ("mixed-random", "random", "1"),
            ("mixed-random", "random", "2"),
        ]
    );
    // Each row is what a single `hetsearch run` of that scenario and seed reports.
    for r in &runs {
        let single = dir.path().join(format!("single-{}-{}", r[h["policy"]], r[h["seed"]]));
        let policy = &r[h["policy"]];
        let status = hetsearch()
            .args(["run", "--quiet", "--seed", &r[h["seed"]]])
            .args(TINY)
            .args(["--set", "report.figures=false"])
            .args(["--set", &format!("team[0].policy=\"{policy}\"")])
            .args(["--set", &format!("team[1].policy=\"{policy}\"")])
            .arg("--out")
            .arg(&single)
            .status()
            .expect("spawn");
        assert!(status.success());
        let res = read_json(&single.join("results.json"));
        let field = |k: &str| r[h[k]].clone();
        assert_eq!(field("ticks"), res["ticks"].to_string());
        assert_eq!(field("marked"), res["targets_marked"].to_string());
        let all = res["ticks_to_mark_all"]
            .as_u64()
            .map_or(String::new(), |t| t.to_string());
        assert_eq!(field("ticks_to_mark_all"), all);
        assert_eq!(field("sent"), res["messages"]["sent"].to_string());
        assert_eq!(field("dropped"), res["messages"]["dropped"].to_string());
        let kl = res["map_error"]["kl_final"].as_f64().expect("kl");
        assert!((field("kl_final").parse::<f64>().expect("kl") - kl).abs() < 1e-12);
        let distance: f64 = res["agents"]
            .as_array()
            .expect("agents")
            .iter()
            .filter_map(|a| a["distance"].as_f64())
            .sum();
        assert!((field("distance").parse::<f64>().expect("distance") - distance).abs() < 1e-9);
    }

    let (ch, points) = csv(&out.join("compare.csv"));
    assert_eq!(points.len(), 2);
    for p in &points {
        let ticks: Vec<f64> = runs
            .iter()
            .filter(|r| r[h["point"]] == p[ch["point"]])
            .map(|r| r[h["ticks_to_mark_all_or_max"]].parse().expect("ticks"))
            .collect();
        assert_eq!(ticks.len(), 2);
        let median: f64 = p[ch["ticks_median"]].parse().expect("median");
        assert_eq!(median, (ticks[0] + ticks[1]) / 2.0);
    }
    assert_png(&out.join("ticks_to_mark_all.png"));
}

#[test]
fn homogeneous_teams_keep_the_team_size() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("teams");
    let o = hetsearch()
        .arg("compare")
        .args(TINY)
        .args(["--seeds", "1", "--teams", "mixed,uav,ugv", "--quiet", "--out"])
        .arg(&out)
        .output()
        .expect("spawn");
    assert_success(&o, "compare --teams");
    let (h, runs) = csv(&out.join("runs.csv"));
    let teams: Vec<(&str, &str, &str)> = runs
        .iter()
        .map(|r| {
            (
                r[h["team"]].as_str(),
                r[h["policy"]].as_str(),
                r[h["team_size"]].as_str(),
            )
        })
        .collect();
    // The default team is 2 uav + 2 ugv, all greedy: the policy is kept.
    assert_eq!(
        teams,
        vec![("mixed", "greedy", "4"), ("uav", "greedy", "4"), ("ugv", "greedy", "4")]
    );
    assert_eq!(
        runs.iter()
            .map(|r| r[h["config_hash"]].clone())
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        3,
        "three different scenarios"
    );
}

#[test]
fn a_policy_this_build_lacks_is_the_configs_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    for p in PolicyKind::ALL.iter().filter(|p| !p.is_available()) {
        let o = compare(&dir.path().join("x"), &["--policies", &format!("greedy,{}", p.name())]);
        assert_eq!(o.status.code(), Some(2), "{}", p.name());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("team[0].policy") && err.contains(p.name()), "{err}");
        assert!(!err.contains("panicked"));
    }
    let o = compare(&dir.path().join("y"), &["--policies", "psychic"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--policies"));
}

/// A model evaluated on the worlds it was trained on is refused, naming the team entry; the
/// shipped models' training seeds are disjoint from the default evaluation seeds.
#[test]
fn evaluation_seeds_overlapping_a_models_training_seeds_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/default-td.toml");
    let run = |base: &str, out: &str| {
        hetsearch()
            .args(["compare", config, "--policies", "td", "--seeds", "1", "--quiet"])
            .args(TINY)
            .args(["--seed-base", base, "--out"])
            .arg(dir.path().join(out))
            .output()
            .expect("spawn")
    };
    let o = run("1000003", "overlap");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("team[0].model") && err.contains("overlap"), "{err}");
    let o = run("1", "held-out");
    assert_success(&o, "held-out seeds");
}
