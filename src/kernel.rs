//! Separable Gaussian kernels and their convolution over grids.
//!
//! Footprints, the predicted map's smoothing and the responsible map's gain rates are all
//! convolutions with separable Gaussians: a 2-D pass costs two 1-D passes (rows, then columns).
//! Borders are handled by truncating the kernel (zero padding), which is what a clipped sensor
//! footprint does.

/// A 1-D Gaussian kernel `exp(-d²/2s²)` for `d` in `-r..=r` (unnormalised: the centre weight is 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Kernel1d {
    radius: usize,
    taps: Vec<f32>,
}

impl Kernel1d {
    /// A kernel of half-width `radius` and std `spread` (cells). `spread` must be positive.
    pub fn gaussian(radius: usize, spread: f64) -> Self {
        assert!(spread > 0.0 && spread.is_finite(), "kernel spread must be positive");
        let taps = (0..=2 * radius)
            .map(|i| {
                let d = i as f64 - radius as f64;
                (-d * d / (2.0 * spread * spread)).exp() as f32
            })
            .collect();
        Self { radius, taps }
    }

    /// Half-width, cells.
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// The taps, `2·radius + 1` of them, centre in the middle.
    pub fn taps(&self) -> &[f32] {
        &self.taps
    }

    /// Weight at offset `d` (|d| ≤ radius).
    #[inline]
    pub fn at(&self, d: i32) -> f32 {
        self.taps[(d + self.radius as i32) as usize]
    }

    /// Sum of the 2-D kernel `k(dx)·k(dy)` over its full square.
    pub fn sum_2d(&self) -> f64 {
        let s: f64 = self.taps.iter().map(|&t| f64::from(t)).sum();
        s * s
    }
}

/// Scratch space for [`convolve`], reused across calls so the hot path does not allocate.
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    tmp: Vec<f32>,
}

/// `out = k ⊛ src` over a `width × height` row-major grid with the separable kernel `k(x)·k(y)`.
///
/// Values outside the grid count as zero. Only rows `y0..y1` of `out` are written (all columns);
/// pass `0..height` for the whole grid.
pub fn convolve(
    src: &[f32],
    width: usize,
    height: usize,
    k: &Kernel1d,
    rows: std::ops::Range<usize>,
    scratch: &mut Scratch,
    out: &mut [f32],
) {
    convolve_window(src, width, height, k, 0..width, rows, scratch, out);
}

crate::avx2_dispatch! {
    /// [`convolve`] restricted to the output window `cols × rows`.
    ///
    /// Only those cells of `out` are written, each bit-identical to what the whole-grid pass writes
    /// there (every output sums the same taps in the same order). This is what lets a map refresh
    /// recompute only the region a belief change can reach.
    #[allow(clippy::too_many_arguments)]
    pub fn convolve_window(
        src: &[f32],
        width: usize,
        height: usize,
        k: &Kernel1d,
        cols: std::ops::Range<usize>,
        rows: std::ops::Range<usize>,
        scratch: &mut Scratch,
        out: &mut [f32],
    ) {
        debug_assert_eq!(src.len(), width * height);
        debug_assert_eq!(out.len(), width * height);
        let (c0, c1) = (cols.start, cols.end.min(width));
        if c0 >= c1 {
            return;
        }
        let r = k.radius;
        let taps = &k.taps;
        // Horizontal pass over the rows the vertical pass needs.
        let need0 = rows.start.saturating_sub(r);
        let need1 = (rows.end + r).min(height);
        scratch.tmp.resize(width * height, 0.0);
        let tmp = &mut scratch.tmp;
        // Outputs whose every tap falls inside the row are summed a block of neighbouring outputs
        // at a time, each block's sums held in registers over the taps; the few near the row's ends
        // sum only their valid taps. Every output sums its taps in increasing order from zero, as a
        // per-cell dot product does, so the results are the same bits either way.
        let in0 = r.max(c0).min(c1);
        let in1 = width.saturating_sub(r).min(c1).max(in0);
        for y in need0..need1 {
            let row = &src[y * width..(y + 1) * width];
            let trow = &mut tmp[y * width..(y + 1) * width];
            for x in (c0..in0).chain(in1..c1) {
                let lo = x.saturating_sub(r);
                let hi = (x + r + 1).min(width);
                let mut acc = 0.0f32;
                for (a, &kt) in row[lo..hi].iter().zip(&taps[lo + r - x..]) {
                    acc += a * kt;
                }
                trow[x] = acc;
            }
            if in0 == in1 {
                continue;
            }
            // Output x reads row[x - r..=x + r]: the block at x reads from x - r on.
            let (done, blocks) = sum_blocks::<32>(
                &row[in0 - r..],
                taps.len(),
                in1 - in0,
                |t| taps[t],
                1,
                &mut trow[in0..in1],
            );
            let (more, _) = sum_blocks::<8>(
                &row[in0 - r + done..],
                taps.len(),
                blocks,
                |t| taps[t],
                1,
                &mut trow[in0 + done..in1],
            );
            for x in in0 + done + more..in1 {
                let mut acc = 0.0f32;
                for (a, &kt) in row[x - r..=x + r].iter().zip(taps) {
                    acc += a * kt;
                }
                trow[x] = acc;
            }
        }
        // Vertical pass: each output sums its column's valid taps, top to bottom, a block of
        // neighbouring columns at a time.
        let n = c1 - c0;
        for y in rows {
            let lo = y.saturating_sub(r);
            let hi = (y + r + 1).min(height);
            let orow = &mut out[y * width + c0..y * width + c1];
            let col = &tmp[lo * width + c0..];
            let weight = |i: usize| taps[lo + i + r - y];
            let (done, left) = sum_blocks::<32>(col, hi - lo, n, weight, width, orow);
            let (more, _) = sum_blocks::<8>(&col[done..], hi - lo, left, weight, width, &mut orow[done..]);
            for x in done + more..n {
                let mut acc = 0.0f32;
                for i in 0..hi - lo {
                    acc += weight(i) * col[i * width + x];
                }
                orow[x] = acc;
            }
        }
    }
}

/// Weighted sums of `terms` strided inputs for whole blocks of `L` neighbouring outputs.
///
/// The blocks are taken out of `n` outputs; output `x` is `Σ_i weight(i)·src[i·stride + x]`, added
/// in increasing `i` from zero. Each block's `L` sums stay in registers over the terms. Returns the
/// outputs written (a multiple of `L`) and how many are left.
#[inline(always)]
fn sum_blocks<const L: usize>(
    src: &[f32],
    terms: usize,
    n: usize,
    weight: impl Fn(usize) -> f32,
    stride: usize,
    out: &mut [f32],
) -> (usize, usize) {
    let mut x = 0;
    while x + L <= n {
        let mut acc = [0.0f32; L];
        for i in 0..terms {
            let w = weight(i);
            let at = i * stride + x;
            for (a, &v) in acc.iter_mut().zip(&src[at..at + L]) {
                *a += v * w;
            }
        }
        out[x..x + L].copy_from_slice(&acc);
        x += L;
    }
    (x, n - x)
}

#[cfg(test)]
mod tests;
