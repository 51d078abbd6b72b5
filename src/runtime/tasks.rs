//! Tasks mode: every agent is a tokio task in this process, over the in-process transport.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::frame::{Frame, OwnedFrame};
use super::{drive, Progress, RunError, RunRecord, Supervisor};
use crate::agent::{run_agent, BySegment, Intake, PeerSlots, Pilot};
use crate::config::Scenario;
use crate::model::{self, TdModel};
use crate::transport::local::LocalNetwork;
use crate::transport::{Member, Network, Sizing, Topic};
use crate::wire;

/// Sizing of a run's topics for a team.
pub fn sizing(scenario: &Scenario) -> Sizing {
    Sizing {
        agents: scenario.team_size(),
        max_message: wire::MAX_MESSAGE,
        per_publisher_backlog: 64,
    }
}

struct TaskSupervisor {
    handles: BTreeMap<u32, JoinHandle<()>>,
    deadlines: bool,
}

impl Supervisor for TaskSupervisor {
    fn kill(&mut self, id: u32) {
        if let Some(h) = self.handles.get(&id) {
            tracing::info!(agent = id, "fault: aborting the agent's task");
            h.abort();
        }
    }

    fn deadlines(&self) -> bool {
        self.deadlines
    }
}

/// Run a scenario with agents as tokio tasks.
///
/// TD agents start from their team entries' model files. Must be called within a tokio runtime.
///
/// The agents share each peer message's parse and take in the in-process log a segment at a
/// time (`BySegment`).
pub async fn run(scenario: Arc<Scenario>, progress: &mut dyn Progress) -> Result<RunRecord, RunError> {
    let net = LocalNetwork::<PeerSlots>::with_slots(sizing(&scenario));
    run_on(scenario, net, BySegment, progress).await
}

/// [`run`] with the team's models given instead of read from their files.
///
/// There is one per team entry, as [`model::load_team`] returns them (training runs its episodes on
/// weights in memory).
pub async fn run_with_models(
    scenario: Arc<Scenario>,
    models: &[Option<TdModel>],
    progress: &mut dyn Progress,
) -> Result<RunRecord, RunError> {
    let net = LocalNetwork::<PeerSlots>::with_slots(sizing(&scenario));
    launch(scenario, models, net, BySegment, progress).await
}

/// [`run`] over `net`, a network of this process whose topics are sized by [`sizing`].
///
/// Each agent takes in its peers' messages with a copy of `intake` (the tests compare intakes).
pub async fn run_on<N, I>(
    scenario: Arc<Scenario>,
    net: N,
    intake: I,
    progress: &mut dyn Progress,
) -> Result<RunRecord, RunError>
where
    N: Network,
    I: Intake<N::Endpoint> + Clone + 'static,
{
    let models = model::load_team(&scenario)?;
    launch(scenario, &models, net, intake, progress).await
}

/// Spawn the agents over `net`, each TD agent with its team entry's model, and drive the run.
async fn launch<N, I>(
    scenario: Arc<Scenario>,
    models: &[Option<TdModel>],
    net: N,
    intake: I,
    progress: &mut dyn Progress,
) -> Result<RunRecord, RunError>
where
    N: Network,
    I: Intake<N::Endpoint> + Clone + 'static,
{
    // Progress reaches the caller through a channel, once per tick.
    let (tx, mut told) = mpsc::unbounded_channel();
    let pilots = (0..scenario.team_size()).map(|_| None).collect();
    let forward = Forward {
        tx,
        frames: progress.wants_frames(),
        frame: None,
    };
    let mut world = spawn(scenario, models, net, intake, pilots, forward, true)?;
    let tell = |Told(tick, marked, frame): Told, progress: &mut dyn Progress| {
        if let Some(f) = frame {
            progress.frame(&f.frame());
        }
        progress.tick(tick, marked);
    };
    loop {
        tokio::select! {
            biased;
            Some(t) = told.recv() => tell(t, progress),
            r = &mut world => {
                // What the world told just before it ended.
                while let Ok(t) = told.try_recv() {
                    tell(t, progress);
                }
                return r.map_err(|e| RunError::Launch(format!("the world's task failed: {e}")))?;
            }
        }
    }
}

