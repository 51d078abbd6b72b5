//! Whole runs pinned to golden files under `tests/golden/`, so that a change to what a run
//! computes fails here instead of drifting by unnoticed (a refactor should leave every byte).
//!
//! - `default-canopy.json`, `lossy.json`, `three-kinds.json`: results.json of a tasks-mode run of
//!   the default scenario, `configs/lossy.toml` and `configs/three-kinds.toml`, without the keys
//!   in [`hetsearch::report::WALL_CLOCK_KEYS`], pretty-printed.
//! - `default.json`: the same of the default scenario with `world.canopy.cover=0` and
//!   `world.decoys=0`, the world before canopy and decoys, which must come back bit for bit.
//! - `sweep-tiny-runs.csv`: runs.csv of `hetsearch sweep configs/sweep-tiny.toml`, byte for byte
//!   (it has no wall-clock columns).
//!
//! When a change is meant to change runs, regenerate the files deliberately with
//!
//! ```text
//! HETSEARCH_BLESS=1 cargo test --test pinned
//! ```
//!
//! then read `git diff tests/golden/` and commit it with the change, saying why the runs moved.

mod common;

use std::collections::BTreeSet;
use std::path::PathBuf;

use common::{assert_success, comparable, hetsearch, load, manifest_path, run, scenario};
use serde_json::Value;

/// The variable that, set to `1`, rewrites the golden files instead of comparing with them.
const BLESS: &str = "HETSEARCH_BLESS";

/// How to regenerate the golden files, for failure messages.
const HOW_TO_BLESS: &str = "if the change is intended, regenerate the golden files with \
     `HETSEARCH_BLESS=1 cargo test --test pinned` and review `git diff tests/golden/`";

fn golden_path(name: &str) -> PathBuf {
    manifest_path("tests/golden").join(name)
}

/// Compares `actual` with the golden file `name`, or rewrites the file when blessing;
/// `difference` describes where a mismatching golden text first differs from `actual`.
fn check(name: &str, actual: &str, difference: impl Fn(&str) -> String) {
    let path = golden_path(name);
    if std::env::var_os(BLESS).is_some_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().expect("tests/golden")).expect("create tests/golden");
        std::fs::write(&path, actual).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        eprintln!("{BLESS}=1: rewrote {}", path.display());
        return;
    }
    let golden = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("tests/golden/{name}: {e}; generate it with `{BLESS}=1 cargo test --test pinned`"));
    if golden != actual {
        panic!(
            "tests/golden/{name} differs from this build's run: {}; {HOW_TO_BLESS}",
            difference(&golden)
        );
    }
}

/// The first line where `golden` and `actual` differ, as `line N: golden `…`, now `…``.
fn first_line_difference(golden: &str, actual: &str) -> String {
    let (mut g, mut a) = (golden.lines(), actual.lines());
    for n in 1.. {
        match (g.next(), a.next()) {
            (None, None) => break,
            (x, y) if x == y => continue,
            (x, y) => {
                return format!(
                    "line {n}: golden `{}`, now `{}`",
                    x.unwrap_or("<end of file>"),
                    y.unwrap_or("<end of file>")
                )
            }
        }
    }
    "the same lines, other line endings".to_string()
}

/// The first key path (in key order) where two JSON values differ, with both values there.
fn first_json_difference(path: &str, golden: &Value, actual: &Value) -> Option<String> {
    let at = |p: &str, g: Option<&Value>, a: Option<&Value>| {
        let show = |v: Option<&Value>| v.map_or("<absent>".to_string(), Value::to_string);
        format!("at `{p}`: golden {}, now {}", show(g), show(a))
    };
    match (golden, actual) {
        (Value::Object(g), Value::Object(a)) => {
            let keys: BTreeSet<&String> = g.keys().chain(a.keys()).collect();
            keys.into_iter().find_map(|k| {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (g.get(k), a.get(k)) {
                    (Some(x), Some(y)) => first_json_difference(&p, x, y),
                    (x, y) => Some(at(&p, x, y)),
                }
            })
        }
        (Value::Array(g), Value::Array(a)) => (0..g.len().max(a.len())).find_map(|i| {
            let p = format!("{path}[{i}]");
            match (g.get(i), a.get(i)) {
                (Some(x), Some(y)) => first_json_difference(&p, x, y),
                (x, y) => Some(at(&p, x, y)),
            }
        }),
        (g, a) if g == a => None,
        (g, a) => Some(at(path, Some(g), Some(a))),
    }
}

