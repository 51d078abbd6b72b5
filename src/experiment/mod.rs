//! Experiments: many independent runs in parallel, summarised into tables and figures.
//!
//! An experiment is a [`plan::Plan`]: points (one scenario each, named by the labels that make it
//! differ — a policy, a team, a value of each sweep axis) times seeds. [`plan::execute`] runs the
//! plan's jobs on the [`pool`] (one small single-threaded runtime per run, `--jobs` at a time),
//! turning each [`RunRecord`](crate::runtime::RunRecord) into a [`metrics::RunMetrics`] row that
//! [`store`] appends to `runs.csv` as soon as the run finishes, so an interrupted experiment
//! resumes where it stopped. [`summary`] aggregates rows per point (medians, percentiles, the map
//! error over time, the scaling fit) with the helpers of [`stats`], and [`outputs`] writes the
//! aggregates every experiment shares.
//!
//! Two commands sit on top:
//!
//! - [`compare`]: every policy (and, optionally, homogeneous teams) on the same held-out seeds:
//!   `compare.md`, `compare.csv`, `runs.csv` and a box plot.
//! - [`sweep`]: the cartesian product of axes from a sweep file, resumable, with per-point
//!   aggregates, timelines and scaling plots (a power law fitted on log–log axes, with a 95%
//!   confidence interval on the exponent).
//!
//! Files import only those listed before them here, never this one: [`error`] and [`stats`];
//! [`metrics`], [`store`] and [`pool`]; [`summary`]; [`plan`]; [`outputs`]; then [`compare`] and
//! [`sweep`].
//!
//! Every result depends only on its scenario and seed: runs share nothing, and the files are
//! written in plan order (point, then seed), never in completion order.

pub mod compare;
pub mod error;
pub mod metrics;
pub mod outputs;
pub mod plan;
pub mod pool;
pub mod stats;
pub mod store;
pub mod summary;
pub mod sweep;

use std::process::ExitCode;

pub use error::ExperimentError;
pub use pool::default_jobs;

/// The first world seed that training uses (`hetsearch train`; defined with the models).
///
/// Evaluation seeds (`--seed-base`, default 1) are expected to stay below it, so that held-out
/// seeds and training seeds are disjoint.
pub use crate::model::TRAINING_SEED_BASE;

/// `hetsearch compare`: run the comparison, print its table; errors as one line and an exit code.
pub fn compare_main(args: &compare::CompareArgs) -> ExitCode {
    let result = compare::CompareSpec::from_args(args).and_then(|spec| {
        let report = compare::run(&spec, args.quiet, &mut say)?;
        say(&format!("\n{}", report.table));
        say(&format!("report: {}", spec.out.join("compare.md").display()));
        if report.failed > 0 {
            return Err(ExperimentError::RunsFailed {
                failed: report.failed,
                total: report.ran,
            });
        }
        Ok(())
    });
    finish(result)
}

/// `hetsearch sweep`: run or resume the sweep, print the fits; errors as one line and a code.
pub fn sweep_main(args: &sweep::SweepArgs) -> ExitCode {
    let result = sweep::SweepSpec::load(&args.sweep).and_then(|spec| {
        if args.jobs == Some(0) {
            return Err(ExperimentError::config("command line", "--jobs", "at least 1"));
        }
        let out = args.out.clone().unwrap_or_else(|| spec.default_out());
        let jobs = args.jobs.unwrap_or_else(default_jobs);
        sweep::run(&spec, &out, jobs, args.restart, args.quiet, &mut say).map(|_| ())
    });
    finish(result)
}

fn finish(result: Result<(), ExperimentError>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

/// Print a line on standard output; a closed pipe (`| head`) is not an error worth a panic.
fn say(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stdout(), "{line}");
}
