//! The hosts file of `--mode hosts`: which agents run where, and how to start a process there.
//!
//! ```toml
//! # Optional: the endpoint hosts connect to reach the world (default: runtime.listen).
//! world = "tcp/10.77.0.1:7447"
//! # Optional: zenoh's lease, ms; a link silent this long is closed (default: zenoh's 10 s).
//! lease_ms = 2000
//!
//! [[host]]
//! name = "a"
//! exec = ["ip", "netns", "exec", "hs-a"]   # prefix that starts a process there: ssh, a netns, or []
//! listen = "tcp/10.77.0.2:7447"           # this host's zenoh endpoint
//! agents = [0, 1, 2, 3]                   # which agents run there
//! # exe = "/opt/hetsearch/bin/hetsearch"  # the binary there (default: this one's path)
//! # start = "manual"                      # started by hand: the launcher prints the commands
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// A hosts file, as written.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HostsFile {
    /// The endpoint hosts connect to reach the world. Default: `runtime.listen`.
    #[serde(default)]
    pub world: Option<String>,
    /// zenoh's lease in milliseconds, 100..=600,000. Default: zenoh's (10,000).
    #[serde(default)]
    pub lease_ms: Option<u64>,
    /// The hosts, at least one.
    #[serde(default)]
    pub host: Vec<Host>,
}

/// One host of a hosts file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Host {
    /// The host's name: 1 to 32 letters, digits, `-` or `_`; unique in the file.
    pub name: String,
    /// The command prefix that starts a process on the host (`["ssh", "robot1"]`,
    /// `["ip", "netns", "exec", "hs-a"]`), or `[]` for this machine.
    #[serde(default)]
    pub exec: Vec<String>,
    /// The host's zenoh endpoint, where its bridge listens: `PROTOCOL/ADDRESS`.
    pub listen: String,
    /// The agents that run on the host; every agent of the team is on exactly one host.
    pub agents: Vec<u32>,
    /// The `hetsearch` binary on the host. Default: the launcher's own path.
    #[serde(default)]
    pub exe: Option<PathBuf>,
    /// Who starts the host's bridge and agents: the launcher (through `exec`), or a person.
    #[serde(default)]
    pub start: Start,
}

/// Who starts a host's processes.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Start {
    /// The launcher, through the host's `exec` prefix.
    #[default]
    Launcher,
    /// By hand: the launcher writes the host's input file and prints the commands to run there,
    /// then waits for the host as for any other (`runtime.connect_timeout_ms`).
    Manual,
}

/// A hosts file that cannot be used: one line, naming the file and the key.
#[derive(Debug, thiserror::Error)]
#[error("hosts file {file}: {message}")]
pub struct HostsError {
    /// The file.
    pub file: String,
    /// What is wrong, naming the key.
    pub message: String,
}

