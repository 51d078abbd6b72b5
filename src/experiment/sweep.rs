// Over 600 lines: reading a sweep file, running it and writing sweep.md all turn on one SweepSpec.
//! `hetsearch sweep`: the cartesian product of a sweep file's axes, times seeds, resumable.
//!
//! A sweep file names a base scenario (`base = "path.toml"`, relative to the sweep file, or an
//! inline `[base]` table), optional `set = ["key=value", ...]` overrides, `seeds = N` (seeds
//! `seed_base..seed_base+N`, `seed_base` default 1) or a list, optional `budgets` (ticks), and
//! `[axes]`: any override key mapped to a list of values. Named axes are shorthands:
//!
//! | axis | values | sets |
//! |---|---|---|
//! | `agents` | `[[2, 2], [4, 8]]`: a count per base team entry | `team[i].count` |
//! | `grid` | `[64, 128]` | `world.width` and `world.height` |
//! | `policy` | `["greedy", "random"]` | every `team[i].policy` |
//! | `loss`, `delay`, `jitter`, `range`, `bandwidth` | numbers | `comms.<axis>` |
//! | `targets` | numbers | `world.targets` |
//!
//! Axes combine in name order (the first varies slowest). [`SweepSpec::load`] validates the file
//! once; every error names its key path in the sweep file (`axes.loss[2]`, `seeds`, `set[0]`),
//! followed by the scenario key it broke. [`run`] executes the plan with
//! [`resume`](super::plan::ExecOptions::resume) on: runs already in `runs.csv` for the same
//! scenario are not run again. It then writes `points.csv`, `timelines.csv`, `map_error.png`,
//! the scaling fit (`fits.csv`, `scaling_agents*.png`) when the sweep has an `agents` axis,
//! `ticks_vs_<axis>.png` for every other numeric axis (the median over seeds, with their p10–p90
//! spread shaded), and `sweep.md`.
//!
//! The scaling fit is `ticks = a · agents^b` by least squares on log–log axes over every run's
//! ticks to mark all (censored runs at `max_ticks`), one fit per combination of the other axes,
//! with a 95% confidence interval on `b` from Student's t with `n − 2` degrees of freedom.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::error::ExperimentError;
use super::outputs::{self, figure};
use super::plan::{self, ExecOptions, Plan, Point, RunResult, RUN_OVERRIDES};
use super::pool::Bar;
use super::stats;
use super::store;
use super::summary::{show, PointStats, ScalingFit, FIT_COLUMNS};
use crate::config::{ConfigError, Scenario};
use crate::figures::{self, Series};
use crate::model::TRAINING_SEED_BASE;

/// Options of `hetsearch sweep`, as parsed from the command line.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The sweep file (TOML).
    pub sweep: PathBuf,
    /// Output directory. Default: runs/sweep-NAME, NAME the sweep file name.
    ///
    /// Runs already in its runs.csv are kept.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Runs at a time. Default: one per core.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Discard the runs already in the output directory and start again.
    #[arg(long)]
    pub restart: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// A sweep file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// A title for sweep.md.
    #[serde(default)]
    title: Option<String>,
    base: toml::Value,
    #[serde(default)]
    set: Vec<String>,
    seeds: toml::Value,
    #[serde(default = "one")]
    seed_base: u64,
    #[serde(default)]
    budgets: Option<Vec<u64>>,
    #[serde(default)]
    axes: BTreeMap<String, Vec<toml::Value>>,
}

fn one() -> u64 {
    1
}

/// One axis of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Its name in the sweep file.
    pub name: String,
    /// Per value, its label (`2+2`, `0.3`, `greedy`).
    pub labels: Vec<String>,
    /// Per value, the scenario overrides it applies.
    pub overrides: Vec<Vec<String>>,
    /// Per value, its number for plots (`None` for policies; for team counts, the first entry's).
    pub x: Vec<Option<f64>>,
}

