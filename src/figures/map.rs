//! What every map shares: layout, cell chart, raster and overlays.
//!
//! The pixel layout has square cells and a side panel; the cell-coordinate chart draws the axes;
//! the raster fills the cells; the overlays are tracks, targets and their legend.

use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;

use super::canvas::{draw_note, draw_title, font, rgb, Area, Chart};
use super::color::EMPTY_FILL;
use super::ticks::AxisSpec;
use super::{FigureError, Overlay};
use crate::grid::{Grid, Pos};

/// Font size of the side panel (colour-bar labels, class legend).
pub(super) const SIDE_FONT: f64 = 13.0;

/// Pixel geometry of a map figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct MapLayout {
    /// Canvas size.
    pub(super) size: (u32, u32),
    /// Top-left pixel of the plotting area (the cells).
    pub(super) plot_origin: (i32, i32),
    /// Size of the plotting area in pixels.
    pub(super) plot_size: (u32, u32),
    /// Left edge of the side panel (colour bar or legend).
    pub(super) side_x: i32,
    /// Height available to the side panel, from the plot's top.
    pub(super) side_h: u32,
}

const MAP_TITLE_H: u32 = 46;
pub(super) const MAP_LEFT: u32 = 62;
const MAP_BOTTOM: u32 = 52;
pub(super) const MAP_RIGHT_PAD: u32 = 14;
pub(super) const MAP_SIDE_GAP: u32 = 18;
/// Largest side of the plotting area.
const MAP_BOX: f64 = 512.0;
/// Smallest side of the plotting area (only very elongated grids hit this and lose aspect).
const MAP_MIN_SIDE: u32 = 24;
/// Smallest height of a colour bar.
pub(super) const MAP_MIN_BAR_H: u32 = 120;

/// Lay out a map of a `w × h` grid with square cells and a side panel.
///
/// The panel is `side_w` px wide and needs at least `side_min_h` px of height. Cells have an
/// integer size when that fills most of the box, a fractional one otherwise.
pub(super) fn map_layout(w: usize, h: usize, side_w: u32, side_min_h: u32) -> MapLayout {
    let (w, h) = (w.max(1) as f64, h.max(1) as f64);
    let mut s = (MAP_BOX / w).min(MAP_BOX / h);
    if s.floor() >= 1.0 && s.floor() * w.max(h) >= 0.8 * MAP_BOX {
        s = s.floor();
    }
    let pw = ((w * s).round() as u32).clamp(MAP_MIN_SIDE, MAP_BOX as u32);
    let ph = ((h * s).round() as u32).clamp(MAP_MIN_SIDE, MAP_BOX as u32);
    let side_h = ph.max(side_min_h.min(MAP_BOX as u32));
    let width = MAP_LEFT + pw + MAP_SIDE_GAP + side_w + MAP_RIGHT_PAD;
    let height = MAP_TITLE_H + side_h + MAP_BOTTOM;
    MapLayout {
        size: (width, height),
        plot_origin: (MAP_LEFT as i32, MAP_TITLE_H as i32),
        plot_size: (pw, ph),
        side_x: (MAP_LEFT + pw + MAP_SIDE_GAP) as i32,
        side_h,
    }
}

/// Build the cell-coordinate chart on the layout's plot rectangle and draw its axes.
///
/// The axes get ticks and labels, no grid lines.
pub(super) fn map_chart<'a, 'b>(
    root: &'a Area<'b>,
    layout: &MapLayout,
    w: usize,
    h: usize,
) -> Result<Chart<'a, 'b>, FigureError> {
    let (x0, y0) = layout.plot_origin;
    let (pw, ph) = layout.plot_size;
    let (cw, ch) = layout.size;
    let xs = AxisSpec::linear_min_step(0.0, w.max(1) as f64, ticks_for(pw), 1.0);
    let ys = AxisSpec::linear_min_step(0.0, h.max(1) as f64, ticks_for(ph), 1.0);
    let mut builder = ChartBuilder::on(root);
    builder
        .margin_left(x0 - MAP_LEFT as i32)
        .margin_top(y0)
        .margin_right(cw as i32 - x0 - pw as i32)
        .margin_bottom(ch as i32 - y0 - ph as i32 - MAP_BOTTOM as i32)
        .set_label_area_size(LabelAreaPosition::Left, MAP_LEFT)
        .set_label_area_size(LabelAreaPosition::Bottom, MAP_BOTTOM);
    let mut chart = builder.build_cartesian_2d(xs.coord(), ys.coord())?;
    let fx = |v: &f64| xs.label(*v);
    let fy = |v: &f64| ys.label(*v);
    chart
        .configure_mesh()
        .disable_mesh()
        .set_all_tick_mark_size(5)
        .axis_style(BLACK)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style(font(13.0))
        .axis_desc_style(font(15.0))
        .x_desc("x (cells)")
        .y_desc("y (cells)")
        .draw()?;
    Ok(chart)
}

