//! Hosts mode: one run over several hosts, iceoryx2 inside each, zenoh between them.
//!
//! # Layout
//!
//! Every host of the hosts file ([`HostsFile`]) runs one **bridge** (`hetsearch bridge`) and its
//! agents (`hetsearch agent --host NAME`, the processes-mode agent unchanged). The agents of a
//! host talk over that host's iceoryx2 services, whose files are the host's domain of the run
//! ([`ipc::host_domain`]); the bridge forwards the run's topics between them and zenoh:
//!
//! - its own agents' frames on the peers topic and the actions topic go out to zenoh, once per
//!   message whatever the number of receivers elsewhere;
//! - other hosts' agents' peers frames come in from zenoh and are published into the host's
//!   peers service, each by a publisher of its own (one per remote agent, as if that agent were
//!   a local process), and the world's control frames for each local agent into its control
//!   service.
//!
//! The world runs in the launcher, on the machine the command is run on, as a zenoh peer of its
//! own (a [`ZenohNetwork`]) that listens on `runtime.listen`. Bridges connect to the world and
//! to every other host's `listen` endpoint.
//!
//! Why a bridge per host rather than every agent a zenoh peer: with `h` hosts of `k` agents each,
//! a message costs `h − 1` zenoh sends instead of `h·k − 1`, the links are `h(h+1)/2` instead of
//! a full mesh of the team, and inside a host it stays one shared-memory publish. The agents are
//! the processes-mode agents, with nothing of zenoh in them.
//!
//! # Membership and frames
//!
//! Frames are sealed by the member that wrote them ([`crate::transport::auth`]) and forwarded
//! unchanged: the bridge can neither forge nor alter a member's message, only drop it. Each
//! bridge verifies what it takes in (from zenoh: anything on the network; from its host: its own
//! agents only) and forwards a frame only from the side its sealer lives on, so nothing loops.
//! Receivers verify again and keep sequence numbers per member. A process on the network that
//! does not hold the run key can connect to a zenoh endpoint, and can read the run's traffic
//! (zenoh here has no TLS), but nothing it publishes is handed to any member.
//!
//! # The same run as in one host
//!
//! In one host a peer message is in every receiver's queue when its publish returns, before its
//! sender acts, so the world's next control message never overtakes it. Across hosts it can: the
//! message goes host to host, the action host to world and the next control world to host. So
//! here the world's control messages say how many peer messages each agent had published by its
//! last action (`wire::PeersSent`), and an agent takes those in before it steps,
//! waiting at most a second (half `runtime.deadline_ms` if less). A peer whose messages do not
//! come in that time is given up on, and not waited for again until it is heard (a host cut off
//! costs one wait). The world also waits up to two seconds for the final report of an agent
//! whose process it saw end, as the report may still be on its way. A lossless run over hosts is
//! then the same run as in tasks mode.
//!
//! # Start-up
//!
//! The launcher opens the world's session and endpoints, then starts every host's bridge through
//! the host's `exec` prefix, handing each the run key and the scenario on its standard input.
//! A bridge creates its host's services, declares its zenoh subscribers, then a liveliness token
//! `…/live/up/<host>/<zid>`; once it has a direct link to the world and to every other host's
//! bridge and sees their tokens (a token follows its session's subscriber declarations on the
//! same link, so their subscribers are known), it declares `…/live/ready/<host>/<zid>`. When
//! every host is ready the launcher starts the agents; a host not ready within
//! `runtime.connect_timeout_ms` fails the run with one line naming it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use tokio::io::AsyncWriteExt as _;
use tokio::sync::mpsc;

pub mod file;

use super::processes::{grace_after, host_sizing, reap, Shutdown};
use super::{drive, tasks, Progress, RunError, RunRecord, Supervisor};
use crate::config::Scenario;
use crate::model;
use crate::transport::auth::RunKey;
use crate::transport::ipc::{self, IpcNetwork};
use crate::transport::zenoh::{self as zn, SessionSettings, ZenohNetwork};
use crate::transport::{Member, Network, Topic, TransportError};
pub use file::{Host, HostsError, HostsFile, Start};

mod bridge;
pub use bridge::bridge_main;

