//! `hetsearch sweep` end to end on a tiny grid: the rows it writes, the aggregates and the fit
//! recomputed from those rows, resuming without rerunning, refusing a changed sweep, and errors
//! that name the sweep file's key path.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{assert_png, assert_success, assert_user_error, csv, hetsearch, manifest_path};
use hetsearch::experiment::sweep::SweepSpec;

fn default_toml() -> PathBuf {
    manifest_path("configs/default.toml")
}

/// A sweep file: 2 team sizes × 2 grids (× `seeds` seeds) on tiny grids.
fn write_sweep(dir: &Path, seeds: u64, max_ticks: u64) -> PathBuf {
    let path = dir.join("tiny.toml");
    let text = format!(
        "base = {:?}\nset = [\"world.targets=2\", \"max_ticks={max_ticks}\"]\nseeds = {seeds}\nbudgets = [10, 20]\n\
         [axes]\nagents = [[1, 1], [2, 2]]\ngrid = [16, 20]\n",
        default_toml().display().to_string()
    );
    std::fs::write(&path, text).expect("write sweep");
    path
}

fn sweep(file: &Path, out: &Path) -> Output {
    hetsearch()
        .arg("sweep")
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(["--jobs", "2", "--quiet"])
        .output()
        .expect("spawn")
}

/// The median written out again, not `hetsearch::stats::median`: the test checks the sweep's
/// medians against an oracle that does not share their code.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn num(s: &str) -> f64 {
    s.parse().unwrap_or_else(|_| panic!("`{s}` is not a number"))
}

