//! Aggregates over runs, with their CSV columns and fields; [`super::outputs`] writes them.
//!
//! [`PointStats`] holds medians and percentiles of a point's run metrics, [`timeline`] the median
//! map error over time, and [`ScalingFit`] a sweep's power law of ticks against agents.
//!
//! Ticks to mark all targets are aggregated over `ticks_to_mark_all_or_max`, so a censored run
//! (not every target marked) counts as `max_ticks`; a percentile that such a run enters is a
//! lower bound, flagged by [`PointStats::ticks_median_censored`] and shown as `≥` in tables.

use std::collections::BTreeSet;

use super::metrics::{RunMetrics, Sample};
use super::stats::{median, percentile, LineFit};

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
    /// Whether the 10th percentile involves a censored run.
    pub ticks_p10_censored: bool,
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
    /// Median false marks (marks by any agent on a cell without a target).
    pub false_marks: Option<f64>,
    /// Median of the runs' mean conflicting tiles per tick (region ownership).
    pub conflicts: Option<f64>,
    /// Median of the runs' median conflict lives, ticks (runs with conflicts).
    pub conflict_life: Option<f64>,
    /// Median hand-overs per tile.
    pub handovers: Option<f64>,
    /// Median duplicated-coverage fraction.
    pub duplicated: Option<f64>,
}

/// Whether the `p`-percentile of `n` values uses one of the top `censored`, the censored ones.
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
            ticks_p10_censored: uses_censored(runs.len(), censored, 0.1),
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
            false_marks: med(&|m| Some(m.false_marks as f64)),
            conflicts: med(&|m| Some(m.conflicts_mean)),
            conflict_life: med(&|m| m.conflict_life_median),
            handovers: med(&|m| Some(m.handovers_per_tile)),
            duplicated: med(&|m| Some(m.duplicated)),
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
            "false_marks_median",
            "conflicts_median",
            "conflict_life_median",
            "handovers_per_tile_median",
            "duplicated_median",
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
            self.false_marks,
            self.conflicts,
            self.conflict_life,
            self.handovers,
            self.duplicated,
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
    /// 10th percentile of the KL over the runs.
    pub kl_p10: Option<f64>,
    /// 90th percentile of the KL over the runs.
    pub kl_p90: Option<f64>,
    /// Median RMSE.
    pub rmse: Option<f64>,
    /// Median targets marked.
    pub marked: Option<f64>,
    /// Median coverage.
    pub coverage: Option<f64>,
}

/// The median timeline of several runs.
///
/// The ticks are every tick any run sampled; a run contributes at a tick its latest sample at or
/// before it, so a run that ended early (all targets marked) keeps its final values.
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
            let kls: Vec<f64> = at.iter().filter_map(|s| s.kl).collect();
            TimelinePoint {
                tick: t,
                runs: at.len(),
                kl: median(&kls),
                kl_p10: percentile(&kls, 0.1),
                kl_p90: percentile(&kls, 0.9),
                rmse: med(&|s| s.rmse),
                marked: med(&|s| Some(s.marked as f64)),
                coverage: med(&|s| Some(s.coverage)),
            }
        })
        .collect()
}

/// Column names of a timeline row after the point's own columns.
pub const TIMELINE_COLUMNS: [&str; 8] = [
    "tick",
    "runs",
    "kl_median",
    "rmse_median",
    "targets_marked_median",
    "coverage_median",
    "kl_p10",
    "kl_p90",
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
            num(self.kl_p10),
            num(self.kl_p90),
        ]
    }
}

/// The columns of `fits.csv` after the group and its axes' labels: [`ScalingFit::fields`].
pub const FIT_COLUMNS: [&str; 7] = [
    "runs",
    "censored",
    "exponent",
    "ci95_low",
    "ci95_high",
    "prefactor",
    "exponent_se",
];

/// A power-law fit of ticks to mark all against the number of agents, for one group of points.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalingFit {
    /// The other axes' values, `name=value, ...` (empty for a sweep over agents alone).
    pub group: String,
    /// Runs fitted.
    pub runs: usize,
    /// Of which censored (not every target marked; at max_ticks).
    pub censored: usize,
    /// The fit on (ln agents, ln ticks): slope = exponent, intercept = ln a.
    pub fit: Option<LineFit>,
    /// 95% confidence interval of the exponent.
    pub ci: Option<(f64, f64)>,
}

impl ScalingFit {
    /// The CSV fields, in the order of [`FIT_COLUMNS`] (empty for a missing value).
    pub fn fields(&self) -> Vec<String> {
        vec![
            self.runs.to_string(),
            self.censored.to_string(),
            num(self.fit.map(|x| x.slope)),
            num(self.ci.map(|c| c.0)),
            num(self.ci.map(|c| c.1)),
            num(self.fit.map(|x| x.intercept.exp())),
            num(self.fit.and_then(|x| x.slope_se)),
        ]
    }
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
            conflicts_mean: 0.0,
            conflict_life_median: None,
            conflict_life_p90: None,
            handovers_per_tile: 0.0,
            duplicated: 0.5,
            ownership_bytes: 0.0,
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
        // The spread over the two runs: at tick 0, KL 1 and 3, so p10 1.2 and p90 2.8.
        assert!((t[0].kl_p10.unwrap_or(0.0) - 1.2).abs() < 1e-12, "{:?}", t[0].kl_p10);
        assert!((t[0].kl_p90.unwrap_or(0.0) - 2.8).abs() < 1e-12, "{:?}", t[0].kl_p90);
        assert_eq!(t[0].fields().len(), TIMELINE_COLUMNS.len());
    }
}
