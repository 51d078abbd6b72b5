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
    /// A window of the separable pass is bit-identical to a per-cell dot product in tap order.
    ///
    /// The dot product is the original formulation, over the valid taps, borders included; this
    /// holds on grids, kernels and windows of any size (so every block width and the ends are
    /// exercised). Cells outside the window are left as they were.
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

/// A window of the pass is bit-identical to the whole-grid pass inside it.
///
/// It leaves every cell outside it untouched.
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
