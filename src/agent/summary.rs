//! Summaries of an agent's own evicted observations, sent to a peer that missed them.

use crate::belief::Belief;
use crate::wire::{self, PeerBody};

/// A summary of `ev`'s accumulators (own observations `0..covers`) in row chunks.
///
/// A chunk whose cells have no precision is left out (absorbing it changes no cell: see
/// [`Belief::absorb_summary`]), but for the last, which tells the receiver the summary is over.
pub(super) fn summary_chunks(ev: &Belief, covers: u64) -> Vec<PeerBody> {
    let (w, h) = (ev.width(), ev.height());
    let (prec, info, evidence) = ev.accumulators();
    let decoy = ev.decoy_evidence();
    let per = wire::rows_per_chunk(w, if decoy.is_empty() { 32 } else { 42 });
    let mut out = Vec::new();
    let mut y0 = 0;
    while y0 < h {
        let y1 = (y0 + per).min(h);
        let span = y0 * w..y1 * w;
        if y1 < h && prec[span.clone()].iter().all(|&p| p == 0) {
            y0 = y1;
            continue;
        }
        out.push(PeerBody::Summary {
            covers,
            rows: [y0 as u32, y1 as u32],
            prec: prec[span.clone()].to_vec(),
            info: info[span.clone()].to_vec(),
            evidence: evidence[span.clone()].to_vec(),
            decoy: if decoy.is_empty() { Vec::new() } else { decoy[span].to_vec() },
        });
        y0 = y1;
    }
    out
}
