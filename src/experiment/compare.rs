//! `hetsearch compare`: policies (and team make-ups) side by side on the same held-out seeds.
//!
//! [`CompareArgs`] are the raw options; [`CompareSpec::from_args`] validates them once (policy
//! names, teams, seeds, budgets) and [`CompareSpec::plan`] builds a point per (team, policy),
//! each a full, validated scenario — so a policy this build lacks fails up front with the config's
//! own error (`team[0].policy: policy `...` is not available in this build; ...`). The runs are
//! world seeds `seed_base..seed_base + seeds`; training uses seeds from
//! [`TRAINING_SEED_BASE`] up, so the two never meet.
//!
//! Teams: `mixed` is the config's team; any kind name (`uav`, `ugv`, ...) replaces the team by
//! the same total number of agents, all of that kind, keeping the config's policy for it unless
//! `--policies` says otherwise.
//!
//! [`run`] writes `runs.csv` (one row per run), `samples.csv`, `compare.csv` (one row per point),
//! `compare.md` (the table), `timelines.csv` and `map_error.png` (median map error over time),
//! and `ticks_to_mark_all.png` (a box plot per point).

use std::path::{Path, PathBuf};

use super::error::ExperimentError;
use super::outputs::{self, figure};
use super::plan::{self, ExecOptions, Plan, Point, RUN_OVERRIDES};
use super::pool::{self, Bar};
use super::store;
use super::summary::{show, PointStats};
use crate::config::{PolicyKind, Scenario, DEFAULT_SCENARIO};
use crate::figures;
use crate::model::{self, TRAINING_SEED_BASE};

/// Options of `hetsearch compare`, as parsed from the command line.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {
    /// Scenario file (TOML). Default: the embedded configs/default.toml.
    pub config: Option<PathBuf>,
    /// Policies to compare, e.g. greedy,lawnmower,random; each sets every team entry's policy.
    ///
    /// Default: the config's policies, as they are.
    #[arg(long, value_delimiter = ',')]
    pub policies: Vec<String>,
    /// Number of held-out world seeds.
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// First seed; runs use seeds B..B+N. Training uses seeds from 1,000,000 up.
    #[arg(long, default_value_t = 1)]
    pub seed_base: u64,
    /// Teams to run: `mixed` (the config's team) and/or kind names such as `uav` or `ugv`.
    ///
    /// A kind name stands for as many agents as the config's team, all of that kind.
    #[arg(long, value_delimiter = ',', default_value = "mixed")]
    pub teams: Vec<String>,
    /// Tick budgets at which targets marked and map error are reported.
    #[arg(long, value_delimiter = ',', default_value = "25,50,100,200")]
    pub budgets: Vec<u64>,
    /// Output directory. Default: runs/compare-NAME, NAME the config file name.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Runs at a time. Default: one per core.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Override any scenario key, as for `run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// A validated comparison.
#[derive(Debug, Clone)]
pub struct CompareSpec {
    /// The scenario file, or `None` for the embedded default.
    pub config: Option<PathBuf>,
    /// Policies, or empty to keep the config's.
    pub policies: Vec<PolicyKind>,
    /// Teams: `mixed` or a kind name.
    pub teams: Vec<String>,
    /// World seeds.
    pub seeds: Vec<u64>,
    /// Tick budgets, ascending.
    pub budgets: Vec<u64>,
    /// Scenario overrides.
    pub set: Vec<String>,
    /// Output directory.
    pub out: PathBuf,
    /// Runs at a time.
    pub jobs: usize,
}

fn option_error(option: &str, message: impl Into<String>) -> ExperimentError {
    ExperimentError::config("command line", option, message)
}