/// About one tick per 80 px, at least 2.
fn ticks_for(px: u32) -> usize {
    (px as usize / 80).clamp(2, 8)
}

/// The plot rectangle filled from the grid, nearest-cell sampling, row 0 at the bottom.
fn map_raster(w: usize, h: usize, (pw, ph): (u32, u32), color: &dyn Fn(usize) -> [u8; 3]) -> Vec<u8> {
    let (pw, ph) = (pw as usize, ph as usize);
    let mut buf = Vec::with_capacity(pw * ph * 3);
    if w == 0 || h == 0 {
        for _ in 0..pw * ph {
            buf.extend_from_slice(&EMPTY_FILL);
        }
        return buf;
    }
    let cols: Vec<usize> = (0..pw)
        .map(|px| (((px as f64 + 0.5) * w as f64 / pw as f64) as usize).min(w - 1))
        .collect();
    let mut prev_row = usize::MAX;
    for py in 0..ph {
        let from_top = (((py as f64 + 0.5) * h as f64 / ph as f64) as usize).min(h - 1);
        let y = h - 1 - from_top;
        if y == prev_row {
            let start = buf.len() - pw * 3;
            buf.extend_from_within(start..);
            continue;
        }
        prev_row = y;
        for &x in &cols {
            buf.extend_from_slice(&color(y * w + x));
        }
    }
    buf
}

/// Everything a map shares: title, cells, axes, frame, tracks and targets.
pub(super) fn draw_map_body(
    root: &Area,
    layout: &MapLayout,
    title: &str,
    w: usize,
    h: usize,
    color: &dyn Fn(usize) -> [u8; 3],
    overlay: &Overlay,
) -> Result<(), FigureError> {
    draw_title(root, title, MAP_TITLE_H as i32)?;
    let (x0, y0) = layout.plot_origin;
    let (pw, ph) = layout.plot_size;
    let mut raster = map_raster(w, h, layout.plot_size, color);
    if let Some(cover) = overlay.cover.filter(|c| c.width() == w && c.height() == h) {
        hatch(&mut raster, cover, layout.plot_size);
    }
    let image = BitMapElement::with_owned_buffer((x0, y0), (pw, ph), raster)
        .ok_or(FigureError::Draw(DrawingAreaErrorKind::LayoutError))?;
    root.draw(&image)?;
    let mut chart = map_chart(root, layout, w, h)?;
    root.draw(&Rectangle::new(
        [(x0 - 1, y0 - 1), (x0 + pw as i32, y0 + ph as i32)],
        BLACK.stroke_width(1),
    ))?;
    if w == 0 || h == 0 {
        draw_note(
            root,
            (x0 + pw as i32 / 2, y0 + ph as i32 / 2),
            &format!("empty grid ({w} × {h})"),
        )?;
    }
    draw_overlays(&mut chart, overlay)
}

/// The spacing of the canopy's hatching, pixels.
const HATCH: usize = 6;
/// The colour of the canopy's hatching: a dark green.
const HATCH_COLOR: [u8; 3] = [20, 60, 25];

/// Hatch the pixels of the cells under canopy with diagonal lines.
fn hatch(raster: &mut [u8], cover: &Grid<f32>, (pw, ph): (u32, u32)) {
    let (w, h) = (cover.width(), cover.height());
    let (pw, ph) = (pw as usize, ph as usize);
    for py in 0..ph {
        let y = h - 1 - ((((py as f64 + 0.5) * h as f64 / ph as f64) as usize).min(h - 1));
        for px in 0..pw {
            if (px + py) % HATCH != 0 {
                continue;
            }
            let x = (((px as f64 + 0.5) * w as f64 / pw as f64) as usize).min(w - 1);
            if cover.as_slice()[y * w + x] >= 0.5 {
                raster[(py * pw + px) * 3..(py * pw + px) * 3 + 3].copy_from_slice(&HATCH_COLOR);
            }
        }
    }
}


/// A found target: a white disc with a black rim, at `$at` (any coordinate type).
macro_rules! found_mark {
    ($at:expr) => {
        EmptyElement::at($at) + Circle::new((0, 0), 7, BLACK.filled()) + Circle::new((0, 0), 5, WHITE.filled())
    };
}

/// A missed target: a hollow (black-edged, white-cored) diagonal cross at `$at`.
macro_rules! missed_mark {
    ($at:expr) => {
        EmptyElement::at($at)
            + PathElement::new(vec![(-6, -6), (6, 6)], BLACK.stroke_width(5))
            + PathElement::new(vec![(-6, 6), (6, -6)], BLACK.stroke_width(5))
            + PathElement::new(vec![(-6, -6), (6, 6)], WHITE.stroke_width(2))
            + PathElement::new(vec![(-6, 6), (6, -6)], WHITE.stroke_width(2))
    };
}

