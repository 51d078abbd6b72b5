//! Training TD models: episodes of real runs on fresh worlds, in parallel, combined
//! deterministically.
//!
//! [`train`] runs a scenario in tasks mode ([`crate::runtime::tasks::run_with_models`]) episode
//! after episode, each on a freshly generated world from the training range
//! ([`crate::model::TRAINING_SEED_BASE`] = 1,000,000 up, so that evaluation seeds, from 1
//! upward, never overlap). Every TD agent acts from its own belief and learns online from its
//! own experience during the episode, and reports its final weights
//! ([`crate::policy::Learned`]). Between episodes — that is training, not run time — the weights
//! are combined:
//!
//! - Episodes run in **rounds** of `batch` episodes, all starting from the same weights; the
//!   round's episodes run at most `jobs` at a time on the experiment pool. After the round the
//!   weights of every TD agent of a kind, over all the round's episodes (in episode order, then
//!   agent order), are averaged and start the next round. The job count decides only how many
//!   episodes run at once, so the same settings give byte-identical models with any `--jobs`.
//! - `replicas` independent trainings run side by side (replica `r` with training seed
//!   `seed + r·`[`REPLICA_STRIDE`], its own worlds and its own fresh weights), for the learning
//!   curve's band over training seeds.
//! - After every round the state is saved to a checkpoint ([`Checkpoint`]); a training started
//!   with `resume` continues from it — after an interruption, or to more episodes — and ends
//!   with the same models as one never stopped (rounds are aligned to `batch` from episode 0, so
//!   a training stopped after a partial last round resumes on other round boundaries).
//!
//! Without a model, a network starts from small random weights drawn from the replica's seed
//! (from scratch); a team entry's model file, if given, is where training starts instead.
//! [`write_outputs`] saves one [`TdModel`] per kind (replica 0's at the top of the output
//! folder, the others' under `replica-<r>/`) and the learning curve (CSV and PNG).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

mod checkpoint;
mod curve;

pub use checkpoint::Checkpoint;
pub use curve::{blocks, write_outputs, BlockRow};

use crate::config::{PolicyKind, Scenario, ValueKind};
use crate::experiment::pool::{self, JobFailure};
use crate::model::{self, Architecture, TdModel, TrainingMeta, TRAINING_SEED_BASE};
use crate::policy::td::{fresh_network, PRIOR};
use crate::runtime::{self, tasks, RunRecord};

/// Errors of a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// No team entry uses the TD policy.
    #[error("no team entry has policy = \"td\"; nothing to train")]
    NoTd,
    /// A count that must be positive is zero.
    #[error("{0} must be at least 1")]
    Zero(&'static str),
    /// The seed range would overflow.
    #[error("--seed {0} is too large: the training seeds would overflow")]
    SeedOverflow(u64),
    /// An episode's run failed.
    #[error("replica {replica}, episode {episode}: {message}")]
    Run {
        /// The replica.
        replica: u64,
        /// The failed episode (0-based).
        episode: u64,
        /// Why.
        message: String,
    },
    /// A model could not be written.
    #[error(transparent)]
    Model(#[from] model::ModelError),
    /// A team entry's starting model file cannot be used.
    #[error(transparent)]
    TeamModel(#[from] model::TeamModelError),
    /// The checkpoint does not belong to this training.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What differs, or why it cannot be read.
        message: String,
    },
    /// An output could not be written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// One episode of the learning curve; serialised, it is a line of `learning_curve.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// The replica (independent training) it belongs to.
    pub replica: u64,
    /// Episode number within the replica, from 0.
    pub episode: u64,
    /// The episode's world seed.
    pub world_seed: u64,
    /// Ticks the run lasted: to mark every target, or `max_ticks`.
    pub ticks: u64,
    /// Whether every target was marked.
    pub all_marked: bool,
    /// Total reward of the TD agents in the episode.
    pub reward: f64,
    /// Targets marked.
    #[serde(rename = "targets_marked")]
    pub marked: u64,
    /// Targets in the world.
    pub targets: u64,
    /// False marks (decoys or empty cells marked).
    pub false_marks: u64,
}

/// Training seeds of successive replicas lie this far apart, so their worlds never meet.
pub const REPLICA_STRIDE: u64 = 1_000_000_000;

/// How to train.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Episodes per replica.
    pub episodes: u64,
    /// Training seed of replica 0.
    pub seed: u64,
    /// Episodes per round, run from the same weights and then combined.
    pub batch: u64,
    /// Episodes run at once (at least 1).
    pub jobs: usize,
    /// Independent trainings.
    pub replicas: u64,
    /// The command line, recorded in the models.
    pub command: String,
    /// Where to save the state after every round (none: no checkpoint).
    pub checkpoint: Option<PathBuf>,
    /// Continue from the checkpoint if it exists.
    pub resume: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            episodes: 1,
            seed: 0,
            batch: 2,
            jobs: 1,
            replicas: 1,
            command: String::new(),
            checkpoint: None,
            resume: false,
        }
    }
}

