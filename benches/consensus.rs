//! Consensus figures: ownership negotiation on vs off, repair traffic against loss, and the cost
//! of merging one tick's peer observations.
//!
//! `cargo bench --bench consensus` (add `-- --quick` for 5 seeds instead of 20). Whole runs are
//! separate `hetsearch run` processes of the release binary; the merge cost is timed in-process.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use hetsearch::belief::{Belief, FixedSensor};
use hetsearch::config::Scenario;
use hetsearch::consensus::SeqSet;
use hetsearch::grid::Pos;
use hetsearch::rng::{self, Purpose};
use hetsearch::sensor::Sensor;
use hetsearch::world::World;

fn run(exe: &PathBuf, config: Option<&str>, set: &[String]) -> Option<serde_json::Value> {
    let out = std::env::temp_dir().join(format!("hetsearch-consensus-bench-{}", std::process::id()));
    let mut cmd = Command::new(exe);
    cmd.arg("run");
    if let Some(c) = config {
        cmd.arg(c);
    }
    cmd.args(["--quiet", "--out"])
        .arg(&out)
        .args(["--set", "report.figures=false"]);
    for s in set {
        cmd.arg("--set").arg(s);
    }
    let status = cmd.status().ok()?;
    if !status.success() {
        return None;
    }
    let v = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).ok()?).ok()?;
    let _ = std::fs::remove_dir_all(&out);
    Some(v)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        return;
    }
    let seeds: u64 = if args.iter().any(|a| a == "--quick") { 5 } else { 20 };
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_hetsearch"));

    println!("## Ownership negotiation on vs off (greedy, seeds 1..={seeds})\n");
    println!("| scenario | ownership | median ticks to mark all | p90 | all marked | median final KL |");
    println!("|---|---|---:|---:|---:|---:|");
    for (name, config) in [
        ("2 uav + 2 ugv, 64×64", None),
        ("4 uav + 8 ugv, 128×128", Some("configs/seed-4x8-128.toml")),
    ] {
        for on in [false, true] {
            let mut ticks = Vec::new();
            let mut kl = Vec::new();
            let mut all = 0;
            for seed in 1..=seeds {
                let set = vec![format!("seed={seed}"), format!("ownership.enabled={on}")];
                if let Some(v) = run(&exe, config, &set) {
                    let t = v["ticks_to_mark_all"].as_f64();
                    all += usize::from(t.is_some());
                    ticks.push(t.unwrap_or(v["ticks"].as_f64().unwrap_or(f64::NAN)));
                    kl.push(v["map_error"]["kl_final"].as_f64().unwrap_or(f64::NAN));
                }
            }
            let mut sorted = ticks.clone();
            sorted.sort_by(f64::total_cmp);
            let p90 = sorted
                .get(((sorted.len() as f64 * 0.9).ceil() as usize).saturating_sub(1))
                .copied()
                .unwrap_or(f64::NAN);
            println!(
                "| {name} | {} | {:.0} | {:.0} | {all}/{} | {:.4} |",
                if on { "on" } else { "off" },
                median(ticks),
                p90,
                sorted.len(),
                median(kl)
            );
        }
    }

    println!("\n## Repair traffic against loss (default team: 300 ticks of search, then 100 quiet ticks)\n");
    println!("| loss | repair bytes / agent / tick | observation bytes / agent / tick | agents equal to the common map at the end |");
    println!("|---:|---:|---:|---:|");
    for loss in [0.0, 0.3, 0.6, 0.9] {
        let set = vec![
            format!("comms.loss={loss}"),
            "max_ticks=400".to_string(),
            "runtime.stop=\"max_ticks\"".to_string(),
            "faults=[{ kind = \"blind\", from = 300, to = 400 }]".to_string(),
        ];
        if let Some(v) = run(&exe, None, &set) {
            let ticks = v["ticks"].as_f64().unwrap_or(1.0);
            let repair = v["consensus"]["repair_bytes_per_agent_tick"]
                .as_f64()
                .unwrap_or(f64::NAN);
            let all = v["messages"]["sent_bytes"].as_f64().unwrap_or(f64::NAN) / (4.0 * ticks);
            println!(
                "| {loss} | {repair:.0} | {:.0} | {} |",
                all - repair,
                v["consensus"]["agents_equal_to_common_map"]
            );
        }
    }

    println!("\n## Merge cost per tick: fusing every peer's observation once (64×64)\n");
    println!("| agents | observations merged per agent per tick | median µs per agent per tick |");
    println!("|---:|---:|---:|");
    let s = Scenario::default_with(&[]).expect("default scenario");
    let w = World::generate(&s.config.world, 1);
    let b = &s.config.belief;
    let prior = w.prior(s.config.world.prior, b.prior_mean, b.prior_var, 0.3, 1);
    let sensors: Vec<Sensor> = s.kinds.iter().map(|k| Sensor::new(&k.sensor)).collect();
    let fixed: Vec<FixedSensor> = sensors.iter().map(FixedSensor::new).collect();
    for n in [16usize, 256] {
        let mut r = rng::stream(1, Purpose::Test, n as u64, 0, 0);
        let ticks = 50;
        let obs: Vec<Vec<_>> = (0..ticks)
            .map(|t| {
                (1..n)
                    .map(|a| {
                        let k = a % 2;
                        let p = Pos::new(((a * 7 + t * 3) % 64) as i32, ((a * 13 + t) % 64) as i32);
                        (a as u32, k, sensors[k].measure(&w, p, &mut r))
                    })
                    .collect()
            })
            .collect();
        let mut belief = Belief::new(&prior, s.target_prior(), b.confirm);
        let mut set = SeqSet::new();
        let mut times = Vec::new();
        for (t, tick) in obs.iter().enumerate() {
            let start = Instant::now();
            for (a, k, m) in tick {
                if set.insert(*a, t as u64) {
                    belief.apply(&fixed[*k], m);
                }
            }
            times.push(start.elapsed().as_secs_f64() * 1e6);
        }
        println!("| {n} | {} | {:.1} |", n - 1, median(times));
    }
}