/// A validated sweep.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// The sweep file.
    pub path: PathBuf,
    /// Title for sweep.md (default: the file name).
    pub title: String,
    /// Where the base scenario came from (a path, or `inline`).
    pub base_origin: String,
    /// The axes, in name order.
    pub axes: Vec<Axis>,
    /// The plan: every point validated.
    pub plan: Plan,
}

fn err(path: &Path, key: impl Into<String>, message: impl Into<String>) -> ExperimentError {
    ExperimentError::config(path.display().to_string(), key, message)
}

/// A scenario error found under a sweep key: the sweep key first, then the scenario's.
fn nested(path: &Path, key: &str, e: ConfigError) -> ExperimentError {
    err(path, key, format!("{}: {}", e.path, e.message))
}

fn label_of(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn number_of(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// Expand a named or raw axis into per-value overrides.
fn expand_axis(path: &Path, name: &str, values: &[toml::Value], team_entries: usize) -> Result<Axis, ExperimentError> {
    if values.is_empty() {
        return Err(err(path, format!("axes.{name}"), "an axis needs at least one value"));
    }
    let mut axis = Axis {
        name: name.to_string(),
        labels: Vec::new(),
        overrides: Vec::new(),
        x: Vec::new(),
    };
    for (i, v) in values.iter().enumerate() {
        let key = format!("axes.{name}[{i}]");
        let (label, overrides, x) = match name {
            "agents" => {
                let counts: Option<Vec<i64>> = v
                    .as_array()
                    .map(|a| a.iter().map(toml::Value::as_integer).collect::<Option<Vec<i64>>>())
                    .unwrap_or(None);
                let counts = counts
                    .filter(|c| c.len() == team_entries && c.iter().all(|&n| n >= 1))
                    .ok_or_else(|| {
                        err(
                            path,
                            &key,
                            format!(
                                "`{v}` is not a list of {team_entries} positive counts, one per base team entry \
                             (e.g. [[2, 2], [4, 8]])"
                            ),
                        )
                    })?;
                (
                    counts.iter().map(i64::to_string).collect::<Vec<_>>().join("+"),
                    counts
                        .iter()
                        .enumerate()
                        .map(|(t, c)| format!("team[{t}].count={c}"))
                        .collect(),
                    // The first entry's count: the x of the split figure when the total is fixed.
                    Some(counts[0] as f64),
                )
            }
            "grid" => {
                let n = v
                    .as_integer()
                    .ok_or_else(|| err(path, &key, format!("`{v}` is not a grid side in cells (e.g. 64)")))?;
                (
                    n.to_string(),
                    vec![format!("world.width={n}"), format!("world.height={n}")],
                    Some(n as f64),
                )
            }
            "policy" => {
                let p = v
                    .as_str()
                    .ok_or_else(|| err(path, &key, format!("`{v}` is not a policy name (e.g. \"greedy\")")))?;
                (
                    p.to_string(),
                    (0..team_entries)
                        .map(|t| format!("team[{t}].policy={}", toml::Value::String(p.to_string())))
                        .collect(),
                    None,
                )
            }
            _ => {
                let target = match name {
                    "loss" | "delay" | "jitter" | "range" | "bandwidth" => format!("comms.{name}"),
                    "targets" => "world.targets".to_string(),
                    other => other.to_string(),
                };
                (label_of(v), vec![format!("{target}={v}")], number_of(v))
            }
        };
        axis.labels.push(label);
        axis.overrides.push(overrides);
        axis.x.push(x);
    }
    Ok(axis)
}

impl SweepSpec {
    /// Read and validate a sweep file.
    ///
    /// `out` is the output folder; every run is a validated scenario when this returns.
    pub fn load(path: &Path) -> Result<SweepSpec, ExperimentError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| err(path, "<file>", format!("cannot read {}: {e}", path.display())))?;
        let value: toml::Value = toml::from_str(&text).map_err(|e| err(path, "<file>", one_line(&e.to_string())))?;
        let file: SweepFile = serde_path_to_error::deserialize(value).map_err(|e| {
            let key = e.path().to_string();
            let msg = one_line(&e.into_inner().to_string());
            err(path, if key == "." { "<file>".to_string() } else { key }, msg)
        })?;
        let dir = plan::base_dir(path).to_path_buf();
        let (base_text, base_dir, base_origin) = match &file.base {
            toml::Value::String(p) => {
                let full = dir.join(p);
                let t = std::fs::read_to_string(&full)
                    .map_err(|e| err(path, "base", format!("cannot read {}: {e}", full.display())))?;
                (t, plan::base_dir(&full).to_path_buf(), p.clone())
            }
            toml::Value::Table(t) => (
                toml::to_string(t).map_err(|e| err(path, "base", e.to_string()))?,
                dir.clone(),
                "inline [base]".to_string(),
            ),
            other => {
                return Err(err(
                    path,
                    "base",
                    format!("`{other}` is neither a scenario path nor a [base] table"),
                ))
            }
        };
        // A scenario as its runs will see it: validated, with model files that can be used.
        let scenario = |set: &[String]| -> Result<Scenario, ConfigError> {
            let s = Scenario::from_toml(&base_text, &base_dir, set)?;
            crate::model::load_team(&s)?;
            Ok(s)
        };
        let base = scenario(&[]).map_err(|e| nested(path, "base", e))?;
        for i in 0..file.set.len() {
            scenario(&file.set[..=i]).map_err(|e| nested(path, &format!("set[{i}]"), e))?;
        }
        let team_entries = base.config.team.len();
        let seeds: Vec<u64> = match &file.seeds {
            toml::Value::Integer(n) if (1..=100_000).contains(n) => {
                let n = *n as u64;
                let last = file
                    .seed_base
                    .checked_add(n - 1)
                    .ok_or_else(|| err(path, "seed_base", "seed range overflows"))?;
                (file.seed_base..=last).collect()
            }
            toml::Value::Array(a) if !a.is_empty() => {
                let mut s = Vec::new();
                for (i, v) in a.iter().enumerate() {
                    let n = v
                        .as_integer()
                        .filter(|&n| n >= 0)
                        .ok_or_else(|| err(path, format!("seeds[{i}]"), format!("`{v}` is not a seed (0 or more)")))?;
                    if s.contains(&(n as u64)) {
                        return Err(err(path, format!("seeds[{i}]"), format!("seed {n} is listed twice")));
                    }
                    s.push(n as u64);
                }
                // Files list runs by point, then seed: in ascending seed order.
                s.sort_unstable();
                s
            }
            other => {
                return Err(err(
                    path,
                    "seeds",
                    format!("`{other}` is not a number of seeds (1..=100000) or a list of seeds"),
                ))
            }
        };
        let mut budgets = file.budgets.clone().unwrap_or_else(|| vec![25, 50, 100, 200]);
        budgets.sort_unstable();
        budgets.dedup();
        if budgets.first() == Some(&0) {
            return Err(err(path, "budgets", "budgets are tick counts, at least 1"));
        }
        let mut axes = Vec::new();
        for (name, values) in &file.axes {
            let axis = expand_axis(path, name, values, team_entries)?;
            // Each value alone against the base, so an error names the value that caused it.
            for (i, o) in axis.overrides.iter().enumerate() {
                let mut all = file.set.clone();
                all.extend(o.iter().cloned());
                scenario(&all).map_err(|e| nested(path, &format!("axes.{name}[{i}]"), e))?;
            }
            axes.push(axis);
        }
        // The cartesian product, the first axis varying slowest.
        let mut combos: Vec<Vec<usize>> = vec![Vec::new()];
        for a in &axes {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    (0..a.labels.len()).map(move |v| {
                        let mut c = c.clone();
                        c.push(v);
                        c
                    })
                })
                .collect();
        }
        let mut points: Vec<Point> = combos
            .iter()
            .map(|c| {
                let labels: Vec<String> = c.iter().zip(&axes).map(|(&v, a)| a.labels[v].clone()).collect();
                let id = if axes.is_empty() {
                    "base".to_string()
                } else {
                    axes.iter()
                        .zip(&labels)
                        .map(|(a, l)| plan::safe_id(&format!("{}-{l}", a.name)))
                        .collect::<Vec<_>>()
                        .join("_")
                };
                Point { id, labels }
            })
            .collect();
        plan::dedupe_ids(&mut points);
        let ids: Vec<String> = points.iter().map(|p| p.id.clone()).collect();
        let plan = Plan::new(
            axes.iter().map(|a| a.name.clone()).collect(),
            points,
            seeds,
            budgets,
            |p, seed| {
                let mut o = file.set.clone();
                for (a, &v) in axes.iter().zip(&combos[p]) {
                    o.extend(a.overrides[v].iter().cloned());
                }
                o.extend(RUN_OVERRIDES.iter().map(|s| s.to_string()));
                o.push(format!("seed={seed}"));
                scenario(&o).map_err(|e| err(path, "axes", format!("point {}: {}: {}", ids[p], e.path, e.message)))
            },
        )?;
        let title = file.title.clone().unwrap_or_else(|| {
            path.file_stem()
                .map_or("sweep".to_string(), |s| s.to_string_lossy().into_owned())
        });
        Ok(SweepSpec {
            path: path.to_path_buf(),
            title,
            base_origin,
            axes,
            plan,
        })
    }

    /// The default output folder: `runs/sweep-<file name>`.
    ///
    /// It is the same on every invocation, so that a second one resumes the first.
    pub fn default_out(&self) -> PathBuf {
        let stem = self
            .path
            .file_stem()
            .map_or("sweep".to_string(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("runs").join(format!("sweep-{stem}"))
    }

    /// Index of the axis named `name`.
    fn axis(&self, name: &str) -> Option<usize> {
        self.axes.iter().position(|a| a.name == name)
    }

    /// The group `point` belongs to when plotting along axis `skip`.
    ///
    /// It is the label of every axis but `skip`, joined.
    fn group_of(&self, point: &Point, skip: usize) -> String {
        self.axes
            .iter()
            .zip(&point.labels)
            .enumerate()
            .filter(|(i, _)| *i != skip)
            .map(|(_, (a, l))| format!("{}={l}", a.name))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// What [`run`] produced.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// Per point, its aggregates.
    pub stats: Vec<PointStats>,
    /// The scaling fits (empty without an `agents` axis).
    pub fits: Vec<ScalingFit>,
    /// Runs reused from `runs.csv`.
    pub reused: usize,
    /// Runs run now.
    pub ran: usize,
}

/// Run (or resume) a sweep into `out` and write its files. `say` gets the lines for the user.
pub fn run(
    spec: &SweepSpec,
    out: &Path,
    jobs: usize,
    restart: bool,
    quiet: bool,
    say: &mut dyn FnMut(&str),
) -> Result<SweepReport, ExperimentError> {
    let plan = &spec.plan;
    if plan.seeds.iter().any(|&s| s >= TRAINING_SEED_BASE) {
        say(&format!(
            "warning: some seeds are {} or more, which training uses; results are not held out",
            TRAINING_SEED_BASE
        ));
    }
    let opts = ExecOptions {
        out: out.to_path_buf(),
        jobs,
        resume: !restart,
    };
    let mut bar = Bar::new(quiet);
    let outcome = plan::execute(plan, &opts, &mut bar, say)?;
    let per_point = outputs::by_point(plan, &outcome);
    let stats = outputs::point_stats(plan, &per_point);
    outputs::write_points(&out.join("points.csv"), plan, &stats)?;
    outputs::write_timelines(out, plan, &per_point)?;

    let mut figures_written = vec!["map_error.png".to_string()];
    let fits = scaling_fits(spec, out, &per_point, &mut figures_written)?;
    axis_plots(spec, out, &stats, &mut figures_written)?;
    let md = markdown(spec, &stats, &fits, &figures_written, outcome.reused, outcome.ran);
    store::write_atomic(&out.join("sweep.md"), md.as_bytes())?;
    for f in &fits {
        say(&fit_line(f));
    }
    say(&format!("report: {}", out.join("sweep.md").display()));
    let failed = outcome.failures.len();
    if failed > 0 {
        return Err(ExperimentError::RunsFailed {
            failed,
            total: outcome.ran,
        });
    }
    Ok(SweepReport {
        stats,
        fits,
        reused: outcome.reused,
        ran: outcome.ran,
    })
}

/// Runs of one group of points: (agents, ticks) per run, and how many were censored.
struct Group {
    name: String,
    points: Vec<(f64, f64)>,
    censored: usize,
    /// A point of the group (they share every label but the agents axis').
    first: usize,
}

/// The scaling fits, their figures and `fits.csv`, when the sweep has an `agents` axis.
///
/// One power-law fit per combination of the other axes.
fn scaling_fits(
    spec: &SweepSpec,
    out: &Path,
    per_point: &[Vec<&RunResult>],
    figures_written: &mut Vec<String>,
) -> Result<Vec<ScalingFit>, ExperimentError> {
    let plan = &spec.plan;
    let mut fits = Vec::new();
    if let Some(ai) = spec.axis("agents") {
        let mut groups: Vec<Group> = Vec::new();
        for (pi, (p, runs)) in plan.points.iter().zip(per_point).enumerate() {
            let g = spec.group_of(p, ai);
            let pos = match groups.iter().position(|x| x.name == g) {
                Some(i) => i,
                None => {
                    groups.push(Group {
                        name: g,
                        points: Vec::new(),
                        censored: 0,
                        first: pi,
                    });
                    groups.len() - 1
                }
            };
            for r in runs {
                groups[pos]
                    .points
                    .push((r.metrics.agents as f64, r.metrics.ticks_or_max() as f64));
                groups[pos].censored += usize::from(!r.metrics.all_marked());
            }
        }
        for Group {
            name: g,
            points: pts,
            censored,
            ..
        } in &groups
        {
            let fit = stats::power_law(pts);
            let ci = fit.and_then(|f| f.slope_ci(0.95));
            let name = if groups.len() == 1 {
                "scaling_agents.png".to_string()
            } else {
                format!(
                    "scaling_agents_{}.png",
                    plan::safe_id(&g.replace(", ", "_").replace('=', "-"))
                )
            };
            let title = if g.is_empty() {
                "Ticks to mark all vs agents".to_string()
            } else {
                format!("Ticks to mark all vs agents ({g})")
            };
            figure(
                &name,
                figures::loglog_fit(
                    &out.join(&name),
                    &title,
                    "agents",
                    "ticks to mark all",
                    pts,
                    fit.map(|f| (f.slope, f.intercept.exp())),
                ),
            )?;
            figures_written.push(name);
            fits.push(ScalingFit {
                group: g.clone(),
                runs: pts.len(),
                censored: *censored,
                fit,
                ci,
            });
        }
        let mut header = vec!["group".to_string()];
        let columns = plan.label_columns();
        header.extend(
            spec.axes
                .iter()
                .zip(&columns)
                .enumerate()
                .filter(|(i, _)| *i != ai)
                .map(|(_, (_, c))| c.clone()),
        );
        header.extend(FIT_COLUMNS.iter().map(|s| s.to_string()));
        let mut rows = Vec::new();
        for (f, g) in fits.iter().zip(&groups) {
            let mut row = vec![f.group.clone()];
            let labels = &plan.points[g.first].labels;
            row.extend(
                labels
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != ai)
                    .map(|(_, l)| l.clone()),
            );
            row.extend(f.fields());
            rows.push(row);
        }
        store::rewrite(&out.join("fits.csv"), &header, rows)?;
    }
    Ok(fits)
}

/// A figure of median ticks to mark all against each numeric axis, and against the first team
/// entry's count when an `agents` axis keeps the team's size (a split of a fixed team:
/// `ticks_vs_split.png`).
///
/// One line per combination of the other axes.
fn axis_plots(
    spec: &SweepSpec,
    out: &Path,
    stats: &[PointStats],
    figures_written: &mut Vec<String>,
) -> Result<(), ExperimentError> {
    let plan = &spec.plan;
    for (ai, axis) in spec.axes.iter().enumerate() {
        let split = axis.name == "agents" && {
            let totals: Vec<i64> = axis
                .overrides
                .iter()
                .map(|o| o.iter().filter_map(|s| s.split('=').nth(1)?.parse::<i64>().ok()).sum())
                .collect();
            axis.labels.len() > 1 && totals.windows(2).all(|w| w[0] == w[1])
        };
        if (axis.name == "agents" && !split) || axis.x.iter().any(Option::is_none) {
            continue;
        }
        // Per group: the medians, and the p10–p90 spread over seeds around them.
        type Group = (String, Vec<(f64, f64)>, Vec<(f64, f64, f64)>);
        let mut groups: Vec<Group> = Vec::new();
        for (p, st) in plan.points.iter().zip(stats) {
            let g = spec.group_of(p, ai);
            let x = axis
                .labels
                .iter()
                .position(|l| *l == p.labels[ai])
                .and_then(|v| axis.x[v]);
            let (Some(x), Some(y)) = (x, st.ticks_median) else {
                continue;
            };
            let band = st.ticks_p10.zip(st.ticks_p90).map(|(lo, hi)| (x, lo, hi));
            match groups.iter_mut().find(|(name, ..)| *name == g) {
                Some((_, pts, bands)) => {
                    pts.push((x, y));
                    bands.extend(band);
                }
                None => groups.push((g, vec![(x, y)], band.into_iter().collect())),
            }
        }
        for (_, pts, bands) in &mut groups {
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            bands.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        let series: Vec<Series> = groups
            .iter()
            .enumerate()
            .map(|(i, (g, pts, bands))| Series {
                label: if g.is_empty() { "median".to_string() } else { g.clone() },
                color: figures::category_color(i),
                points: pts,
                band: bands,
            })
            .collect();
        let (name, what) = if split {
            (
                "ticks_vs_split.png".to_string(),
                "team[0].count (the rest of a fixed team in team[1..])".to_string(),
            )
        } else {
            (format!("ticks_vs_{}.png", plan::safe_id(&axis.name)), axis.name.clone())
        };
        figure(
            &name,
            figures::line_chart(
                &out.join(&name),
                &format!("Ticks to mark all vs {what} (median, p10–p90 of seeds)"),
                &what,
                "ticks to mark all",
                &series,
                false,
            ),
        )?;
        figures_written.push(name);
    }
    Ok(())
}

/// One line stating a fit: exponent, interval and sample.
pub fn fit_line(f: &ScalingFit) -> String {
    let group = if f.group.is_empty() {
        String::new()
    } else {
        format!(" ({})", f.group)
    };
    match (f.fit, f.ci) {
        (Some(fit), Some((lo, hi))) => format!(
            "ticks to mark all ∝ agents^{:.3}{group}, 95% CI [{lo:.3}, {hi:.3}], {} runs ({} censored)",
            fit.slope, f.runs, f.censored
        ),
        (Some(fit), None) => format!(
            "ticks to mark all ∝ agents^{:.3}{group}, no interval (fewer than 3 runs), {} runs",
            fit.slope, f.runs
        ),
        _ => format!("no scaling fit{group}: fewer than two team sizes with runs"),
    }
}

fn markdown(
    spec: &SweepSpec,
    stats: &[PointStats],
    fits: &[ScalingFit],
    figures_written: &[String],
    reused: usize,
    ran: usize,
) -> String {
    let plan = &spec.plan;
    let mut s = format!(
        "# Sweep: {}\n\nBase scenario: {}. {} points × {} seeds = {} runs ({reused} reused from runs.csv, {ran} run now).\n\
         Seeds: {}. Axes: {}.\n\n",
        spec.title,
        spec.base_origin,
        plan.points.len(),
        plan.seeds.len(),
        plan.jobs.len(),
        seeds_text(&plan.seeds),
        if spec.axes.is_empty() {
            "none".to_string()
        } else {
            spec.axes
                .iter()
                .map(|a| format!("`{}` = {}", a.name, a.labels.join(", ")))
                .collect::<Vec<_>>()
                .join("; ")
        }
    );
    s.push_str("## Points\n\nTicks to mark all targets over seeds; runs that did not mark every target count as max_ticks (≥: the value is a lower bound).\n\n");
    let mut head: Vec<String> = vec!["point".into()];
    head.extend(plan.label_names.iter().cloned());
    head.extend(
        [
            "runs",
            "all marked",
            "ticks p10",
            "ticks median",
            "ticks p90",
            "KL final",
        ]
        .map(String::from),
    );
    s.push_str(&format!("| {} |\n|{}\n", head.join(" | "), "---|".repeat(head.len())));
    for (p, st) in plan.points.iter().zip(stats) {
        let mut row = vec![p.id.clone()];
        row.extend(p.labels.iter().cloned());
        let bound = |v, c: bool| if c { format!("≥{}", show(v, 1)) } else { show(v, 1) };
        row.extend([
            st.runs.to_string(),
            format!("{}/{}", st.all_marked, st.runs),
            show(st.ticks_p10, 1),
            bound(st.ticks_median, st.ticks_median_censored),
            bound(st.ticks_p90, st.ticks_p90_censored),
            show(st.kl_final, 3),
        ]);
        s.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    if !fits.is_empty() {
        s.push_str(
            "\n## Scaling with the number of agents\n\n`ticks = a · agents^b`, fitted by least squares on (ln agents, ln ticks) over every run \
             (censored runs at max_ticks, which pulls b toward 0); 95% confidence interval of b from Student's t with n − 2 \
             degrees of freedom.\n\n| group | runs | censored | exponent b | 95% CI | a |\n|---|---|---|---|---|---|\n",
        );
        for f in fits {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                if f.group.is_empty() { "all" } else { &f.group },
                f.runs,
                f.censored,
                show(f.fit.map(|x| x.slope), 3),
                f.ci.map_or("–".to_string(), |(lo, hi)| format!("[{lo:.3}, {hi:.3}]")),
                show(f.fit.map(|x| x.intercept.exp()), 1),
            ));
        }
    }
    s.push_str("\n## Files\n\n`runs.csv` (one row per run), `samples.csv` (each run's map error over time), `points.csv` (per point), \
                `timelines.csv` (per point and tick: medians over seeds, and the map error's p10–p90)");
    if !fits.is_empty() {
        s.push_str(", `fits.csv`");
    }
    s.push_str(".\n\nFigures: ");
    s.push_str(
        &figures_written
            .iter()
            .map(|f| format!("`{f}`"))
            .collect::<Vec<_>>()
            .join(", "),
    );
    s.push('\n');
    s
}

fn seeds_text(seeds: &[u64]) -> String {
    match (seeds.first(), seeds.last()) {
        (Some(a), Some(b)) if seeds.windows(2).all(|w| w[1] == w[0] + 1) && seeds.len() > 2 => format!("{a}..={b}"),
        _ => seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
