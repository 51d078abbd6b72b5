//! `timeline.csv`: one line per tick of a run, its columns named after [`TimelineRow`]'s fields.

use std::path::Path;

use serde::Serialize;

use super::{io_err, ReportError};
use crate::runtime::{RunRecord, TimelineRow};

/// Serialise a number with six decimals, as `timeline.csv` writes fractions and map errors.
fn six_decimals<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{v:.6}"))
}

/// [`six_decimals`], or an empty field for none.
fn six_decimals_opt<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => six_decimals(v, s),
        None => s.serialize_none(),
    }
}

/// One line of `timeline.csv`: a [`TimelineRow`], its columns named after the fields.
#[derive(Serialize)]
struct TimelineLine {
    tick: u64,
    #[serde(serialize_with = "six_decimals_opt")]
    kl: Option<f64>,
    #[serde(serialize_with = "six_decimals_opt")]
    rmse: Option<f64>,
    #[serde(serialize_with = "six_decimals")]
    coverage: f64,
    targets_marked: usize,
    sent: u64,
    delivered: u64,
    dropped: u64,
    repair_bytes: u64,
    #[serde(serialize_with = "six_decimals_opt")]
    divergence: Option<f64>,
    agreeing: Option<usize>,
    conflicts: usize,
    handovers: usize,
    #[serde(serialize_with = "six_decimals")]
    duplicated: f64,
    orphans: usize,
    live: usize,
}

impl From<&TimelineRow> for TimelineLine {
    fn from(t: &TimelineRow) -> Self {
        TimelineLine {
            tick: t.tick,
            kl: t.kl,
            rmse: t.rmse,
            coverage: t.coverage,
            targets_marked: t.targets_marked,
            sent: t.sent,
            delivered: t.delivered,
            dropped: t.dropped,
            repair_bytes: t.repair_bytes,
            divergence: t.divergence,
            agreeing: t.agreeing,
            conflicts: t.conflicts,
            handovers: t.handovers,
            duplicated: t.duplicated,
            orphans: t.orphans,
            live: t.live,
        }
    }
}

/// Write `timeline.csv`: a header from [`TimelineLine`]'s fields, then a line per tick.
pub(super) fn write(path: &Path, r: &RunRecord) -> Result<(), ReportError> {
    let f = std::fs::File::create(path).map_err(io_err(path))?;
    let mut out = csv::Writer::from_writer(f);
    for t in &r.timeline {
        out.serialize(TimelineLine::from(t))
            .map_err(|e| io_err(path)(e.into()))?;
    }
    out.flush().map_err(io_err(path))
}
