//! Hosts mode over real network namespaces: real zenoh over real (virtual) network interfaces.
//!
//! Each test builds its own lab ([`Lab`]): a switch namespace holding two bridges (a control
//! network, 10.78.0.0/24, and a peer network, 10.77.0.0/24), the world's namespace on the control
//! network, and one namespace per host on both. The world listens on the control network, the
//! hosts' bridges on the peer network, so taking a host's peer link down is a real partition of
//! that host from the others while the world still reaches it. The addresses exist only inside
//! the lab's namespaces; everything is removed when the lab is dropped, also when a test fails.
//! Without the rights to make namespaces (not root) every test says so and is skipped.

#![cfg(feature = "zenoh")]

mod common;
#[path = "common/netns.rs"]
mod netns;

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{exe, read_json};
use netns::{ip, Lab};

fn run_id(test: &str) -> String {
    format!("hosts-{}-{test}", std::process::id())
}

/// Nothing of the run is left in `/dev/shm` or `/tmp/iceoryx2`, for any of its hosts.
fn assert_clean(run_id: &str, lab: &Lab) {
    for (name, _) in &lab.hosts {
        common::assert_no_files_left(&hetsearch::transport::ipc::host_domain(run_id, name), "hosts run");
    }
}

fn output_of(mut child: Child, secs: u64) -> Output {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if child.try_wait().expect("try_wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "the run did not end within {secs} s: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn spawn(mut c: Command) -> Child {
    c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn")
}

/// results.json without wall-clock keys, the mode, or the runtime section.
///
/// The value goes through JSON text first, as a results.json read back does (serde_json reads
/// some floats back one unit in the last place off), so a file and a record compare equal.
fn comparable(v: serde_json::Value) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&v.to_string()).expect("json");
    if let Some(o) = v.as_object_mut() {
        for k in hetsearch::report::WALL_CLOCK_KEYS {
            o.remove(k);
        }
        o.remove("mode");
        if let Some(c) = o.get_mut("config").and_then(|c| c.as_object_mut()) {
            c.remove("runtime");
        }
    }
    v
}

/// Asserts `a == b`, naming the keys that differ and their values.
fn assert_same(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    if a == b {
        return;
    }
    let (Some(x), Some(y)) = (a.as_object(), b.as_object()) else {
        panic!("{what}: {a} != {b}");
    };
    let diff: Vec<String> = x
        .keys()
        .chain(y.keys())
        .filter(|k| x.get(*k) != y.get(*k))
        .map(|k| {
            format!(
                "{k}: {} != {}",
                x.get(k).map_or("-".into(), |v| v.to_string()),
                y.get(k).map_or("-".into(), |v| v.to_string())
            )
        })
        .collect();
    panic!("{what}: {}", diff.join("; "));
}

fn timeline(out: &Path) -> Vec<(u64, Option<f64>)> {
    let (cols, rows) = common::csv(&out.join("timeline.csv"));
    rows.iter()
        .map(|r| (r[cols["tick"]].parse().unwrap(), r[cols["divergence"]].parse().ok()))
        .collect()
}

