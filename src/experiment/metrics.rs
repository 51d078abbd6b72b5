//! What an experiment keeps of one run: a [`RunMetrics`] row and its map-error [`Sample`]s.
//!
//! [`RunMetrics::from_record`] reads a finished [`RunRecord`] — the same numbers `results.json`
//! reports — plus the number of targets marked and the map error (KL) after fixed tick budgets,
//! taken from the timeline. A run that did not mark every target is *censored*: its
//! `ticks_to_mark_all` is empty and `ticks_to_mark_all_or_max` holds `max_ticks`, so that medians
//! and fits over runs never silently drop the hard cases. Rows are written to and read back from
//! CSV exactly (floats in shortest round-trip form), so a resumed experiment aggregates the same
//! values as one run in a single go.

use crate::report::Results;
use crate::runtime::RunRecord;

/// The numbers an experiment keeps of one run.
///
/// Every field is a function of the scenario and seed (nothing from the wall clock).
#[derive(Debug, Clone, PartialEq)]
pub struct RunMetrics {
    /// Agents in the team.
    pub agents: usize,
    /// Ticks run.
    pub ticks: u64,
    /// The scenario's `max_ticks`.
    pub max_ticks: u64,
    /// Targets in the world.
    pub targets: usize,
    /// Targets marked by the end.
    pub marked: usize,
    /// Ticks until every target was marked; `None` if not all were (a censored run).
    pub ticks_to_mark_all: Option<u64>,
    /// Targets marked within each budget of ticks (the plan's budgets, in order).
    ///
    /// A run that ended before a budget counts what it had marked at its end.
    pub marked_at: Vec<usize>,
    /// Map error (KL, nats) of the latest sample within each budget.
    ///
    /// A run that ended before a budget gives its final map error.
    pub kl_at: Vec<Option<f64>>,
    /// Final KL of the sampled agents' predicted maps to the truth (mean), nats.
    pub kl_final: Option<f64>,
    /// Final RMSE of the same.
    pub rmse_final: Option<f64>,
    /// Fraction of cells inside any footprint by the end.
    pub coverage: f64,
    /// Distance travelled, summed over agents, cells.
    pub distance: f64,
    /// Peer messages sent (all agents that reported).
    pub sent: u64,
    /// Deliveries.
    pub delivered: u64,
    /// Drops, all causes.
    pub dropped: u64,
    /// Marks on cells without a target.
    pub false_marks: u64,
    /// Agents lost during the run.
    pub lost: usize,
    /// Ownership: conflicting tiles per tick, mean.
    pub conflicts_mean: f64,
    /// Ownership: how long a conflict lasted, ticks, median; `None` without conflicts.
    pub conflict_life_median: Option<f64>,
    /// The same, 90th percentile.
    pub conflict_life_p90: Option<f64>,
    /// Ownership: hand-overs per tile that was ever owned.
    pub handovers_per_tile: f64,
    /// Fraction of footprint area on cells another agent of the looker's kind covered earlier.
    pub duplicated: f64,
    /// Bytes of ownership traffic per agent and tick.
    pub ownership_bytes: f64,
}

/// One point of a run's map-error timeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The tick.
    pub tick: u64,
    /// Mean KL of the sampled agents' maps (latest sample), nats.
    pub kl: Option<f64>,
    /// Mean RMSE of the same.
    pub rmse: Option<f64>,
    /// Targets marked by this tick.
    pub marked: usize,
    /// Coverage by this tick.
    pub coverage: f64,
}

