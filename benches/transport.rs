//! Transport latency and throughput: `cargo bench --bench transport`.
//!
//! A custom harness (criterion reports means, not p50/p99): a ping-pong between this process and
//! an echo peer measures one-way latency as round-trip / 2; a windowed stream measures
//! throughput. Transports: iceoryx2 (`IpcNetwork`, the peer is this bench binary re-executed as a
//! separate OS process) and the in-process `LocalNetwork` (the peer is a thread). Waiting:
//! `poll` spins on `drain`, `block` awaits `readable()` (event-driven, no spinning). The two
//! sides are pinned to CPUs 0 and 1. Results are printed as a table; see `benches/README.md`.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hetsearch::transport::auth::RunKey;
use hetsearch::transport::ipc::IpcNetwork;
use hetsearch::transport::local::LocalNetwork;
use hetsearch::transport::{Endpoint, Member, Network, Sizing, Topic};

/// A member no other endpoint of the test process speaks for.
fn member() -> Member {
    static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    Member::Agent(NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
}

const PEER_ENV: &str = "HETSEARCH_BENCH_PEER";
const WARMUP: usize = 2_000;
const ROUNDS: usize = 20_000;
const STREAM_MESSAGES: usize = 50_000;
/// `HETSEARCH_BENCH_QUICK=1` divides every count by this (a smoke run).
const QUICK_DIVISOR: usize = 50;

fn scaled(n: usize) -> usize {
    if std::env::var_os("HETSEARCH_BENCH_QUICK").is_some() {
        (n / QUICK_DIVISOR).max(WINDOW)
    } else {
        n
    }
}
const WINDOW: usize = 32;
/// First byte of a message: what it asks of the peer.
const PING: u8 = 1;
const STREAM: u8 = 2;
const STOP: u8 = 3;
const ACK: u8 = 4;

const SIZING: Sizing = Sizing {
    agents: 2,
    max_message: 16 * 1024,
    per_publisher_backlog: 2 * WINDOW,
};

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Wait {
    Poll,
    Block,
}

impl Wait {
    fn name(self) -> &'static str {
        match self {
            Wait::Poll => "poll",
            Wait::Block => "block",
        }
    }
    fn parse(s: &str) -> Wait {
        if s == "block" {
            Wait::Block
        } else {
            Wait::Poll
        }
    }
}

fn pin_to_cpu(cpu: usize) {
    // SAFETY: a zeroed cpu_set_t is valid; CPU_SET writes inside it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        let _ = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn unpin() {
    // SAFETY: as in `pin_to_cpu`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let cpus = libc::sysconf(libc::_SC_NPROCESSORS_ONLN).max(1) as usize;
        for cpu in 0..cpus {
            libc::CPU_SET(cpu, &mut set);
        }
        let _ = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("tokio runtime")
}

/// Waits (by spinning or by `readable()`) until `drain` hands over at least one message.
fn receive<E: Endpoint>(ep: &mut E, wait: Wait, rt: &tokio::runtime::Runtime, f: &mut dyn FnMut(&[u8])) -> usize {
    loop {
        if wait == Wait::Block {
            rt.block_on(ep.readable()).expect("readable");
        }
        let n = ep.drain(&mut |m| f(m.bytes)).expect("drain");
        if n > 0 {
            return n;
        }
        if wait == Wait::Poll {
            std::hint::spin_loop();
        }
    }
}

/// The echo peer: answers each PING with a message of the same size, counts STREAM messages and
/// ACKs every WINDOW of them, exits on STOP.
fn echo<E: Endpoint>(mut ep: E, wait: Wait) {
    let rt = runtime();
    let mut reply = vec![0u8; SIZING.max_message];
    let mut streamed = 0usize;
    loop {
        let mut pings = Vec::new();
        let mut stop = false;
        receive(&mut ep, wait, &rt, &mut |m| match m.first() {
            Some(&PING) => pings.push(m.len()),
            Some(&STREAM) => streamed += 1,
            Some(&STOP) => stop = true,
            _ => {}
        });
        for len in pings {
            reply[0] = PING;
            ep.publish(&reply[..len]).expect("publish reply");
        }
        while streamed >= WINDOW {
            streamed -= WINDOW;
            ep.publish(&[ACK]).expect("publish ack");
        }
        if stop {
            return;
        }
    }
}

struct Stats {
    p50: Duration,
    p99: Duration,
    min: Duration,
    mean: Duration,
}

/// One-way latency (round trip / 2) of `size`-byte messages.
fn latency<E: Endpoint>(ep: &mut E, size: usize, wait: Wait, rt: &tokio::runtime::Runtime) -> Stats {
    let mut ping = vec![0u8; size];
    ping[0] = PING;
    let (warmup, rounds) = (scaled(WARMUP), scaled(ROUNDS));
    let mut samples = Vec::with_capacity(rounds);
    for round in 0..warmup + rounds {
        let start = Instant::now();
        ep.publish(&ping).expect("publish ping");
        let mut got = 0;
        while got == 0 {
            receive(ep, wait, rt, &mut |m| {
                if m.first() == Some(&PING) {
                    got += 1;
                }
            });
        }
        let one_way = start.elapsed() / 2;
        if round >= warmup {
            samples.push(one_way);
        }
    }
    stats(samples)
}

