//! A plan — points times seeds — and its execution into `runs.csv` and `samples.csv`.
//!
//! A [`Point`] is one scenario of an experiment, named by its labels (`team = uav`,
//! `policy = greedy`, `grid = 64`, ...); a [`Plan`] holds the points, the seeds and, for every
//! (point, seed), the validated scenario and its hash. [`execute`] runs what `runs.csv` does not
//! hold yet on the [`super::pool`], appends each finished run's row as it ends, and finally
//! rewrites both files in plan order. On a second invocation the runs already in `runs.csv` are
//! kept — provided their scenario hash matches the plan's; a row written for another scenario
//! is refused ([`ExperimentError::Stale`]), because mixing them would corrupt every aggregate.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::error::ExperimentError;
use super::metrics::{metric_columns, RunMetrics, Sample, SAMPLE_COLUMNS};
use super::pool::{self, PoolProgress};
use super::store::{self, Appender, Record};
use super::summary::{PointStats, FIT_COLUMNS, TIMELINE_COLUMNS};
use crate::config::Scenario;

/// One scenario of an experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Unique, file-name safe id, e.g. `mixed-greedy` or `agents-2+2_grid-64`.
    pub id: String,
    /// Label values, one per [`Plan::label_names`] entry.
    pub labels: Vec<String>,
}

/// One run of the plan.
#[derive(Debug, Clone)]
pub struct Job {
    /// Index into [`Plan::points`].
    pub point: usize,
    /// The world seed.
    pub seed: u64,
    /// The validated scenario, in tasks mode on one thread, figures off.
    pub scenario: Arc<Scenario>,
    /// Hash of the scenario (hex), to detect a changed experiment on resume.
    pub hash: String,
}

/// Points times seeds, every job validated.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Names of the label columns (e.g. `team`, `policy`; or the sweep's axes).
    pub label_names: Vec<String>,
    /// The points, in plan order.
    pub points: Vec<Point>,
    /// The seeds, in order.
    pub seeds: Vec<u64>,
    /// Tick budgets at which targets marked and map error are read.
    pub budgets: Vec<u64>,
    /// Every (point, seed), point-major.
    pub jobs: Vec<Job>,
}

/// Overrides that every experiment run gets: tasks mode on one thread, and no per-run figures.
///
/// One thread because the pool gives each run its own single-threaded runtime.
pub const RUN_OVERRIDES: [&str; 3] = ["runtime.mode=\"tasks\"", "runtime.threads=1", "report.figures=false"];

impl Plan {
    /// Build the plan, `scenario(point, seed)` giving each job's validated scenario.
    ///
    /// The closure's errors are returned as they are.
    pub fn new(
        label_names: Vec<String>,
        points: Vec<Point>,
        seeds: Vec<u64>,
        budgets: Vec<u64>,
        mut scenario: impl FnMut(usize, u64) -> Result<Scenario, ExperimentError>,
    ) -> Result<Plan, ExperimentError> {
        let mut jobs = Vec::with_capacity(points.len() * seeds.len());
        for p in 0..points.len() {
            for &seed in &seeds {
                let s = scenario(p, seed)?;
                let hash = scenario_hash(&s);
                jobs.push(Job {
                    point: p,
                    seed,
                    scenario: Arc::new(s),
                    hash,
                });
            }
        }
        Ok(Plan {
            label_names,
            points,
            seeds,
            budgets,
            jobs,
        })
    }

    /// The label columns' names in CSV headers.
    ///
    /// A column is the label's name, or `axis.<name>` where the name is also one of the
    /// experiment's own columns (an axis over `max_ticks`, say).
    pub fn label_columns(&self) -> Vec<String> {
        let mut reserved: Vec<String> = ["point", "seed", "config_hash", "group"].map(String::from).to_vec();
        reserved.extend(metric_columns(&self.budgets));
        reserved.extend(PointStats::columns(&self.budgets));
        reserved.extend(TIMELINE_COLUMNS.iter().map(|s| s.to_string()));
        reserved.extend(FIT_COLUMNS.iter().map(|s| s.to_string()));
        self.label_names
            .iter()
            .map(|n| {
                if reserved.contains(n) {
                    format!("axis.{n}")
                } else {
                    n.clone()
                }
            })
            .collect()
    }

    /// The header of `runs.csv`.
    pub fn runs_header(&self) -> Vec<String> {
        let mut h = vec!["point".to_string(), "seed".to_string(), "config_hash".to_string()];
        h.extend(self.label_columns());
        h.extend(metric_columns(&self.budgets));
        h
    }

    /// The header of `samples.csv`.
    pub fn samples_header(&self) -> Vec<String> {
        let mut h = vec!["point".to_string(), "seed".to_string()];
        h.extend(SAMPLE_COLUMNS.iter().map(|s| s.to_string()));
        h
    }

