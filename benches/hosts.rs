//! Hosts mode on one machine, hosts as network namespaces: `cargo bench --features zenoh --bench
//! hosts` (as root; see `benches/README.md`, "Hosts mode").
//!
//! 1. One-way latency, round trip / 2 of a ping-pong that waits with `readable()`: over zenoh
//!    between two namespaces (`ZenohNetwork`, a TCP link over veth pairs and a bridge), and over
//!    iceoryx2 within one host (`IpcNetwork`). Both sides are this bench binary re-executed, each
//!    in its namespace.
//! 2. Whole runs, back to back: processes mode on one host against hosts mode over four
//!    namespaces (the world in a fifth), at 16 and 64 agents, default scenario, 300 ticks:
//!    ticks/s, start-up to the first tick, and the bytes the hosts put on the wire (what every
//!    namespace sent into the switch, counted at its ports) per agent and tick.
//!
//! `HETSEARCH_BENCH_QUICK=1` shortens everything (a smoke run).

#[path = "../tests/common/netns.rs"]
#[allow(dead_code)]
mod netns;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use hetsearch::transport::auth::RunKey;
use hetsearch::transport::ipc::IpcNetwork;
use hetsearch::transport::zenoh::{open_session, SessionSettings, ZenohNetwork};
use hetsearch::transport::{Endpoint, Member, Network, Sizing, Topic};
use netns::Lab;

const PEER_ENV: &str = "HETSEARCH_HOSTS_BENCH";

fn quick() -> bool {
    std::env::var_os("HETSEARCH_BENCH_QUICK").is_some()
}

fn rounds() -> usize {
    if quick() {
        500
    } else {
        10_000
    }
}

const WARMUP: usize = 500;

fn sizing() -> Sizing {
    Sizing {
        agents: 4,
        max_message: 1024,
        per_publisher_backlog: 64,
    }
}

fn now_ns() -> u64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the struct it is given.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t);
    }
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// Wait for one message on `e`; its first 8 bytes.
async fn next<E: Endpoint>(e: &mut E, patience: Duration) -> Option<u64> {
    let until = tokio::time::Instant::now() + patience;
    loop {
        let mut got = None;
        e.drain(&mut |m| got = m.bytes.get(..8).map(|b| u64::from_le_bytes(b.try_into().unwrap())))
            .unwrap();
        if got.is_some() {
            return got;
        }
        if tokio::time::timeout_at(until, e.readable()).await.is_err() {
            return None;
        }
    }
}

/// The pinging side: pings until the first pong (the echo's subscription has arrived), then
/// measures `rounds()` round trips. Prints `RESULT p50_us p99_us`.
async fn ping<E: Endpoint>(mut e: E) {
    let mut n = 0u64;
    loop {
        e.publish(&n.to_le_bytes()).unwrap();
        if next(&mut e, Duration::from_millis(100)).await.is_some() {
            break;
        }
        n += 1;
    }
    // Drain late pongs of the first pings.
    while next(&mut e, Duration::from_millis(200)).await.is_some() {}
    let mut rtts = Vec::with_capacity(rounds());
    for i in 0..WARMUP + rounds() {
        let t0 = now_ns();
        e.publish(&t0.to_le_bytes()).unwrap();
        loop {
            let echoed = next(&mut e, Duration::from_secs(10)).await.expect("a pong");
            if echoed == t0 {
                break;
            }
        }
        if i >= WARMUP {
            rtts.push(now_ns() - t0);
        }
    }
    rtts.sort_unstable();
    let q = |p: f64| rtts[((rtts.len() - 1) as f64 * p) as usize] as f64 / 2.0 / 1000.0;
    println!("RESULT {:.1} {:.1}", q(0.5), q(0.99));
}

/// The echo side: sends back every message until the pinger is done (silent for 3 s).
async fn echo<E: Endpoint>(mut e: E) {
    let mut patience = Duration::from_secs(60);
    while let Some(v) = next(&mut e, patience).await {
        e.publish(&v.to_le_bytes()).unwrap();
        patience = Duration::from_secs(3);
    }
}

