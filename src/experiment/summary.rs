//! Aggregates over the seeds of each point: [`PointStats`] (medians and percentiles of the run
//! metrics) and [`timeline`] (the median map error over time), with their CSV forms.
//!
//! Ticks to mark all targets are aggregated over `ticks_to_mark_all_or_max`, so a censored run
//! (not every target marked) counts as `max_ticks`; a percentile that such a run enters is a
//! lower bound, flagged by [`PointStats::ticks_median_censored`] and shown as `≥` in tables.

use std::collections::BTreeSet;
use std::path::Path;

use super::metrics::{RunMetrics, Sample};
use super::plan::{Outcome, Plan, RunResult};
use super::stats::{median, percentile};
use super::store;
use super::ExperimentError;
use crate::figures::{self, Series};

/// Aggregates of one point's runs.
#[derive(Debug, Clone, PartialEq)]
pub struct PointStats {
    /// Runs aggregated.
    pub runs: usize,
    /// Runs that marked every target.
    pub all_marked: usize,
    /// 10th percentile of ticks to mark all (censored runs at `max_ticks`).
    pub ticks_p10: Option<f64>,
    /// Median of the same.
    pub ticks_median: Option<f64>,
    /// 90th percentile of the same.
    pub ticks_p90: Option<f64>,
    /// Whether the median involves a censored run (so it is a lower bound).
    pub ticks_median_censored: bool,
    /// Whether the 90th percentile involves a censored run.
    pub ticks_p90_censored: bool,
    /// Median targets marked within each budget.
    pub marked_at: Vec<Option<f64>>,
    /// Median KL within each budget.
    pub kl_at: Vec<Option<f64>>,
    /// Median final KL.
    pub kl_final: Option<f64>,
    /// Median final RMSE.
    pub rmse_final: Option<f64>,
    /// Median coverage.
    pub coverage: Option<f64>,
    /// Median distance travelled (all agents), cells.
    pub distance: Option<f64>,
    /// Median messages sent.
    pub sent: Option<f64>,
    /// Median deliveries.
    pub delivered: Option<f64>,
    /// Median drops.
    pub dropped: Option<f64>,
}

/// Whether the `p`-percentile of `n` values, the top `censored` of which are censored, uses a
/// censored value.
fn uses_censored(n: usize, censored: usize, p: f64) -> bool {
    if n == 0 || censored == 0 {
        return false;
    }
    let h = p * (n - 1) as f64;
    h.ceil() as usize >= n - censored
}

impl PointStats {
    /// Aggregate runs (any order).
    pub fn of(runs: &[&RunMetrics], budgets: usize) -> PointStats {
        let col = |f: &dyn Fn(&RunMetrics) -> Option<f64>| -> Vec<f64> { runs.iter().filter_map(|m| f(m)).collect() };
        let ticks = col(&|m| Some(m.ticks_or_max() as f64));
        let all_marked = runs.iter().filter(|m| m.all_marked()).count();
        let censored = runs.len() - all_marked;
        let med = |f: &dyn Fn(&RunMetrics) -> Option<f64>| median(&col(f));
        PointStats {
            runs: runs.len(),
            all_marked,
            ticks_p10: percentile(&ticks, 0.1),
            ticks_median: median(&ticks),
            ticks_p90: percentile(&ticks, 0.9),
            ticks_median_censored: uses_censored(runs.len(), censored, 0.5),
            ticks_p90_censored: uses_censored(runs.len(), censored, 0.9),
            marked_at: (0..budgets)
                .map(|b| med(&|m| m.marked_at.get(b).map(|&v| v as f64)))
                .collect(),
            kl_at: (0..budgets)
                .map(|b| med(&|m| m.kl_at.get(b).copied().flatten()))
                .collect(),
            kl_final: med(&|m| m.kl_final),
            rmse_final: med(&|m| m.rmse_final),
            coverage: med(&|m| Some(m.coverage)),
            distance: med(&|m| Some(m.distance)),
            sent: med(&|m| Some(m.sent as f64)),
            delivered: med(&|m| Some(m.delivered as f64)),
            dropped: med(&|m| Some(m.dropped as f64)),
        }
    }

