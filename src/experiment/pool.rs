//! The job pool: independent runs in parallel, at most `workers` at a time.
//!
//! [`run_jobs`] starts `workers` OS threads that take jobs in plan order from a shared counter.
//! Each job runs in tasks mode on its own single-threaded runtime ([`runtime::block_on`]), built
//! for that run and dropped after it, so runs share no state and a run's result depends only on
//! its scenario and seed — never on which thread ran it or what ran beside it. The worker turns
//! the [`RunRecord`] into the caller's summary (so that the large record never crosses threads)
//! and sends it to the calling thread, which hands each result to a callback as it arrives (in
//! completion order; callers sort by job index). A run that fails or panics is a
//! [`JobFailure`], not a crash of the pool.
//!
//! [`PoolProgress`] is how the pool reports; `()` reports nothing, [`Bar`] draws an indicatif
//! progress bar with the elapsed time and an ETA.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

use crate::config::Scenario;
use crate::runtime::{self, tasks, RunRecord};

/// Why a job produced no result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobFailure {
    /// What went wrong: the run's error, or the panic message.
    pub message: String,
}

/// Progress reports of the pool. The no-op implementation is `()`.
pub trait PoolProgress {
    /// `total` jobs are about to run.
    fn start(&mut self, _total: usize) {}
    /// One job finished (or failed).
    fn done(&mut self, _failed: bool) {}
    /// A line for the user (e.g. a failure), printed without breaking the bar.
    fn note(&mut self, _line: &str) {}
    /// Every job has finished.
    fn finish(&mut self) {}
}

impl PoolProgress for () {}

/// An indicatif progress bar on standard error: runs done of total, failures, elapsed and ETA.
///
/// Hidden when standard error is not a terminal.
#[derive(Debug)]
pub struct Bar {
    bar: indicatif::ProgressBar,
    failed: usize,
}

impl Bar {
    /// A bar, or a hidden one if `quiet`.
    pub fn new(quiet: bool) -> Bar {
        let bar = if quiet {
            indicatif::ProgressBar::hidden()
        } else {
            let b = indicatif::ProgressBar::new(0);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} {pos}/{len} runs {wide_bar} {msg} [{elapsed_precise}, ETA {eta_precise}]",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        };
        Bar { bar, failed: 0 }
    }
}

impl PoolProgress for Bar {
    fn start(&mut self, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.reset_eta();
        // Runs can take minutes each: keep the spinner and the clock moving between them.
        self.bar.enable_steady_tick(std::time::Duration::from_millis(200));
    }

    fn done(&mut self, failed: bool) {
        if failed {
            self.failed += 1;
            self.bar.set_message(format!("{} failed", self.failed));
        }
        self.bar.inc(1);
    }

    fn note(&mut self, line: &str) {
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    fn finish(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// The default number of parallel runs: one per core.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Run one scenario to the end in tasks mode on a fresh single-threaded runtime.
///
/// The runtime is [`runtime::block_on`]'s, built for this run and dropped after it.
pub fn run_one(scenario: Arc<Scenario>) -> Result<RunRecord, JobFailure> {
    runtime::block_on(tasks::run(scenario, &mut ()))
        .and_then(std::convert::identity)
        .map_err(|e| JobFailure { message: e.to_string() })
}

/// Run every scenario of `jobs`, at most `workers` at a time (at least 1).
///
/// Each record is summarised with `summarise` on the worker, and `on_done(index, result)` is
/// called on this thread as each job ends. Returns when every job has ended or `on_done`
/// returned an error (the jobs still running are then finished and discarded).
pub fn run_jobs<T, E, S, D>(
    jobs: &[Arc<Scenario>],
    workers: usize,
    summarise: S,
    progress: &mut dyn PoolProgress,
    on_done: D,
) -> Result<(), E>
where
    T: Send,
    S: Fn(&RunRecord) -> T + Sync,
    D: FnMut(usize, Result<T, JobFailure>) -> Result<(), E>,
{
    run_jobs_with(
        jobs,
        workers,
        |s: &Arc<Scenario>| run_one(s.clone()),
        summarise,
        progress,
        on_done,
    )
}

/// [`run_jobs`] over any jobs, each run by `run` (training runs its episodes with models in
/// memory).
pub fn run_jobs_with<J, T, E, R, S, D>(
    jobs: &[J],
    workers: usize,
    run: R,
    summarise: S,
    progress: &mut dyn PoolProgress,
    mut on_done: D,
) -> Result<(), E>
where
    J: Sync,
    T: Send,
    R: Fn(&J) -> Result<RunRecord, JobFailure> + Sync,
    S: Fn(&RunRecord) -> T + Sync,
    D: FnMut(usize, Result<T, JobFailure>) -> Result<(), E>,
{
    progress.start(jobs.len());
    if jobs.is_empty() {
        progress.finish();
        return Ok(());
    }
    let next = AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<(usize, Result<T, JobFailure>)>();
    let result = std::thread::scope(|scope| {
        for _ in 0..workers.clamp(1, jobs.len()) {
            let tx = tx.clone();
            let (next, stop, summarise, run) = (&next, &stop, &summarise, &run);
            scope.spawn(move || loop {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(i) else { break };
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run(job).map(|record| summarise(&record))
                }))
                .unwrap_or_else(|panic| {
                    let message = panic
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "unknown panic".to_string());
                    Err(JobFailure {
                        message: format!("panicked: {message}"),
                    })
                });
                if tx.send((i, outcome)).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for (i, outcome) in rx.iter() {
            progress.done(outcome.is_err());
            if let Err(e) = on_done(i, outcome) {
                stop.store(true, Ordering::Relaxed);
                return Err(e);
            }
        }
        Ok(())
    });
    progress.finish();
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(seed: u64) -> Arc<Scenario> {
        let set: Vec<String> = [
            "world.width=16",
            "world.height=16",
            "world.targets=2",
            "max_ticks=60",
            "team[0].count=1",
            "team[1].count=1",
            "report.figures=false",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([format!("seed={seed}")])
        .collect();
        Arc::new(Scenario::default_with(&set).expect("valid"))
    }

    /// Ticks, marking ticks and the common map's hash.
    type Digest = (u64, Vec<Option<u64>>, u64);

    /// The same jobs give the same summaries with one worker and with three.
    #[test]
    fn results_do_not_depend_on_the_number_of_workers() {
        let jobs: Vec<Arc<Scenario>> = (1..=5).map(tiny).collect();
        let collect = |workers: usize| {
            let mut out: Vec<Option<Digest>> = vec![None; jobs.len()];
            run_jobs::<_, (), _, _>(
                &jobs,
                workers,
                |r| (r.ticks, r.marked_at.clone(), r.common.field_hash()),
                &mut (),
                |i, res| {
                    out[i] = res.ok();
                    Ok(())
                },
            )
            .expect("pool");
            out
        };
        let one = collect(1);
        assert!(one.iter().all(Option::is_some));
        assert_eq!(one, collect(3));
    }

    #[test]
    fn a_panicking_summary_is_a_failure_not_a_crash() {
        let jobs = vec![tiny(1), tiny(2)];
        let mut failures = Vec::new();
        run_jobs::<(), (), _, _>(
            &jobs,
            2,
            |r| {
                if r.scenario.config.seed == 2 {
                    panic!("boom");
                }
            },
            &mut (),
            |i, res| {
                if let Err(e) = res {
                    failures.push((i, e.message));
                }
                Ok(())
            },
        )
        .expect("pool");
        assert_eq!(failures, vec![(1, "panicked: boom".to_string())]);
    }
}
