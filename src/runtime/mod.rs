//! Launching a run: the world as environment, the lockstep clock, and supervision.
//!
//! [`drive`] is the world's loop, the same for every mode: each tick it measures every live
//! agent at its position (the only place the truth is read), sends each its measurement, and
//! waits for every live agent's action until a deadline; an agent whose task or process ended, or
//! that misses the deadline, is declared lost and the run goes on without it. It applies moves,
//! checks reported marks against the targets, records the timeline, and ends when every target
//! is marked or at `max_ticks`. [`tasks::run`] runs agents as tokio tasks over the in-process
//! transport.

pub mod child;
pub mod episode;
pub mod frame;
#[cfg(feature = "zenoh")]
pub mod hosts;
mod lockstep;
pub mod processes;
mod record;
pub mod tasks;

pub use lockstep::drive;
pub use record::{rms_difference, sampled_agents, AgentMaps, Reassignment, RunRecord, TimelineRow};

use std::time::Duration;

use crate::transport::TransportError;
use crate::wire;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A control message could not be encoded.
    #[error(transparent)]
    Wire(#[from] wire::WireError),
    /// A team entry's model file cannot be used.
    #[error(transparent)]
    Model(#[from] crate::model::TeamModelError),
    /// Launching agents failed.
    #[error("launch: {0}")]
    Launch(String),
    /// The run was interrupted (Ctrl-C or SIGTERM).
    #[error("interrupted")]
    Interrupted,
    /// Agents were lost before the first tick, and the scenario does not allow it.
    #[error("agents lost before the first tick: {0} (runtime.allow_lost_at_start = true runs without them)")]
    LostAtStart(String),
}

/// What supervises the agents: kills on purpose, and reports deaths.
pub trait Supervisor: Send {
    /// Kill agent `id` now (a fault on purpose).
    fn kill(&mut self, id: u32);

    /// Whether an agent that misses `runtime.deadline_ms` is declared lost. Default: yes.
    ///
    /// An environment whose caller paces the run (the Python environment waits for its
    /// learner's actions, however long it thinks) says no.
    fn deadlines(&self) -> bool {
        true
    }

    /// Whether the world's control message can reach an agent before the peer messages that its
    /// peers published before their last action. Default: no (one process, or one host, where
    /// a publish is in every receiver's queue when it returns).
    ///
    /// Where it can (hosts mode), the world tells each agent how many peer messages every peer
    /// had published (`wire::PeersSent`), and the agent takes those in before it acts.
    fn reorders_peers(&self) -> bool {
        false
    }

    /// How long the world still waits for the final report of an agent whose process has ended.
    /// Default: not at all (its report, published before it exited, is already in).
    fn final_grace(&self) -> Duration {
        Duration::ZERO
    }
}

/// Progress callbacks, e.g. a progress bar. The no-op implementation is `()`.
pub trait Progress: Send {
    /// Called after each tick with the number of targets marked so far.
    fn tick(&mut self, _tick: u64, _marked: usize) {}

    /// Called when the world has sent tick `tick`'s measurements, with the agents it now waits for.
    fn measured(&mut self, _tick: u64, _waiting: &std::collections::BTreeSet<u32>) {}

    /// Called when the world declares agent `agent` lost (its task or process ended, or it missed
    /// the deadline) during tick `tick`.
    fn lost(&mut self, _tick: u64, _agent: u32) {}

    /// Called after each tick's moves with every agent's position and, per target, the tick it
    /// was first marked at (the truth: for figures of a run under way, never for an agent).
    fn moved(&mut self, _tick: u64, _positions: &[crate::grid::Pos], _marked_at: &[Option<u64>]) {}

    /// Called after each tick (after [`Progress::moved`]) with what the world knows of it: for a
    /// replay or a live view ([`frame::Frame`]).
    fn frame(&mut self, _frame: &frame::Frame<'_>) {}

    /// Whether [`Progress::frame`] does anything. Default: no. Where the world runs in a task of
    /// its own (tasks mode), a frame is copied across only for a progress that wants it.
    fn wants_frames(&self) -> bool {
        false
    }
}

impl Progress for () {}

/// Both, in order: e.g. a progress bar and a replay's recorder.
impl<A: Progress, B: Progress> Progress for (A, B) {
    fn tick(&mut self, tick: u64, marked: usize) {
        self.0.tick(tick, marked);
        self.1.tick(tick, marked);
    }

    fn measured(&mut self, tick: u64, waiting: &std::collections::BTreeSet<u32>) {
        self.0.measured(tick, waiting);
        self.1.measured(tick, waiting);
    }

    fn lost(&mut self, tick: u64, agent: u32) {
        self.0.lost(tick, agent);
        self.1.lost(tick, agent);
    }

    fn moved(&mut self, tick: u64, positions: &[crate::grid::Pos], marked_at: &[Option<u64>]) {
        self.0.moved(tick, positions, marked_at);
        self.1.moved(tick, positions, marked_at);
    }

    fn frame(&mut self, frame: &frame::Frame<'_>) {
        self.0.frame(frame);
        self.1.frame(frame);
    }

    fn wants_frames(&self) -> bool {
        self.0.wants_frames() || self.1.wants_frames()
    }
}

/// The worker threads a run of `scenario` uses in this process: `runtime.threads`, where 0 means
/// one for a team of at most [`crate::config::SINGLE_THREAD_TEAM`] agents (the lockstep hand-offs
/// between threads cost more than they gain) and one per core above.
///
/// In processes mode this process runs only the world (and the reapers): one thread polls the
/// agents' acts itself instead of handing each wake-up across threads.
pub fn worker_threads(scenario: &crate::config::Scenario) -> usize {
    match scenario.config.runtime.threads {
        _ if scenario.config.runtime.mode == crate::config::RuntimeMode::Processes => 1,
        // zenoh refuses a current-thread runtime; the world needs no more than two workers.
        _ if scenario.config.runtime.mode == crate::config::RuntimeMode::Hosts => 2,
        0 if scenario.team_size() <= crate::config::SINGLE_THREAD_TEAM => 1,
        0 => std::thread::available_parallelism().map_or(2, |n| n.get()),
        n => n,
    }
}

/// Run `future` to completion on a fresh current-thread tokio runtime, timers and I/O enabled.
///
/// This is how synchronous code (the experiment pool's workers, training driven from a plain
/// thread) runs a scenario without naming tokio itself. Each call builds its own runtime and
/// drops it on return, so no task, timer or channel outlives the future or is shared between
/// calls. The error is [`RunError::Launch`] when the runtime cannot be built.
pub fn block_on<F: std::future::Future>(future: F) -> Result<F::Output, RunError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| RunError::Launch(format!("cannot start the tokio runtime: {e}")))?;
    Ok(rt.block_on(future))
}
