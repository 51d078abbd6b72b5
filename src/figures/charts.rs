//! Charts on 800×480 px: line charts, Tukey box plots and log–log scaling plots.
//!
//! They share a frame (title band, label areas sized to the tick labels, light grid) and a
//! legend placed in the emptiest corner.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos as TextPos, VPos};

use super::canvas::{
    draw_note, draw_title, ensure_font, fit_text, font, render_to_file, rgb, rgb3, text_width, Area, Chart,
};
use super::color::{category_color, tint};
use super::ticks::{extent, fmt_num, AxisSpec};
use super::{FigureError, Series};
use crate::stats::percentile_of_sorted;

/// Canvas size of every chart.
pub(super) const CHART_SIZE: (u32, u32) = (800, 480);
/// Opacity of a series' band over the white plot area.
pub(super) const BAND_ALPHA: f64 = 0.18;

/// Line chart of one or more series over x (e.g. map error over ticks), optional log-scale y.
///
/// 800×480 px, light grid, legend in the emptiest corner. Non-finite points (and, with `log_y`,
/// points with `y <= 0`) are skipped and break the line. Series of at most 40 points also get a
/// marker per point, so a single point shows.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_y: bool,
) -> Result<(), FigureError> {
    ensure_font()?;
    render_to_file(path, CHART_SIZE, |root| {
        draw_line_chart(root, title, x_label, y_label, series, log_y)
    })
}

/// Box plot of named groups (e.g. ticks to mark all per policy).
///
/// It shows the median, quartiles, whiskers and outliers as dots.
///
/// Tukey's convention: the box spans the first to third quartile (by the interpolation rule of
/// [`crate::stats::percentile`]), the thick line is the median, whiskers reach the most extreme
/// values within 1.5 IQR of the box, values beyond are outliers (hollow dots). Each group's name
/// and sample count are written under it; non-finite values are ignored; a group with no value
/// reads "no data".
pub fn box_plot(path: &Path, title: &str, y_label: &str, groups: &[(String, Vec<f64>)]) -> Result<(), FigureError> {
    ensure_font()?;
    render_to_file(path, CHART_SIZE, |root| draw_box_plot(root, title, y_label, groups))
}

/// A log-log scatter plot with a fitted power law, for scaling plots.
///
/// `points` are drawn as dots (those with a non-positive or non-finite coordinate are left out);
/// `fit = Some((b, a))`, exponent first, draws `y = a·x^b` across the data's x range, with the
/// exponent in the legend. A fit with `a <= 0` or a non-finite parameter is not drawn.
pub fn loglog_fit(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
    fit: Option<(f64, f64)>,
) -> Result<(), FigureError> {
    ensure_font()?;
    render_to_file(path, CHART_SIZE, |root| {
        draw_loglog(root, title, x_label, y_label, points, fit)
    })
}

const CHART_TITLE_H: u32 = 42;
const TICK_FONT: f64 = 13.0;
const DESC_FONT: f64 = 15.0;
const LEGEND_FONT: f64 = 13.0;

/// Build a chart below the title band and draw its grid, axes, labels and frame.
///
/// The label areas are sized to the tick labels; the grid is light.
#[allow(clippy::too_many_arguments)]
fn chart_frame<'a, 'b>(
    root: &'a Area<'b>,
    xs: &AxisSpec,
    ys: &AxisSpec,
    x_label: &str,
    y_label: &str,
    bottom_extra: u32,
    x_labels: &dyn Fn(&f64) -> String,
    x_grid: bool,
) -> Result<Chart<'a, 'b>, FigureError> {
    let (w, h) = root.dim_in_pixel();
    let left = ys.max_label_width(TICK_FONT) + 12 + if y_label.is_empty() { 0 } else { 26 };
    let bottom = 26 + bottom_extra + if x_label.is_empty() { 0 } else { 24 };
    let mut builder = ChartBuilder::on(root);
    builder
        .margin_top(CHART_TITLE_H)
        .margin_left(8)
        .margin_right(28)
        .margin_bottom(8)
        .set_label_area_size(LabelAreaPosition::Left, left)
        .set_label_area_size(LabelAreaPosition::Bottom, bottom);
    let mut chart = builder.build_cartesian_2d(xs.coord(), ys.coord())?;
    let x_desc = fit_text(x_label, w.saturating_sub(left + 60), DESC_FONT);
    let y_desc = fit_text(y_label, h.saturating_sub(CHART_TITLE_H + bottom + 20), DESC_FONT);
    let fy = |v: &f64| ys.label(*v);
    let mut mesh = chart.configure_mesh();
    if !x_grid {
        mesh.disable_x_mesh();
    }
    mesh.bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.05))
        .set_all_tick_mark_size(5)
        .axis_style(BLACK.mix(0.85))
        .x_label_formatter(x_labels)
        .y_label_formatter(&fy)
        .label_style(font(TICK_FONT))
        .axis_desc_style(font(DESC_FONT))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    // On top of the axis lines (drawn just left of and below the plotting area).
    root.draw(&Rectangle::new(
        [(xr.start - 1, yr.start - 1), (xr.end, yr.end)],
        BLACK.mix(0.85).stroke_width(1),
    ))?;
    Ok(chart)
}