#[test]
fn tiny_sweep_rows_medians_and_fit_match_the_runs_and_a_second_invocation_reruns_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = write_sweep(dir.path(), 2, 150);
    let out = dir.path().join("out");
    let first = sweep(&file, &out);
    assert_success(&first, "first sweep");
    assert!(String::from_utf8_lossy(&first.stdout).contains("8 runs planned: 0 already in"));

    // runs.csv: exactly the 8 (point, seed) pairs, in plan order (agents slowest, then grid, seed).
    let (h, runs) = csv(&out.join("runs.csv"));
    let keys: Vec<(String, String)> = runs
        .iter()
        .map(|r| (r[h["point"]].clone(), r[h["seed"]].clone()))
        .collect();
    let mut want = Vec::new();
    for a in ["1+1", "2+2"] {
        for g in ["16", "20"] {
            for s in ["1", "2"] {
                want.push((format!("agents-{a}_grid-{g}"), s.to_string()));
            }
        }
    }
    assert_eq!(keys, want);
    for r in &runs {
        let size = match r[h["agents"]].as_str() {
            "1+1" => "2",
            "2+2" => "4",
            other => panic!("agents label {other}"),
        };
        assert_eq!(r[h["team_size"]], size);
        assert_eq!(
            r[h["point"]],
            format!("agents-{}_grid-{}", r[h["agents"]], r[h["grid"]])
        );
    }

    // points.csv: medians over the runs of each point.
    let (ph, points) = csv(&out.join("points.csv"));
    assert_eq!(points.len(), 4);
    for p in &points {
        let of: Vec<&Vec<String>> = runs.iter().filter(|r| r[h["point"]] == p[ph["point"]]).collect();
        assert_eq!(of.len(), 2);
        let ticks = median(of.iter().map(|r| num(&r[h["ticks_to_mark_all_or_max"]])).collect());
        assert_eq!(num(&p[ph["ticks_median"]]), ticks, "point {}", p[ph["point"]]);
        let kl = median(of.iter().map(|r| num(&r[h["kl_final"]])).collect());
        assert!((num(&p[ph["kl_final_median"]]) - kl).abs() < 1e-12);
        let sent = median(of.iter().map(|r| num(&r[h["sent"]])).collect());
        assert_eq!(num(&p[ph["sent_median"]]), sent);
        assert_eq!(p[ph["runs"]], "2");
    }

    // fits.csv: one fit per grid, equal to a least-squares fit of ln ticks on ln agents over
    // that grid's runs, with the 95% interval from t(0.975, n - 2 = 2) = 4.302653.
    let (fh, fits) = csv(&out.join("fits.csv"));
    assert_eq!(fits.len(), 2);
    for f in &fits {
        let pts: Vec<(f64, f64)> = runs
            .iter()
            .filter(|r| r[h["grid"]] == f[fh["grid"]])
            .map(|r| {
                (
                    num(&r[h["team_size"]]).ln(),
                    num(&r[h["ticks_to_mark_all_or_max"]]).ln(),
                )
            })
            .collect();
        assert_eq!(pts.len(), 4);
        let n = pts.len() as f64;
        let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
        let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let b = sxy / sxx;
        let a = my - b * mx;
        let sse: f64 = pts.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
        let se = (sse / (n - 2.0) / sxx).sqrt();
        assert!(
            (num(&f[fh["exponent"]]) - b).abs() < 1e-9,
            "exponent {} vs {b}",
            f[fh["exponent"]]
        );
        assert!((num(&f[fh["ci95_low"]]) - (b - 4.302_652_73 * se)).abs() < 1e-6);
        assert!((num(&f[fh["ci95_high"]]) - (b + 4.302_652_73 * se)).abs() < 1e-6);
        assert_eq!(f[fh["runs"]], "4");
    }
    let md = std::fs::read_to_string(out.join("sweep.md")).expect("sweep.md");
    assert!(md.contains("exponent b") && md.contains("95% CI"));
    for png in [
        "map_error.png",
        "scaling_agents_grid-16.png",
        "scaling_agents_grid-20.png",
        "ticks_vs_grid.png",
    ] {
        assert_png(&out.join(png));
    }
    assert!(
        !out.join("ticks_vs_split.png").exists(),
        "team sizes differ: no split figure"
    );
    let timelines = std::fs::read_to_string(out.join("timelines.csv")).expect("timelines");
    assert!(timelines.starts_with("point,agents,grid,tick,runs,kl_median"));

    // Second invocation: nothing to run, runs.csv untouched.
    let before = std::fs::read(out.join("runs.csv")).expect("runs");
    let second = sweep(&file, &out);
    assert_success(&second, "second sweep");
    assert!(
        String::from_utf8_lossy(&second.stdout).contains("8 runs planned: 8 already in"),
        "{}",
        String::from_utf8_lossy(&second.stdout)
    );
    assert!(String::from_utf8_lossy(&second.stdout).contains(", 0 to run"));
    assert_eq!(std::fs::read(out.join("runs.csv")).expect("runs"), before);

    // A changed sweep (another max_ticks) is refused, naming the clash; --restart reruns it.
    let changed = write_sweep(dir.path(), 2, 160);
    let refused = sweep(&changed, &out);
    assert_eq!(refused.status.code(), Some(2));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("different scenario") && err.contains("--restart"), "{err}");
    assert_eq!(
        std::fs::read(out.join("runs.csv")).expect("runs"),
        before,
        "nothing overwritten"
    );
}

/// A sweep interrupted after some seeds (here: run with 1 seed, then with 2) runs only the
/// missing runs, and ends with the same files as a sweep run in one go.
#[test]
fn resumed_sweep_runs_only_missing_runs_and_equals_a_fresh_one() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("resumed");
    let one = write_sweep(dir.path(), 1, 120);
    assert_success(&sweep(&one, &out), "one seed");
    let two = write_sweep(dir.path(), 2, 120);
    let resumed = sweep(&two, &out);
    assert_success(&resumed, "resumed sweep");
    assert!(
        String::from_utf8_lossy(&resumed.stdout).contains("8 runs planned: 4 already in"),
        "{}",
        String::from_utf8_lossy(&resumed.stdout)
    );
    let fresh = dir.path().join("fresh");
    assert_success(&sweep(&two, &fresh), "fresh sweep");
    for f in ["runs.csv", "samples.csv", "points.csv", "timelines.csv", "fits.csv"] {
        assert_eq!(
            std::fs::read_to_string(out.join(f)).expect("resumed"),
            std::fs::read_to_string(fresh.join(f)).expect("fresh"),
            "{f}"
        );
    }
}

