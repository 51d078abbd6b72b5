//! The harness the integration tests share: scenarios from `--set` strings, whole runs in tasks
//! mode, results.json without its wall-clock keys, the built binary, CSV files and deadlines.
//!
//! Every library path that more than one test file names goes through this module (a function
//! here, or a re-export below), so a move of the library's public items is fixed in one file.
//! Each test file opens with `mod common;`.

// Every test file is its own crate and compiles this module anew, using only some of it; the
// rest would warn as dead code in each.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;
use std::time::{Duration, Instant};

use hetsearch::report::{Results, WALL_CLOCK_KEYS};
use hetsearch::runtime::tasks;
use hetsearch::transport::ipc;
use hetsearch::transport::Sizing;

pub use hetsearch::config::Scenario;
pub use hetsearch::runtime::RunRecord;
// Only the test files that build endpoints use these, and a `pub use` unused in a crate warns.
#[allow(unused_imports)]
pub use hetsearch::transport::{Endpoint, Network, Topic};
pub use hetsearch::wire::DropCause;

/// The first eight bytes of every PNG file.
pub const PNG_MAGIC: &[u8; 8] = b"\x89PNG\r\n\x1a\n";

/// A path inside the package, from one relative to its root (`configs/lossy.toml`).
pub fn manifest_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// The default scenario with `set` applied, as `--set` would; panics if it is invalid.
pub fn scenario(set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::default_with(&set).expect("valid scenario")
}

/// The default scenario with `report.figures=false` and then `set` applied.
pub fn scenario_without_figures(set: &[&str]) -> Scenario {
    let mut all = vec!["report.figures=false"];
    all.extend(set);
    scenario(&all)
}

/// The scenario file `path` (relative to the package root) with `set` applied; panics if invalid.
pub fn load(path: &str, set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::load(&manifest_path(path), &set).expect("valid scenario")
}

/// A multi-threaded tokio runtime with 2 workers, the shape every test runs on.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

/// Runs `s` in tasks mode on a fresh [`runtime`]; panics if the run fails.
pub fn run(s: Scenario) -> RunRecord {
    runtime().block_on(tasks::run(Arc::new(s), &mut ())).expect("run")
}

/// The sizing of a run's topics for the team of `s`, as tasks and processes mode size them.
pub fn sizing(s: &Scenario) -> Sizing {
    tasks::sizing(s)
}

/// results.json of `r` as a JSON value, without its wall-clock keys: equal for equal runs.
pub fn comparable(r: &RunRecord) -> serde_json::Value {
    let mut v = serde_json::to_value(Results::from_record(r)).expect("json");
    if let Some(o) = v.as_object_mut() {
        for k in WALL_CLOCK_KEYS {
            o.remove(k);
        }
    }
    v
}

/// The messages of `r` dropped for `cause`, all receivers together.
pub fn dropped(r: &RunRecord, cause: DropCause) -> u64 {
    *r.messages().dropped.get(&cause).unwrap_or(&0)
}

/// Asserts that nothing of run `run_id` is left in `/dev/shm` or `/tmp/iceoryx2`.
pub fn assert_no_files_left(run_id: &str, what: &str) {
    let left = ipc::run_files(run_id);
    assert!(left.is_empty(), "{what}: run {run_id} left files behind: {left:#?}");
}

/// The built `hetsearch` binary.
pub fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_hetsearch"))
}

/// A command running the built `hetsearch` binary.
pub fn hetsearch() -> Command {
    Command::new(exe())
}

/// Asserts that a command exited with success, showing its stderr if not.
pub fn assert_success(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Asserts that a command failed as on bad user input: exit code 2 and one line on stderr that
/// contains every needle.
pub fn assert_user_error(out: &Output, what: &str, needles: &[&str]) {
    assert_eq!(out.status.code(), Some(2), "{what} exits with 2");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{what}: one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{what}: `{err}` should name `{n}`");
    }
}

/// The JSON file at `path` (a run's results.json); panics naming the file if it is missing or
/// malformed.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Asserts that the file at `path` exists and is a PNG.
pub fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.starts_with(PNG_MAGIC), "{} is a PNG", path.display());
}

/// A CSV file as header → column index and rows (no quoted fields in the files it reads).
pub fn csv(path: &Path) -> (BTreeMap<String, usize>, Vec<Vec<String>>) {
    let mut reader = ::csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = reader
        .headers()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .iter()
        .enumerate()
        .map(|(i, c)| (c.to_string(), i))
        .collect();
    let rows = reader
        .records()
        .map(|r| match r {
            Ok(r) => r.iter().map(String::from).collect(),
            Err(e) => panic!("{}: {e}", path.display()),
        })
        .collect();
    (header, rows)
}

/// Polls `f` every 25 ms until it holds; panics naming `what` after `secs` seconds.
pub fn wait_until(what: &str, secs: u64, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !f() {
        assert!(Instant::now() < deadline, "timed out waiting for: {what}");
        std::thread::sleep(Duration::from_millis(25));
    }
}
