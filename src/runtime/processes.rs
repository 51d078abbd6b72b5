//! Processes mode: every agent is its own OS process, over iceoryx2 shared memory.
//!
//! The launcher cleans up what dead iceoryx2 nodes of earlier runs left behind, draws the run's
//! key, creates the run's services (named `hetsearch/<run-id>/...`), and spawns one `hetsearch
//! agent` child per agent (the same binary), handing each the key and the validated scenario on
//! its standard input: a pipe only the launcher and that child hold (see
//! [`crate::transport::auth`]). A reaper task
//! per child waits for it, so every child is reaped and its death reported to the world at once.
//! Children die with the launcher (`PR_SET_PDEATHSIG`), exit when the world says stop, and are
//! killed and reaped if they do not. Ctrl-C or SIGTERM stops the whole run.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::AsyncWriteExt as _;
use tokio::sync::mpsc;

use super::{drive, tasks, Progress, RunError, RunRecord, Supervisor};
use crate::agent::{run_agent, EachMessage};
use crate::config::Scenario;
use crate::model;
use crate::transport::auth::RunKey;
use crate::transport::ipc::{self, IpcNetwork};
use crate::transport::{Member, Network, Topic};

/// How to launch a processes-mode run.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The `hetsearch` binary to run agents with.
    pub exe: PathBuf,
    /// The run id: names the iceoryx2 services, unique per run.
    pub run_id: String,
}

impl Launch {
    /// Agents run with `exe`, under a fresh run id.
    pub fn new(exe: PathBuf) -> Self {
        Self {
            exe,
            run_id: fresh_run_id(),
        }
    }
}

/// A run id unique on this machine: process id, a counter and the clock.
pub fn fresh_run_id() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!(
        "r{}x{}x{:x}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed),
        nanos
    )
}

struct ProcessSupervisor {
    pids: BTreeMap<u32, u32>,
}

impl ProcessSupervisor {
    fn signal(&self, id: u32, sig: i32) {
        if let Some(&pid) = self.pids.get(&id) {
            // SAFETY: kill(2) with a pid we spawned; it has no memory effects on this process.
            unsafe {
                libc::kill(pid as libc::pid_t, sig);
            }
        }
    }
}

impl Supervisor for ProcessSupervisor {
    fn kill(&mut self, id: u32) {
        tracing::info!(agent = id, "fault: SIGKILL to the agent's process");
        self.signal(id, libc::SIGKILL);
    }
}

