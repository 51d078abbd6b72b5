//! The learning curve: blocks of episodes over replicas, written as CSV and PNG with the models.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{EpisodeRow, TrainError, TrainOutcome};
use crate::figures::{self, Series};
use crate::model;

/// One block of the learning curve over replicas; a line of `learning_blocks.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockRow {
    /// Block number, from 0.
    pub block: u64,
    /// Episodes done at the block's end (per replica).
    pub episodes: u64,
    /// Replicas with a full block.
    pub replicas: u64,
    /// Median over replicas of the block's mean ticks to mark all (`max_ticks` when not all).
    pub ticks_median: f64,
    /// Least and largest over replicas.
    pub ticks_min: f64,
    /// See `ticks_min`.
    pub ticks_max: f64,
    /// Median over replicas of the block's share of episodes that marked every target.
    pub all_marked: f64,
}

/// The learning curve in blocks of `block` episodes: per replica the block's mean ticks, then
/// the median and range over replicas.
pub fn blocks(curve: &[EpisodeRow], block: u64) -> Vec<BlockRow> {
    let block = block.max(1);
    let mut per: BTreeMap<u64, BTreeMap<u64, Vec<&EpisodeRow>>> = BTreeMap::new();
    for r in curve {
        per.entry(r.episode / block)
            .or_default()
            .entry(r.replica)
            .or_default()
            .push(r);
    }
    per.into_iter()
        .filter_map(|(b, reps)| {
            let full: Vec<&Vec<&EpisodeRow>> = reps.values().filter(|v| v.len() as u64 == block).collect();
            if full.is_empty() {
                return None;
            }
            let mut means: Vec<f64> = full
                .iter()
                .map(|v| v.iter().map(|r| r.ticks as f64).sum::<f64>() / v.len() as f64)
                .collect();
            let mut done: Vec<f64> = full
                .iter()
                .map(|v| v.iter().filter(|r| r.all_marked).count() as f64 / v.len() as f64)
                .collect();
            means.sort_by(f64::total_cmp);
            done.sort_by(f64::total_cmp);
            Some(BlockRow {
                block: b,
                episodes: (b + 1) * block,
                replicas: full.len() as u64,
                ticks_median: crate::stats::median(&means).unwrap_or(f64::NAN),
                ticks_min: means[0],
                ticks_max: means[means.len() - 1],
                all_marked: crate::stats::median(&done).unwrap_or(f64::NAN),
            })
        })
        .collect()
}

/// Write the models, `learning_curve.csv`, `learning_blocks.csv` and `learning_curve.png` into
/// `out`; `block` is the curve's block size.
///
/// Returns the files written.
pub fn write_outputs(out: &Path, outcome: &TrainOutcome, block: u64) -> Result<Vec<PathBuf>, TrainError> {
    let io = |path: &Path, e: &dyn std::fmt::Display| TrainError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| io(out, &e))?;
    let mut files = Vec::new();
    for (r, models) in outcome.models.iter().enumerate() {
        let dir = if r == 0 {
            out.to_path_buf()
        } else {
            out.join(format!("replica-{r}"))
        };
        for (kind, m) in models {
            let path = dir.join(format!("{kind}.bin"));
            model::save(&path, m)?;
            files.push(path);
        }
    }
    let csv_out = |name: &str, rows: &mut dyn FnMut(&mut csv::Writer<std::fs::File>) -> Result<(), csv::Error>| {
        let path = out.join(name);
        let mut w = csv::Writer::from_path(&path).map_err(|e| io(&path, &e))?;
        rows(&mut w).map_err(|e| io(&path, &e))?;
        w.flush().map_err(|e| io(&path, &e))?;
        Ok::<PathBuf, TrainError>(path)
    };
    files.push(csv_out("learning_curve.csv", &mut |w| {
        outcome.curve.iter().try_for_each(|r| w.serialize(r))
    })?);
    let rows = blocks(&outcome.curve, block);
    files.push(csv_out("learning_blocks.csv", &mut |w| {
        rows.iter().try_for_each(|r| w.serialize(r))
    })?);
    let png = out.join("learning_curve.png");
    let median: Vec<(f64, f64)> = rows.iter().map(|b| (b.episodes as f64, b.ticks_median)).collect();
    let band: Vec<(f64, f64, f64)> = rows
        .iter()
        .map(|b| (b.episodes as f64, b.ticks_min, b.ticks_max))
        .collect();
    let replicas = outcome.models.len();
    figures::line_chart(
        &png,
        &format!("TD training: mean ticks to mark every target per {block} episodes"),
        "episodes",
        "ticks (max_ticks when not all marked)",
        &[Series {
            label: format!("median of {replicas} training seeds (band: range)"),
            color: figures::category_color(0),
            points: &median,
            band: &band,
        }],
        false,
    )
    .map_err(|e| io(&png, &e))?;
    files.push(png);
    Ok(files)
}