/// Centre of a chart's plotting area, in canvas pixels.
fn plot_center(chart: &Chart) -> (i32, i32) {
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    ((xr.start + xr.end) / 2, (yr.start + yr.end) / 2)
}

/// The legend corner that covers the fewest of `points` (plot-space coordinates).
fn legend_corner(points: &[(f64, f64)], xs: &AxisSpec, ys: &AxisSpec) -> SeriesLabelPosition {
    let mut counts = [0usize; 4];
    for &(x, y) in points {
        let u = (x - xs.lo) / (xs.hi - xs.lo);
        let v = (y - ys.lo) / (ys.hi - ys.lo);
        let (right, left, top, bottom) = (u > 0.55, u < 0.45, v > 0.6, v < 0.4);
        counts[0] += usize::from(right && top);
        counts[1] += usize::from(left && top);
        counts[2] += usize::from(right && bottom);
        counts[3] += usize::from(left && bottom);
    }
    match (0..4).min_by_key(|&i| counts[i]) {
        Some(1) => SeriesLabelPosition::UpperLeft,
        Some(2) => SeriesLabelPosition::LowerRight,
        Some(3) => SeriesLabelPosition::LowerLeft,
        _ => SeriesLabelPosition::UpperRight,
    }
}

fn draw_legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, position: SeriesLabelPosition) -> Result<(), FigureError> {
    chart
        .configure_series_labels()
        .position(position)
        .margin(10)
        .legend_area_size(28)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.5))
        .label_font(font(LEGEND_FONT))
        .draw()?;
    Ok(())
}

/// Points of a polyline sampled densely enough to tell which corners it crosses.
fn densify(segment: &[(f64, f64)], out: &mut Vec<(f64, f64)>) {
    const CAP: usize = 50_000;
    let stride = (segment.len() / CAP).max(1);
    let pts: Vec<(f64, f64)> = segment.iter().copied().step_by(stride).collect();
    out.extend(pts.iter().copied());
    for pair in pts.windows(2) {
        for k in 1..8 {
            let f = f64::from(k) / 8.0;
            out.push((
                pair[0].0 + (pair[1].0 - pair[0].0) * f,
                pair[0].1 + (pair[1].1 - pair[0].1) * f,
            ));
        }
    }
}

/// Series with at most this many points get a marker on each point.
const MARKER_MAX_POINTS: usize = 40;

pub(super) fn draw_line_chart<'a>(
    root: &Area,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &'a [Series<'a>],
    log_y: bool,
) -> Result<(), FigureError> {
    draw_title(root, title, CHART_TITLE_H as i32)?;
    let usable = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!log_y || y > 0.0);
    // A band's edges count as points: the axes hold the whole band.
    let edges = |s: &'a Series| s.band.iter().flat_map(|&(x, lo, hi)| [(x, lo), (x, hi)]);
    let all = || {
        series
            .iter()
            .flat_map(|s| s.points.iter().copied().chain(edges(s)))
            .filter(usable)
    };
    let xs = AxisSpec::for_data(extent(all().map(|p| p.0)), 0.02, false, 8);
    let ys = AxisSpec::for_data(extent(all().map(|p| p.1)), 0.05, log_y, 6);
    let fx = |v: &f64| xs.label(*v);
    let mut chart = chart_frame(root, &xs, &ys, x_label, y_label, 0, &fx, true)?;
    // Bands first, under every line: each unbroken run as one shaded polygon.
    for s in series {
        let mut run: Vec<(f64, f64, f64)> = Vec::new();
        let shade = |run: &mut Vec<(f64, f64, f64)>, chart: &mut Chart| -> Result<(), FigureError> {
            if run.len() >= 2 {
                let mut outline: Vec<(f64, f64)> = run.iter().map(|&(x, _, hi)| (x, hi)).collect();
                outline.extend(run.iter().rev().map(|&(x, lo, _)| (x, lo)));
                chart.draw_series(std::iter::once(Polygon::new(outline, rgb(s.color).mix(BAND_ALPHA).filled())))?;
            }
            run.clear();
            Ok(())
        };
        for &(x, lo, hi) in s.band {
            match (usable(&(x, lo)) && usable(&(x, hi)), ys.to_plot(lo), ys.to_plot(hi)) {
                (true, Some(lo), Some(hi)) => run.push((x, lo, hi)),
                _ => shade(&mut run, &mut chart)?,
            }
        }
        shade(&mut run, &mut chart)?;
    }
    let mut covered = Vec::new();
    let mut any_label = false;
    for s in series {
        let c = rgb(s.color);
        // Split at unusable points; map y into plot space (log10 on a log axis).
        let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for p in s.points {
            match (usable(p), ys.to_plot(p.1)) {
                (true, Some(y)) => segments.last_mut().map_or((), |seg| seg.push((p.0, y))),
                _ => {
                    if segments.last().is_some_and(|seg| !seg.is_empty()) {
                        segments.push(Vec::new());
                    }
                }
            }
        }
        let n_points: usize = segments.iter().map(Vec::len).sum();
        let markers = n_points <= MARKER_MAX_POINTS;
        for seg in segments.iter().filter(|seg| !seg.is_empty()) {
            densify(seg, &mut covered);
            if seg.len() >= 2 {
                chart.draw_series(std::iter::once(PathElement::new(seg.clone(), c.stroke_width(2))))?;
            }
            if markers {
                chart.draw_series(seg.iter().map(|&p| {
                    EmptyElement::at(p) + Circle::new((0, 0), 4, WHITE.filled()) + Circle::new((0, 0), 3, c.filled())
                }))?;
            }
        }
        if !s.label.is_empty() {
            any_label = true;
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    let r = if markers { 3 } else { 0 };
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (20, 0)], c.stroke_width(2))
                        + Circle::new((10, 0), r, c.filled())
                });
        }
    }
    if covered.is_empty() {
        draw_note(root, plot_center(&chart), "no data")?;
    }
    if any_label {
        draw_legend(&mut chart, legend_corner(&covered, &xs, &ys))?;
    }
    Ok(())
}

