//! The entry points of the processes a launcher starts (`hetsearch agent`, `hetsearch bridge`)
//! and of hosts mode's launcher, for the command line: each prints its one-line error and returns
//! the exit code.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use crate::config::Scenario;
use crate::runtime::{self, Progress};

/// The run key and the scenario, from standard input (as a launcher hands them).
pub fn child_input(who: &str) -> Result<(crate::transport::auth::RunKey, Scenario), ExitCode> {
    let mut input = Vec::new();
    if let Err(e) = std::io::Read::read_to_end(&mut std::io::stdin(), &mut input) {
        eprintln!("error: {who}: reading the scenario: {e}");
        return Err(ExitCode::FAILURE);
    }
    runtime::processes::read_input(&input).map_err(|e| {
        eprintln!("error: {who}: standard input: {e}");
        ExitCode::from(2)
    })
}

/// What a bridge is started with: `hetsearch bridge`'s flags.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct BridgeArgs {
    /// The run id.
    #[arg(long)]
    pub run_id: String,
    /// This host's name in the hosts file.
    #[arg(long)]
    pub host: String,
    /// This host's zenoh endpoint, e.g. tcp/10.77.0.2:7447.
    #[arg(long)]
    pub listen: String,
    /// An endpoint to connect to: the world's, and every other host's.
    #[arg(long)]
    pub connect: Vec<String>,
    /// The other hosts' names, whose bridges this one waits for: a,b,c.
    #[arg(long, value_delimiter = ',')]
    pub others: Vec<String>,
    /// The agents on this host: 0,1,2.
    #[arg(long, value_delimiter = ',', required = true)]
    pub agents: Vec<u32>,
    /// zenoh's lease, milliseconds (default: zenoh's).
    #[arg(long)]
    pub lease_ms: Option<u64>,
    /// Stop after this long without a link to the world, milliseconds (a bridge started by
    /// hand; without it the bridge runs until SIGTERM).
    #[arg(long)]
    pub linger_ms: Option<u64>,
}

#[cfg(feature = "zenoh")]
pub fn bridge(args: BridgeArgs) -> ExitCode {
    let who = format!("bridge {}", args.host);
    let (key, scenario) = match child_input(&who) {
        Ok(read) => read,
        Err(code) => return code,
    };
    // zenoh needs a multi-thread runtime; two workers carry a host's traffic.
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: {who}: cannot start the tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(runtime::hosts::bridge_main(args, key, scenario)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(not(feature = "zenoh"))]
pub fn bridge(args: BridgeArgs) -> ExitCode {
    eprintln!("error: bridge {}: {NO_ZENOH}", args.host);
    ExitCode::from(2)
}

/// The error of hosts mode in a build without zenoh.
#[cfg(not(feature = "zenoh"))]
const NO_ZENOH: &str =
    "runtime.mode: \"hosts\" needs hetsearch built with `--features zenoh`; allowed here: tasks, processes";

pub fn agent(run_id: &str, id: u32, host: Option<&str>) -> ExitCode {
    let (key, scenario) = match child_input(&format!("agent {id}")) {
        Ok(read) => read,
        Err(code) => return code,
    };
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: agent {id}: cannot start the tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(runtime::processes::agent_main(run_id, id, host, key, scenario)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The hosts file at `path`, checked for a team of `team`.
#[cfg(feature = "zenoh")]
pub type Hosts = runtime::hosts::HostsFile;
#[cfg(not(feature = "zenoh"))]
pub type Hosts = ();

#[cfg(feature = "zenoh")]
pub fn load_hosts(path: &std::path::Path, team: usize) -> Result<Hosts, ExitCode> {
    runtime::hosts::HostsFile::load(path, team).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })
}

#[cfg(not(feature = "zenoh"))]
pub fn load_hosts(_path: &std::path::Path, _team: usize) -> Result<Hosts, ExitCode> {
    eprintln!("error: {NO_ZENOH}");
    Err(ExitCode::from(2))
}

#[cfg(feature = "zenoh")]
pub async fn run_hosts(
    scenario: Arc<Scenario>,
    hosts: Option<Hosts>,
    run_id: Option<String>,
    out: &Path,
    progress: &mut dyn Progress,
) -> Result<runtime::RunRecord, runtime::RunError> {
    let hosts = hosts.ok_or_else(|| runtime::RunError::Launch("hosts mode without a hosts file".into()))?;
    let exe =
        std::env::current_exe().map_err(|e| runtime::RunError::Launch(format!("cannot find this executable: {e}")))?;
    let launch = runtime::hosts::Launch {
        exe,
        run_id: run_id.unwrap_or_else(runtime::processes::fresh_run_id),
        hosts,
        inputs: out.join("hosts"),
    };
    tracing::info!(run_id = %launch.run_id, hosts = launch.hosts.host.len(), "launching over hosts");
    runtime::hosts::run(scenario, &launch, progress).await
}

#[cfg(not(feature = "zenoh"))]
pub async fn run_hosts(
    _scenario: Arc<Scenario>,
    _hosts: Option<Hosts>,
    _run_id: Option<String>,
    _out: &Path,
    _progress: &mut dyn Progress,
) -> Result<runtime::RunRecord, runtime::RunError> {
    Err(runtime::RunError::Launch(NO_ZENOH.into()))
}

/// The multi-thread tokio runtime a run (or a training episode) uses.
///
/// It has `runtime.threads` workers, 0 meaning one per core. A runtime that cannot start is a clear
/// error.
pub fn runtime_for(scenario: &Scenario) -> Result<tokio::runtime::Runtime, ExitCode> {
    let threads = runtime::worker_threads(scenario);
    let mut builder = if threads == 1 {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(threads);
        b
    };
    builder.enable_all().build().map_err(|e| {
        eprintln!("error: cannot start the tokio runtime: {e}");
        ExitCode::FAILURE
    })
}