impl CompareSpec {
    /// Validate the options.
    pub fn from_args(a: &CompareArgs) -> Result<CompareSpec, ExperimentError> {
        let mut policies = Vec::new();
        for name in a.policies.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
            let p = PolicyKind::parse(name).ok_or_else(|| {
                option_error(
                    "--policies",
                    format!("unknown policy `{name}`; known: {}", PolicyKind::names()),
                )
            })?;
            if !policies.contains(&p) {
                policies.push(p);
            }
        }
        let mut teams: Vec<String> = Vec::new();
        for t in a.teams.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
            if !teams.iter().any(|x| x == t) {
                teams.push(t.to_string());
            }
        }
        if teams.is_empty() {
            return Err(option_error("--teams", "no team given; e.g. mixed,uav,ugv"));
        }
        if a.seeds == 0 || a.seeds > 100_000 {
            return Err(option_error(
                "--seeds",
                format!("{} is out of range; allowed 1..=100000", a.seeds),
            ));
        }
        let last = a
            .seed_base
            .checked_add(a.seeds - 1)
            .ok_or_else(|| option_error("--seed-base", "seed range overflows"))?;
        let mut budgets: Vec<u64> = a.budgets.clone();
        budgets.sort_unstable();
        budgets.dedup();
        if budgets.first() == Some(&0) {
            return Err(option_error("--budgets", "budgets are tick counts, at least 1"));
        }
        let out = a.out.clone().unwrap_or_else(|| {
            let stem = a
                .config
                .as_deref()
                .and_then(Path::file_stem)
                .map_or("default".to_string(), |s| s.to_string_lossy().into_owned());
            PathBuf::from("runs").join(format!("compare-{stem}"))
        });
        if a.jobs == Some(0) {
            return Err(option_error("--jobs", "at least 1"));
        }
        let spec = CompareSpec {
            config: a.config.clone(),
            policies,
            teams,
            seeds: (a.seed_base..=last).collect(),
            budgets,
            set: a.set.clone(),
            out,
            jobs: a.jobs.unwrap_or_else(pool::default_jobs),
        };
        Ok(spec)
    }

    fn origin(&self) -> String {
        self.config
            .as_deref()
            .map_or("default scenario".to_string(), |p| p.display().to_string())
    }

    /// Build the plan: one point per (team, policy), teams outer; every job validated.
    pub fn plan(&self) -> Result<Plan, ExperimentError> {
        let origin = self.origin();
        let (text, base) = match &self.config {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|e| {
                    ExperimentError::config(&origin, "<file>", format!("cannot read {}: {e}", p.display()))
                })?,
                plan::base_dir(p).to_path_buf(),
            ),
            None => (DEFAULT_SCENARIO.to_string(), PathBuf::from(".")),
        };
        let config_error = |what: &str| {
            let origin = format!("{origin}{what}");
            move |error| ExperimentError::Config { origin, error }
        };
        let base_scenario = Scenario::from_toml(&text, &base, &self.set).map_err(config_error(""))?;
        model::load_team(&base_scenario).map_err(|e| config_error("")(e.into()))?;
        let policies: Vec<Option<PolicyKind>> = if self.policies.is_empty() {
            vec![None]
        } else {
            self.policies.iter().copied().map(Some).collect()
        };
        let mut points = Vec::new();
        let mut teams_toml = Vec::new();
        for team in &self.teams {
            for &policy in &policies {
                let entries = team_entries(&base_scenario, team, policy);
                let label = policy.map_or_else(
                    || {
                        let mut names: Vec<&str> = Vec::new();
                        for e in &entries {
                            if !names.contains(&e.policy.name()) {
                                names.push(e.policy.name());
                            }
                        }
                        names.join("+")
                    },
                    |p| p.name().to_string(),
                );
                points.push(Point {
                    id: plan::safe_id(&format!("{team}-{label}")),
                    labels: vec![team.clone(), label],
                });
                teams_toml.push(team_override(&entries));
            }
        }
        plan::dedupe_ids(&mut points);
        let labels: Vec<(String, String)> = points
            .iter()
            .map(|p| (p.labels[0].clone(), p.labels[1].clone()))
            .collect();
        Plan::new(
            vec!["team".to_string(), "policy".to_string()],
            points,
            self.seeds.clone(),
            self.budgets.clone(),
            |p, seed| {
                let mut o = self.set.clone();
                o.push(teams_toml[p].clone());
                o.extend(RUN_OVERRIDES.iter().map(|s| s.to_string()));
                o.push(format!("seed={seed}"));
                let (team, policy) = &labels[p];
                Scenario::from_toml(&text, &base, &o).map_err(config_error(&format!(" (team {team}, policy {policy})")))
            },
        )
    }
}