/// Tukey box statistics of one group.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct BoxStats {
    pub(super) n: usize,
    pub(super) q1: f64,
    pub(super) median: f64,
    pub(super) q3: f64,
    pub(super) whisker_lo: f64,
    pub(super) whisker_hi: f64,
    pub(super) outliers: Vec<f64>,
}

impl BoxStats {
    /// Statistics of the finite values, `None` if there are none.
    pub(super) fn new(values: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| percentile_of_sorted(&v, p);
        let (q1, median, q3) = (q(0.25)?, q(0.5)?, q(0.75)?);
        let iqr = q3 - q1;
        let (lo_fence, hi_fence) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let inside = || v.iter().copied().filter(|&x| x >= lo_fence && x <= hi_fence);
        let whisker_lo = inside().fold(q1, f64::min);
        let whisker_hi = inside().fold(q3, f64::max);
        let outliers = v.iter().copied().filter(|&x| x < lo_fence || x > hi_fence).collect();
        Some(BoxStats {
            n: v.len(),
            q1,
            median,
            q3,
            whisker_lo,
            whisker_hi,
            outliers,
        })
    }
}

fn draw_box_plot(root: &Area, title: &str, y_label: &str, groups: &[(String, Vec<f64>)]) -> Result<(), FigureError> {
    draw_title(root, title, CHART_TITLE_H as i32)?;
    let stats: Vec<Option<BoxStats>> = groups.iter().map(|(_, v)| BoxStats::new(v)).collect();
    let n = groups.len();
    let ys = AxisSpec::for_data(
        extent(
            groups
                .iter()
                .flat_map(|(_, v)| v.iter().copied().filter(|x| x.is_finite())),
        ),
        0.06,
        false,
        6,
    );
    let xs = AxisSpec {
        lo: -0.5,
        hi: n.max(1) as f64 - 0.5,
        log: false,
        major: (0..n).map(|i| i as f64).collect(),
        minor: Vec::new(),
        step: 1.0,
    };
    let blank = |_: &f64| String::new();
    let mut chart = chart_frame(root, &xs, &ys, "", y_label, 22, &blank, false)?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let slot_px = f64::from((xr.end - xr.start).max(1)) / n.max(1) as f64;
    // Half box width in data units: 30% of a slot, at most 36 px.
    let hw = 0.3f64.min(36.0 / slot_px);
    let count_style = font(11.0)
        .color(&RGBColor(100, 100, 100))
        .pos(TextPos::new(HPos::Center, VPos::Top));
    for (i, ((name, _), st)) in groups.iter().zip(&stats).enumerate() {
        let x = i as f64;
        let (px, _) = chart.backend_coord(&(x, ys.lo));
        let max_w = (slot_px - 6.0).max(10.0) as u32;
        let size = if text_width(name, TICK_FONT) > max_w {
            11.0
        } else {
            TICK_FONT
        };
        let label = fit_text(name, max_w, size);
        let style = font(size).color(&BLACK).pos(TextPos::new(HPos::Center, VPos::Top));
        root.draw_text(&label, &style, (px, yr.end + 8))?;
        let Some(st) = st else {
            root.draw_text("no data", &count_style, (px, yr.end + 26))?;
            continue;
        };
        root.draw_text(&format!("n = {}", st.n), &count_style, (px, yr.end + 26))?;
        let c = category_color(i);
        let edge = BLACK.mix(0.85).stroke_width(1);
        chart.draw_series([
            PathElement::new(vec![(x, st.q3), (x, st.whisker_hi)], edge),
            PathElement::new(vec![(x, st.q1), (x, st.whisker_lo)], edge),
            PathElement::new(vec![(x - hw / 2.0, st.whisker_hi), (x + hw / 2.0, st.whisker_hi)], edge),
            PathElement::new(vec![(x - hw / 2.0, st.whisker_lo), (x + hw / 2.0, st.whisker_lo)], edge),
        ])?;
        chart.draw_series([
            Rectangle::new([(x - hw, st.q3), (x + hw, st.q1)], rgb3(tint(c, 0.5)).filled()),
            Rectangle::new([(x - hw, st.q3), (x + hw, st.q1)], edge),
        ])?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x - hw, st.median), (x + hw, st.median)],
            BLACK.stroke_width(3),
        )))?;
        chart.draw_series(
            st.outliers
                .iter()
                .map(|&y| Circle::new((x, y), 3, rgb(c).stroke_width(1))),
        )?;
    }
    if stats.iter().all(Option::is_none) {
        draw_note(root, plot_center(&chart), "no data")?;
    }
    Ok(())
}