fn stats(mut samples: Vec<Duration>) -> Stats {
    samples.sort_unstable();
    let pct = |p: f64| samples[((samples.len() - 1) as f64 * p) as usize];
    Stats {
        p50: pct(0.50),
        p99: pct(0.99),
        min: samples[0],
        mean: samples.iter().sum::<Duration>() / samples.len() as u32,
    }
}

/// Throughput of a stream of `size`-byte messages, WINDOW messages in flight at most.
fn throughput<E: Endpoint>(ep: &mut E, size: usize, wait: Wait, rt: &tokio::runtime::Runtime) -> f64 {
    let mut m = vec![0u8; size];
    m[0] = STREAM;
    let start = Instant::now();
    let windows = scaled(STREAM_MESSAGES) / WINDOW;
    for _ in 0..windows {
        for _ in 0..WINDOW {
            ep.publish(&m).expect("publish stream");
        }
        let mut acked = false;
        while !acked {
            receive(ep, wait, rt, &mut |m| acked |= m.first() == Some(&ACK));
        }
    }
    (windows * WINDOW) as f64 / start.elapsed().as_secs_f64()
}

struct Row {
    transport: &'static str,
    wait: Wait,
    size: usize,
    stats: Stats,
    msgs_per_s: f64,
}

fn measure<E: Endpoint>(ep: &mut E, transport: &'static str, wait: Wait, rows: &mut Vec<Row>) {
    let rt = runtime();
    for size in [1024, 16 * 1024] {
        eprintln!("{transport} {} {size} B: latency", wait.name());
        let stats = latency(ep, size, wait, &rt);
        eprintln!("{transport} {} {size} B: throughput", wait.name());
        let msgs_per_s = throughput(ep, size, wait, &rt);
        rows.push(Row {
            transport,
            wait,
            size,
            stats,
            msgs_per_s,
        });
    }
    ep.publish(&[STOP]).expect("publish stop");
}

fn bench_ipc(wait: Wait, rows: &mut Vec<Row>) {
    let run = format!("bench-{}-{}", std::process::id(), wait.name());
    let net = IpcNetwork::new(&run, SIZING, RunKey::from_bytes([7; RunKey::LEN])).expect("ipc network");
    let mut ep = net
        .endpoint(member(), Some(Topic::Control(0)), Some(Topic::Actions))
        .expect("endpoint");
    let mut child = Command::new(std::env::current_exe().expect("current exe"))
        .env(PEER_ENV, format!("ipc,{run},{}", wait.name()))
        .stdin(Stdio::null())
        .spawn()
        .expect("spawn echo peer");
    // The peer says hello once its endpoint exists (its subscriber must exist before pings).
    let rt = runtime();
    receive(&mut ep, Wait::Block, &rt, &mut |_| {});
    measure(&mut ep, "iceoryx2 ipc (2 processes)", wait, rows);
    let status = child.wait().expect("reap echo peer");
    assert!(status.success(), "echo peer failed: {status}");
}

fn bench_local(wait: Wait, rows: &mut Vec<Row>) {
    let net = LocalNetwork::new(SIZING);
    let mut ep = net
        .endpoint(member(), Some(Topic::Control(0)), Some(Topic::Actions))
        .expect("endpoint");
    let peer = net
        .endpoint(member(), Some(Topic::Actions), Some(Topic::Control(0)))
        .expect("endpoint");
    let handle = std::thread::spawn(move || {
        pin_to_cpu(1);
        echo(peer, wait);
    });
    measure(&mut ep, "local (2 threads)", wait, rows);
    handle.join().expect("echo thread");
}

/// Tasks mode: both sides are tokio tasks of one multi-threaded runtime (2 workers, unpinned),
/// waiting with `readable()` only.
fn bench_tasks<N: Network>(net: N, transport: &'static str, rows: &mut Vec<Row>) {
    unpin();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let mut ep = net
        .endpoint(member(), Some(Topic::Control(0)), Some(Topic::Actions))
        .expect("endpoint");
    let peer = net
        .endpoint(member(), Some(Topic::Actions), Some(Topic::Control(0)))
        .expect("endpoint");
    let measured = rt.block_on(async move {
        let echo = tokio::spawn(echo_task(peer));
        let measured = tokio::spawn(async move {
            let mut out = Vec::new();
            for size in [1024, 16 * 1024] {
                eprintln!("{transport} tasks {size} B");
                let stats = latency_task(&mut ep, size).await;
                let msgs_per_s = throughput_task(&mut ep, size).await;
                out.push((size, stats, msgs_per_s));
            }
            ep.publish(&[STOP]).expect("publish stop");
            out
        })
        .await
        .expect("measuring task");
        echo.await.expect("echo task");
        measured
    });
    for (size, stats, msgs_per_s) in measured {
        rows.push(Row {
            transport,
            wait: Wait::Block,
            size,
            stats,
            msgs_per_s,
        });
    }
    pin_to_cpu(0);
}