/// How to launch a hosts-mode run.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The `hetsearch` binary, for hosts that name none.
    pub exe: PathBuf,
    /// The run id: names the zenoh key expressions and each host's iceoryx2 domain.
    pub run_id: String,
    /// Where the agents run.
    pub hosts: HostsFile,
    /// Where the input files of hosts started by hand are written (`start = "manual"`).
    pub inputs: PathBuf,
}

/// The liveliness key expressions of a run.
pub(crate) fn live_key(run_id: &str, what: &str) -> String {
    format!("hetsearch/{run_id}/live/{what}")
}

/// The zenoh ids of the peers `session` has a direct link to.
pub(crate) async fn linked_peers(session: &::zenoh::Session) -> BTreeSet<String> {
    session.info().peers_zid().await.map(|z| z.to_string()).collect()
}

/// What a liveliness subscriber reports: a token's key, and whether it appeared.
pub(crate) type TokenEvent = (String, bool);

/// Subscribe to every liveliness token of the run, those already declared included.
pub(crate) async fn watch_tokens(
    session: &::zenoh::Session,
    run_id: &str,
) -> Result<(::zenoh::pubsub::Subscriber<()>, mpsc::UnboundedReceiver<TokenEvent>), TransportError> {
    let (tx, rx) = mpsc::unbounded_channel();
    let sub = session
        .liveliness()
        .declare_subscriber(live_key(run_id, "**"))
        .history(true)
        .callback(move |s: ::zenoh::sample::Sample| {
            let alive = s.kind() == ::zenoh::sample::SampleKind::Put;
            let _ = tx.send((s.key_expr().as_str().to_owned(), alive));
        })
        .await
        .map_err(|e| TransportError::backend("declare zenoh liveliness subscriber", e))?;
    Ok((sub, rx))
}

/// The tokens of a run alive now, by the part of their key after `…/live/`: `kind/host` → zid.
#[derive(Debug, Default)]
pub(crate) struct Tokens {
    prefix: String,
    alive: BTreeMap<String, String>,
}

impl Tokens {
    pub(crate) fn new(run_id: &str) -> Self {
        Tokens {
            prefix: live_key(run_id, ""),
            alive: BTreeMap::new(),
        }
    }

    /// Take in one event. Tokens of other shapes are ignored.
    pub(crate) fn take(&mut self, (key, alive): TokenEvent) {
        let Some(rest) = key.strip_prefix(&self.prefix) else {
            return;
        };
        let Some((what, zid)) = rest.rsplit_once('/') else {
            return;
        };
        if alive {
            self.alive.insert(what.to_owned(), zid.to_owned());
        } else if self.alive.get(what).is_some_and(|z| z == zid) {
            self.alive.remove(what);
        }
    }

    /// The zid of the token `what` (`world`, `up/a`, `ready/a`), if alive.
    pub(crate) fn zid(&self, what: &str) -> Option<&str> {
        self.alive.get(what).map(String::as_str)
    }
}

/// A child process and its pid, reaped by a task that reports its exit.
struct Started {
    pid: Option<u32>,
}

/// Start `args` on `host` through its exec prefix, writing `input` to its standard input.
///
/// The child is reaped by a task that sends `report` on `exited`, with its exit status.
async fn start_on(
    host: &Host,
    exe: &std::path::Path,
    args: &[String],
    input: &[u8],
    report: u32,
    exited: &mpsc::UnboundedSender<(u32, String)>,
    reapers: &mut Vec<(u32, tokio::task::JoinHandle<()>)>,
) -> Result<Started, RunError> {
    let exe = host.exe.as_deref().unwrap_or(exe);
    let mut cmd = match host.exec.split_first() {
        Some((first, rest)) => {
            let mut c = tokio::process::Command::new(first);
            c.args(rest).arg(exe);
            c
        }
        None => tokio::process::Command::new(exe),
    };
    cmd.args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .kill_on_drop(true);
    let mut child = cmd
        .spawn()
        .map_err(|e| RunError::Launch(format!("host {}: starting {}: {e}", host.name, exe.display())))?;
    let pid = child.id();
    if let Some(mut stdin) = child.stdin.take() {
        if let Err(e) = stdin.write_all(input).await {
            tracing::warn!(host = %host.name, "cannot hand a process its input: {e}");
        }
    }
    let tx = exited.clone();
    reapers.push((
        report,
        tokio::spawn(async move {
            let status = child.wait().await;
            let why = match status {
                Ok(s) => s.to_string(),
                Err(e) => e.to_string(),
            };
            let _ = tx.send((report, why));
        }),
    ));
    Ok(Started { pid })
}