/// Run a scenario with agents as OS processes.
///
/// Must be called within a multi-threaded tokio runtime.
pub async fn run(scenario: Arc<Scenario>, launch: &Launch, progress: &mut dyn Progress) -> Result<RunRecord, RunError> {
    let launched = Instant::now();
    // Install the handlers before anything is created, so that a signal arriving at any point
    // of the launch still leads to a clean stop rather than the default abrupt exit.
    let mut shutdown = Shutdown::install()?;
    // Each agent process reads its own model file; a file that cannot be used fails the run
    // here, before any agent is spawned.
    model::load_team(&scenario)?;
    ipc::cleanup_dead_nodes();
    ipc::remove_dead_runs();
    let n = scenario.team_size();
    let _ = ipc::raise_fd_limit();
    let key = RunKey::generate()?;
    let net = IpcNetwork::new(&launch.run_id, tasks::sizing(&scenario), key.clone())?;
    let services = net.create_services(n as u32)?;
    let mut controls = Vec::with_capacity(n);
    for i in 0..n as u32 {
        controls.push(net.endpoint(Member::World, Some(Topic::Control(i)), None)?);
    }
    let mut actions = net.endpoint(Member::World, None, Some(Topic::Actions))?;
    let mut input = key.as_bytes().to_vec();
    serde_json::to_writer(&mut input, &*scenario).map_err(|e| RunError::Launch(e.to_string()))?;
    let (death_tx, mut deaths) = mpsc::unbounded_channel();
    let mut pids = BTreeMap::new();
    let mut reapers = Vec::new();
    for i in 0..n as u32 {
        let mut cmd = tokio::process::Command::new(&launch.exe);
        cmd.arg("agent")
            .arg("--run-id")
            .arg(&launch.run_id)
            .arg("--id")
            .arg(i.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .kill_on_drop(true);
        let mut child = cmd
            .spawn()
            .map_err(|e| RunError::Launch(format!("spawning {}: {e}", launch.exe.display())))?;
        if let Some(pid) = child.id() {
            pids.insert(i, pid);
        }
        // Dropped after the write: the child reads to the end of its input. A child that exits
        // before it has read it is reaped below, and is an agent lost before the first tick.
        if let Some(mut stdin) = child.stdin.take() {
            if let Err(e) = stdin.write_all(&input).await {
                tracing::warn!(agent = i, "cannot hand the agent its input: {e}");
            }
        }
        let tx = death_tx.clone();
        reapers.push(tokio::spawn(async move {
            let status = child.wait().await;
            tracing::debug!(agent = i, ?status, "agent process exited");
            let _ = tx.send(i);
        }));
    }
    drop(death_tx);
    let mut supervisor = ProcessSupervisor { pids };
    let result = tokio::select! {
        r = drive(&scenario, &mut controls, &mut actions, &mut deaths, &mut supervisor, progress, launched) => r,
        _ = shutdown.recv() => Err(RunError::Interrupted),
    };
    // Children exit after their final report; give them a moment (none after an interrupt, when
    // no stop was sent), then kill and reap the rest.
    let grace = grace_after(&result);
    let reapers = reapers.into_iter().enumerate().map(|(i, r)| (i as u32, r)).collect();
    reap(reapers, grace, |&id| supervisor.signal(id, libc::SIGKILL)).await;
    drop(controls);
    drop(actions);
    drop(services);
    drop(net);
    // iceoryx2 may still count a just-reaped node as alive for a moment; retry briefly.
    for _ in 0..40 {
        if ipc::remove_run_services(&launch.run_id).is_ok() && ipc::run_files(&launch.run_id).is_empty() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    result
}

/// How long children get to exit by themselves after the world's loop: 5 s after a run that
/// ended (they exit after their final report), none after a failure or an interrupt (no stop was
/// sent).
pub(crate) fn grace_after<T>(result: &Result<T, RunError>) -> Duration {
    if result.is_ok() {
        Duration::from_secs(5)
    } else {
        Duration::ZERO
    }
}

/// Wait up to `grace` for every reaper; then `kill` those still running, and wait for them.
pub(crate) async fn reap<T>(reapers: Vec<(T, tokio::task::JoinHandle<()>)>, grace: Duration, mut kill: impl FnMut(&T)) {
    let deadline = tokio::time::Instant::now() + grace;
    let mut remaining = Vec::new();
    for (id, mut r) in reapers {
        if tokio::time::timeout_at(deadline, &mut r).await.is_err() {
            remaining.push((id, r));
        }
    }
    for (id, _) in &remaining {
        kill(id);
    }
    for (_, r) in remaining {
        let _ = r.await;
    }
}

/// SIGINT and SIGTERM, registered when created.
pub(crate) struct Shutdown {
    int: tokio::signal::unix::Signal,
    term: tokio::signal::unix::Signal,
}

impl Shutdown {
    pub(crate) fn install() -> Result<Self, RunError> {
        use tokio::signal::unix::{signal, SignalKind};
        let err = |e: std::io::Error| RunError::Launch(format!("installing signal handlers: {e}"));
        Ok(Self {
            int: signal(SignalKind::interrupt()).map_err(err)?,
            term: signal(SignalKind::terminate()).map_err(err)?,
        })
    }

    /// Resolves on Ctrl-C or SIGTERM.
    pub(crate) async fn recv(&mut self) {
        tokio::select! {
            _ = self.int.recv() => {}
            _ = self.term.recv() => {}
        }
    }
}

/// What a launcher hands a child on its standard input: the run key, then the scenario as JSON.
pub fn read_input(input: &[u8]) -> Result<(RunKey, Scenario), String> {
    let (key, json) = input
        .split_first_chunk::<{ RunKey::LEN }>()
        .ok_or_else(|| format!("{} bytes is too short for the run key", input.len()))?;
    let scenario = serde_json::from_slice(json).map_err(|e| format!("the scenario is not valid: {e}"))?;
    Ok((RunKey::from_bytes(*key), scenario))
}

/// The sizing of a host's iceoryx2 services in hosts mode: the team's, with one more reader of
/// the peers topic (the host's bridge).
pub fn host_sizing(scenario: &Scenario) -> crate::transport::Sizing {
    let mut s = tasks::sizing(scenario);
    s.agents += 1;
    s
}

/// The child side: agent `id` of run `run_id`, holding the run's `key`.
///
/// With `host`, the agent is on that host of a hosts-mode run, and opens the host's domain of the
/// run's services ([`ipc::host_domain`]), sized by [`host_sizing`].
pub async fn agent_main(
    run_id: &str,
    id: u32,
    host: Option<&str>,
    key: RunKey,
    scenario: Scenario,
) -> Result<(), RunError> {
    // Die with the launcher, so that a killed launcher leaves no agents behind.
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a flag on this process.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
    }
    let scenario = Arc::new(scenario);
    if id as usize >= scenario.team_size() {
        return Err(RunError::Launch(format!(
            "agent id {id} is not in a team of {}",
            scenario.team_size()
        )));
    }
    let net = match host {
        None => IpcNetwork::new(run_id, tasks::sizing(&scenario), key)?,
        Some(h) => {
            let net = IpcNetwork::in_domain(run_id, &ipc::host_domain(run_id, h), host_sizing(&scenario), key)?;
            // The host's bridge creates the services; an agent started by hand may come first.
            let topics = [Topic::Peers, Topic::Actions, Topic::Control(id)];
            let wait = Duration::from_millis(scenario.config.runtime.connect_timeout_ms);
            let until = Instant::now() + wait;
            while !net.topics_exist(&topics)? {
                if Instant::now() > until {
                    return Err(RunError::Launch(format!(
                        "agent {id}: host {h} has no bridge after {} ms (runtime.connect_timeout_ms): start its bridge first",
                        wait.as_millis()
                    )));
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            net
        }
    };
    let control = net.endpoint(Member::Agent(id), Some(Topic::Actions), Some(Topic::Control(id)))?;
    let peers = net.endpoint(Member::Agent(id), Some(Topic::Peers), Some(Topic::Peers))?;
    let model = model::load_entry(&scenario, scenario.agents[id as usize].team)?;
    run_agent(scenario, id, model, control, peers, EachMessage, None)
        .await
        .map_err(|e| RunError::Launch(format!("agent {id}: {e}")))
}