fn draw_loglog(
    root: &Area,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
    fit: Option<(f64, f64)>,
) -> Result<(), FigureError> {
    draw_title(root, title, CHART_TITLE_H as i32)?;
    let pts: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|&(x, y)| x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0)
        .collect();
    let fit = fit.filter(|&(b, a)| b.is_finite() && a.is_finite() && a > 0.0);
    let x_ext = extent(pts.iter().map(|p| p.0));
    let (fx0, fx1) = x_ext.unwrap_or((1.0, 10.0));
    // The fitted line spans the data's x range; include its ends in the y range.
    let fit_line = fit.map(|(b, a)| {
        let (x0, x1) = if fx1 > fx0 { (fx0, fx1) } else { (fx0 / 2.0, fx1 * 2.0) };
        [(x0, a * x0.powf(b)), (x1, a * x1.powf(b))]
    });
    let fit_line = fit_line.filter(|l| l.iter().all(|p| p.1.is_finite() && p.1 > 0.0));
    let x_all = pts.iter().map(|p| p.0).chain(fit_line.iter().flatten().map(|p| p.0));
    let y_all = pts.iter().map(|p| p.1).chain(fit_line.iter().flatten().map(|p| p.1));
    let xs = AxisSpec::for_data(extent(x_all), 0.05, true, 6);
    let ys = AxisSpec::for_data(extent(y_all), 0.05, true, 6);
    let fx = |v: &f64| xs.label(*v);
    let mut chart = chart_frame(root, &xs, &ys, x_label, y_label, 0, &fx, true)?;
    let to_plot = |&(x, y): &(f64, f64)| (x.log10(), y.log10());
    let plotted: Vec<(f64, f64)> = pts.iter().map(to_plot).collect();
    let mut covered = plotted.clone();
    let dot = rgb(category_color(0));
    let line = rgb(category_color(3));
    if let (Some(l), Some((b, a))) = (fit_line, fit) {
        let seg: Vec<(f64, f64)> = l.iter().map(to_plot).collect();
        densify(&seg, &mut covered);
        chart
            .draw_series(std::iter::once(PathElement::new(seg, line.stroke_width(2))))?
            .label(format!("fit y = {}·x^{:.3}", fmt_num(a), b))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], line.stroke_width(2)));
    }
    let anno = chart.draw_series(plotted.iter().map(|&p| {
        EmptyElement::at(p)
            + Circle::new((0, 0), 4, dot.filled())
            + Circle::new((0, 0), 4, BLACK.mix(0.8).stroke_width(1))
    }))?;
    if !pts.is_empty() {
        anno.label(format!("data (n = {})", pts.len())).legend(move |(x, y)| {
            EmptyElement::at((x + 10, y))
                + Circle::new((0, 0), 4, dot.filled())
                + Circle::new((0, 0), 4, BLACK.mix(0.8).stroke_width(1))
        });
    } else {
        draw_note(root, plot_center(&chart), "no data")?;
    }
    if !pts.is_empty() || fit_line.is_some() {
        draw_legend(&mut chart, legend_corner(&covered, &xs, &ys))?;
    }
    Ok(())
}
