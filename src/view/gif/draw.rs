//! Drawing on a frame of palette indices: the canvas, and the shapes of targets, decoys and
//! agents.

use super::{BLACK, WHITE};

/// The centre pixel of cell `p`, row 0 at the bottom.
pub(super) fn centre(grid_h: u32, s: i32, p: [u16; 2]) -> (i32, i32) {
    let y = grid_h as i32 - 1 - i32::from(p[1]);
    (i32::from(p[0]) * s + s / 2, y * s + s / 2)
}

/// How deep `(dx, dy)` lies inside a disc of radius `r`, pixels; not positive outside.
pub(super) fn disc_depth(r: i32, dx: i32, dy: i32) -> f32 {
    r as f32 + 0.5 - ((dx * dx + dy * dy) as f32).sqrt()
}

/// How deep `(dx, dy)` lies inside a diamond of taxicab radius `r`, pixels; not positive outside.
pub(super) fn diamond_depth(r: i32, dx: i32, dy: i32) -> f32 {
    (r as f32 + 0.5 - (dx.abs() + dy.abs()) as f32) / std::f32::consts::SQRT_2
}

/// A target's or decoy's colour at depth `d` inside it: a black rim, then white; marked, filled
/// with `fill`; not, a black inner rim and hollow.
pub(super) fn ring(d: f32, bw: f32, filled: bool, fill: u8) -> Option<u8> {
    match d {
        d if d <= 0.0 => None,
        d if d < bw => Some(BLACK),
        _ if filled => Some(if fill == WHITE || d >= 2.0 * bw { fill } else { WHITE }),
        d if d < 2.0 * bw => Some(WHITE),
        d if d < 3.0 * bw => Some(BLACK),
        _ => None,
    }
}

/// A frame's pixels as palette indices, drawn on with clipping.
pub(super) struct Canvas<'a> {
    px: &'a mut [u8],
    w: i32,
    h: i32,
}

impl<'a> Canvas<'a> {
    /// The canvas of `px`, `w` pixels a row.
    pub(super) fn over(px: &'a mut [u8], w: usize) -> Self {
        let h = (px.len() / w.max(1)) as i32;
        Self { px, w: w as i32, h }
    }

    fn put(&mut self, x: i32, y: i32, c: u8) {
        if (0..self.w).contains(&x) && (0..self.h).contains(&y) {
            self.px[(y * self.w + x) as usize] = c;
        }
    }

    /// The square of half-size `r` around `(cx, cy)`: `paint` gets each pixel's offset from it.
    pub(super) fn stamp(&mut self, (cx, cy): (i32, i32), r: i32, paint: impl Fn(i32, i32) -> Option<u8>) {
        for dy in -r..=r {
            for dx in -r..=r {
                if let Some(c) = paint(dx, dy) {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    /// A line from `a` to `b` (Bresenham), `width` pixels thick.
    pub(super) fn line(&mut self, a: (i32, i32), b: (i32, i32), width: i32, c: u8) {
        self.dashed(a, b, width, 0, c);
    }

    /// A line from `a` to `b`, `width` pixels thick, in dashes of `dash` steps with gaps as
    /// long; solid for `dash` 0.
    pub(super) fn dashed(&mut self, a: (i32, i32), b: (i32, i32), width: i32, dash: i32, c: u8) {
        let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
        let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
        let (mut x, mut y, mut err) = (a.0, a.1, dx + dy);
        let lo = -(width - 1) / 2;
        let mut step = 0i64;
        loop {
            if dash == 0 || (step / i64::from(dash)) % 2 == 0 {
                for oy in lo..lo + width {
                    for ox in lo..lo + width {
                        self.put(x + ox, y + oy, c);
                    }
                }
            }
            step += 1;
            if (x, y) == b {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }
}
