//! The files every experiment writes from its outcome: per-point aggregates and timelines.
//!
//! They are the per-point aggregates (`points.csv` or `compare.csv`), the median timelines
//! (`timelines.csv`) and the median map error over time (`map_error.png`).
//!
//! [`by_point`] groups an [`Outcome`]'s results by point in plan order, [`point_stats`]
//! aggregates each group into a [`PointStats`], and the writers put `point`, the plan's label
//! columns and the aggregate's fields on each row.

use std::path::Path;

use super::error::ExperimentError;
use super::metrics::{RunMetrics, Sample};
use super::plan::{Outcome, Plan, RunResult};
use super::store;
use super::summary::{timeline, PointStats, TimelinePoint, TIMELINE_COLUMNS};
use crate::figures::{self, Series};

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

/// Most points whose map error spread `map_error.png` shades.
pub const MAX_SHADED: usize = 4;

/// Write every point's median timeline to `timelines.csv` and draw it in `map_error.png`.
///
/// The CSV is one long table (`point`, the labels, then [`TIMELINE_COLUMNS`]); the figure is the
/// median map error over time, one line per point, with the p10–p90 of seeds shaded when there
/// are at most [`MAX_SHADED`] points.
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
    // Spreads of more than a few points overlap into one smear: those get their lines only.
    let shaded = timelines.len() <= MAX_SHADED;
    let bands: Vec<Vec<(f64, f64, f64)>> = timelines
        .iter()
        .filter(|_| shaded)
        .map(|t| {
            t.iter()
                .filter_map(|r| Some((r.tick as f64, r.kl_p10?, r.kl_p90?)))
                .collect()
        })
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
            band: bands.get(i).map_or(&[], Vec::as_slice),
        })
        .collect();
    figure(
        "map_error.png",
        figures::line_chart(
            &dir.join("map_error.png"),
            if shaded {
                "Map error over time (median, p10–p90 of seeds)"
            } else {
                "Map error over time (median over seeds)"
            },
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
