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

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::{exe, read_json};

/// A set of network namespaces: a switch, the world, and hosts.
struct Lab {
    prefix: String,
    namespaces: Vec<String>,
    hosts: Vec<(String, Vec<u32>)>,
    dir: tempfile::TempDir,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

const WORLD_ADDR: &str = "10.78.0.1";

impl Lab {
    /// A lab with these hosts (name, agents), or `None` (the test is skipped) without the rights.
    fn new(test: &str, hosts: &[(&str, &[u32])]) -> Option<Lab> {
        static N: AtomicUsize = AtomicUsize::new(0);
        let prefix = format!("hs{}x{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed));
        let mut lab = Lab {
            prefix: prefix.clone(),
            namespaces: Vec::new(),
            hosts: hosts.iter().map(|(n, a)| (n.to_string(), a.to_vec())).collect(),
            dir: tempfile::tempdir().expect("tempdir"),
        };
        if let Err(e) = lab.add_ns("sw") {
            eprintln!("SKIPPED {test}: cannot make network namespaces here (needs root): {e}");
            return None;
        }
        lab.build().unwrap_or_else(|e| panic!("{test}: building the lab: {e}"));
        Some(lab)
    }

    fn ns(&self, name: &str) -> String {
        format!("{}-{name}", self.prefix)
    }

    fn add_ns(&mut self, name: &str) -> Result<(), String> {
        let ns = self.ns(name);
        ip(&["netns", "add", &ns])?;
        self.namespaces.push(ns.clone());
        ip(&["-n", &ns, "link", "set", "lo", "up"])
    }

    /// A veth from `ns` (named `inner`, with `addr`) to the switch's bridge `bridge`.
    fn wire(&self, ns: &str, inner: &str, outer: &str, bridge: &str, addr: &str) -> Result<(), String> {
        let sw = self.ns("sw");
        ip(&[
            "-n", ns, "link", "add", inner, "type", "veth", "peer", "name", outer, "netns", &sw,
        ])?;
        ip(&["-n", &sw, "link", "set", outer, "master", bridge, "up"])?;
        ip(&["-n", ns, "addr", "add", addr, "dev", inner])?;
        ip(&["-n", ns, "link", "set", inner, "up"])
    }

    fn build(&mut self) -> Result<(), String> {
        let sw = self.ns("sw");
        for br in ["brc", "brp"] {
            ip(&["-n", &sw, "link", "add", br, "type", "bridge"])?;
            ip(&["-n", &sw, "link", "set", br, "up"])?;
        }
        self.add_ns("w")?;
        self.wire(&self.ns("w"), "c0", "cw", "brc", &format!("{WORLD_ADDR}/24"))?;
        let hosts = self.hosts.clone();
        for (i, (name, _)) in hosts.iter().enumerate() {
            self.add_ns(name)?;
            let ns = self.ns(name);
            self.wire(&ns, "c0", &format!("c{i}"), "brc", &format!("10.78.0.{}/24", 10 + i))?;
            self.wire(&ns, "p0", &format!("p{i}"), "brp", &format!("10.77.0.{}/24", 10 + i))?;
        }
        Ok(())
    }

    /// The hosts file: each host in its namespace, its bridge on the peer network.
    fn hosts_file(&self, extra: &str) -> PathBuf {
        let mut text = format!("{extra}\n");
        for (i, (name, agents)) in self.hosts.iter().enumerate() {
            let list: Vec<String> = agents.iter().map(u32::to_string).collect();
            text.push_str(&format!(
                "[[host]]\nname = \"{name}\"\nexec = [\"ip\", \"netns\", \"exec\", \"{}\"]\nlisten = \"tcp/10.77.0.{}:7447\"\nagents = [{}]\n\n",
                self.ns(name),
                10 + i,
                list.join(", ")
            ));
        }
        let path = self.dir.path().join("hosts.toml");
        std::fs::write(&path, text).expect("write hosts file");
        path
    }

    /// `hetsearch run` in the world's namespace, over the lab's hosts.
    fn run_command(&self, out: &Path, run_id: &str, set: &[&str], extra: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.ns("w")])
            .arg(exe())
            .args(["run", "--mode", "hosts", "-q", "--run-id", run_id])
            .arg("--hosts")
            .arg(self.hosts_file(extra))
            .args(["--listen", &format!("tcp/{WORLD_ADDR}:7447")])
            .arg("--out")
            .arg(out)
            .args(["--set", "report.figures=false"]);
        for s in set {
            c.args(["--set", s]);
        }
        c
    }

    /// Take host `name`'s link to the peer network down, or bring it back up.
    fn peer_link(&self, name: &str, up: bool) {
        ip(&[
            "-n",
            &self.ns(name),
            "link",
            "set",
            "p0",
            if up { "up" } else { "down" },
        ])
        .expect("set link");
    }

    /// The pids of the processes in host `name`'s namespace.
    fn pids(&self, name: &str) -> Vec<i32> {
        let out = Command::new("ip")
            .args(["netns", "pids", &self.ns(name)])
            .output()
            .expect("ip netns pids");
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .collect()
    }

    fn kill_all_in(&self, name: &str) {
        for pid in self.pids(name) {
            // SAFETY: kill(2) on pids of the lab's own namespace.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
            }
        }
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        let names: Vec<String> = self.hosts.iter().map(|(n, _)| n.clone()).chain(["w".into()]).collect();
        for n in &names {
            self.kill_all_in(n);
        }
        for ns in self.namespaces.iter().rev() {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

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
fn comparable(mut v: serde_json::Value) -> serde_json::Value {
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
    let o = output_of(spawn(lab.run_command(&out, &id, &set, "")), 120);
    common::assert_success(&o, "hosts run");
    let hosts = comparable(read_json(&out.join("results.json")));
    let mut all = vec!["report.figures=false"];
    all.extend(set);
    let tasks = comparable(common::comparable(&common::run(common::scenario(&all))));
    assert_eq!(hosts, tasks, "hosts and tasks modes give the same results.json");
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
    let child = spawn(lab.run_command(&out, &id, &set, ""));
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
        "max_ticks=700",
        "runtime.stop=\"max_ticks\"",
        "runtime.tick_ms=10",
        "report.every=10",
    ];
    let child = spawn(lab.run_command(&out, &id, &set, "lease_ms = 1000"));
    common::wait_until("the agents", 60, || lab.pids("b").len() >= 3);
    std::thread::sleep(Duration::from_millis(1500));
    lab.peer_link("a", false);
    std::thread::sleep(Duration::from_millis(2500));
    lab.peer_link("a", true);
    let o = output_of(child, 120);
    common::assert_success(&o, "hosts run with a partition");
    let r = read_json(&out.join("results.json"));
    assert!(
        r["messages"]["dropped_by_cause"]["evicted"].as_u64().unwrap_or(0) > 0,
        "the link was cut: receivers missed frames ({})",
        r["messages"]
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
        spawn(lab.run_command(&out, &id, &["runtime.connect_timeout_ms=2000"], "")),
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