fn kill(pid: Option<u32>, sig: i32) {
    if let Some(pid) = pid {
        // SAFETY: kill(2) with a pid this process spawned; no memory effects here.
        unsafe {
            libc::kill(pid as libc::pid_t, sig);
        }
    }
}

struct HostsSupervisor {
    pids: Arc<Mutex<BTreeMap<u32, Option<u32>>>>,
}

impl Supervisor for HostsSupervisor {
    fn kill(&mut self, id: u32) {
        tracing::info!(agent = id, "fault: SIGKILL to the agent's process");
        let pid = self
            .pids
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(&id)
            .copied();
        kill(pid.flatten(), libc::SIGKILL);
    }

    /// A peer message goes host to host, its sender's action host to world, and the world's next
    /// control world to host: the control can come first.
    fn reorders_peers(&self) -> bool {
        true
    }

    /// An agent's final report goes through its host's bridge and zenoh; its exit is seen at
    /// once. Under load the report can take a while.
    fn final_grace(&self) -> Duration {
        FINAL_GRACE
    }
}

/// How long the world waits for the final report of an agent that has exited (see
/// [`Supervisor::final_grace`]).
const FINAL_GRACE: Duration = Duration::from_secs(2);

/// Run a scenario over the hosts of `launch`.
///
/// Must be called within a multi-threaded tokio runtime.
pub async fn run(scenario: Arc<Scenario>, launch: &Launch, progress: &mut dyn Progress) -> Result<RunRecord, RunError> {
    let launched = Instant::now();
    let mut shutdown = Shutdown::install()?;
    model::load_team(&scenario)?;
    if !zn::valid_run_id(&launch.run_id) {
        return Err(RunError::Launch(format!(
            "run id {:?}: allowed 1 to 64 letters, digits, '-' or '_'",
            launch.run_id
        )));
    }
    let cfg = &scenario.config;
    let n = scenario.team_size();
    let run_id = launch.run_id.as_str();
    let key = RunKey::generate()?;
    let sizing = tasks::sizing(&scenario);
    let session = zn::open_session(&SessionSettings {
        listen: vec![cfg.runtime.listen.clone()],
        connect: Vec::new(),
        lease_ms: launch.hosts.lease_ms,
        max_message: sizing.max_message,
    })
    .await
    .map_err(|e| RunError::Launch(format!("runtime.listen {:?}: {e}", cfg.runtime.listen)))?;
    let net = ZenohNetwork::new(session.clone(), run_id, sizing, key.clone())?;
    let mut controls = Vec::with_capacity(n);
    for i in 0..n as u32 {
        controls.push(net.endpoint(Member::World, Some(Topic::Control(i)), None)?);
    }
    let mut actions = net.endpoint(Member::World, None, Some(Topic::Actions))?;
    let (_watch, mut tokens_rx) = watch_tokens(&session, run_id).await?;
    let _world_token = session
        .liveliness()
        .declare_token(live_key(run_id, &format!("world/{}", session.zid())))
        .await
        .map_err(|e| TransportError::backend("declare zenoh liveliness token", e))?;

    let mut input = key.as_bytes().to_vec();
    serde_json::to_writer(&mut input, &*scenario).map_err(|e| RunError::Launch(e.to_string()))?;
    let world_endpoint = launch.hosts.world.clone().unwrap_or_else(|| cfg.runtime.listen.clone());
    let hosts = &launch.hosts.host;
    let (bridge_tx, mut bridge_exits) = mpsc::unbounded_channel();
    let mut bridge_reapers = Vec::new();
    let mut bridges = Vec::new();
    for (h, host) in hosts.iter().enumerate() {
        let mut args: Vec<String> = vec![
            "bridge".into(),
            "--run-id".into(),
            run_id.into(),
            "--host".into(),
            host.name.clone(),
            "--listen".into(),
            host.listen.clone(),
            "--connect".into(),
            world_endpoint.clone(),
        ];
        let others: Vec<&Host> = hosts.iter().filter(|o| o.name != host.name).collect();
        for other in &others {
            args.extend(["--connect".into(), other.listen.clone()]);
        }
        if !others.is_empty() {
            let names: Vec<&str> = others.iter().map(|o| o.name.as_str()).collect();
            args.extend(["--others".into(), names.join(",")]);
        }
        let agents: Vec<String> = host.agents.iter().map(u32::to_string).collect();
        args.extend(["--agents".into(), agents.join(",")]);
        if let Some(l) = launch.hosts.lease_ms {
            args.extend(["--lease-ms".into(), l.to_string()]);
        }
        if host.start == Start::Manual {
            // No launcher stops it: it stops once the world is gone for three leases.
            let linger = 3 * launch.hosts.lease_ms.unwrap_or(10_000);
            args.extend(["--linger-ms".into(), linger.to_string()]);
            print_manual(host, &launch.exe, &args, &launch.inputs, &input, run_id)?;
            bridges.push(None);
            continue;
        }
        let started = start_on(
            host,
            &launch.exe,
            &args,
            &input,
            h as u32,
            &bridge_tx,
            &mut bridge_reapers,
        )
        .await?;
        bridges.push(started.pid);
    }
    drop(bridge_tx);

    // Wait for every host to be ready, for a bridge to exit, or for the timeout.
    let timeout = Duration::from_millis(cfg.runtime.connect_timeout_ms);
    let until = tokio::time::Instant::now() + timeout;
    let mut tokens = Tokens::new(run_id);
    let ready: Result<(), RunError> = loop {
        let linked = linked_peers(&session).await;
        let waiting: Vec<&Host> = hosts
            .iter()
            .filter(|h| {
                !tokens
                    .zid(&format!("ready/{}", h.name))
                    .is_some_and(|z| linked.contains(z))
            })
            .collect();
        if waiting.is_empty() {
            break Ok(());
        }
        tokio::select! {
            Some(ev) = tokens_rx.recv() => tokens.take(ev),
            Some((h, status)) = bridge_exits.recv() => {
                let host = &hosts[h as usize];
                break Err(RunError::Launch(format!(
                    "host {}: its bridge exited ({status}) before the host was ready",
                    host.name
                )));
            }
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            _ = tokio::time::sleep_until(until) => {
                // A host that never came up holds the others back: name it alone.
                let up = |h: &Host| tokens.zid(&format!("up/{}", h.name)).is_some_and(|z| linked.contains(z));
                let down: Vec<&Host> = waiting.iter().copied().filter(|h| !up(h)).collect();
                let (culprits, why) = if down.is_empty() {
                    (waiting, "linked to the world, not to every other host")
                } else {
                    (down, "never linked to the world")
                };
                let names: Vec<String> = culprits.iter().map(|h| format!("{} ({}, {why})", h.name, h.listen)).collect();
                break Err(RunError::Launch(format!(
                    "host {} not ready after {} ms (runtime.connect_timeout_ms)",
                    names.join(", host "),
                    cfg.runtime.connect_timeout_ms
                )));
            }
            _ = shutdown.recv() => break Err(RunError::Interrupted),
        }
    };
    if let Err(e) = ready {
        stop_hosts(&bridges, bridge_reapers, hosts, run_id).await;
        return Err(e);
    }
    tracing::info!(hosts = hosts.len(), "every host is ready; starting the agents");

    let (death_tx, mut deaths) = mpsc::unbounded_channel::<(u32, String)>();
    let pids: Arc<Mutex<BTreeMap<u32, Option<u32>>>> = Arc::default();
    let mut reapers = Vec::new();
    for host in hosts {
        if host.start == Start::Manual {
            continue;
        }
        for &i in &host.agents {
            let args = agent_args(run_id, i, &host.name);
            let started = start_on(host, &launch.exe, &args, &input, i, &death_tx, &mut reapers).await?;
            pids.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .insert(i, started.pid);
        }
    }
    drop(death_tx);
    // An agent's death, or its host's bridge's: then the host's agents are cut off, and killed.
    let (dead_tx, mut dead) = mpsc::unbounded_channel::<u32>();
    let host_agents: Vec<Vec<u32>> = hosts.iter().map(|h| h.agents.clone()).collect();
    let watcher = {
        let pids = pids.clone();
        tokio::spawn(async move {
            loop {
                tokio::select! {
                    Some((i, _)) = deaths.recv() => { let _ = dead_tx.send(i); }
                    Some((h, status)) = bridge_exits.recv() => {
                        tracing::warn!(host = h, %status, "a host's bridge exited; its agents are lost");
                        for a in &host_agents[h as usize] {
                            let pid = pids.lock().unwrap_or_else(PoisonError::into_inner).get(a).copied();
                            kill(pid.flatten(), libc::SIGKILL);
                        }
                    }
                    else => break,
                }
            }
        })
    };
    let mut supervisor = HostsSupervisor { pids: pids.clone() };
    let result = tokio::select! {
        r = drive(&scenario, &mut controls, &mut actions, &mut dead, &mut supervisor, progress, launched) => r,
        _ = shutdown.recv() => Err(RunError::Interrupted),
    };
    // Agents exit after their final report; then the bridges are told to stop.
    let grace = grace_after(&result);
    reap(reapers, grace, |id| {
        let pid = pids.lock().unwrap_or_else(PoisonError::into_inner).get(id).copied();
        kill(pid.flatten(), libc::SIGKILL);
    })
    .await;
    // From here on a bridge that exits was told to.
    watcher.abort();
    let _ = watcher.await;
    stop_hosts(&bridges, bridge_reapers, hosts, run_id).await;
    drop(controls);
    drop(actions);
    drop(net);
    let _ = session.close().await;
    result
}