    /// Column names of [`PointStats::fields`].
    pub fn columns(budgets: &[u64]) -> Vec<String> {
        let mut c: Vec<String> = ["runs", "all_marked", "ticks_p10", "ticks_median", "ticks_p90"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        c.extend(budgets.iter().map(|b| format!("marked_at_{b}_median")));
        c.extend(budgets.iter().map(|b| format!("kl_at_{b}_median")));
        for s in [
            "kl_final_median",
            "rmse_final_median",
            "coverage_median",
            "distance_median",
            "sent_median",
            "delivered_median",
            "dropped_median",
        ] {
            c.push(s.into());
        }
        c
    }

    /// The CSV fields (empty for a missing value).
    pub fn fields(&self) -> Vec<String> {
        let mut f = vec![
            self.runs.to_string(),
            self.all_marked.to_string(),
            num(self.ticks_p10),
            num(self.ticks_median),
            num(self.ticks_p90),
        ];
        f.extend(self.marked_at.iter().map(|&v| num(v)));
        f.extend(self.kl_at.iter().map(|&v| num(v)));
        for v in [
            self.kl_final,
            self.rmse_final,
            self.coverage,
            self.distance,
            self.sent,
            self.delivered,
            self.dropped,
        ] {
            f.push(num(v));
        }
        f
    }
}

/// A CSV number: shortest round-trip form, empty for none.
pub fn num(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// A number for a table: integers as such, others with `digits` decimals, `–` for none.
pub fn show(v: Option<f64>, digits: usize) -> String {
    match v {
        None => "–".to_string(),
        Some(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{x:.0}"),
        Some(x) => format!("{x:.digits$}"),
    }
}

/// One row of a point's timeline: medians over its runs at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct TimelinePoint {
    /// The tick.
    pub tick: u64,
    /// Runs with a value at this tick.
    pub runs: usize,
    /// Median KL, nats.
    pub kl: Option<f64>,
    /// Median RMSE.
    pub rmse: Option<f64>,
    /// Median targets marked.
    pub marked: Option<f64>,
    /// Median coverage.
    pub coverage: Option<f64>,
}

/// The median timeline of several runs. The ticks are every tick any run sampled; a run
/// contributes at a tick its latest sample at or before it, so a run that ended early (all
/// targets marked) keeps its final values.
pub fn timeline(runs: &[&[Sample]]) -> Vec<TimelinePoint> {
    let ticks: BTreeSet<u64> = runs.iter().flat_map(|r| r.iter().map(|s| s.tick)).collect();
    let mut sorted: Vec<Vec<Sample>> = runs.iter().map(|r| r.to_vec()).collect();
    for r in &mut sorted {
        r.sort_by_key(|s| s.tick);
    }
    ticks
        .into_iter()
        .map(|t| {
            let at: Vec<Sample> = sorted
                .iter()
                .filter_map(|r| r.iter().take_while(|s| s.tick <= t).last().copied())
                .collect();
            let med = |f: &dyn Fn(&Sample) -> Option<f64>| median(&at.iter().filter_map(f).collect::<Vec<_>>());
            TimelinePoint {
                tick: t,
                runs: at.len(),
                kl: med(&|s| s.kl),
                rmse: med(&|s| s.rmse),
                marked: med(&|s| Some(s.marked as f64)),
                coverage: med(&|s| Some(s.coverage)),
            }
        })
        .collect()
}

/// Column names of a timeline row after the point's own columns.
pub const TIMELINE_COLUMNS: [&str; 6] = [
    "tick",
    "runs",
    "kl_median",
    "rmse_median",
    "targets_marked_median",
    "coverage_median",
];

impl TimelinePoint {
    /// The CSV fields, in the order of [`TIMELINE_COLUMNS`].
    pub fn fields(&self) -> Vec<String> {
        vec![
            self.tick.to_string(),
            self.runs.to_string(),
            num(self.kl),
            num(self.rmse),
            num(self.marked),
            num(self.coverage),
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// Files shared by every experiment
// ---------------------------------------------------------------------------------------------

/// Each point's results, in plan order (failed runs left out).
pub fn by_point<'a>(plan: &Plan, outcome: &'a Outcome) -> Vec<Vec<&'a RunResult>> {
    let mut per: Vec<Vec<&RunResult>> = vec![Vec::new(); plan.points.len()];
    for (&i, r) in &outcome.results {
        per[plan.jobs[i].point].push(r);
    }
    per
}

/// Aggregate every point.
pub fn point_stats(plan: &Plan, per_point: &[Vec<&RunResult>]) -> Vec<PointStats> {
    per_point
        .iter()
        .map(|runs| {
            let m: Vec<&RunMetrics> = runs.iter().map(|r| &r.metrics).collect();
            PointStats::of(&m, plan.budgets.len())
        })
        .collect()
}

/// Write per-point aggregates: `point`, the labels, then [`PointStats::columns`].
pub fn write_points(path: &Path, plan: &Plan, stats: &[PointStats]) -> Result<(), ExperimentError> {
    let mut header = vec!["point".to_string()];
    header.extend(plan.label_columns());
    header.extend(PointStats::columns(&plan.budgets));
    store::rewrite(
        path,
        &header,
        plan.points.iter().zip(stats).map(|(p, s)| {
            let mut f = vec![p.id.clone()];
            f.extend(p.labels.iter().cloned());
            f.extend(s.fields());
            f
        }),
    )
}

/// Every point's median timeline, written as one long CSV (`point`, the labels, then
/// [`TIMELINE_COLUMNS`]) and drawn as the median map error over time, one line per point.
pub fn write_timelines(
    dir: &Path,
    plan: &Plan,
    per_point: &[Vec<&RunResult>],
) -> Result<Vec<Vec<TimelinePoint>>, ExperimentError> {
    let timelines: Vec<Vec<TimelinePoint>> = per_point
        .iter()
        .map(|runs| {
            let s: Vec<&[Sample]> = runs.iter().map(|r| r.samples.as_slice()).collect();
            timeline(&s)
        })
        .collect();
    let mut header = vec!["point".to_string()];
    header.extend(plan.label_columns());
    header.extend(TIMELINE_COLUMNS.iter().map(|s| s.to_string()));
    let mut rows = Vec::new();
    for (p, t) in plan.points.iter().zip(&timelines) {
        for row in t {
            let mut f = vec![p.id.clone()];
            f.extend(p.labels.iter().cloned());
            f.extend(row.fields());
            rows.push(f);
        }
    }
    store::rewrite(&dir.join("timelines.csv"), &header, rows)?;
    let points: Vec<Vec<(f64, f64)>> = timelines
        .iter()
        .map(|t| t.iter().filter_map(|r| r.kl.map(|k| (r.tick as f64, k))).collect())
        .collect();
    let series: Vec<Series> = plan
        .points
        .iter()
        .zip(&points)
        .enumerate()
        .map(|(i, (p, pts))| Series {
            label: p.id.clone(),
            color: figures::category_color(i),
            points: pts,
        })
        .collect();
    figure(
        "map_error.png",
        figures::line_chart(
            &dir.join("map_error.png"),
            "Map error over time (median over seeds)",
            "tick",
            "KL (nats)",
            &series,
            false,
        ),
    )?;
    Ok(timelines)
}

/// Name a figure's error.
pub fn figure(name: &str, r: Result<(), figures::FigureError>) -> Result<(), ExperimentError> {
    r.map_err(|source| ExperimentError::Figure {
        name: name.to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(ticks: Option<u64>, kl: f64) -> RunMetrics {
        RunMetrics {
            agents: 2,
            ticks: ticks.unwrap_or(100),
            max_ticks: 100,
            targets: 2,
            marked: if ticks.is_some() { 2 } else { 1 },
            ticks_to_mark_all: ticks,
            marked_at: vec![1],
            kl_at: vec![Some(kl)],
            kl_final: Some(kl),
            rmse_final: None,
            coverage: 0.5,
            distance: 10.0,
            sent: 4,
            delivered: 8,
            dropped: 0,
            false_marks: 0,
            lost: 0,
        }
    }

    #[test]
    fn censored_runs_count_as_max_ticks_and_flag_the_percentiles_they_enter() {
        let rs = [run(Some(20), 0.3), run(Some(40), 0.1), run(None, 0.2)];
        let refs: Vec<&RunMetrics> = rs.iter().collect();
        let s = PointStats::of(&refs, 1);
        assert_eq!((s.runs, s.all_marked), (3, 2));
        assert_eq!(s.ticks_median, Some(40.0));
        assert!(!s.ticks_median_censored);
        // h = 0.9 · 2 = 1.8: between 40 and the censored 100.
        assert_eq!(s.ticks_p90, Some(40.0 + 0.8 * 60.0));
        assert!(s.ticks_p90_censored);
        assert_eq!(s.kl_final, Some(0.2));
        assert_eq!(s.fields().len(), PointStats::columns(&[25]).len());
    }

    #[test]
    fn timelines_carry_a_finished_run_forward() {
        let s = |tick, kl| Sample {
            tick,
            kl: Some(kl),
            rmse: None,
            marked: 0,
            coverage: 0.0,
        };
        let a = [s(0, 1.0), s(10, 0.5), s(20, 0.2)];
        let b = [s(0, 3.0), s(7, 0.1)];
        let t = timeline(&[&a, &b]);
        let ticks: Vec<u64> = t.iter().map(|p| p.tick).collect();
        assert_eq!(ticks, vec![0, 7, 10, 20]);
        assert_eq!(t[0].kl, Some(2.0));
        assert!((t[1].kl.unwrap_or(0.0) - 0.55).abs() < 1e-12);
        assert!((t[3].kl.unwrap_or(0.0) - 0.15).abs() < 1e-12);
        assert!(t.iter().all(|p| p.runs == 2));
    }
}
