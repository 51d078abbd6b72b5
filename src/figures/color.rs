//! Colours: continuous palettes, categorical colours, tints and the greys of missing values.
//!
//! Viridis and magma are lookup tables; the categorical colours are those of kinds, agents and
//! classes.

use super::Palette;

/// A categorical colour for index `i`, for kinds, agents and classes.
///
/// The first eight are the Okabe–Ito colour-blind-safe palette (blue, orange, bluish green,
/// vermillion, sky blue, reddish purple, yellow, black), then six more muted colours, then hues
/// spaced by the golden angle.
pub fn category_color(i: usize) -> (u8, u8, u8) {
    const BASE: [(u8, u8, u8); 14] = [
        (0, 114, 178),
        (230, 159, 0),
        (0, 158, 115),
        (213, 94, 0),
        (86, 180, 233),
        (204, 121, 167),
        (240, 228, 66),
        (0, 0, 0),
        (156, 117, 95),
        (255, 157, 167),
        (118, 183, 178),
        (89, 161, 79),
        (176, 122, 161),
        (186, 176, 172),
    ];
    if let Some(&c) = BASE.get(i) {
        return c;
    }
    let hue = ((i - BASE.len()) as f64 * 137.507_764).rem_euclid(360.0);
    hsl_to_rgb(hue, 0.6, 0.5)
}

/// Fill of a NaN cell (and of the colour bar's NaN swatch).
pub(super) const NAN_GREY: [u8; 3] = [170, 170, 170];
/// Fill of a cell with no class ("none" in a category map's legend).
pub(super) const NONE_GREY: [u8; 3] = [232, 232, 232];
/// Fill of the plotting area of an empty grid.
pub(super) const EMPTY_FILL: [u8; 3] = [245, 245, 245];

/// Every 16th entry (0, 16, …, 240, 255) of matplotlib's viridis table.
const VIRIDIS: [[f32; 3]; 17] = [
    [0.267004, 0.004874, 0.329415],
    [0.282327, 0.094955, 0.417331],
    [0.278826, 0.175490, 0.483397],
    [0.258965, 0.251537, 0.524736],
    [0.229739, 0.322361, 0.545706],
    [0.199430, 0.387607, 0.554642],
    [0.172719, 0.448791, 0.557885],
    [0.149039, 0.508051, 0.557250],
    [0.127568, 0.566949, 0.550556],
    [0.120638, 0.625828, 0.533488],
    [0.157851, 0.683765, 0.501686],
    [0.246070, 0.738910, 0.452024],
    [0.369214, 0.788888, 0.382914],
    [0.515992, 0.831158, 0.294279],
    [0.678489, 0.863742, 0.189503],
    [0.845561, 0.887322, 0.099702],
    [0.993248, 0.906157, 0.143936],
];

/// Every 16th entry (0, 16, …, 240, 255) of matplotlib's magma table.
const MAGMA: [[f32; 3]; 17] = [
    [0.001462, 0.000466, 0.013866],
    [0.039608, 0.031090, 0.133515],
    [0.113094, 0.065492, 0.276784],
    [0.211718, 0.061992, 0.418647],
    [0.316654, 0.071690, 0.485380],
    [0.414709, 0.110431, 0.504662],
    [0.512831, 0.148179, 0.507648],
    [0.613617, 0.181811, 0.498536],
    [0.716387, 0.214982, 0.475290],
    [0.816914, 0.255895, 0.436461],
    [0.904281, 0.319610, 0.388137],
    [0.960949, 0.418323, 0.359630],
    [0.986700, 0.535582, 0.382210],
    [0.996096, 0.653659, 0.446213],
    [0.996898, 0.769591, 0.534892],
    [0.992440, 0.884330, 0.640099],
    [0.987053, 0.991438, 0.749504],
];

/// A 256-entry lookup table of a continuous palette, interpolated from its 17 knots.
pub(super) fn palette_lut(palette: Palette) -> Vec<[u8; 3]> {
    let knots = match palette {
        Palette::Magma => &MAGMA,
        Palette::Viridis | Palette::Categorical => &VIRIDIS,
    };
    (0..256)
        .map(|i| {
            // Knot k sits at table index 16k, the last at 255.
            let idx = i as f32;
            let k = ((idx / 16.0).floor() as usize).min(15);
            let (i0, i1) = (16.0 * k as f32, if k == 15 { 255.0 } else { 16.0 * (k + 1) as f32 });
            let f = ((idx - i0) / (i1 - i0)).clamp(0.0, 1.0);
            let (a, b) = (knots[k], knots[k + 1]);
            let ch = |c: usize| ((a[c] + (b[c] - a[c]) * f) * 255.0).round().clamp(0.0, 255.0) as u8;
            [ch(0), ch(1), ch(2)]
        })
        .collect()
}

fn hsl_to_rgb(h: f64, s: f64, l: f64) -> (u8, u8, u8) {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let hp = h / 60.0;
    let x = c * (1.0 - (hp.rem_euclid(2.0) - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = l - c / 2.0;
    let to = |v: f64| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    (to(r), to(g), to(b))
}

/// `c` mixed with white: `amount` 0 keeps it, 1 gives white.
pub(super) fn tint((r, g, b): (u8, u8, u8), amount: f64) -> [u8; 3] {
    let mix = |v: u8| (f64::from(v) + (255.0 - f64::from(v)) * amount).round() as u8;
    [mix(r), mix(g), mix(b)]
}

/// How much category fills are lightened so full-colour tracks stand out on them.
pub(super) const CATEGORY_TINT: f64 = 0.45;