/// `hetsearch agent`'s flags for agent `id` on `host`.
fn agent_args(run_id: &str, id: u32, host: &str) -> Vec<String> {
    ["agent", "--run-id", run_id, "--id", &id.to_string(), "--host", host]
        .map(String::from)
        .to_vec()
}

/// For a host started by hand: write its input file (owner-only) and print the commands.
fn print_manual(
    host: &Host,
    exe: &std::path::Path,
    bridge: &[String],
    dir: &std::path::Path,
    input: &[u8],
    run_id: &str,
) -> Result<(), RunError> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let fail = |e: std::io::Error| RunError::Launch(format!("host {}: writing its input file: {e}", host.name));
    std::fs::create_dir_all(dir).map_err(fail)?;
    let path = dir.join(format!("{}.input", host.name));
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&path)
        .map_err(fail)?;
    f.write_all(input).map_err(fail)?;
    let exe = host.exe.as_deref().unwrap_or(exe).display().to_string();
    let file = path.display();
    let mut lines = vec![format!(
        "host {}: start by hand; copy {file} there (it holds the run key: keep it private) and run, bridge first:",
        host.name
    )];
    lines.push(format!("    {exe} {} < {file}", bridge.join(" ")));
    for &i in &host.agents {
        lines.push(format!(
            "    {exe} {} < {file}",
            agent_args(run_id, i, &host.name).join(" ")
        ));
    }
    eprintln!("{}", lines.join("\n"));
    Ok(())
}