    /// A job's record in `runs.csv`.
    fn run_record(&self, job: &Job, m: &RunMetrics) -> Record {
        let p = &self.points[job.point];
        let mut f = vec![p.id.clone(), job.seed.to_string(), job.hash.clone()];
        f.extend(p.labels.iter().cloned());
        f.extend(m.fields());
        f
    }

    /// A job's records in `samples.csv`, one per sample.
    fn sample_records(&self, job: &Job, samples: &[Sample]) -> Vec<Record> {
        let id = &self.points[job.point].id;
        samples
            .iter()
            .map(|s| {
                let mut f = vec![id.clone(), job.seed.to_string()];
                f.extend(s.fields());
                f
            })
            .collect()
    }
}

/// A stable hash of a validated scenario (FNV-1a over its JSON form), as 16 hex digits.
pub fn scenario_hash(s: &Scenario) -> String {
    let bytes = serde_json::to_vec(s).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// How to execute a plan.
#[derive(Debug, Clone)]
pub struct ExecOptions {
    /// The output folder.
    pub out: PathBuf,
    /// Runs at a time.
    pub jobs: usize,
    /// Keep the runs already in `runs.csv` (a sweep) or start afresh (a comparison).
    pub resume: bool,
}

/// One finished run: its metrics and samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// The run's metrics.
    pub metrics: RunMetrics,
    /// Its map-error timeline.
    pub samples: Vec<Sample>,
}

/// What [`execute`] did, and every run's result.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Per job index (see [`Plan::jobs`]), its result; missing for failed runs.
    pub results: BTreeMap<usize, RunResult>,
    /// Runs found done in `runs.csv`.
    pub reused: usize,
    /// Runs run now (including failed ones).
    pub ran: usize,
    /// Failures: job index and message.
    pub failures: Vec<(usize, String)>,
}

/// Run the plan's missing jobs, appending their rows as they finish, then sort the files.
///
/// `runs.csv` and `samples.csv` are rewritten in plan order at the end. `announce` gets one line
/// saying how many runs are planned, done and to run, before any run starts.
pub fn execute(
    plan: &Plan,
    opts: &ExecOptions,
    progress: &mut dyn PoolProgress,
    announce: &mut dyn FnMut(&str),
) -> Result<Outcome, ExperimentError> {
    std::fs::create_dir_all(&opts.out).map_err(ExperimentError::io(&opts.out))?;
    let runs_path = opts.out.join("runs.csv");
    let samples_path = opts.out.join("samples.csv");
    let runs_header = plan.runs_header();
    let samples_header = plan.samples_header();
    if !opts.resume {
        for p in [&runs_path, &samples_path] {
            match std::fs::remove_file(p) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(ExperimentError::io(p)(e)),
            }
        }
    }
    let index: BTreeMap<(&str, u64), usize> = plan
        .jobs
        .iter()
        .enumerate()
        .map(|(i, j)| ((plan.points[j.point].id.as_str(), j.seed), i))
        .collect();
    let mut results: BTreeMap<usize, RunResult> = BTreeMap::new();
    let labels = plan.label_names.len();
    for row in store::read_table(&runs_path, &runs_header)?.unwrap_or_default() {
        let bad = |why: String| {
            ExperimentError::Stale(format!(
                "{}: {why}: the experiment changed since it was written; use another --out folder, \
                 or --restart to discard the runs in it",
                runs_path.display()
            ))
        };
        if row.len() < 3 + labels {
            return Err(bad(format!("a row has {} fields", row.len())));
        }
        let seed: u64 = row[1]
            .parse()
            .map_err(|_| bad(format!("seed `{}` is not a number", row[1])))?;
        let Some(&i) = index.get(&(row[0].as_str(), seed)) else {
            return Err(bad(format!("point `{}` seed {seed} is not in this experiment", row[0])));
        };
        if plan.jobs[i].hash != row[2] {
            return Err(bad(format!(
                "point `{}` seed {seed} was run with a different scenario",
                row[0]
            )));
        }
        let metrics = RunMetrics::parse(&row[3 + labels..], plan.budgets.len())
            .map_err(|e| bad(format!("point `{}` seed {seed}: {e}", row[0])))?;
        results.insert(
            i,
            RunResult {
                metrics,
                samples: Vec::new(),
            },
        );
    }
    for row in store::read_table(&samples_path, &samples_header)?.unwrap_or_default() {
        let (Some(point), Some(seed)) = (row.first(), row.get(1).and_then(|s| s.parse::<u64>().ok())) else {
            continue;
        };
        let Some(&i) = index.get(&(point.as_str(), seed)) else {
            continue;
        };
        // Samples of a run whose row never made it to runs.csv (a crash in between) are dropped:
        // the run is redone and writes them again.
        if let (Some(r), Ok(s)) = (results.get_mut(&i), Sample::parse(&row[2..])) {
            r.samples.push(s);
        }
    }
    let reused = results.len();
    let todo: Vec<usize> = (0..plan.jobs.len()).filter(|i| !results.contains_key(i)).collect();
    announce(&format!(
        "{} runs planned: {reused} already in {}, {} to run",
        plan.jobs.len(),
        runs_path.display(),
        todo.len()
    ));
    // Samples of runs being redone are stale; they are written again with the run.
    let mut samples_out = {
        let kept = results
            .iter()
            .flat_map(|(&i, r)| plan.sample_records(&plan.jobs[i], &r.samples));
        store::rewrite(&samples_path, &samples_header, kept)?;
        Appender::open(&samples_path, &samples_header)?
    };
    let mut runs_out = Appender::open(&runs_path, &runs_header)?;
    let scenarios: Vec<Arc<Scenario>> = todo.iter().map(|&i| plan.jobs[i].scenario.clone()).collect();
    let budgets = plan.budgets.clone();
    let mut failures = Vec::new();
    pool::run_jobs(
        &scenarios,
        opts.jobs,
        |record| RunResult {
            metrics: RunMetrics::from_record(record, &budgets),
            samples: Sample::from_record(record),
        },
        progress,
        |k, outcome| {
            let i = todo[k];
            let job = &plan.jobs[i];
            match outcome {
                Ok(r) => {
                    // Samples first: a run in runs.csv always has its samples.
                    samples_out.append(&plan.sample_records(job, &r.samples))?;
                    runs_out.append(&[plan.run_record(job, &r.metrics)])?;
                    results.insert(i, r);
                }
                Err(e) => failures.push((i, e.message)),
            }
            Ok::<(), ExperimentError>(())
        },
    )?;
    for (i, msg) in &failures {
        let job = &plan.jobs[*i];
        progress.note(&format!(
            "error: run failed: point {}, seed {}: {msg}",
            plan.points[job.point].id, job.seed
        ));
    }
    drop((runs_out, samples_out));
    store::rewrite(
        &runs_path,
        &runs_header,
        results.iter().map(|(&i, r)| plan.run_record(&plan.jobs[i], &r.metrics)),
    )?;
    store::rewrite(
        &samples_path,
        &samples_header,
        results
            .iter()
            .flat_map(|(&i, r)| plan.sample_records(&plan.jobs[i], &r.samples)),
    )?;
    Ok(Outcome {
        results,
        reused,
        ran: todo.len(),
        failures,
    })
}

