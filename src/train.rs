//! Training TD models: episodes of real runs on fresh worlds, weights carried across episodes.
//!
//! [`train`] runs a scenario `episodes` times in tasks mode ([`crate::runtime::tasks::run_with_models`]),
//! each episode on a freshly generated world whose seed is drawn from the training range
//! `TRAINING_SEED_BASE + seed + episode` ([`crate::model::TRAINING_SEED_BASE`] = 1,000,000, so
//! that evaluation seeds, from 1 upward, never overlap). Every TD agent learns online during the
//! episode and reports its final weights ([`crate::policy::Learned`]); the weights of a kind's
//! agents are averaged (in agent order) and seed every agent of that kind in the next episode.
//! [`write_outputs`] saves one [`TdModel`] per kind and the learning curve (CSV and PNG).
//! The same scenario and seed give byte-identical models.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::config::{PolicyKind, Scenario};
use crate::figures::{self, Series};
use crate::model::{self, TdModel, TrainingMeta, FEATURES, TRAINING_SEED_BASE};
use crate::policy::td::PRIOR;
use crate::runtime::{tasks, RunError};

/// Errors of a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// No team entry uses the TD policy.
    #[error("no team entry has policy = \"td\"; nothing to train")]
    NoTd,
    /// No episodes asked for.
    #[error("--episodes must be at least 1")]
    NoEpisodes,
    /// The seed range would overflow.
    #[error("--seed {0} is too large: the training seeds would overflow")]
    SeedOverflow(u64),
    /// An episode's run failed.
    #[error("episode {episode}: {source}")]
    Run {
        /// The failed episode (0-based).
        episode: u64,
        /// Why.
        #[source]
        source: RunError,
    },
    /// A model could not be written.
    #[error(transparent)]
    Model(#[from] model::ModelError),
    /// A team entry's starting model file cannot be used.
    #[error(transparent)]
    TeamModel(#[from] model::TeamModelError),
    /// The learning curve could not be written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// One episode of the learning curve; serialised, it is a line of `learning_curve.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeRow {
    /// Episode number, from 0.
    pub episode: u64,
    /// The episode's world seed.
    pub world_seed: u64,
    /// Ticks the run lasted: to mark every target, or `max_ticks`.
    pub ticks: u64,
    /// Whether every target was marked.
    pub all_marked: bool,
    /// Total reward of the TD agents in the episode (six decimals in the CSV).
    #[serde(serialize_with = "six_decimals")]
    pub reward: f64,
    /// Targets marked.
    #[serde(rename = "targets_marked")]
    pub marked: usize,
    /// Targets in the world.
    pub targets: usize,
}

/// Serialise a number with six decimals.
fn six_decimals<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{v:.6}"))
}

/// What a training run produced.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The learning curve.
    pub curve: Vec<EpisodeRow>,
    /// The trained model of each TD kind, by kind name.
    pub models: BTreeMap<String, TdModel>,
    /// Wall time of all episodes, seconds.
    pub wall_seconds: f64,
}