#[test]
fn a_lossless_run_over_two_hosts_equals_tasks_mode() {
    let Some(lab) = Lab::new("equals_tasks_mode", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    let set = ["max_ticks=150", "comms.delay=1"];
    let id = run_id("equal");
    let out = lab.dir.path().join("out");
    let o = output_of(spawn(lab.run_command(&exe(), &out, &id, &set, "")), 120);
    common::assert_success(&o, "hosts run");
    let hosts = comparable(read_json(&out.join("results.json")));
    let mut all = vec!["report.figures=false"];
    all.extend(set);
    let tasks = comparable(common::comparable(&common::run(common::scenario(&all))));
    assert_same(&hosts, &tasks, "hosts and tasks modes give the same results.json");
    assert_clean(&id, &lab);
}

#[test]
fn losing_a_host_loses_its_agents_and_the_others_finish() {
    let Some(lab) = Lab::new("losing_a_host", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    let id = run_id("lose");
    let out = lab.dir.path().join("out");
    let set = [
        "max_ticks=400",
        "runtime.stop=\"max_ticks\"",
        "runtime.tick_ms=10",
        "runtime.deadline_ms=1500",
    ];
    let child = spawn(lab.run_command(&exe(), &out, &id, &set, ""));
    // Wait until host b's bridge and its two agents run, and some ticks have passed.
    common::wait_until("host b's processes", 60, || lab.pids("b").len() >= 3);
    std::thread::sleep(Duration::from_millis(1000));
    lab.kill_all_in("b");
    let o = output_of(child, 120);
    common::assert_success(&o, "hosts run after a host was lost");
    let r = read_json(&out.join("results.json"));
    let lost: Vec<bool> = r["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| !a["lost_at"].is_null())
        .collect();
    assert_eq!(
        lost,
        [false, false, true, true],
        "host b's agents, and only they, are lost"
    );
    assert_eq!(r["ticks"], 400, "the others finish the run");
    assert_clean(&id, &lab);
}

#[test]
fn a_partition_of_a_host_heals_and_consensus_converges_again() {
    let Some(lab) = Lab::new("partition", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    let id = run_id("partition");
    let out = lab.dir.path().join("out");
    let set = [
        "max_ticks=1200",
        "runtime.stop=\"max_ticks\"",
        "runtime.tick_ms=10",
        "report.every=10",
    ];
    let child = spawn(lab.run_command(&exe(), &out, &id, &set, ""));
    common::wait_until("the agents", 60, || lab.pids("b").len() >= 3);
    // Ticks of 10 ms: the cut lands well inside the run whatever the start-up takes.
    std::thread::sleep(Duration::from_millis(3000));
    lab.peer_link("a", false);
    std::thread::sleep(Duration::from_millis(3000));
    lab.peer_link("a", true);
    let o = output_of(child, 120);
    common::assert_success(&o, "hosts run with a partition");
    let r = read_json(&out.join("results.json"));
    assert!(
        r["messages"]["dropped_by_cause"]["evicted"].as_u64().unwrap_or(0) > 0,
        "the link was cut: receivers missed frames ({}; agents {}; {})",
        r["messages"],
        r["agents"],
        String::from_utf8_lossy(&o.stderr)
    );
    // Past the start-up transient, the partition drives beliefs apart far more than the same
    // run without it (tasks mode, lossless); after it heals they agree again.
    let late_peak = |t: &[(u64, Option<f64>)]| t.iter().filter(|x| x.0 >= 100).filter_map(|x| x.1).fold(0.0, f64::max);
    let cut = timeline(&out);
    let mut all = vec!["report.figures=false"];
    all.extend(&set[..3]);
    let reference = common::run(common::scenario(&all));
    let whole: Vec<(u64, Option<f64>)> = reference.timeline.iter().map(|t| (t.tick, t.divergence)).collect();
    let (peak, calm) = (late_peak(&cut), late_peak(&whole));
    let last = cut.iter().rev().find_map(|&(_, d)| d).expect("a divergence sample");
    eprintln!("partition: late peak divergence {peak}, without it {calm}; last {last}");
    assert!(
        peak > 2.0 * calm,
        "the partition made beliefs diverge: peak {peak}, without it {calm}"
    );
    assert!(
        last < peak / 10.0,
        "consensus converged again: last {last}, peak {peak}"
    );
    assert!(
        r["agents"].as_array().unwrap().iter().all(|a| a["lost_at"].is_null()),
        "no agent lost: the world reached every host throughout"
    );
    assert_clean(&id, &lab);
}

#[test]
fn a_host_unreachable_at_start_is_named_after_the_timeout() {
    let Some(lab) = Lab::new("unreachable", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    // Host b has no network at all.
    ip(&["-n", &lab.ns("b"), "link", "set", "c0", "down"]).unwrap();
    lab.peer_link("b", false);
    let id = run_id("unreachable");
    let out = lab.dir.path().join("out");
    let started = Instant::now();
    let o = output_of(
        spawn(lab.run_command(&exe(), &out, &id, &["runtime.connect_timeout_ms=2000"], "")),
        60,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the run fails");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 1, "one error line: {err}");
    assert!(
        lines[0].contains("host b") && lines[0].contains("2000 ms") && !lines[0].contains("host a"),
        "it names host b and the timeout: {err}"
    );
    assert!(started.elapsed() >= Duration::from_secs(2), "after the timeout");
    assert!(
        lab.pids("a").is_empty() && lab.pids("b").is_empty(),
        "no bridge is left running"
    );
    assert_clean(&id, &lab);
}

/// Plays an outsider on the network when `HETSEARCH_OUTSIDER` is set (`ENDPOINT,ENDPOINT RUN_ID
/// SECONDS`): a zenoh peer without the run key that publishes garbage and frames sealed with
/// another key on every topic of the run, and replays every frame it overhears. Returns at once
/// otherwise.
#[test]
fn outsider_helper() {
    let Ok(spec) = std::env::var(OUTSIDER_ENV) else {
        return;
    };
    use hetsearch::transport::auth::RunKey;
    use hetsearch::transport::zenoh::{open_session, SessionSettings};
    use hetsearch::transport::{Member, Topic};
    use zenoh::Wait as _;
    let parts: Vec<&str> = spec.split_whitespace().collect();
    let (connect, run, secs) = (parts[0], parts[1], parts[2].parse::<u64>().unwrap());
    let rt = common::runtime();
    rt.block_on(async {
        let session = open_session(&SessionSettings {
            listen: vec![],
            connect: connect.split(',').map(String::from).collect(),
            lease_ms: None,
            max_message: 65_536,
        })
        .await
        .unwrap();
        let topics: Vec<Topic> = [Topic::Peers, Topic::Actions]
            .into_iter()
            .chain((0..4).map(Topic::Control))
            .collect();
        let names: Vec<String> = topics.iter().map(|t| t.service_name(run)).collect();
        // Replay what it overhears on the actions and peers topics.
        let (tx, mut heard) = tokio::sync::mpsc::unbounded_channel::<(String, Vec<u8>)>();
        let mut subs = Vec::new();
        for name in &names[..2] {
            let tx = tx.clone();
            let key = name.clone();
            subs.push(
                session
                    .declare_subscriber(name.clone())
                    .allowed_origin(zenoh::sample::Locality::Remote)
                    .callback(move |s: zenoh::sample::Sample| {
                        let _ = tx.send((key.clone(), s.payload().to_bytes().into_owned()));
                    })
                    .await
                    .unwrap(),
            );
        }
        let wrong = RunKey::from_bytes([0x5a; RunKey::LEN]);
        let until = Instant::now() + Duration::from_secs(secs);
        let mut seq = 0;
        let (mut sent, mut replayed) = (0u64, 0u64);
        while Instant::now() < until {
            seq += 1;
            for name in &names {
                let forged = wrong.topic(name).seal(&[1, 2, 3, 4], Member::Agent(0), seq);
                let world = wrong.topic(name).seal(&[9; 40], Member::World, seq);
                for bytes in [vec![0u8; 3], vec![0xff; 200], forged, world] {
                    let _ = session.put(name.clone(), bytes).wait();
                    sent += 1;
                }
            }
            for _ in 0..64 {
                let Ok((name, frame)) = heard.try_recv() else { break };
                let _ = session.put(name, frame).wait();
                replayed += 1;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let peers = session.info().peers_zid().await.count();
        eprintln!("outsider: {sent} forged, {replayed} replayed, linked to {peers} peers");
        drop(subs);
        let _ = session.close().await;
    });
}

const OUTSIDER_ENV: &str = "HETSEARCH_OUTSIDER";

#[test]
fn an_outsider_on_the_network_changes_nothing_and_is_counted() {
    let Some(lab) = Lab::new("outsider", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    let id = run_id("outsider");
    let out = lab.dir.path().join("out");
    let set = ["max_ticks=300", "runtime.stop=\"max_ticks\"", "runtime.tick_ms=10"];
    let run = spawn(lab.run_command(&exe(), &out, &id, &set, ""));
    // The outsider sits in host a's namespace, next to a member, and reaches the world and
    // host b's bridge.
    common::wait_until("the agents", 60, || lab.pids("b").len() >= 3);
    let outsider = Command::new("ip")
        .args(["netns", "exec", &lab.ns("a")])
        .arg(std::env::current_exe().unwrap())
        .args(["--exact", "outsider_helper", "--nocapture", "--test-threads=1"])
        .env(
            OUTSIDER_ENV,
            format!("tcp/{}:7447,tcp/10.77.0.11:7447 {id} 2", netns::WORLD_ADDR),
        )
        .output()
        .expect("outsider");
    let said = String::from_utf8_lossy(&outsider.stderr);
    assert!(outsider.status.success(), "outsider: {said}");
    let o = output_of(run, 120);
    common::assert_success(&o, "hosts run with an outsider");
    let mut r = read_json(&out.join("results.json"));
    let refused = r["messages"]["refused_by_world"].clone();
    assert!(
        refused["unauthenticated"].as_u64().unwrap_or(0) > 0 && refused["replayed"].as_u64().unwrap_or(0) > 0,
        "the world counted the outsider's actions as unauthenticated and replayed: {refused} ({said})"
    );
    r["messages"].as_object_mut().unwrap().remove("refused_by_world");
    let mut all = vec!["report.figures=false"];
    all.extend(&set[..2]);
    let tasks = comparable(common::comparable(&common::run(common::scenario(&all))));
    assert_same(&comparable(r), &tasks, "nothing the outsider sent reached a member");
    assert_clean(&id, &lab);
}

#[test]
fn a_host_started_by_hand_with_the_printed_commands_joins() {
    let Some(mut lab) = Lab::new("by_hand", &[("a", &[0, 1]), ("b", &[2, 3])]) else {
        return;
    };
    lab.manual.push("b".into());
    let id = run_id("byhand");
    let out = lab.dir.path().join("out");
    let set = ["max_ticks=100", "runtime.connect_timeout_ms=30000"];
    let mut run = lab
        .run_command(&exe(), &out, &id, &set, "lease_ms = 2000")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    // The launcher prints what to run on host b: run those lines there, as a person would.
    use std::io::BufRead as _;
    let stderr = run.stderr.take().unwrap();
    let mut lines = std::io::BufReader::new(stderr).lines();
    let mut said = Vec::new();
    let mut commands = Vec::new();
    while commands.len() < 3 {
        let line = lines.next().expect("the launcher's commands").unwrap();
        if let Some(c) = line.strip_prefix("    ") {
            commands.push(c.to_string());
        }
        said.push(line);
    }
    assert!(said.iter().any(|l| l.starts_with("host b: start by hand")), "{said:?}");
    let by_hand: Vec<Child> = commands
        .iter()
        .map(|c| {
            Command::new("ip")
                .args(["netns", "exec", &lab.ns("b"), "sh", "-c", c])
                .spawn()
                .expect("a command by hand")
        })
        .collect();
    let rest = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>().join("\n"));
    let o = output_of(run, 120);
    let rest = rest.join().unwrap();
    assert!(o.status.success(), "the run with host b by hand: {}: {rest}", o.status);
    for mut c in by_hand {
        let status = c.wait().unwrap();
        assert!(
            status.success(),
            "a process started by hand exits cleanly at the end: {status}"
        );
    }
    let r = comparable(read_json(&out.join("results.json")));
    let mut all = vec!["report.figures=false"];
    all.extend(&set[..1]);
    let tasks = comparable(common::comparable(&common::run(common::scenario(&all))));
    assert_same(&r, &tasks, "the same results as tasks mode");
    assert_clean(&id, &lab);
}
