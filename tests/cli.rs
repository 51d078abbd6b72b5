//! The command line as a user meets it: the default run writes its report; bad input gets one
//! clear line naming the key path and a non-zero exit.

mod common;

use common::{assert_png, assert_user_error, hetsearch, read_json};

#[test]
fn default_run_writes_results_timeline_and_figures() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    let status = hetsearch()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .status()
        .expect("spawn");
    assert!(status.success());
    let r = read_json(&out.join("results.json"));
    for key in [
        "seed",
        "ticks",
        "targets_total",
        "targets_marked",
        "ticks_to_mark_all",
        "false_marks",
        "wall_seconds",
        "ticks_per_second",
    ] {
        assert!(r.get(key).is_some(), "results.json has {key}");
    }
    assert!(r["ticks_to_mark_all"].is_u64(), "every target found");
    assert!(r["map_error"]["kl_final"].is_f64() && r["map_error"]["rmse_final"].is_f64());
    for key in ["sent", "delivered", "dropped"] {
        assert!(r["messages"][key].is_u64());
    }
    assert!(r["agents"][0]["distance"].is_f64() && r["agents"][0]["belief_hash"].is_string());
    let timeline = std::fs::read_to_string(out.join("timeline.csv")).expect("timeline");
    assert!(timeline.starts_with(
        "tick,kl,rmse,coverage,targets_marked,sent,delivered,dropped,repair_bytes,divergence,agreeing,conflicts,handovers,duplicated,orphans,live"
    ));
    assert_eq!(timeline.lines().count() as u64, r["ticks"].as_u64().unwrap_or(0) + 1);
    for f in [
        "ground_truth",
        "predicted_mean",
        "predicted_var",
        "responsible",
        "map_error",
    ] {
        assert_png(&out.join(format!("{f}.png")));
    }
}

fn fails_naming(args: &[&str], needles: &[&str]) {
    let out = hetsearch().args(args).output().expect("spawn");
    assert_user_error(&out, &format!("{args:?}"), needles);
}

#[test]
fn out_of_range_value_names_key_and_range() {
    fails_naming(&["run", "--quiet", "--set", "comms.loss=1.5"], &["comms.loss", "0..=1"]);
    fails_naming(
        &["run", "--quiet", "--set", "team[1].count=0"],
        &["team[1].count", "1..=4096"],
    );
}

#[test]
fn unknown_key_malformed_file_and_missing_kind() {
    let dir = tempfile::tempdir().expect("tempdir");
    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "[world]\nwidht = 32\n[[team]]\nkind = \"uav\"\ncount = 1\n").expect("write");
    fails_naming(
        &["check", unknown.to_str().unwrap_or("")],
        &["world.widht", "unknown key"],
    );
    let broken = dir.path().join("broken.toml");
    std::fs::write(&broken, "[world\nwidth = ").expect("write");
    fails_naming(&["run", "--quiet", broken.to_str().unwrap_or("")], &["broken.toml"]);
    let missing = dir.path().join("missing-kind.toml");
    std::fs::write(&missing, "[[team]]\nkind = \"hovercraft\"\ncount = 2\n").expect("write");
    fails_naming(
        &["run", "--quiet", missing.to_str().unwrap_or("")],
        &["team[0].kind", "hovercraft"],
    );
    fails_naming(&["run", "--quiet", "no/such/file.toml"], &["cannot read"]);
}