/// One replica's state: its weights per TD kind and its curve so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplicaState {
    /// Training seed: its worlds are `TRAINING_SEED_BASE + seed + episode`.
    pub seed: u64,
    /// Episodes done.
    pub done: u64,
    /// Weights per TD kind index.
    pub weights: BTreeMap<usize, Vec<f64>>,
    /// Its episodes so far.
    pub curve: Vec<EpisodeRow>,
}

/// What a training run produced.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Every replica's curve, replica by replica.
    pub curve: Vec<EpisodeRow>,
    /// The trained models of each replica, by kind name.
    pub models: Vec<BTreeMap<String, TdModel>>,
    /// Wall time of this call's episodes, seconds.
    pub wall_seconds: f64,
    /// Episodes this call ran (fewer than asked when resumed).
    pub episodes_run: u64,
}

/// Called after every episode, e.g. to move a progress bar. The no-op implementation is `()`.
pub trait TrainProgress {
    /// Training starts: `total` episodes to run now, `done` already in the checkpoint.
    fn start(&mut self, _total: u64, _done: u64) {}
    /// An episode has finished.
    fn episode(&mut self, _row: &EpisodeRow) {}
}

impl TrainProgress for () {}

/// The world seeds of `episodes` episodes started with `seed`, inclusive.
pub fn seed_range(seed: u64, episodes: u64) -> Option<[u64; 2]> {
    let first = TRAINING_SEED_BASE.checked_add(seed)?;
    let last = first.checked_add(episodes.checked_sub(1)?)?;
    Some([first, last])
}

/// A fingerprint of the training scenario: FNV-1a over its config's JSON.
///
/// The seed and the model paths are left out.
pub fn config_hash(s: &Scenario) -> u64 {
    let mut c = s.config.clone();
    c.seed = 0;
    for t in &mut c.team {
        t.model = None;
    }
    model::fnv1a(serde_json::to_string(&c).unwrap_or_default().as_bytes())
}

/// The TD kinds of a scenario with their team entry's starting model, by kind index.
fn td_kinds(base: &Scenario) -> Result<BTreeMap<usize, Option<TdModel>>, TrainError> {
    let start = model::load_team(base)?;
    let mut kinds = BTreeMap::new();
    for (t, entry) in base.config.team.iter().enumerate() {
        if entry.policy != PolicyKind::Td {
            continue;
        }
        let Some(kind) = base.agents.iter().find(|a| a.team == t).map(|a| a.kind) else {
            continue;
        };
        kinds.entry(kind).or_insert_with(|| start.get(t).cloned().flatten());
    }
    if kinds.is_empty() {
        return Err(TrainError::NoTd);
    }
    Ok(kinds)
}

/// What one episode hands back: its row and the learned weights per TD kind, in agent order.
struct EpisodeResult {
    row: EpisodeRow,
    learned: BTreeMap<usize, Vec<Vec<f64>>>,
}

/// One episode to run: its scenario and the team's models.
struct EpisodeJob {
    replica: u64,
    episode: u64,
    scenario: Arc<Scenario>,
    models: Vec<Option<TdModel>>,
}