/// Spawn a run's agents and world on the current tokio runtime; the handle yields its record.
///
/// Agent `i` is piloted when `pilots[i]` is given. `progress` is the world task's; with
/// `deadlines` false no agent is declared lost for missing `runtime.deadline_ms`.
pub(super) fn spawn<N, I, P>(
    scenario: Arc<Scenario>,
    models: &[Option<TdModel>],
    net: N,
    intake: I,
    mut pilots: Vec<Option<Pilot>>,
    mut progress: P,
    deadlines: bool,
) -> Result<JoinHandle<Result<RunRecord, RunError>>, RunError>
where
    N: Network,
    I: Intake<N::Endpoint> + Clone + 'static,
    P: Progress + 'static,
{
    let launched = Instant::now();
    let n = scenario.team_size();
    let mut controls = Vec::with_capacity(n);
    for i in 0..n as u32 {
        controls.push(net.endpoint(Member::World, Some(Topic::Control(i)), None)?);
    }
    let mut actions = net.endpoint(Member::World, None, Some(Topic::Actions))?;
    let (death_tx, mut deaths) = mpsc::unbounded_channel();
    let mut handles = BTreeMap::new();
    pilots.resize_with(n, || None);
    for (i, pilot) in (0..n as u32).zip(pilots) {
        let control = net.endpoint(Member::Agent(i), Some(Topic::Actions), Some(Topic::Control(i)))?;
        let peers = net.endpoint(Member::Agent(i), Some(Topic::Peers), Some(Topic::Peers))?;
        let sc = scenario.clone();
        let tx = death_tx.clone();
        let intake = intake.clone();
        let model = models.get(scenario.agents[i as usize].team).cloned().flatten();
        let task = tokio::spawn(async move {
            // Dropped when the task ends, however it ends (returned, failed, aborted): the world
            // learns of the death at once instead of waiting for a deadline.
            let _notice = DeathNotice { id: i, tx };
            if let Err(e) = run_agent(sc, i, model, control, peers, intake, pilot).await {
                tracing::warn!(agent = i, error = %e, "agent stopped");
            }
        });
        handles.insert(i, task);
    }
    drop(death_tx);
    // The world is a task like the agents, so that on a pool of workers an agent's act wakes it
    // on a worker instead of waking the thread that awaits the run (a thread wake-up per act).
    Ok(tokio::spawn(async move {
        let mut supervisor = TaskSupervisor { handles, deadlines };
        let record = drive(
            &scenario,
            &mut controls,
            &mut actions,
            &mut deaths,
            &mut supervisor,
            &mut progress,
            launched,
        )
        .await;
        for h in supervisor.handles.values() {
            h.abort();
        }
        record
    }))
}

/// What the world's task tells the caller's progress at the end of a tick: the tick, the
/// targets marked, and the tick's frame if the caller wants frames.
struct Told(u64, usize, Option<Box<OwnedFrame>>);

/// Progress of the world's task, sent on to the caller: ticks, and frames if it wants them.
///
/// The world gives a tick's frame just before the tick: both go in one message, so the caller's
/// task is woken once a tick, with frames or without.
struct Forward {
    tx: mpsc::UnboundedSender<Told>,
    frames: bool,
    frame: Option<Box<OwnedFrame>>,
}

impl Progress for Forward {
    fn tick(&mut self, tick: u64, marked: usize) {
        let _ = self.tx.send(Told(tick, marked, self.frame.take()));
    }

    fn frame(&mut self, frame: &Frame<'_>) {
        if self.frames {
            self.frame = Some(Box::new(OwnedFrame::of(frame)));
        }
    }
}

/// Sends the agent's id when dropped.
struct DeathNotice {
    id: u32,
    tx: mpsc::UnboundedSender<u32>,
}

impl Drop for DeathNotice {
    fn drop(&mut self) {
        let _ = self.tx.send(self.id);
    }
}