fn valid_name(name: &str) -> bool {
    (1..=32).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

fn valid_endpoint(e: &str) -> bool {
    matches!(e.split_once('/'), Some((p, a)) if !p.is_empty() && !a.is_empty())
}

impl HostsFile {
    /// Read and check the hosts file at `path` for a team of `team` agents.
    pub fn load(path: &Path, team: usize) -> Result<Self, HostsError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| HostsError {
            file: file.clone(),
            message: format!("cannot read it: {e}"),
        })?;
        Self::parse(&text, team).map_err(|message| HostsError { file, message })
    }

    /// Parse and check a hosts file's text for a team of `team` agents.
    pub fn parse(text: &str, team: usize) -> Result<Self, String> {
        let parsed: HostsFile = toml::from_str(text).map_err(|e| e.message().replace('\n', " "))?;
        parsed.check(team)?;
        Ok(parsed)
    }

    fn check(&self, team: usize) -> Result<(), String> {
        if self.host.is_empty() {
            return Err("host: no [[host]] entries; allowed at least one".into());
        }
        if let Some(w) = &self.world {
            if !valid_endpoint(w) {
                return Err(format!(
                    "world: {w:?} is not a zenoh endpoint; allowed PROTOCOL/ADDRESS"
                ));
            }
        }
        if let Some(l) = self.lease_ms {
            if !(100..=600_000).contains(&l) {
                return Err(format!("lease_ms: {l} is out of range; allowed 100..=600000"));
            }
        }
        let mut names = BTreeMap::new();
        let mut placed: BTreeMap<u32, &str> = BTreeMap::new();
        for (i, h) in self.host.iter().enumerate() {
            if !valid_name(&h.name) {
                return Err(format!(
                    "host[{i}].name: {:?}; allowed 1 to 32 letters, digits, '-' or '_'",
                    h.name
                ));
            }
            if let Some(j) = names.insert(h.name.as_str(), i) {
                return Err(format!("host[{i}].name: {:?} is also host[{j}]'s name", h.name));
            }
            if !valid_endpoint(&h.listen) {
                return Err(format!(
                    "host[{i}].listen: {:?} is not a zenoh endpoint; allowed PROTOCOL/ADDRESS, e.g. \"tcp/10.77.0.2:7447\"",
                    h.listen
                ));
            }
            if h.agents.is_empty() {
                return Err(format!("host[{i}].agents: empty; allowed at least one agent id"));
            }
            for &a in &h.agents {
                if a as usize >= team {
                    return Err(format!(
                        "host[{i}].agents: agent {a} is not in the team; allowed 0..={}",
                        team.saturating_sub(1)
                    ));
                }
                if let Some(other) = placed.insert(a, &h.name) {
                    return Err(format!("host[{i}].agents: agent {a} is also on host {other:?}"));
                }
            }
        }
        if let Some(missing) = (0..team as u32).find(|a| !placed.contains_key(a)) {
            return Err(format!(
                "host: agent {missing} is on no host; every agent 0..{team} must be on one"
            ));
        }
        Ok(())
    }

    /// The host agent `id` runs on.
    pub fn host_of(&self, id: u32) -> Option<&Host> {
        self.host.iter().find(|h| h.agents.contains(&id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"
        [[host]]
        name = "a"
        exec = ["ip", "netns", "exec", "hs-a"]
        listen = "tcp/10.77.0.2:7447"
        agents = [0, 1]
        [[host]]
        name = "b"
        listen = "tcp/10.77.0.3:7447"
        agents = [2, 3]
    "#;

    #[test]
    fn a_good_file_places_every_agent() {
        let f = HostsFile::parse(TWO, 4).unwrap();
        assert_eq!(f.host.len(), 2);
        assert_eq!(f.host_of(3).map(|h| h.name.as_str()), Some("b"));
        assert_eq!(f.host[0].exec, ["ip", "netns", "exec", "hs-a"]);
        assert!(f.host[1].exec.is_empty());
        assert_eq!(f.host[0].start, Start::Launcher);
        let manual = HostsFile::parse(
            &TWO.replace("agents = [2, 3]", "agents = [2, 3]\nstart = \"manual\""),
            4,
        )
        .unwrap();
        assert_eq!(manual.host[1].start, Start::Manual);
    }

    #[test]
    fn bad_files_name_the_key() {
        let cases = [
            (
                TWO.replace("[2, 3]", "[2, 1]"),
                4,
                "host[1].agents: agent 1 is also on host \"a\"",
            ),
            (TWO.replace("[2, 3]", "[2]"), 4, "host: agent 3 is on no host"),
            (
                TWO.to_string(),
                3,
                "host[1].agents: agent 3 is not in the team; allowed 0..=2",
            ),
            (
                TWO.replace("\"b\"", "\"a\""),
                4,
                "host[1].name: \"a\" is also host[0]'s name",
            ),
            (TWO.replace("\"b\"", "\"b/c\""), 4, "host[1].name"),
            (TWO.replace("tcp/10.77.0.3:7447", "nowhere"), 4, "host[1].listen"),
            (format!("lease_ms = 5\n{TWO}"), 4, "lease_ms: 5 is out of range"),
            (format!("world = \"x\"\n{TWO}"), 4, "world:"),
            (String::new(), 4, "host: no [[host]] entries"),
            (
                TWO.replace("agents = [0, 1]", "agents = [0, 1]\nport = 3"),
                4,
                "unknown field `port`",
            ),
        ];
        for (text, team, want) in cases {
            let e = HostsFile::parse(&text, team).unwrap_err();
            assert!(e.contains(want), "{e:?} does not contain {want:?}");
            assert!(!e.contains('\n'), "{e:?} is not one line");
        }
    }
}
