//! A lab of network namespaces on one machine: a switch, the world, and hosts.
//!
//! The switch namespace holds two bridges: a control network (10.78.0.0/24), on which the world
//! listens, and a peer network (10.77.0.0/24), on which the hosts' bridges listen; every host is
//! on both. The addresses exist only inside the lab's namespaces, and dropping the lab removes
//! everything (its processes are killed first). Shared by `tests/hosts.rs` and
//! `benches/hosts.rs`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A set of network namespaces: a switch, the world, and hosts.
pub struct Lab {
    prefix: String,
    namespaces: Vec<String>,
    /// The hosts: name and agents.
    pub hosts: Vec<(String, Vec<u32>)>,
    /// A directory for the test's files.
    pub dir: tempfile::TempDir,
    /// Hosts started by hand (`start = "manual"` in the hosts file).
    pub manual: Vec<String>,
    /// The run ids of the lab's runs, whose files are removed with the lab.
    runs: std::cell::RefCell<Vec<String>>,
}

pub fn ip(args: &[&str]) -> Result<(), String> {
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

/// Remove the labs of test processes that are gone (killed before their labs were dropped).
fn remove_stale_labs() {
    let Ok(out) = Command::new("ip").args(["netns", "list"]).output() else {
        return;
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some(ns) = line.split_whitespace().next() else {
            continue;
        };
        let pid = ns
            .strip_prefix("hs")
            .and_then(|r| r.split('x').next())
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid {
            if !Path::new(&format!("/proc/{pid}")).exists() {
                if let Ok(p) = Command::new("ip").args(["netns", "pids", ns]).output() {
                    for q in String::from_utf8_lossy(&p.stdout).split_whitespace() {
                        if let Ok(q) = q.parse::<i32>() {
                            // SAFETY: kill(2) on a process of a stale lab's namespace.
                            unsafe {
                                libc::kill(q, libc::SIGKILL);
                            }
                        }
                    }
                }
                let _ = ip(&["netns", "del", ns]);
            }
        }
    }
}

pub const WORLD_ADDR: &str = "10.78.0.1";

impl Lab {
    /// A lab with these hosts (name, agents), or `None` (the test is skipped) without the rights.
    pub fn new(test: &str, hosts: &[(&str, &[u32])]) -> Option<Lab> {
        static N: AtomicUsize = AtomicUsize::new(0);
        let prefix = format!("hs{}x{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed));
        let mut lab = Lab {
            prefix: prefix.clone(),
            namespaces: Vec::new(),
            hosts: hosts.iter().map(|(n, a)| (n.to_string(), a.to_vec())).collect(),
            dir: tempfile::tempdir().expect("tempdir"),
            manual: Vec::new(),
            runs: Default::default(),
        };
        remove_stale_labs();
        if let Err(e) = lab.add_ns("sw") {
            eprintln!("SKIPPED {test}: cannot make network namespaces here (needs root): {e}");
            return None;
        }
        lab.build().unwrap_or_else(|e| panic!("{test}: building the lab: {e}"));
        Some(lab)
    }

    pub fn ns(&self, name: &str) -> String {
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
    pub fn hosts_file(&self, extra: &str) -> PathBuf {
        let mut text = format!("{extra}\n");
        for (i, (name, agents)) in self.hosts.iter().enumerate() {
            let list: Vec<String> = agents.iter().map(u32::to_string).collect();
            text.push_str(&format!(
                "[[host]]\nname = \"{name}\"\nexec = [\"ip\", \"netns\", \"exec\", \"{}\"]\nlisten = \"tcp/10.77.0.{}:7447\"\nagents = [{}]\n\n",
                self.ns(name),
                10 + i,
                list.join(", ")
            ));
            if self.manual.contains(name) {
                text.push_str("start = \"manual\"\n\n");
            }
        }
        let path = self.dir.path().join("hosts.toml");
        std::fs::write(&path, text).expect("write hosts file");
        path
    }

    /// `hetsearch run` in the world's namespace, over the lab's hosts.
    pub fn run_command(&self, exe: &Path, out: &Path, run_id: &str, set: &[&str], extra: &str) -> Command {
        self.runs.borrow_mut().push(run_id.to_owned());
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.ns("w")])
            .arg(exe)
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
    pub fn peer_link(&self, name: &str, up: bool) {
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
    pub fn pids(&self, name: &str) -> Vec<i32> {
        let out = Command::new("ip")
            .args(["netns", "pids", &self.ns(name)])
            .output()
            .expect("ip netns pids");
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .collect()
    }

    pub fn kill_all_in(&self, name: &str) {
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
        // What the killed processes of the lab's runs left in /dev/shm and /tmp/iceoryx2.
        for run in self.runs.borrow().iter() {
            for (host, _) in &self.hosts {
                let domain = hetsearch::transport::ipc::host_domain(run, host);
                let _ = hetsearch::transport::ipc::cleanup_dead_nodes_of_run(&domain);
                let _ = hetsearch::transport::ipc::remove_run_services(&domain);
            }
        }
        for ns in self.namespaces.iter().rev() {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}