/// Compares a run's results.json (without wall-clock keys) with the golden file `name`.
fn check_results(name: &str, results: &Value) {
    let actual = serde_json::to_string_pretty(results).expect("json") + "\n";
    check(name, &actual, |golden| {
        let line = first_line_difference(golden, &actual);
        match serde_json::from_str::<Value>(golden) {
            Ok(g) => match first_json_difference("", &g, results) {
                Some(key) => format!("{key} ({line})"),
                None => line,
            },
            Err(e) => format!("the golden file is not JSON ({e}); {line}"),
        }
    });
}

/// The first line where two CSV texts differ, naming its point, seed and first differing field.
fn first_csv_difference(golden: &str, actual: &str) -> String {
    let header: Vec<&str> = actual.lines().next().unwrap_or("").split(',').collect();
    let differing = golden
        .lines()
        .zip(actual.lines())
        .enumerate()
        .find(|(_, (g, a))| g != a);
    let Some((i, (g, a))) = differing.filter(|&(i, _)| i > 0) else {
        return first_line_difference(golden, actual);
    };
    let (g, a): (Vec<&str>, Vec<&str>) = (g.split(',').collect(), a.split(',').collect());
    let Some(c) = (0..g.len().max(a.len())).find(|&c| g.get(c) != a.get(c)) else {
        return first_line_difference(golden, actual);
    };
    let field = |f: &[&str]| f.get(c).map_or("<absent>".to_string(), |v| format!("`{v}`"));
    format!(
        "line {} (point {}, seed {}), column `{}`: golden {}, now {}",
        i + 1,
        a.first().unwrap_or(&"?"),
        a.get(1).unwrap_or(&"?"),
        header.get(c).unwrap_or(&"?"),
        field(&g),
        field(&a)
    )
}

/// Without canopy and decoys the default scenario is the world before them, bit for bit:
/// `default.json` predates them.
#[test]
fn the_default_scenario_without_canopy_or_decoys_gives_its_golden_results() {
    let old_world = ["world.canopy.cover=0", "world.decoys=0"];
    check_results("default.json", &comparable(&run(scenario(&old_world))));
}

#[test]
fn the_default_scenario_gives_its_golden_results() {
    check_results("default-canopy.json", &comparable(&run(scenario(&[]))));
}

#[test]
fn the_lossy_scenario_gives_its_golden_results() {
    check_results("lossy.json", &comparable(&run(load("configs/lossy.toml", &[]))));
}

#[test]
fn the_three_kinds_scenario_gives_its_golden_results() {
    check_results(
        "three-kinds.json",
        &comparable(&run(load("configs/three-kinds.toml", &[]))),
    );
}

#[test]
fn the_tiny_sweep_gives_its_golden_runs_csv() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("sweep-tiny");
    let o = hetsearch()
        .current_dir(manifest_path(""))
        .args(["sweep", "configs/sweep-tiny.toml", "--out"])
        .arg(&out)
        .args(["--restart", "--quiet"])
        .output()
        .expect("spawn");
    assert_success(&o, "hetsearch sweep configs/sweep-tiny.toml");
    let runs = std::fs::read_to_string(out.join("runs.csv")).expect("runs.csv");
    check("sweep-tiny-runs.csv", &runs, |golden| {
        first_csv_difference(golden, &runs)
    });
}