/// The team entries of a point: the config's team, or a homogeneous team of `team`'s kind.
///
/// `mixed` keeps the config's team; a kind name gives one entry of that kind with the same total
/// count. `policy` replaces every entry's policy when given.
fn team_entries(base: &Scenario, team: &str, policy: Option<PolicyKind>) -> Vec<crate::config::TeamConfig> {
    let entries = &base.config.team;
    let mut out: Vec<crate::config::TeamConfig> = if team == "mixed" {
        entries.clone()
    } else {
        let template = entries.iter().find(|e| e.kind == team).or(entries.first()).cloned();
        template
            .map(|t| crate::config::TeamConfig {
                kind: team.to_string(),
                count: base.team_size(),
                ..t
            })
            .into_iter()
            .collect()
    };
    if let Some(p) = policy {
        for e in &mut out {
            e.policy = p;
        }
    }
    for e in &mut out {
        if e.policy != PolicyKind::Td {
            e.model = None;
        }
    }
    out
}

/// A `team=[...]` override replacing the whole team.
fn team_override(entries: &[crate::config::TeamConfig]) -> String {
    let array: Vec<toml::Value> = entries
        .iter()
        .map(|e| {
            let mut t = toml::map::Map::new();
            t.insert("kind".into(), toml::Value::String(e.kind.clone()));
            t.insert("count".into(), toml::Value::Integer(e.count as i64));
            t.insert("policy".into(), toml::Value::String(e.policy.name().to_string()));
            if let Some(m) = &e.model {
                t.insert("model".into(), toml::Value::String(m.display().to_string()));
            }
            toml::Value::Table(t)
        })
        .collect();
    format!("team={}", toml::Value::Array(array))
}

/// What [`run`] produced.
#[derive(Debug, Clone)]
pub struct CompareReport {
    /// The plan that ran.
    pub plan: Plan,
    /// Per point, its aggregates.
    pub stats: Vec<PointStats>,
    /// The markdown table (also in `compare.md`).
    pub table: String,
    /// Runs that failed (reported with their point and seed; left out of the table).
    pub failed: usize,
    /// Runs attempted.
    pub ran: usize,
}