/// Stop the bridges (SIGTERM, then SIGKILL after 5 s), reap them, and remove what the hosts on
/// this machine (network namespaces, `exec = []`) left of the run.
async fn stop_hosts(
    bridges: &[Option<u32>],
    reapers: Vec<(u32, tokio::task::JoinHandle<()>)>,
    hosts: &[Host],
    run_id: &str,
) {
    // Only bridges not reaped yet: a reaped pid may be another process's by now.
    for (h, r) in &reapers {
        if !r.is_finished() {
            kill(bridges[*h as usize], libc::SIGTERM);
        }
    }
    reap(reapers, Duration::from_secs(5), |&h| {
        kill(bridges[h as usize], libc::SIGKILL)
    })
    .await;
    for host in hosts {
        let domain = ipc::host_domain(run_id, &host.name);
        if !ipc::run_files(&domain).is_empty() {
            let _ = ipc::cleanup_dead_nodes_of_run(&domain);
            let _ = ipc::remove_run_services(&domain);
        }
    }
}

/// The iceoryx2 network of agent processes on host `host` of run `run_id`.
pub fn host_network(run_id: &str, host: &str, scenario: &Scenario, key: RunKey) -> Result<IpcNetwork, TransportError> {
    IpcNetwork::in_domain(run_id, &ipc::host_domain(run_id, host), host_sizing(scenario), key)
}