/// Train the TD kinds of `base` as `opts` says.
///
/// Synchronous: the episodes run on the experiment pool's threads, each on its own runtime.
pub fn train(
    base: &Scenario,
    opts: &TrainOptions,
    progress: &mut dyn TrainProgress,
) -> Result<TrainOutcome, TrainError> {
    for (name, v) in [
        ("--episodes", opts.episodes),
        ("--batch", opts.batch),
        ("--replicas", opts.replicas),
        ("--jobs", opts.jobs as u64),
    ] {
        if v == 0 {
            return Err(TrainError::Zero(name));
        }
    }
    let total = opts
        .episodes
        .checked_mul(opts.replicas)
        .ok_or(TrainError::SeedOverflow(opts.seed))?;
    (opts.replicas - 1)
        .checked_mul(REPLICA_STRIDE)
        .and_then(|o| o.checked_add(opts.seed))
        .and_then(|last| seed_range(last, opts.episodes))
        .ok_or(TrainError::SeedOverflow(opts.seed))?;
    let kinds = td_kinds(base)?;
    let td = &base.config.td;
    let arch: BTreeMap<usize, Architecture> = kinds.keys().map(|&k| (k, Architecture::for_config(td))).collect();
    let hash = config_hash(base);
    let fresh = |seed: u64| -> ReplicaState {
        let weights = kinds
            .iter()
            .map(|(&k, start)| {
                let w = match (start, td.value) {
                    (Some(m), _) => m.weights.clone(),
                    (None, ValueKind::Linear) => PRIOR.to_vec(),
                    (None, ValueKind::Network) => fresh_network(seed, k, td.hidden as usize).params(),
                };
                (k, w)
            })
            .collect();
        ReplicaState {
            seed,
            done: 0,
            weights,
            curve: Vec::new(),
        }
    };
    let mut state = Checkpoint {
        config_hash: hash,
        seed: opts.seed,
        batch: opts.batch,
        arch: arch.clone(),
        replicas: (0..opts.replicas)
            .map(|r| fresh(opts.seed + r * REPLICA_STRIDE))
            .collect(),
    };
    if let (true, Some(path)) = (opts.resume, &opts.checkpoint) {
        if let Some(saved) = Checkpoint::load(path)? {
            let differs = |what: &str| TrainError::Checkpoint {
                path: path.clone(),
                message: format!("the checkpoint has another {what}; start without --resume or use its settings"),
            };
            if saved.config_hash != hash {
                return Err(differs("scenario"));
            }
            if saved.seed != opts.seed || saved.batch != opts.batch {
                return Err(differs("--seed or --batch"));
            }
            if saved.arch != arch {
                return Err(differs("architecture"));
            }
            if saved.replicas.len() as u64 != opts.replicas {
                return Err(differs("--replicas"));
            }
            // Decodable is not sound: every kind's weights must fit its architecture.
            let fits = saved.replicas.iter().all(|r| {
                r.weights.len() == arch.len()
                    && r.weights.iter().all(|(k, w)| {
                        arch.get(k).is_some_and(|a| a.params() == w.len()) && w.iter().all(|v| v.is_finite())
                    })
            });
            if !fits {
                return Err(TrainError::Checkpoint {
                    path: path.clone(),
                    message: "corrupt: weights that do not fit the architecture".into(),
                });
            }
            state = saved;
        }
    }
    let done: u64 = state.replicas.iter().map(|r| r.done.min(opts.episodes)).sum();
    progress.start(total.saturating_sub(done), done);
    let started = Instant::now();
    let mut episodes_run = 0;
    let mut failure = None;
    loop {
        let mut jobs = Vec::new();
        for (r, rep) in state.replicas.iter().enumerate() {
            let end = (rep.done + opts.batch).min(opts.episodes);
            for episode in rep.done..end {
                let mut s = base.clone();
                s.config.seed = TRAINING_SEED_BASE + rep.seed + episode;
                s.config.report.figures = false;
                let models = team_models(&s, &rep.weights, &arch);
                jobs.push(EpisodeJob {
                    replica: r as u64,
                    episode,
                    scenario: Arc::new(s),
                    models,
                });
            }
        }
        if jobs.is_empty() {
            break;
        }
        let mut results: Vec<Option<EpisodeResult>> = (0..jobs.len()).map(|_| None).collect();
        let run = |j: &EpisodeJob| -> Result<RunRecord, JobFailure> {
            runtime::block_on(tasks::run_with_models(j.scenario.clone(), &j.models, &mut ()))
                .and_then(std::convert::identity)
                .map_err(|e| JobFailure { message: e.to_string() })
        };
        let summarise = |record: &RunRecord| summarise(record, &kinds);
        pool::run_jobs_with(&jobs, opts.jobs, run, summarise, &mut (), |i, outcome| {
            match outcome {
                Ok(mut res) => {
                    res.row.replica = jobs[i].replica;
                    res.row.episode = jobs[i].episode;
                    progress.episode(&res.row);
                    results[i] = Some(res);
                }
                Err(e) => {
                    failure.get_or_insert(TrainError::Run {
                        replica: jobs[i].replica,
                        episode: jobs[i].episode,
                        message: e.message,
                    });
                }
            }
            Ok::<(), ()>(())
        })
        .ok();
        if let Some(e) = failure.take() {
            return Err(e);
        }
        episodes_run += jobs.len() as u64;
        for (r, rep) in state.replicas.iter_mut().enumerate() {
            let mine: Vec<EpisodeResult> = jobs
                .iter()
                .zip(results.iter_mut())
                .filter(|(j, _)| j.replica == r as u64)
                .filter_map(|(_, res)| res.take())
                .collect();
            if mine.is_empty() {
                continue;
            }
            for (kind, w) in rep.weights.iter_mut() {
                let all: Vec<&Vec<f64>> = mine
                    .iter()
                    .filter_map(|m| m.learned.get(kind))
                    .flatten()
                    .filter(|v| v.len() == w.len())
                    .collect();
                if all.is_empty() {
                    continue;
                }
                let n = all.len() as f64;
                for (i, wi) in w.iter_mut().enumerate() {
                    *wi = all.iter().map(|v| v[i]).sum::<f64>() / n;
                }
            }
            rep.done += mine.len() as u64;
            rep.curve.extend(mine.into_iter().map(|m| m.row));
        }
        if let Some(path) = &opts.checkpoint {
            state.save(path)?;
        }
    }
    let models = state
        .replicas
        .iter()
        .map(|rep| {
            rep.weights
                .iter()
                .map(|(&kind, w)| {
                    let name = base.kinds[kind].name.clone();
                    let start = kinds.get(&kind).cloned().flatten().map(|m| m.meta).unwrap_or_default();
                    let seeds = seed_range(rep.seed, rep.done.max(1)).unwrap_or([0, 0]);
                    let seeds = if start.episodes > 0 {
                        [start.seeds[0].min(seeds[0]), start.seeds[1].max(seeds[1])]
                    } else {
                        seeds
                    };
                    let meta = TrainingMeta {
                        episodes: start.episodes + rep.done,
                        seeds,
                        config_hash: hash,
                        train_seed: rep.seed,
                        batch: opts.batch,
                        command: opts.command.clone(),
                    };
                    let arch = arch.get(&kind).cloned().unwrap_or_else(|| Architecture::for_config(td));
                    (name.clone(), TdModel::new(&name, arch, w.clone(), meta))
                })
                .collect()
        })
        .collect();
    Ok(TrainOutcome {
        curve: state.replicas.iter().flat_map(|r| r.curve.iter().cloned()).collect(),
        models,
        wall_seconds: started.elapsed().as_secs_f64(),
        episodes_run,
    })
}