/// Run a comparison and write its files.
///
/// Failed runs are left out of the aggregates and counted in [`CompareReport::failed`].
pub fn run(spec: &CompareSpec, quiet: bool, say: &mut dyn FnMut(&str)) -> Result<CompareReport, ExperimentError> {
    let plan = spec.plan()?;
    // Every job's models: a file that cannot be used is the config's error, and a model trained
    // on any of these worlds would be evaluated on its own training data.
    for job in &plan.jobs {
        let models = model::load_team(&job.scenario).map_err(|e| {
            let labels = &plan.points[job.point].labels;
            ExperimentError::Config {
                origin: format!("{} (team {}, policy {})", spec.origin(), labels[0], labels[1]),
                error: e.into(),
            }
        })?;
        if let (Some(&lo), Some(&hi)) = (spec.seeds.iter().min(), spec.seeds.iter().max()) {
            for (i, m) in models.iter().enumerate() {
                if let Some(m) = m.as_ref().filter(|m| m.meta.overlaps(lo, hi)) {
                    return Err(ExperimentError::Stale(format!(
                        "team[{i}].model: the `{}` model was trained on world seeds {}..={}, which overlap the evaluation seeds {lo}..={hi}; choose another --seed-base",
                        m.kind, m.meta.seeds[0], m.meta.seeds[1]
                    )));
                }
            }
        }
    }
    if spec.seeds.last().is_some_and(|&s| s >= TRAINING_SEED_BASE) {
        say(&format!(
            "warning: some seeds are {TRAINING_SEED_BASE} or more, which training uses; results are not held out"
        ));
    }
    let opts = ExecOptions {
        out: spec.out.clone(),
        jobs: spec.jobs,
        resume: false,
    };
    let mut bar = Bar::new(quiet);
    let outcome = plan::execute(&plan, &opts, &mut bar, say)?;
    let per_point = outputs::by_point(&plan, &outcome);
    let stats = outputs::point_stats(&plan, &per_point);
    let dir = &spec.out;
    outputs::write_points(&dir.join("compare.csv"), &plan, &stats)?;
    outputs::write_timelines(dir, &plan, &per_point)?;
    let groups: Vec<(String, Vec<f64>)> = plan
        .points
        .iter()
        .zip(&per_point)
        .map(|(p, runs)| {
            let name = if spec.teams.len() > 1 {
                format!("{} {}", p.labels[0], p.labels[1])
            } else {
                p.labels[1].clone()
            };
            (name, runs.iter().map(|r| r.metrics.ticks_or_max() as f64).collect())
        })
        .collect();
    figure(
        "ticks_to_mark_all.png",
        figures::box_plot(
            &dir.join("ticks_to_mark_all.png"),
            "Ticks to mark all targets (not all marked = max_ticks)",
            "ticks",
            &groups,
        ),
    )?;
    let table = markdown_table(&plan, &stats);
    let md = format!(
        "# Policy comparison\n\n\
         Scenario: {}; world seeds {}..={} ({} per point); budgets {:?} ticks.\n\
         Runs that did not mark every target count as max_ticks for the tick percentiles, which are\n\
         then lower bounds (shown with ≥); `all marked` counts the runs that marked every target.\n\
         Marked and KL columns are medians over seeds at the given tick budget.\n\n{table}",
        spec.origin(),
        spec.seeds.first().copied().unwrap_or(0),
        spec.seeds.last().copied().unwrap_or(0),
        spec.seeds.len(),
        plan.budgets,
    );
    store::write_atomic(&dir.join("compare.md"), md.as_bytes())?;
    Ok(CompareReport {
        plan,
        stats,
        table,
        failed: outcome.failures.len(),
        ran: outcome.ran,
    })
}

/// The comparison table, in markdown: one row per point.
pub fn markdown_table(plan: &Plan, stats: &[PointStats]) -> String {
    let mut head = vec![
        "team".to_string(),
        "policy".into(),
        "all marked".into(),
        "ticks p10".into(),
        "ticks median".into(),
        "ticks p90".into(),
        "false marks".into(),
    ];
    head.extend(plan.budgets.iter().map(|b| format!("marked@{b}")));
    head.extend(plan.budgets.iter().map(|b| format!("KL@{b}")));
    head.extend(["KL final", "distance", "sent", "dropped"].map(String::from));
    let mut s = format!("| {} |\n|{}\n", head.join(" | "), "---|".repeat(head.len()));
    for (p, st) in plan.points.iter().zip(stats) {
        let bound = |v: Option<f64>, censored: bool| {
            let t = show(v, 1);
            if censored {
                format!("≥{t}")
            } else {
                t
            }
        };
        let mut row = vec![
            p.labels[0].clone(),
            p.labels[1].clone(),
            format!("{}/{}", st.all_marked, st.runs),
            bound(st.ticks_p10, st.ticks_p10_censored),
            bound(st.ticks_median, st.ticks_median_censored),
            bound(st.ticks_p90, st.ticks_p90_censored),
            show(st.false_marks, 1),
        ];
        row.extend(st.marked_at.iter().map(|&v| show(v, 1)));
        row.extend(st.kl_at.iter().map(|&v| show(v, 3)));
        row.push(show(st.kl_final, 3));
        row.push(show(st.distance, 0));
        row.push(show(st.sent, 0));
        row.push(show(st.dropped, 0));
        s.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    s
}
