//! The sampled agents' map snapshots, assembled from their row chunks.

/// One [`crate::wire::Action::MapRows`] message's rows.
pub(super) struct Part<'a> {
    pub(super) rows: [u32; 2],
    pub(super) mean: &'a [f32],
    pub(super) var: &'a [f32],
    pub(super) responsible: &'a [u8],
    pub(super) precision: &'a [f32],
}

/// Per-agent snapshot rows being assembled.
#[derive(Debug, Default)]
pub(super) struct Assembly {
    pub(super) rows: usize,
    pub(super) mean: Vec<f32>,
    pub(super) var: Vec<f32>,
    pub(super) responsible: Vec<u8>,
    pub(super) precision: Vec<f32>,
}

impl Assembly {
    pub(super) fn add(&mut self, w: usize, h: usize, part: Part<'_>) {
        let Part {
            rows,
            mean,
            var,
            responsible: resp,
            precision: prec,
        } = part;
        let (y0, y1) = (rows[0] as usize, rows[1] as usize);
        if y0 >= y1 || y1 > h || mean.len() != (y1 - y0) * w {
            return;
        }
        if self.mean.len() != w * h {
            self.mean = vec![0.0; w * h];
        }
        self.mean[y0 * w..y1 * w].copy_from_slice(mean);
        if var.len() == mean.len() {
            self.var.resize(w * h, 0.0);
            self.var[y0 * w..y1 * w].copy_from_slice(var);
        }
        if resp.len() == mean.len() {
            self.responsible.resize(w * h, 0);
            self.responsible[y0 * w..y1 * w].copy_from_slice(resp);
        }
        if prec.len() == mean.len() {
            self.precision.resize(w * h, 0.0);
            self.precision[y0 * w..y1 * w].copy_from_slice(prec);
        }
        self.rows += y1 - y0;
    }
}