/// A decoy falsely marked: a red triangle with a black rim, at `$at`.
macro_rules! false_mark {
    ($at:expr) => {
        EmptyElement::at($at)
            + Polygon::new(vec![(0, -8), (7, 5), (-7, 5)], BLACK.filled())
            + Polygon::new(vec![(0, -5), (4, 3), (-4, 3)], RGBColor(215, 40, 40).filled())
    };
}

/// A decoy left unmarked: a hollow triangle, black-edged and white-cored, at `$at`.
macro_rules! decoy_mark {
    ($at:expr) => {
        EmptyElement::at($at)
            + PathElement::new(vec![(0, -7), (6, 5), (-6, 5), (0, -7)], BLACK.stroke_width(4))
            + PathElement::new(vec![(0, -7), (6, 5), (-6, 5), (0, -7)], WHITE.stroke_width(2))
    };
}

/// Tracks (haloed polylines, start and end dots), targets and decoys, with a legend in the plot.
fn draw_overlays<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, overlay: &Overlay) -> Result<(), FigureError> {
    let (tracks, targets, decoys) = (overlay.tracks, overlay.targets, overlay.decoys);
    let mut legend = false;
    if overlay.cover.is_some_and(|c| c.as_slice().iter().any(|&v| v >= 0.5)) {
        legend = true;
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("canopy")
            .legend(|(x, y)| {
                let c = RGBColor(HATCH_COLOR[0], HATCH_COLOR[1], HATCH_COLOR[2]);
                EmptyElement::at((x, y))
                    + Rectangle::new([(2, -6), (16, 6)], BLACK.stroke_width(1))
                    + PathElement::new(vec![(2, 2), (6, -6)], c.stroke_width(1))
                    + PathElement::new(vec![(2, 6), (10, -6)], c.stroke_width(1))
                    + PathElement::new(vec![(6, 6), (14, -6)], c.stroke_width(1))
                    + PathElement::new(vec![(10, 6), (16, -3)], c.stroke_width(1))
            });
    }
    let cell = |p: &Pos| (f64::from(p.x) + 0.5, f64::from(p.y) + 0.5);
    for track in tracks {
        let c = rgb(track.color);
        let pts: Vec<(f64, f64)> = track.points.iter().map(cell).collect();
        if pts.len() >= 2 {
            chart.draw_series(std::iter::once(PathElement::new(
                pts.clone(),
                BLACK.mix(0.7).stroke_width(4),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(pts.clone(), c.stroke_width(2))))?;
        }
        if let (Some(&start), Some(&end)) = (pts.first(), pts.last()) {
            chart.draw_series([(start, 3), (end, 6)].into_iter().map(|(p, r)| {
                EmptyElement::at(p) + Circle::new((0, 0), r, c.filled()) + Circle::new((0, 0), r, BLACK.stroke_width(1))
            }))?;
        }
        if !track.label.is_empty() {
            legend = true;
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(track.label.as_str())
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (18, 0)], c.stroke_width(2))
                        + Circle::new((18, 0), 4, c.filled())
                        + Circle::new((18, 0), 4, BLACK.stroke_width(1))
                });
        }
    }
    let n_found = targets.iter().filter(|t| t.found).count();
    let n_missed = targets.len() - n_found;
    let anno = chart.draw_series(targets.iter().filter(|t| !t.found).map(|t| missed_mark!(cell(&t.pos))))?;
    if n_missed > 0 {
        legend = true;
        anno.label(format!("target missed ({n_missed})"))
            .legend(|(x, y)| missed_mark!((x + 9, y)));
    }
    let anno = chart.draw_series(targets.iter().filter(|t| t.found).map(|t| found_mark!(cell(&t.pos))))?;
    if n_found > 0 {
        legend = true;
        anno.label(format!("target found ({n_found})"))
            .legend(|(x, y)| found_mark!((x + 9, y)));
    }
    let n_false = decoys.iter().filter(|d| d.found).count();
    let anno = chart.draw_series(decoys.iter().filter(|d| !d.found).map(|d| decoy_mark!(cell(&d.pos))))?;
    if decoys.len() > n_false {
        legend = true;
        anno.label(format!("decoy ({})", decoys.len() - n_false))
            .legend(|(x, y)| decoy_mark!((x + 9, y)));
    }
    let anno = chart.draw_series(decoys.iter().filter(|d| d.found).map(|d| false_mark!(cell(&d.pos))))?;
    if n_false > 0 {
        legend = true;
        anno.label(format!("false mark ({n_false})"))
            .legend(|(x, y)| false_mark!((x + 9, y)));
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .margin(6)
            .legend_area_size(26)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.6))
            .label_font(font(13.0))
            .draw()?;
    }
    Ok(())
}