/// A peer role, run when `PEER_ENV` is set: `zenoh-ping|zenoh-echo ENDPOINT RUN` or
/// `ipc-ping|ipc-echo RUN`.
fn peer(spec: &str) {
    let a: Vec<&str> = spec.split_whitespace().collect();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let key = RunKey::from_bytes([3; RunKey::LEN]);
    rt.block_on(async {
        match a[0] {
            "zenoh-ping" | "zenoh-echo" => {
                let pinger = a[0] == "zenoh-ping";
                let (listen, connect) = if pinger {
                    (vec![], vec![a[1].to_string()])
                } else {
                    (vec![a[1].to_string()], vec![])
                };
                let session = open_session(&SessionSettings {
                    listen,
                    connect,
                    lease_ms: None,
                    max_message: 1024,
                })
                .await
                .unwrap();
                let net = ZenohNetwork::new(session, a[2], sizing(), key).unwrap();
                if pinger {
                    ping(
                        net.endpoint(Member::Agent(0), Some(Topic::Actions), Some(Topic::Control(0)))
                            .unwrap(),
                    )
                    .await
                } else {
                    echo(
                        net.endpoint(Member::World, Some(Topic::Control(0)), Some(Topic::Actions))
                            .unwrap(),
                    )
                    .await
                }
            }
            "ipc-ping" | "ipc-echo" => {
                let net = IpcNetwork::new(a[1], sizing(), key).unwrap();
                if a[0] == "ipc-ping" {
                    ping(
                        net.endpoint(Member::Agent(0), Some(Topic::Actions), Some(Topic::Control(0)))
                            .unwrap(),
                    )
                    .await
                } else {
                    echo(
                        net.endpoint(Member::World, Some(Topic::Control(0)), Some(Topic::Actions))
                            .unwrap(),
                    )
                    .await
                }
            }
            other => panic!("unknown role {other}"),
        }
    });
}

/// This bench binary as a peer, in namespace `ns` (or here).
fn peer_command(ns: Option<&str>, spec: &str) -> Command {
    let exe = std::env::current_exe().unwrap();
    let mut c = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(exe);
            c
        }
        None => Command::new(exe),
    };
    c.env(PEER_ENV, spec).stdout(Stdio::piped()).stderr(Stdio::inherit());
    c
}