#[test]
fn sweep_errors_name_the_key_path() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = format!("base = {:?}\n", default_toml().display().to_string());
    let cases = [
        (
            "seeds = 2\n[axes]\nloss = [0.1, 1.5]\n",
            vec!["axes.loss[1]", "comms.loss", "0..=1"],
        ),
        (
            "seeds = 2\n[axes]\nagents = [[1, 2, 3]]\n",
            vec!["axes.agents[0]", "2 positive counts"],
        ),
        ("seeds = 0\n", vec!["seeds"]),
        ("seeds = 1\nset = [\"world.width=2\"]\n", vec!["set[0]", "world.width"]),
        ("seeds = 1\ncolour = 3\n", vec!["colour", "unknown"]),
        ("seeds = 1\n[axes]\ngrid = [\"big\"]\n", vec!["axes.grid[0]"]),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, format!("{base}{body}")).expect("write");
        let out = hetsearch()
            .arg("sweep")
            .arg(&path)
            .arg("--out")
            .arg(dir.path().join("o"))
            .output()
            .expect("spawn");
        assert_user_error(&out, body, needles);
    }
}

#[test]
fn shipped_sweeps_are_valid() {
    let seed = SweepSpec::load(&manifest_path("configs/sweep-seed.toml")).expect("sweep-seed.toml");
    assert_eq!(seed.plan.points.len(), 6);
    assert_eq!(seed.plan.seeds.len(), 10);
    let mut shapes: Vec<(usize, usize)> = seed
        .plan
        .jobs
        .iter()
        .map(|j| (j.scenario.team_size(), j.scenario.config.world.width))
        .collect();
    shapes.dedup();
    assert_eq!(
        shapes,
        vec![(4, 64), (4, 128), (12, 64), (12, 128), (32, 64), (32, 128)]
    );
    let tiny = SweepSpec::load(&manifest_path("configs/sweep-tiny.toml")).expect("sweep-tiny.toml");
    assert_eq!(tiny.plan.jobs.len(), 8);
}

/// An inline `[base]` table, a list of seeds and no axes: one point, the listed seeds.
#[test]
fn inline_base_and_seed_list() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("inline.toml");
    std::fs::write(
        &path,
        "seeds = [5, 3]\n[base]\nmax_ticks = 100\n[base.world]\nwidth = 16\nheight = 16\ntargets = 1\n\
         [[base.team]]\nkind = \"uav\"\ncount = 1\n[[base.team]]\nkind = \"ugv\"\ncount = 1\npolicy = \"lawnmower\"\n",
    )
    .expect("write");
    let out = dir.path().join("out");
    let o = sweep(&path, &out);
    assert_success(&o, "inline sweep");
    let (h, runs) = csv(&out.join("runs.csv"));
    let keys: Vec<(&str, &str)> = runs
        .iter()
        .map(|r| (r[h["point"]].as_str(), r[h["seed"]].as_str()))
        .collect();
    assert_eq!(keys, vec![("base", "3"), ("base", "5")], "seeds in ascending order");
    assert!(!out.join("fits.csv").exists(), "no agents axis, no fit");
}

/// An `agents` axis that keeps the team's size is a split of it: `ticks_vs_split.png` plots
/// ticks against the first entry's count.
#[test]
fn a_split_of_a_fixed_team_gets_its_figure() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("split.toml");
    let text = format!(
        "base = {:?}\nset = [\"world.width=16\", \"world.height=16\", \"world.targets=2\", \"world.decoys=1\", \"max_ticks=120\"]\n\
         seeds = 1\n[axes]\nagents = [[1, 2], [2, 1]]\n",
        default_toml().display().to_string()
    );
    std::fs::write(&file, text).expect("write sweep");
    let out = dir.path().join("out");
    let o = sweep(&file, &out);
    assert_success(&o, "split sweep");
    assert_png(&out.join("ticks_vs_split.png"));
    let md = std::fs::read_to_string(out.join("sweep.md")).expect("sweep.md");
    assert!(md.contains("ticks_vs_split.png"), "{md}");
}
