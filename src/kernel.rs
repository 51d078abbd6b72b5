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

/// `out = k ⊛ src` over a `width × height` row-major grid with the separable kernel `k(x)·k(y)`,
/// zero outside the grid. Only rows `y0..y1` of `out` are written (all columns); pass `0..height`
/// for the whole grid.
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
    /// [`convolve`] restricted to the output window `cols × rows`: only those cells of `out` are
    /// written, each bit-identical to what the whole-grid pass writes there (every output sums the
    /// same taps in the same order). This is what lets a map refresh recompute only the region a
    /// belief change can reach.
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

/// Weighted sums of `terms` strided inputs for whole blocks of `L` neighbouring outputs, out of
/// `n`: output `x` is `Σ_i weight(i)·src[i·stride + x]`, added in increasing `i` from zero. Each
/// block's `L` sums stay in registers over the terms. Returns the outputs written (a multiple of
/// `L`) and how many are left.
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
mod tests {
    use super::*;

    /// A unit impulse convolves into the kernel itself, and the 2-D sum matches `sum_2d`.
    #[test]
    fn impulse_response_is_the_kernel() {
        let (w, h) = (21, 17);
        let mut src = vec![0.0f32; w * h];
        src[8 * w + 10] = 1.0;
        let k = Kernel1d::gaussian(4, 1.7);
        let mut out = vec![0.0f32; w * h];
        convolve(&src, w, h, &k, 0..h, &mut Scratch::default(), &mut out);
        for dy in -4i32..=4 {
            for dx in -4i32..=4 {
                let v = out[((8 + dy) as usize) * w + (10 + dx) as usize];
                assert!((v - k.at(dx) * k.at(dy)).abs() < 1e-6);
            }
        }
        let total: f64 = out.iter().map(|&v| f64::from(v)).sum();
        assert!((total - k.sum_2d()).abs() < 1e-4);
    }

    /// The separable pass equals the direct 2-D sum, including at borders.
    #[test]
    fn separable_equals_direct() {
        let (w, h) = (13, 9);
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32 / 11.0).collect();
        let k = Kernel1d::gaussian(3, 1.2);
        let mut out = vec![0.0f32; w * h];
        convolve(&src, w, h, &k, 0..h, &mut Scratch::default(), &mut out);
        for y in 0..h as i32 {
            for x in 0..w as i32 {
                let mut acc = 0.0f64;
                for dy in -3..=3 {
                    for dx in -3..=3 {
                        let (xx, yy) = (x + dx, y + dy);
                        if xx >= 0 && yy >= 0 && xx < w as i32 && yy < h as i32 {
                            acc += f64::from(src[yy as usize * w + xx as usize] * k.at(dx) * k.at(dy));
                        }
                    }
                }
                assert!((acc - f64::from(out[y as usize * w + x as usize])).abs() < 1e-4);
            }
        }
    }

    proptest::proptest! {
        /// A window of the separable pass is bit-identical to a per-cell dot product in tap
        /// order (the original formulation) over the valid taps, borders included, on grids,
        /// kernels and windows of any size (so every block width and the ends are exercised);
        /// cells outside the window are left as they were.
        #[test]
        fn blocked_pass_is_bit_identical_to_the_dot_product(
            w in 1usize..90,
            h in 1usize..30,
            r in 0usize..24,
            spread in 0.3f64..8.0,
            cells in proptest::collection::vec(proptest::prop_oneof![-10.0f32..10.0, proptest::strategy::Just(-0.0f32)], 90 * 30),
            window in proptest::array::uniform4(0usize..100),
        ) {
            let src = &cells[..w * h];
            let k = Kernel1d::gaussian(r, spread);
            let (c0, c1) = (window[0] % w, (window[0] % w + 1 + window[1]).min(w));
            let (r0, r1) = (window[2] % h, (window[2] % h + 1 + window[3]).min(h));
            let mut out = vec![f32::NAN; w * h];
            convolve_window(src, w, h, &k, c0..c1, r0..r1, &mut Scratch::default(), &mut out);
            let mut tmp = vec![0.0f32; w * h];
            for y in 0..h {
                for x in 0..w {
                    let lo = x.saturating_sub(r);
                    let hi = (x + r + 1).min(w);
                    let mut acc = 0.0f32;
                    let taps = &k.taps()[lo + r - x..hi + r - x];
                    for (a, b) in src[y * w + lo..y * w + hi].iter().zip(taps) {
                        acc += a * b;
                    }
                    tmp[y * w + x] = acc;
                }
            }
            for y in 0..h {
                for x in 0..w {
                    let got = out[y * w + x];
                    if !((c0..c1).contains(&x) && (r0..r1).contains(&y)) {
                        proptest::prop_assert!(got.is_nan(), "({}, {}) outside the window was written", x, y);
                        continue;
                    }
                    let lo = y.saturating_sub(r);
                    let hi = (y + r + 1).min(h);
                    let mut acc = 0.0f32;
                    for yy in lo..hi {
                        acc += k.taps()[yy + r - y] * tmp[yy * w + x];
                    }
                    proptest::prop_assert_eq!(acc.to_bits(), got.to_bits(), "r = {} at ({}, {})", r, x, y);
                }
            }
        }
    }

    /// A window of the pass is bit-identical to the whole-grid pass inside it and leaves every
    /// cell outside it untouched.
    #[test]
    fn window_equals_the_whole_pass_inside_and_touches_nothing_outside() {
        let (w, h) = (41, 29);
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 7919) % 1013) as f32 / 97.0 - 3.0).collect();
        let k = Kernel1d::gaussian(5, 1.9);
        let mut whole = vec![0.0f32; w * h];
        convolve(&src, w, h, &k, 0..h, &mut Scratch::default(), &mut whole);
        for (cols, rows) in [
            (0..w, 0..h),
            (3..17, 2..9),
            (0..4, 20..29),
            (30..41, 0..1),
            (10..11, 14..15),
        ] {
            let mut out = vec![-7.0f32; w * h];
            convolve_window(
                &src,
                w,
                h,
                &k,
                cols.clone(),
                rows.clone(),
                &mut Scratch::default(),
                &mut out,
            );
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    if cols.contains(&x) && rows.contains(&y) {
                        assert_eq!(out[i].to_bits(), whole[i].to_bits(), "({x}, {y})");
                    } else {
                        assert_eq!(out[i], -7.0, "({x}, {y}) outside the window was written");
                    }
                }
            }
        }
    }
}