async fn echo_task<E: Endpoint>(mut ep: E) {
    let mut reply = vec![0u8; SIZING.max_message];
    let mut streamed = 0usize;
    let mut pings = Vec::new();
    loop {
        ep.readable().await.expect("readable");
        let mut stop = false;
        ep.drain(&mut |m| match m.bytes.first() {
            Some(&PING) => pings.push(m.bytes.len()),
            Some(&STREAM) => streamed += 1,
            Some(&STOP) => stop = true,
            _ => {}
        })
        .expect("drain");
        for len in pings.drain(..) {
            reply[0] = PING;
            ep.publish(&reply[..len]).expect("publish reply");
        }
        while streamed >= WINDOW {
            streamed -= WINDOW;
            ep.publish(&[ACK]).expect("publish ack");
        }
        if stop {
            return;
        }
    }
}

/// Waits with `readable()` until a message whose first byte is `kind` was drained.
async fn await_kind<E: Endpoint>(ep: &mut E, kind: u8) {
    loop {
        ep.readable().await.expect("readable");
        let mut found = false;
        ep.drain(&mut |m| found |= m.bytes.first() == Some(&kind))
            .expect("drain");
        if found {
            return;
        }
    }
}

async fn latency_task<E: Endpoint>(ep: &mut E, size: usize) -> Stats {
    let mut ping = vec![0u8; size];
    ping[0] = PING;
    let (warmup, rounds) = (scaled(WARMUP), scaled(ROUNDS));
    let mut samples = Vec::with_capacity(rounds);
    for round in 0..warmup + rounds {
        let start = Instant::now();
        ep.publish(&ping).expect("publish ping");
        await_kind(ep, PING).await;
        if round >= warmup {
            samples.push(start.elapsed() / 2);
        }
    }
    stats(samples)
}

async fn throughput_task<E: Endpoint>(ep: &mut E, size: usize) -> f64 {
    let mut m = vec![0u8; size];
    m[0] = STREAM;
    let windows = scaled(STREAM_MESSAGES) / WINDOW;
    let start = Instant::now();
    for _ in 0..windows {
        for _ in 0..WINDOW {
            ep.publish(&m).expect("publish stream");
        }
        await_kind(ep, ACK).await;
    }
    (windows * WINDOW) as f64 / start.elapsed().as_secs_f64()
}

fn peer_main(spec: &str) {
    pin_to_cpu(1);
    let parts: Vec<&str> = spec.split(',').collect();
    let [_, run, wait] = parts.as_slice() else {
        panic!("bad {PEER_ENV}: {spec}");
    };
    let net = IpcNetwork::new(run, SIZING, RunKey::from_bytes([7; RunKey::LEN])).expect("ipc network");
    let mut ep = net
        .endpoint(member(), Some(Topic::Actions), Some(Topic::Control(0)))
        .expect("endpoint");
    ep.publish(b"hello").expect("publish hello");
    echo(ep, Wait::parse(wait));
}

fn us(d: Duration) -> String {
    format!("{:.2}", d.as_secs_f64() * 1e6)
}

fn main() {
    if let Ok(spec) = std::env::var(PEER_ENV) {
        peer_main(&spec);
        return;
    }
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing of interest either:
    // run a short smoke version when not benchmarking.
    if !std::env::args().any(|a| a == "--bench") {
        println!("transport bench: run with `cargo bench --bench transport`");
        return;
    }
    // Start clean: remove what earlier, killed runs left in /dev/shm and /tmp/iceoryx2.
    hetsearch::transport::ipc::cleanup_dead_nodes();
    hetsearch::transport::ipc::remove_dead_runs();
    pin_to_cpu(0);
    let mut rows = Vec::new();
    for wait in [Wait::Poll, Wait::Block] {
        bench_ipc(wait, &mut rows);
        bench_local(wait, &mut rows);
    }
    let run = format!("bench-{}-tasks", std::process::id());
    let ipc = IpcNetwork::new(&run, SIZING, RunKey::from_bytes([7; RunKey::LEN])).expect("ipc network");
    bench_tasks(ipc, "iceoryx2 ipc (tokio tasks, 1 process)", &mut rows);
    bench_tasks(LocalNetwork::new(SIZING), "local (tokio tasks)", &mut rows);
    println!();
    println!("| transport | wait | size | p50 µs | p99 µs | min µs | mean µs | msgs/s | MiB/s |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} KiB | {} | {} | {} | {} | {:.0} | {:.0} |",
            r.transport,
            r.wait.name(),
            r.size / 1024,
            us(r.stats.p50),
            us(r.stats.p99),
            us(r.stats.min),
            us(r.stats.mean),
            r.msgs_per_s,
            r.msgs_per_s * r.size as f64 / (1024.0 * 1024.0),
        );
    }
}