/// The team's models for one episode: every TD entry gets its kind's current weights.
fn team_models(
    s: &Scenario,
    weights: &BTreeMap<usize, Vec<f64>>,
    arch: &BTreeMap<usize, Architecture>,
) -> Vec<Option<TdModel>> {
    s.config
        .team
        .iter()
        .enumerate()
        .map(|(t, entry)| {
            if entry.policy != PolicyKind::Td {
                return None;
            }
            let kind = s.agents.iter().find(|a| a.team == t).map(|a| a.kind)?;
            let w = weights.get(&kind)?;
            Some(TdModel::new(
                &s.kinds[kind].name,
                arch.get(&kind)?.clone(),
                w.clone(),
                TrainingMeta::default(),
            ))
        })
        .collect()
}

/// An episode's row and its TD agents' learned weights.
fn summarise(record: &RunRecord, kinds: &BTreeMap<usize, Option<TdModel>>) -> EpisodeResult {
    let mut reward = 0.0;
    let mut learned: BTreeMap<usize, Vec<Vec<f64>>> = BTreeMap::new();
    for a in &record.scenario.agents {
        if a.policy != PolicyKind::Td || !kinds.contains_key(&a.kind) {
            continue;
        }
        let Some(l) = record
            .finals
            .get(a.id as usize)
            .and_then(|f| f.as_ref()?.learned.as_ref())
        else {
            continue;
        };
        reward += l.reward;
        learned.entry(a.kind).or_default().push(l.weights.clone());
    }
    let marked = record.marked_at.iter().filter(|m| m.is_some()).count() as u64;
    EpisodeResult {
        row: EpisodeRow {
            replica: 0,
            episode: 0,
            world_seed: record.scenario.config.seed,
            ticks: record.ticks,
            all_marked: record.ticks_to_mark_all().is_some(),
            reward,
            marked,
            targets: record.marked_at.len() as u64,
            false_marks: record.false_marks,
        },
        learned,
    }
}