/// Column names of [`RunMetrics::fields`], for the given budgets.
pub fn metric_columns(budgets: &[u64]) -> Vec<String> {
    let mut c: Vec<String> = [
        "team_size",
        "ticks",
        "max_ticks",
        "targets",
        "marked",
        "all_marked",
        "ticks_to_mark_all",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    c.push("ticks_to_mark_all_or_max".into());
    c.extend(budgets.iter().map(|b| format!("marked_at_{b}")));
    c.extend(budgets.iter().map(|b| format!("kl_at_{b}")));
    for s in [
        "kl_final",
        "rmse_final",
        "coverage",
        "distance",
        "sent",
        "delivered",
        "dropped",
        "false_marks",
        "lost",
        "conflicts_mean",
        "conflict_life_median",
        "conflict_life_p90",
        "handovers_per_tile",
        "duplicated",
        "ownership_bytes",
    ] {
        c.push(s.into());
    }
    c
}

impl RunMetrics {
    /// Summarise a finished run; `budgets` are tick counts (each at least 1).
    pub fn from_record(r: &RunRecord, budgets: &[u64]) -> RunMetrics {
        let results = Results::from_record(r);
        let at = |b: u64| {
            let i = usize::try_from(b.saturating_sub(1)).unwrap_or(usize::MAX);
            r.timeline.get(i).or(r.timeline.last())
        };
        RunMetrics {
            agents: r.scenario.team_size(),
            ticks: r.ticks,
            max_ticks: r.scenario.config.max_ticks,
            targets: results.targets_total,
            marked: results.targets_marked,
            ticks_to_mark_all: results.ticks_to_mark_all,
            marked_at: budgets
                .iter()
                .map(|&b| at(b).map_or(0, |row| row.targets_marked))
                .collect(),
            kl_at: budgets
                .iter()
                .map(|&b| {
                    if b > r.ticks {
                        results.map_error.kl_final.or(r.timeline.last().and_then(|row| row.kl))
                    } else {
                        at(b).and_then(|row| row.kl)
                    }
                })
                .collect(),
            kl_final: results.map_error.kl_final,
            rmse_final: results.map_error.rmse_final,
            coverage: results.coverage,
            distance: results.agents.iter().map(|a| a.distance).sum(),
            sent: results.messages.sent,
            delivered: results.messages.delivered,
            dropped: results.messages.dropped,
            false_marks: results.false_marks,
            lost: results.agents.iter().filter(|a| a.lost_at.is_some()).count(),
            conflicts_mean: results.ownership.conflicts_mean,
            conflict_life_median: results.ownership.conflict_life_median,
            conflict_life_p90: results.ownership.conflict_life_p90,
            handovers_per_tile: results.ownership.handovers_per_tile,
            duplicated: results.ownership.duplicated_coverage,
            ownership_bytes: results.ownership.bytes_per_agent_tick,
        }
    }

    /// Ticks to mark all targets, or `max_ticks` for a censored run.
    pub fn ticks_or_max(&self) -> u64 {
        self.ticks_to_mark_all.unwrap_or(self.max_ticks)
    }

    /// Whether every target was marked.
    pub fn all_marked(&self) -> bool {
        self.ticks_to_mark_all.is_some()
    }

    /// The CSV fields, in the order of [`metric_columns`].
    pub fn fields(&self) -> Vec<String> {
        let mut f = vec![
            self.agents.to_string(),
            self.ticks.to_string(),
            self.max_ticks.to_string(),
            self.targets.to_string(),
            self.marked.to_string(),
            self.all_marked().to_string(),
            opt_u(self.ticks_to_mark_all),
            self.ticks_or_max().to_string(),
        ];
        f.extend(self.marked_at.iter().map(|m| m.to_string()));
        f.extend(self.kl_at.iter().map(|&k| opt_f(k)));
        f.extend([
            opt_f(self.kl_final),
            opt_f(self.rmse_final),
            self.coverage.to_string(),
            self.distance.to_string(),
            self.sent.to_string(),
            self.delivered.to_string(),
            self.dropped.to_string(),
            self.false_marks.to_string(),
            self.lost.to_string(),
            self.conflicts_mean.to_string(),
            opt_f(self.conflict_life_median),
            opt_f(self.conflict_life_p90),
            self.handovers_per_tile.to_string(),
            self.duplicated.to_string(),
            self.ownership_bytes.to_string(),
        ]);
        f
    }

    /// Parse the fields written by [`RunMetrics::fields`] for `budgets` budgets.
    pub fn parse(f: &[String], budgets: usize) -> Result<RunMetrics, String> {
        let want = 23 + 2 * budgets;
        if f.len() != want {
            return Err(format!("{} metric fields, expected {want}", f.len()));
        }
        let mut it = f.iter();
        let mut next = || it.next().map(String::as_str).unwrap_or("");
        let agents = parse_num(next(), "team_size")?;
        let ticks = parse_num(next(), "ticks")?;
        let max_ticks = parse_num(next(), "max_ticks")?;
        let targets = parse_num(next(), "targets")?;
        let marked = parse_num(next(), "marked")?;
        let _all: bool = parse_num(next(), "all_marked")?;
        let ticks_to_mark_all = parse_opt(next(), "ticks_to_mark_all")?;
        let _or_max: u64 = parse_num(next(), "ticks_to_mark_all_or_max")?;
        let mut marked_at = Vec::with_capacity(budgets);
        for _ in 0..budgets {
            marked_at.push(parse_num(next(), "marked_at")?);
        }
        let mut kl_at = Vec::with_capacity(budgets);
        for _ in 0..budgets {
            kl_at.push(parse_opt(next(), "kl_at")?);
        }
        Ok(RunMetrics {
            agents,
            ticks,
            max_ticks,
            targets,
            marked,
            ticks_to_mark_all,
            marked_at,
            kl_at,
            kl_final: parse_opt(next(), "kl_final")?,
            rmse_final: parse_opt(next(), "rmse_final")?,
            coverage: parse_num(next(), "coverage")?,
            distance: parse_num(next(), "distance")?,
            sent: parse_num(next(), "sent")?,
            delivered: parse_num(next(), "delivered")?,
            dropped: parse_num(next(), "dropped")?,
            false_marks: parse_num(next(), "false_marks")?,
            lost: parse_num(next(), "lost")?,
            conflicts_mean: parse_num(next(), "conflicts_mean")?,
            conflict_life_median: parse_opt(next(), "conflict_life_median")?,
            conflict_life_p90: parse_opt(next(), "conflict_life_p90")?,
            handovers_per_tile: parse_num(next(), "handovers_per_tile")?,
            duplicated: parse_num(next(), "duplicated")?,
            ownership_bytes: parse_num(next(), "ownership_bytes")?,
        })
    }
}

impl Sample {
    /// The samples of a run: every tick whose map error was sampled, and the last tick.
    ///
    /// Sampled ticks are those with `tick % report.every == 0`; the last tick carries the final
    /// maps' error.
    pub fn from_record(r: &RunRecord) -> Vec<Sample> {
        let every = u64::from(r.scenario.config.report.every.max(1));
        let last = r.timeline.len().saturating_sub(1);
        r.timeline
            .iter()
            .enumerate()
            .filter(|(i, t)| t.tick % every == 0 || *i == last)
            .map(|(i, t)| Sample {
                tick: t.tick,
                // The last sample is the final maps' error, measured when the run ended.
                kl: if i == last {
                    r.final_error.map(|e| e.kl).or(t.kl)
                } else {
                    t.kl
                },
                rmse: if i == last {
                    r.final_error.map(|e| e.rmse).or(t.rmse)
                } else {
                    t.rmse
                },
                marked: t.targets_marked,
                coverage: t.coverage,
            })
            .collect()
    }

    /// The CSV fields: tick, kl, rmse, targets_marked, coverage.
    pub fn fields(&self) -> [String; 5] {
        [
            self.tick.to_string(),
            opt_f(self.kl),
            opt_f(self.rmse),
            self.marked.to_string(),
            self.coverage.to_string(),
        ]
    }

    /// Parse the fields written by [`Sample::fields`].
    pub fn parse(f: &[String]) -> Result<Sample, String> {
        if f.len() != 5 {
            return Err(format!("{} sample fields, expected 5", f.len()));
        }
        Ok(Sample {
            tick: parse_num(&f[0], "tick")?,
            kl: parse_opt(&f[1], "kl")?,
            rmse: parse_opt(&f[2], "rmse")?,
            marked: parse_num(&f[3], "targets_marked")?,
            coverage: parse_num(&f[4], "coverage")?,
        })
    }
}

/// Column names of [`Sample::fields`].
pub const SAMPLE_COLUMNS: [&str; 5] = ["tick", "kl", "rmse", "targets_marked", "coverage"];

fn opt_u(v: Option<u64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

fn opt_f(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

fn parse_num<T: std::str::FromStr>(s: &str, what: &str) -> Result<T, String> {
    s.parse().map_err(|_| format!("{what}: `{s}` is not a valid value"))
}

fn parse_opt<T: std::str::FromStr>(s: &str, what: &str) -> Result<Option<T>, String> {
    if s.is_empty() {
        Ok(None)
    } else {
        parse_num(s, what).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_round_trip_through_csv_fields() {
        let m = RunMetrics {
            agents: 4,
            ticks: 120,
            max_ticks: 500,
            targets: 3,
            marked: 2,
            ticks_to_mark_all: None,
            marked_at: vec![0, 1],
            kl_at: vec![None, Some(0.123_456_789_012_345_67)],
            kl_final: Some(0.1 + 0.2),
            rmse_final: None,
            coverage: 0.75,
            distance: 123.456,
            sent: 10,
            delivered: 30,
            dropped: 2,
            false_marks: 0,
            lost: 1,
            conflicts_mean: 0.25,
            conflict_life_median: Some(2.0),
            conflict_life_p90: None,
            handovers_per_tile: 1.5,
            duplicated: 0.125,
            ownership_bytes: 20.0,
        };
        let f = m.fields();
        assert_eq!(f.len(), metric_columns(&[25, 50]).len());
        assert_eq!(RunMetrics::parse(&f, 2), Ok(m.clone()));
        assert_eq!(m.ticks_or_max(), 500);
        assert!(RunMetrics::parse(&f, 3).is_err());
        let s = Sample {
            tick: 40,
            kl: Some(1.0 / 3.0),
            rmse: None,
            marked: 1,
            coverage: 0.5,
        };
        assert_eq!(Sample::parse(&s.fields()), Ok(s));
    }
}
