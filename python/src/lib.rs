//! The Python module `hetsearch._hetsearch`: runs and comparisons, as the CLI makes them.
//!
//! Every function takes its overrides as `KEY=VALUE` strings exactly as `--set` takes them (the
//! Python package turns a dict into those). A scenario that cannot be used raises `ValueError`
//! with the CLI's one-line message (`default scenario: comms.loss: 1.5 is out of range; allowed
//! 0..=1`); a run that fails raises `RuntimeError`. Results come back as JSON text, parsed by the
//! package, so that what Python sees is byte for byte `results.json`.

use std::path::PathBuf;
use std::sync::Arc;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use hetsearch::experiment::compare::{self, CompareArgs};
use hetsearch::model::load_scenario;
use hetsearch::policy::observation::ObsLayout;
use hetsearch::runtime::episode::{Episode, EpisodeError};
use hetsearch::runtime::{self, tasks};
use hetsearch::{Move, Results};

/// Load a scenario as `hetsearch run` does; a bad one is a `ValueError` with the CLI's message.
fn scenario(config: Option<PathBuf>, set: Vec<String>) -> PyResult<hetsearch::Scenario> {
    load_scenario(config.as_deref(), &set).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Run a scenario to the end in tasks mode and return its `results.json` as JSON text.
///
/// `seed` replaces the scenario's seed when given. The run writes no files. The GIL is released
/// while it runs.
#[pyfunction]
#[pyo3(signature = (config=None, set=Vec::new(), seed=None))]
fn run_json(py: Python<'_>, config: Option<PathBuf>, set: Vec<String>, seed: Option<u64>) -> PyResult<String> {
    let mut set = set;
    if let Some(s) = seed {
        set.push(format!("seed={s}"));
    }
    let s = scenario(config, set)?;
    let record = py
        .allow_threads(|| runtime::block_on(tasks::run(Arc::new(s), &mut ())))
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    serde_json::to_string(&Results::from_record(&record)).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Compare policies on held-out seeds as `hetsearch compare` does, writing its files into `out`;
/// returns the markdown table.
///
/// A bad option or scenario is a `ValueError` with the CLI's message; runs that failed are a
/// `RuntimeError` naming how many.
#[pyfunction]
#[pyo3(signature = (out, config=None, policies=Vec::new(), seeds=10, seed_base=1, teams=vec!["mixed".to_string()], budgets=vec![25, 50, 100, 200], set=Vec::new(), jobs=None))]
#[allow(clippy::too_many_arguments)]
fn compare_table(
    py: Python<'_>,
    out: PathBuf,
    config: Option<PathBuf>,
    policies: Vec<String>,
    seeds: u64,
    seed_base: u64,
    teams: Vec<String>,
    budgets: Vec<u64>,
    set: Vec<String>,
    jobs: Option<usize>,
) -> PyResult<String> {
    let args = CompareArgs {
        config,
        policies,
        seeds,
        seed_base,
        teams,
        budgets,
        out: Some(out),
        jobs,
        set,
        quiet: true,
    };
    let spec = compare::CompareSpec::from_args(&args).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let report = py
        .allow_threads(|| compare::run(&spec, true, &mut |_| {}))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    if report.failed > 0 {
        return Err(PyRuntimeError::new_err(format!(
            "{} of {} runs failed",
            report.failed, report.ran
        )));
    }
    Ok(report.table)
}

/// The observation's layout with a window of `side` cells; a bad side is a `ValueError`.
fn layout(s: &hetsearch::Scenario, side: usize) -> PyResult<ObsLayout> {
    ObsLayout::new(s, side).ok_or_else(|| PyValueError::new_err(format!("window: {side} is not an odd number of cells in 3..=255")))
}

/// An episode's error as Python's: bad moves are a `ValueError`, the rest a `RuntimeError`.
fn episode_error(e: EpisodeError) -> PyErr {
    match e {
        EpisodeError::Moves(_) | EpisodeError::UnknownAgent(..) => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// One episode of a scenario with some agents piloted from Python: the core of
/// `hetsearch.parallel_env`.
///
/// Piloted agents are given by team id; index `i` below is the `i`-th of them in id order. Moves
/// are indices into the nine moves (0 stays; see `hetsearch.MOVES`).
#[pyclass(unsendable)]
struct RawEpisode {
    inner: Episode,
}

#[pymethods]
impl RawEpisode {
    /// Load the scenario as `hetsearch run` does (a bad one is a `ValueError` with the CLI's
    /// message), start it, and run it to the piloted agents' first decision point.
    #[new]
    #[pyo3(signature = (config, set, controlled, side))]
    fn new(py: Python<'_>, config: Option<PathBuf>, set: Vec<String>, controlled: Vec<u32>, side: usize) -> PyResult<Self> {
        let s = scenario(config, set)?;
        let layout = layout(&s, side)?;
        let inner = py
            .allow_threads(|| Episode::start(s, &controlled, layout))
            .map_err(episode_error)?;
        Ok(RawEpisode { inner })
    }

    /// What an environment of the scenario is fixed to: `(team, seed, side, channel names,
    /// channel upper bounds, vector length)`, the team as `(id, kind name)` by id.
    #[staticmethod]
    #[pyo3(signature = (config, set, side))]
    #[allow(clippy::type_complexity)]
    fn describe(
        config: Option<PathBuf>,
        set: Vec<String>,
        side: usize,
    ) -> PyResult<(Vec<(u32, String)>, u64, usize, Vec<&'static str>, Vec<f32>, usize)> {
        let s = scenario(config, set)?;
        let l = layout(&s, side)?;
        Ok((
            s.agents.iter().map(|a| (a.id, s.kinds[a.kind].name.clone())).collect(),
            s.config.seed,
            l.side,
            l.channels.iter().map(|c| c.name()).collect(),
            l.channels.iter().map(|c| c.high(s.team_size())).collect(),
            l.vector_len(),
        ))
    }

    /// The piloted agents' windows, `(piloted, channels, side, side)` float32, as bytes.
    ///
    /// They are written once into a fresh `bytes` object, which numpy views without a copy.
    fn windows<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let n = self.inner.layout().window_len();
        self.pack(py, n, |s| &s.window)
    }

    /// The piloted agents' vectors, `(piloted, length)` float32, as bytes.
    fn vectors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let n = self.inner.layout().vector_len();
        self.pack(py, n, |s| &s.vector)
    }

    /// Per piloted agent: `(tick, reward, deciding, lost, traffic)`, traffic a dict of `sent`,
    /// `delivered`, `fused` and `dropped` (cause to count).
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Vec<(u64, f64, bool, bool, Bound<'py, PyDict>)>> {
        let mut out = Vec::new();
        for i in 0..self.inner.controlled().len() {
            let latest = self.inner.latest(i);
            let traffic = PyDict::new(py);
            let dropped = PyDict::new(py);
            if let Some(s) = latest {
                traffic.set_item("sent", s.traffic.sent)?;
                traffic.set_item("delivered", s.traffic.delivered)?;
                traffic.set_item("fused", s.traffic.fused)?;
                for (cause, n) in &s.traffic.dropped {
                    dropped.set_item(cause, n)?;
                }
            }
            traffic.set_item("dropped", dropped)?;
            out.push((
                latest.map_or(0, |s| s.tick),
                latest.map_or(0.0, |s| s.reward),
                self.inner.deciding(i),
                self.inner.is_lost(i),
                traffic,
            ));
        }
        Ok(out)
    }

    /// Give each deciding piloted agent its move (`None` for one not deciding) and run to the next
    /// decision point or the end. Moves that do not fit raise `ValueError` and change nothing.
    fn step(&mut self, py: Python<'_>, moves: Vec<Option<usize>>) -> PyResult<()> {
        let mut mv = Vec::with_capacity(moves.len());
        for m in moves {
            mv.push(match m {
                None => None,
                Some(k) => Some(*Move::ALL.get(k).ok_or_else(|| {
                    PyValueError::new_err(format!("move {k} is out of range; allowed 0..=8"))
                })?),
            });
        }
        py.allow_threads(|| self.inner.step(&mv)).map_err(episode_error)
    }

    /// The move each deciding piloted agent's own configured policy would choose now, as an
    /// index (`None` for one not deciding).
    fn suggest(&mut self, py: Python<'_>) -> PyResult<Vec<Option<usize>>> {
        let moves = py.allow_threads(|| self.inner.suggest()).map_err(episode_error)?;
        Ok(moves
            .into_iter()
            .map(|m| m.and_then(|m| Move::ALL.iter().position(|&x| x == m)))
            .collect())
    }

    /// Whether the run has ended, and whether every target was marked.
    fn ended(&self) -> (bool, bool) {
        match self.inner.record() {
            None => (false, false),
            Some(r) => (true, r.marked_at.iter().all(|m| m.is_some())),
        }
    }

    /// The run's `results.json` as JSON text, once it has ended.
    fn results_json(&self) -> PyResult<Option<String>> {
        self.inner
            .record()
            .map(|r| serde_json::to_string(&Results::from_record(r)).map_err(|e| PyRuntimeError::new_err(e.to_string())))
            .transpose()
    }

    /// The ground-truth figure so far: `(height, width, RGB bytes)`.
    fn render<'py>(&self, py: Python<'py>) -> PyResult<(u32, u32, Bound<'py, PyBytes>)> {
        let (w, h, px) = hetsearch::report::ground_truth_pixels(self.inner.scenario(), &self.inner.tracks())
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok((h, w, PyBytes::new(py, &px)))
    }
}

impl RawEpisode {
    /// Every piloted agent's `n` floats from `part` of its latest decision point (zeros before
    /// one), written straight into one `bytes` object.
    fn pack<'py>(
        &self,
        py: Python<'py>,
        n: usize,
        part: impl Fn(&hetsearch::runtime::episode::AgentStep) -> &Vec<f32>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let k = self.inner.controlled().len();
        PyBytes::new_with(py, k * n * 4, |buf| {
            for (i, chunk) in buf.chunks_exact_mut(n * 4).enumerate() {
                match self.inner.latest(i).map(&part) {
                    Some(v) if v.len() == n => {
                        for (b, x) in chunk.chunks_exact_mut(4).zip(v) {
                            b.copy_from_slice(&x.to_ne_bytes());
                        }
                    }
                    _ => chunk.fill(0),
                }
            }
            Ok(())
        })
    }
}

/// The extension module.
#[pymodule]
fn _hetsearch(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RawEpisode>()?;
    m.add_function(wrap_pyfunction!(run_json, m)?)?;
    m.add_function(wrap_pyfunction!(compare_table, m)?)?;
    Ok(())
}
