//! The web view's costs: `cargo bench --bench view` (see `benches/README.md`, "Web view").
//!
//! 1. Replay size: the default scenario, and a 16-agent team on 128×128, each with
//!    `report.replay = true` for `max_ticks` ticks: bytes of `replay.bin` per agent and tick.
//! 2. What `run --view` costs a run: the default scenario back to back, alternating, without a
//!    replay, with one (the default), and with the live view and a client reading its event
//!    stream, as an open page does; ticks/s from each run's `results.json`; medians and ratios.
//!
//! `HETSEARCH_BENCH_QUICK=1` shortens it (a smoke run).

use std::io::{BufRead as _, BufReader, Read as _, Write as _};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_hetsearch")
}

fn quick() -> bool {
    std::env::var_os("HETSEARCH_BENCH_QUICK").is_some()
}

fn median(v: &[f64]) -> f64 {
    hetsearch::stats::median(v).unwrap_or(f64::NAN)
}

fn results(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("results.json")).expect("results.json");
    serde_json::from_str(&text).expect("json")
}

fn run(dir: &Path, sets: &[&str]) {
    let mut c = Command::new(exe());
    c.args(["run", "--quiet", "--out"]).arg(dir);
    for s in sets {
        c.args(["--set", s]);
    }
    let st = c.status().expect("run");
    assert!(st.success(), "run failed");
}

/// A `run --view` with a client on its event stream; returns once the run is over.
fn run_viewed(dir: &Path, sets: &[&str]) {
    let mut c = Command::new(exe());
    c.args(["run", "--quiet", "--view", "--port", "0", "--out"]).arg(dir);
    for s in sets {
        c.args(["--set", s]);
    }
    let mut child = c.stdout(Stdio::piped()).spawn().expect("run --view");
    let mut out = BufReader::new(child.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("the address");
    let addr = line
        .split("http://")
        .nth(1)
        .map(|s| s.trim().trim_end_matches('/').to_owned())
        .expect("an http:// address");
    let mut events = TcpStream::connect(&addr).expect("connect");
    write!(events, "GET /api/events HTTP/1.1\r\nHost: localhost\r\n\r\n").expect("request");
    let reader = std::thread::spawn(move || {
        let mut buf = vec![0u8; 1 << 16];
        let mut seen = Vec::new();
        while let Ok(n) = events.read(&mut buf) {
            if n == 0 {
                break;
            }
            seen.extend_from_slice(&buf[..n]);
            if seen.windows(10).any(|w| w == b"event: end") {
                break;
            }
        }
        seen.len()
    });
    loop {
        line.clear();
        if out.read_line(&mut line).expect("stdout") == 0 || line.contains("the run is over") {
            break;
        }
    }
    let streamed = reader.join().expect("reader");
    assert!(streamed > 0, "the client read the stream");
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let _ = child.wait();
}

fn main() {
    let tmp = tempfile::tempdir().expect("tempdir");
    println!(
        "# web view (commit {})",
        option_env!("HETSEARCH_COMMIT").unwrap_or("see git log")
    );
    println!();
    println!("## replay size");
    println!();
    println!("| scenario | agents | ticks | cells | replay.bin bytes | bytes per agent-tick |");
    println!("|---|---|---|---|---|---|");
    let ticks = if quick() { "max_ticks=50" } else { "max_ticks=300" };
    let cases: [(&str, Vec<&str>); 3] = [
        (
            "default",
            vec![
                ticks,
                "runtime.stop=\"max_ticks\"",
                "report.replay=true",
                "report.figures=false",
            ],
        ),
        (
            "default, loss 0.2, a partition 50..150 (drops by cause each tick)",
            vec![
                ticks,
                "runtime.stop=\"max_ticks\"",
                "report.replay=true",
                "report.figures=false",
                "comms.loss=0.2",
                r#"faults=[{ kind = "partition", groups = [[0, 1], [2, 3]], from = 50, to = 150 }]"#,
            ],
        ),
        (
            "16 agents, 128×128",
            vec![
                ticks,
                "runtime.stop=\"max_ticks\"",
                "report.replay=true",
                "report.figures=false",
                "world.width=128",
                "world.height=128",
                "team[0].count=8",
                "team[1].count=8",
            ],
        ),
    ];
    for (i, (name, sets)) in cases.iter().enumerate() {
        let dir = tmp.path().join(format!("size{i}"));
        run(&dir, sets);
        let r = results(&dir);
        let n = r["agents"].as_array().map_or(0, Vec::len) as f64;
        let t = r["ticks"].as_f64().unwrap_or(0.0);
        let cells = r["config"]["world"]["width"].as_f64().unwrap_or(0.0)
            * r["config"]["world"]["height"].as_f64().unwrap_or(0.0);
        let bytes = std::fs::metadata(dir.join("replay.bin")).expect("replay.bin").len() as f64;
        println!("| {name} | {n} | {t} | {cells} | {bytes} | {:.1} |", bytes / (n * t));
    }
    println!();
    println!("## run --view against run, default scenario, back to back");
    println!();
    let rounds = if quick() { 3 } else { 61 };
    let sets = ["report.figures=false"];
    let bare = ["report.figures=false", "report.replay=false"];
    let (mut plain, mut viewed, mut unrecorded) = (Vec::new(), Vec::new(), Vec::new());
    let tps = |d: &Path| results(d)["ticks_per_second"].as_f64().expect("ticks/s");
    for i in 0..rounds {
        let a = tmp.path().join(format!("plain{i}"));
        run(&a, &sets);
        plain.push(tps(&a));
        let b = tmp.path().join(format!("viewed{i}"));
        run_viewed(&b, &sets);
        viewed.push(tps(&b));
        let c = tmp.path().join(format!("bare{i}"));
        run(&c, &bare);
        unrecorded.push(tps(&c));
    }
    let (p, v, u) = (median(&plain), median(&viewed), median(&unrecorded));
    println!("| | runs | median ticks/s | min | max |");
    println!("|---|---|---|---|---|");
    let row = |name: &str, xs: &[f64], m: f64| {
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(0.0, f64::max);
        println!("| {name} | {} | {m:.0} | {lo:.0} | {hi:.0} |", xs.len());
    };
    row("run, report.replay = false", &unrecorded, u);
    row("run (records replay.bin: the default)", &plain, p);
    row("run --view, a client on /api/events", &viewed, v);
    println!();
    println!(
        "ratio of medians, view / run: {:.3} (slowdown {:.1}%)",
        v / p,
        100.0 * (1.0 - v / p)
    );
    println!("ratio of medians, run / run without replay: {:.3}", p / u);
    println!("ratio of medians, view / run without replay: {:.3}", v / u);
}
