//! Whole-run benchmarks: ticks per second and peak memory of `hetsearch run` across team sizes,
//! grid sizes and modes, and start-up time of processes mode.
//!
//! Each point is a separate `hetsearch run` process (the release binary), so peak memory is that
//! run's own (`wait4` resource usage). Run with `cargo bench --bench runs` (add `-- --quick` for a
//! smaller matrix); the table is printed as markdown.

use std::path::PathBuf;
use std::process::Command;

struct Point {
    label: String,
    set: Vec<String>,
}

struct Outcome {
    ticks: u64,
    delivered: u64,
    ticks_per_second: f64,
    startup_seconds: f64,
    peak_mib: f64,
    marked: String,
}

fn run(exe: &PathBuf, p: &Point) -> Option<Outcome> {
    let out = std::env::temp_dir().join(format!("hetsearch-bench-{}", std::process::id()));
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg("--quiet")
        .arg("--out")
        .arg(&out)
        .arg("--set")
        .arg("report.figures=false");
    for s in &p.set {
        cmd.arg("--set").arg(s);
    }
    let child = cmd.spawn().ok()?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value for wait4 to fill in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: waiting for our own child, with valid pointers; the std handle is not used again.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if r != pid || status != 0 {
        eprintln!("{}: run failed (status {status})", p.label);
        return None;
    }
    std::mem::forget(child);
    let text = std::fs::read_to_string(out.join("results.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let _ = std::fs::remove_dir_all(&out);
    Some(Outcome {
        ticks: v["ticks"].as_u64()?,
        delivered: v["messages"]["delivered"].as_u64()?,
        ticks_per_second: v["ticks_per_second"].as_f64()?,
        startup_seconds: v["startup_seconds"].as_f64()?,
        peak_mib: usage.ru_maxrss as f64 / 1024.0,
        marked: format!("{}/{}", v["targets_marked"], v["targets_total"]),
    })
}

fn team(n: usize) -> [String; 2] {
    [
        format!("team[0].count={}", n / 2),
        format!("team[1].count={}", n - n / 2),
    ]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    if args.iter().any(|a| a == "--list") {
        return;
    }
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_hetsearch"));

    println!("## Tasks mode: ticks per second and peak memory (greedy, all-to-all links)\n");
    println!("| agents | grid | ticks run | ticks/s | agent-steps/s | peak RSS (MiB) | marked |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    let agents: &[usize] = if quick { &[4, 32] } else { &[4, 32, 256] };
    let grids: &[usize] = if quick { &[64, 128] } else { &[64, 128, 256] };
    for &g in grids {
        for &n in agents {
            let ticks = if n >= 256 {
                30
            } else if n >= 32 {
                200
            } else {
                2000
            };
            let mut set = vec![
                format!("world.width={g}"),
                format!("world.height={g}"),
                format!("max_ticks={ticks}"),
            ];
            set.extend(team(n));
            let p = Point {
                label: format!("{n} agents {g}x{g}"),
                set,
            };
            if let Some(o) = run(&exe, &p) {
                println!(
                    "| {n} | {g}×{g} | {} | {:.1} | {:.0} | {:.0} | {} |",
                    o.ticks,
                    o.ticks_per_second,
                    o.ticks_per_second * n as f64,
                    o.peak_mib,
                    o.marked
                );
            }
        }
    }

    println!("\n## A finite radio range at scale (256×256, greedy)\n");
    println!("A run of a fixed number of ticks, or (\"until found\") until every target is marked.\n");
    println!("| agents | range (cells) | start | ticks | ticks/s | agent-steps/s | peak RSS (MiB) | delivered per agent-tick | start-up (s) | marked |");
    println!("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|");
    // `None`: until every target is marked (the default stop).
    let scale: &[(usize, u32, &str, Option<u64>)] = if quick {
        &[(32, 0, "edge", Some(30)), (32, 16, "edge", Some(30))]
    } else {
        &[
            (32, 0, "edge", Some(30)),
            (32, 16, "edge", Some(30)),
            (256, 0, "edge", Some(30)),
            (256, 16, "edge", Some(30)),
            (1000, 16, "edge", Some(30)),
            (1000, 16, "spread", Some(30)),
            (1000, 16, "spread", Some(90)),
            (1000, 16, "edge", None),
            (1000, 16, "spread", None),
            (1000, 16, "edge", Some(200)),
        ]
    };
    for &(n, range, start, ticks) in scale {
        let mut set = vec![
            "world.width=256".to_string(),
            "world.height=256".to_string(),
            format!("comms.range={range}"),
            format!("world.start=\"{start}\""),
        ];
        if let Some(t) = ticks {
            set.push(format!("max_ticks={t}"));
            set.push("runtime.stop=\"max_ticks\"".to_string());
        }
        set.extend(team(n));
        let until = ticks.map_or("until found".to_string(), |t| format!("{t} ticks"));
        let p = Point {
            label: format!("{n} agents range {range} {start} {until}"),
            set,
        };
        if let Some(o) = run(&exe, &p) {
            let ticks = match ticks {
                Some(t) => t.to_string(),
                None => format!("{} (until found)", o.ticks),
            };
            println!(
                "| {n} | {} | {start} | {ticks} | {:.2} | {:.0} | {:.0} | {:.1} | {:.2} | {} |",
                if range == 0 {
                    "∞".to_string()
                } else {
                    range.to_string()
                },
                o.ticks_per_second,
                o.ticks_per_second * n as f64,
                o.peak_mib,
                o.delivered as f64 / (n as f64 * o.ticks as f64),
                o.startup_seconds,
                o.marked
            );
        }
    }

    println!("\n## The default scenario (2 uav + 2 ugv, 64×64), seeds 1–20\n");
    let runs: Vec<Outcome> = (1..=if quick { 5 } else { 20 })
        .filter_map(|seed| {
            run(
                &exe,
                &Point {
                    label: format!("default seed {seed}"),
                    set: vec![format!("seed={seed}")],
                },
            )
        })
        .collect();
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    if let (Some(m), Some(t)) = (
        med(runs.iter().map(|o| o.ticks_per_second).collect()),
        med(runs.iter().map(|o| o.ticks as f64).collect()),
    ) {
        let lo = runs.iter().map(|o| o.ticks_per_second).fold(f64::INFINITY, f64::min);
        let hi = runs.iter().map(|o| o.ticks_per_second).fold(0.0, f64::max);
        println!(
            "median ticks/s: {m:.0} ({:.0} agent-steps/s), range {lo:.0}–{hi:.0}; median ticks to mark all: {t}",
            m * 4.0
        );
    }

    println!("\n## Processes vs tasks mode (64×64, 300 ticks or until all marked)\n");
    println!(
        "| agents | tasks ticks/s | processes ticks/s | processes / tasks | start-up to first tick, processes (s) |"
    );
    println!("|---:|---:|---:|---:|---:|");
    let sizes: &[usize] = if quick { &[4, 16] } else { &[4, 16, 64] };
    for &n in sizes {
        let mut set = vec!["max_ticks=300".to_string()];
        set.extend(team(n));
        let t = run(
            &exe,
            &Point {
                label: format!("{n} tasks"),
                set: set.clone(),
            },
        );
        set.push("runtime.mode=\"processes\"".into());
        let p = run(
            &exe,
            &Point {
                label: format!("{n} processes"),
                set,
            },
        );
        if let (Some(t), Some(p)) = (t, p) {
            println!(
                "| {n} | {:.0} | {:.0} | {:.2} | {:.3} |",
                t.ticks_per_second,
                p.ticks_per_second,
                p.ticks_per_second / t.ticks_per_second,
                p.startup_seconds
            );
        }
    }
}