/// One-way latency (p50, p99 in µs) of a ping-pong between `ping` and `echo`.
fn latency(ping: Command, echo: Command) -> (f64, f64) {
    let (mut ping, mut echo) = (ping, echo);
    let mut e = echo.spawn().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let p = ping.output().unwrap();
    let _ = e.wait();
    let out = String::from_utf8_lossy(&p.stdout);
    let line = out.lines().find(|l| l.starts_with("RESULT")).expect("a result");
    let v: Vec<f64> = line.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
    (v[0], v[1])
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Bytes every namespace of `lab` has sent into the switch so far.
fn switch_bytes(lab: &Lab) -> u64 {
    let sw = lab.ns("sw");
    let out = Command::new("ip")
        .args(["netns", "exec", &sw, "sh", "-c"])
        .arg("cat /sys/class/net/[cp]*/statistics/rx_bytes")
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter_map(|x| x.parse::<u64>().ok())
        .sum()
}

struct RunFigures {
    ticks_per_second: f64,
    startup_seconds: f64,
    ticks: u64,
}

fn figures(out: &Path) -> RunFigures {
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    RunFigures {
        ticks_per_second: r["ticks_per_second"].as_f64().unwrap(),
        startup_seconds: r["startup_seconds"].as_f64().unwrap(),
        ticks: r["ticks"].as_u64().unwrap(),
    }
}

fn team_sets(n: usize, ticks: u64) -> Vec<String> {
    vec![
        format!("team[0].count={}", n / 2),
        format!("team[1].count={}", n - n / 2),
        format!("max_ticks={ticks}"),
        "runtime.stop=\"max_ticks\"".into(),
        "report.figures=false".into(),
    ]
}

fn main() {
    if let Ok(spec) = std::env::var(PEER_ENV) {
        peer(&spec);
        return;
    }
    // `cargo bench` passes `--bench`; nothing else is taken.
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_hetsearch"));
    let reps = if quick() { 1 } else { 3 };

    let Some(lab) = Lab::new("hosts bench", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    println!("## One-way latency (round trip / 2), {} round trips, µs\n", rounds());
    println!("| path | p50 | p99 |\n|---|---|---|");
    let mut z = (Vec::new(), Vec::new());
    let mut i = (Vec::new(), Vec::new());
    for r in 0..reps {
        let run = format!("hb{}x{r}", std::process::id());
        let ep = "tcp/10.77.0.11:7447";
        let (p50, p99) = latency(
            peer_command(Some(&lab.ns("a")), &format!("zenoh-ping {ep} {run}")),
            peer_command(Some(&lab.ns("b")), &format!("zenoh-echo {ep} {run}")),
        );
        z.0.push(p50);
        z.1.push(p99);
        let (p50, p99) = latency(
            peer_command(None, &format!("ipc-ping {run}i")),
            peer_command(None, &format!("ipc-echo {run}i")),
        );
        i.0.push(p50);
        i.1.push(p99);
    }
    println!(
        "| zenoh, two namespaces (TCP over veth and a bridge) | {:.1} | {:.1} |",
        median(z.0),
        median(z.1)
    );
    println!("| iceoryx2, one host | {:.1} | {:.1} |", median(i.0), median(i.1));
    drop(lab);

    let ticks = if quick() { 60 } else { 300 };
    println!("\n## Whole runs, default scenario, {ticks} ticks, medians of {reps} back to back\n");
    println!("| agents | processes ticks/s | hosts ticks/s | hosts ÷ processes | start-up processes / hosts | wire bytes per agent-tick |");
    println!("|---|---|---|---|---|---|");
    for n in [16usize, 64] {
        let per = n / 4;
        let agents: Vec<Vec<u32>> = (0..4)
            .map(|h| ((h * per) as u32..((h + 1) * per) as u32).collect())
            .collect();
        let hosts: Vec<(&str, &[u32])> = ["a", "b", "c", "d"]
            .iter()
            .zip(&agents)
            .map(|(n, a)| (*n, a.as_slice()))
            .collect();
        let Some(lab) = Lab::new("hosts bench", &hosts) else {
            return;
        };
        let sets = team_sets(n, ticks);
        let set_refs: Vec<&str> = sets.iter().map(String::as_str).collect();
        let (mut p_tps, mut h_tps, mut p_up, mut h_up, mut wire) = (vec![], vec![], vec![], vec![], vec![]);
        for r in 0..reps {
            let out = lab.dir.path().join(format!("p{n}-{r}"));
            let mut c = Command::new(&exe);
            c.args(["run", "-q", "--mode", "processes", "--out"]).arg(&out);
            for s in &sets {
                c.args(["--set", s]);
            }
            let st = c.status().unwrap();
            assert!(st.success(), "processes run");
            let f = figures(&out);
            p_tps.push(f.ticks_per_second);
            p_up.push(f.startup_seconds);

            let out = lab.dir.path().join(format!("h{n}-{r}"));
            let before = switch_bytes(&lab);
            let st = lab
                .run_command(&exe, &out, &format!("hb{}n{n}r{r}", std::process::id()), &set_refs, "")
                .status()
                .unwrap();
            assert!(st.success(), "hosts run");
            let bytes = switch_bytes(&lab) - before;
            let f = figures(&out);
            h_tps.push(f.ticks_per_second);
            h_up.push(f.startup_seconds);
            wire.push(bytes as f64 / (n as f64 * f.ticks as f64));
        }
        let (p, h) = (median(p_tps), median(h_tps));
        println!(
            "| {n} | {p:.0} | {h:.0} | {:.2} | {:.2} s / {:.2} s | {:.0} |",
            h / p,
            median(p_up),
            median(h_up),
            median(wire)
        );
    }
}