/// A file-name safe form of a label: letters, digits, `.`, `+` and `-` kept, anything else `-`.
pub fn safe_id(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '+' | '-') {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Make point ids unique by suffixing `-<index>` to any that repeat.
pub fn dedupe_ids(points: &mut [Point]) {
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    for p in points.iter() {
        *count.entry(p.id.clone()).or_default() += 1;
    }
    for (i, p) in points.iter_mut().enumerate() {
        if count.get(&p.id).copied().unwrap_or(0) > 1 {
            p.id = format!("{}-{i}", p.id);
        }
    }
}

/// Where a path's relative references resolve: its folder, or `.`.
pub fn base_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An id and a label with commas, quotes and line breaks survive `runs.csv` and a resume.
    ///
    /// A reader splitting on lines would see a different point, or a row too short, and refuse
    /// the folder as stale.
    #[test]
    fn a_field_with_a_line_break_and_a_comma_round_trips_through_runs_csv() {
        let dir = tempfile::tempdir().expect("tempdir");
        let id = "odd, \"id\"\nsecond line".to_string();
        let label = "a,b\nc".to_string();
        let points = vec![Point {
            id: id.clone(),
            labels: vec![label.clone()],
        }];
        let plan = Plan::new(vec!["label".into()], points, vec![3], vec![10], |_, seed| {
            let mut set: Vec<String> = [
                "world.width=16",
                "world.height=16",
                "world.targets=2",
                "max_ticks=40",
                "team[0].count=1",
                "team[1].count=1",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect();
            set.extend(RUN_OVERRIDES.iter().map(|s| s.to_string()));
            set.push(format!("seed={seed}"));
            Scenario::default_with(&set).map_err(|error| ExperimentError::Config {
                origin: "test".into(),
                error,
            })
        })
        .expect("plan");
        let run = |resume: bool| {
            let opts = ExecOptions {
                out: dir.path().to_path_buf(),
                jobs: 1,
                resume,
            };
            execute(&plan, &opts, &mut (), &mut |_| {}).expect("execute")
        };
        let first = run(false);
        assert_eq!((first.ran, first.reused), (1, 0));
        let again = run(true);
        assert_eq!((again.ran, again.reused), (0, 1), "the run is found again");
        assert_eq!(again.results, first.results, "with the same metrics and samples");
        let rows = store::read_table(&dir.path().join("runs.csv"), &plan.runs_header())
            .expect("read")
            .expect("runs.csv exists");
        assert_eq!(rows.len(), 1);
        assert_eq!((&rows[0][0], &rows[0][3]), (&id, &label));
    }
}