/// Called after every episode, e.g. to move a progress bar. The no-op implementation is `()`.
pub trait TrainProgress {
    /// Episode `row.episode` has finished.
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

/// Train the TD kinds of `base` for `episodes` episodes from training seed `seed`.
///
/// An async fn: its episodes run on the caller's runtime (the binary's, or one from
/// [`crate::runtime::block_on`]). Starts from the scenario's models where it has them, else from
/// the hand prior.
pub async fn train(
    base: &Scenario,
    episodes: u64,
    seed: u64,
    progress: &mut dyn TrainProgress,
) -> Result<TrainOutcome, TrainError> {
    if episodes == 0 {
        return Err(TrainError::NoEpisodes);
    }
    let seeds = seed_range(seed, episodes).ok_or(TrainError::SeedOverflow(seed))?;
    // Per TD kind (by index): current weights, and the metadata they started from.
    let mut weights: BTreeMap<usize, (Vec<f64>, TrainingMeta)> = BTreeMap::new();
    let start_models = model::load_team(base)?;
    for (t, entry) in base.config.team.iter().enumerate() {
        if entry.policy != PolicyKind::Td {
            continue;
        }
        let Some(kind) = base.agents.iter().find(|a| a.team == t).map(|a| a.kind) else {
            continue;
        };
        let start = start_models.get(t).and_then(Option::as_ref);
        weights.entry(kind).or_insert_with(|| match start {
            Some(m) => (m.weights.clone(), m.meta.clone()),
            None => (PRIOR.to_vec(), TrainingMeta::default()),
        });
    }
    if weights.is_empty() {
        return Err(TrainError::NoTd);
    }
    let hash = config_hash(base);
    let started = Instant::now();
    let mut curve = Vec::new();
    for episode in 0..episodes {
        let world_seed = seeds[0] + episode;
        let mut s = base.clone();
        s.config.seed = world_seed;
        s.config.report.figures = false;
        let models: Vec<Option<TdModel>> = s
            .config
            .team
            .iter()
            .enumerate()
            .map(|(t, entry)| {
                let kind = s.agents.iter().find(|a| a.team == t).map(|a| a.kind)?;
                let (w, _) = weights.get(&kind).filter(|_| entry.policy == PolicyKind::Td)?;
                Some(TdModel::new(&s.kinds[kind].name, w.clone(), TrainingMeta::default()))
            })
            .collect();
        let record = tasks::run_with_models(Arc::new(s), &models, &mut ())
            .await
            .map_err(|source| TrainError::Run { episode, source })?;
        let mut reward = 0.0;
        for (kind, (w, _)) in weights.iter_mut() {
            let learned: Vec<&Vec<f64>> = record
                .scenario
                .agents
                .iter()
                .filter(|a| a.kind == *kind && a.policy == PolicyKind::Td)
                .filter_map(|a| record.finals.get(a.id as usize)?.as_ref()?.learned.as_ref())
                .inspect(|l| reward += l.reward)
                .map(|l| &l.weights)
                .filter(|v| v.len() == FEATURES)
                .collect();
            if learned.is_empty() {
                continue;
            }
            let n = learned.len() as f64;
            for (i, wi) in w.iter_mut().enumerate() {
                *wi = learned.iter().map(|v| v[i]).sum::<f64>() / n;
            }
        }
        let marked = record.marked_at.iter().filter(|m| m.is_some()).count();
        let row = EpisodeRow {
            episode,
            world_seed,
            ticks: record.ticks,
            all_marked: record.ticks_to_mark_all().is_some(),
            reward,
            marked,
            targets: record.marked_at.len(),
        };
        progress.episode(&row);
        curve.push(row);
    }
    let models = weights
        .into_iter()
        .map(|(kind, (w, start))| {
            let name = base.kinds[kind].name.clone();
            let seeds = if start.episodes > 0 {
                [start.seeds[0].min(seeds[0]), start.seeds[1].max(seeds[1])]
            } else {
                seeds
            };
            let meta = TrainingMeta {
                episodes: start.episodes + episodes,
                seeds,
                config_hash: hash,
                train_seed: seed,
            };
            (name.clone(), TdModel::new(&name, w, meta))
        })
        .collect();
    Ok(TrainOutcome {
        curve,
        models,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

/// Write `<kind>.bin` for every model, `learning_curve.csv` and `learning_curve.png` into `out`.
///
/// Returns the files written.
pub fn write_outputs(out: &Path, outcome: &TrainOutcome) -> Result<Vec<PathBuf>, TrainError> {
    let io = |path: &Path, e: &dyn std::fmt::Display| TrainError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| io(out, &e))?;
    let mut files = Vec::new();
    for (kind, m) in &outcome.models {
        let path = out.join(format!("{kind}.bin"));
        model::save(&path, m)?;
        files.push(path);
    }
    let curve = out.join("learning_curve.csv");
    let mut writer = csv::Writer::from_path(&curve).map_err(|e| io(&curve, &e))?;
    for r in &outcome.curve {
        writer.serialize(r).map_err(|e| io(&curve, &e))?;
    }
    writer.flush().map_err(|e| io(&curve, &e))?;
    files.push(curve);
    let png = out.join("learning_curve.png");
    let ticks: Vec<(f64, f64)> = outcome
        .curve
        .iter()
        .map(|r| (r.episode as f64, r.ticks as f64))
        .collect();
    let window = 10usize;
    let mean: Vec<(f64, f64)> = (0..ticks.len())
        .map(|i| {
            let lo = i.saturating_sub(window - 1);
            let span = &ticks[lo..=i];
            (ticks[i].0, span.iter().map(|p| p.1).sum::<f64>() / span.len() as f64)
        })
        .collect();
    figures::line_chart(
        &png,
        "TD training: ticks to mark every target (or max_ticks) per episode",
        "episode",
        "ticks",
        &[
            Series {
                label: "episode".into(),
                color: figures::category_color(0),
                points: &ticks,
                band: &[],
            },
            Series {
                label: format!("mean of last {window}"),
                color: figures::category_color(1),
                points: &mean,
                band: &[],
            },
        ],
        false,
    )
    .map_err(|e| io(&png, &e))?;
    files.push(png);
    Ok(files)
}
