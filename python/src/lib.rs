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

use hetsearch::experiment::compare::{self, CompareArgs};
use hetsearch::model::load_scenario;
use hetsearch::runtime::{self, tasks};
use hetsearch::Results;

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

/// The extension module.
#[pymodule]
fn _hetsearch(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run_json, m)?)?;
    m.add_function(wrap_pyfunction!(compare_table, m)?)?;
    Ok(())
}
