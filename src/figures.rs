//! Paper-style PNG figures: heat maps, categorical maps, line charts, box plots and log–log
//! scaling plots.
//!
//! Every function here renders one figure into a PNG file (the format follows the file
//! extension; use `.png`) and returns a [`FigureError`] instead of panicking on bad input or a
//! failed write. The parent folder of the output path is created when missing.
//!
//! * [`heatmap`]: a per-cell quantity (belief, information, log-odds, ground truth) on its grid,
//!   cell `(0, 0)` at the bottom-left like a paper's map, square cells, a colour bar, and
//!   optional agent [`Track`]s and [`TargetMark`]s drawn on top.
//! * [`category_map`]: class indices per cell (which kind is responsible for a cell, which agent
//!   owns a tile) with a legend naming each class.
//! * [`line_chart`]: one or more [`Series`] over x, linear or logarithmic y.
//! * [`box_plot`]: the spread of named groups (Tukey boxes: quartiles, whiskers at 1.5 IQR,
//!   outliers as dots).
//! * [`loglog_fit`]: points on log–log axes with a fitted power law `y = a·x^b`.
//!
//! Maps are about 640 px on a side ([`heatmap`] and [`category_map`] size the canvas to the
//! grid's aspect), charts are 800×480 px.
//!
//! Text is drawn with DejaVu Sans, embedded in the library (`assets/fonts/DejaVuSans.ttf`, licence
//! in `assets/fonts/LICENSE-DejaVu.txt`) and registered with plotters once, so figures render the
//! same on a machine with no system fonts at all.
//!
//! Degenerate input is drawn, not rejected: an empty grid or a series with no finite point gives a
//! frame saying "no data", a constant grid a flat colour bar, NaN cells are grey, infinite cells
//! take the end colour of the palette, a single point gets a padded axis range, and on
//! logarithmic axes values that are not positive are left out.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos as TextPos, VPos};
// Named by path in bounds, not imported: importing `BackendStyle` would make its
// `stroke_width` clash with `Color::stroke_width`.
use plotters_backend::{BackendColor, BackendCoord, DrawingErrorKind};

use crate::grid::{Grid, Pos};

/// An agent's trajectory, drawn over a map as a polyline through the cell centres.
#[derive(Debug, Clone)]
pub struct Track<'a> {
    /// Legend text.
    pub label: String,
    /// Line colour (RGB); [`category_color`] gives a consistent one per agent.
    pub color: (u8, u8, u8),
    /// Cells visited, in order. The first gets a small dot, the last a larger one.
    pub points: &'a [Pos],
}

/// A target drawn over a map: found ones as a filled circle, missed ones as a hollow cross.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TargetMark {
    /// The target's cell.
    pub pos: Pos,
    /// Whether the search found it.
    pub found: bool,
}

/// How [`heatmap`] colours values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Palette {
    /// Perceptually uniform blue–green–yellow (matplotlib's viridis), with a colour bar.
    Viridis,
    /// Perceptually uniform black–purple–orange–cream (matplotlib's magma), with a colour bar.
    Magma,
    /// Values are class indices (rounded to the nearest integer, negative or NaN = none), coloured
    /// with [`category_color`] and named `0`, `1`, … in a legend; see [`category_map`] for names.
    Categorical,
}

/// A series of a [`line_chart`].
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// Legend text; an empty label leaves the series out of the legend.
    pub label: String,
    /// Line colour (RGB).
    pub color: (u8, u8, u8),
    /// `(x, y)` points, drawn in order; a non-finite point breaks the line.
    pub points: &'a [(f64, f64)],
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The folder for the output file could not be created.
    #[error("cannot create folder {path}: {source}")]
    Io {
        /// The folder.
        path: PathBuf,
        /// What the file system said.
        #[source]
        source: std::io::Error,
    },
    /// Plotters failed to draw or to encode and write the image.
    #[error("cannot draw or write the figure: {0}")]
    Draw(#[from] DrawingAreaErrorKind<BackendError>),
    /// The embedded font could not be parsed (a corrupt build).
    #[error("the embedded DejaVu Sans font could not be loaded")]
    Font,
}

/// The error type of plotters' bitmap backend.
pub type BackendError = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

/// A categorical colour for index `i`: the Okabe–Ito colour-blind-safe palette (blue, orange,
/// bluish green, vermillion, sky blue, reddish purple, yellow, black), then six more muted
/// colours, then hues spaced by the golden angle. Used for kinds, agents and classes.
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

// ---------------------------------------------------------------------------------------------
// Public figure functions
// ---------------------------------------------------------------------------------------------

/// A heat map of `grid` (cell (0,0) at the bottom-left, like a paper's map), with a colour bar
/// for continuous palettes, optional tracks (polylines in their colour, a dot at the start and
/// end) and target marks (found = filled circle, missed = hollow cross).
///
/// Cells are square; a non-square grid keeps its aspect and the canvas is sized to it. The colour
/// range is the finite minimum to maximum; NaN cells are grey (and the colour bar gets a NaN
/// swatch), a constant grid gets a flat colour bar. An empty grid gives a frame reading
/// "empty grid".
pub fn heatmap(
    path: &Path,
    title: &str,
    grid: &Grid<f32>,
    palette: Palette,
    tracks: &[Track],
    targets: &[TargetMark],
) -> Result<(), FigureError> {
    ensure_font()?;
    if palette == Palette::Categorical {
        let classes = grid.map(|&v| {
            if v.is_finite() && v > -0.5 {
                (v.round() as f64).min(f64::from(NO_CLASS - 1)) as u32
            } else {
                NO_CLASS
            }
        });
        return category_map(path, title, &classes, &[], tracks, targets);
    }
    let plan = HeatPlan::new(grid, palette);
    let layout = map_layout(grid.width(), grid.height(), plan.side_width(), MAP_MIN_BAR_H);
    render_to_file(path, layout.size, |root| {
        draw_heatmap(root, &layout, title, grid, &plan, tracks, targets)
    })
}

/// A categorical map (e.g. the responsible map: which kind is responsible for each cell; or
/// region ownership: which agent owns each tile), values are class indices (u32::MAX = none),
/// with a legend giving `labels[i]` per class.
///
/// Class `i` is filled with a light tint of [`category_color`]`(i)` so that tracks drawn in the
/// full colour stand out; `u32::MAX` cells are light grey ("none" in the legend). Classes that
/// occur in the grid beyond `labels` are named "class i".
pub fn category_map(
    path: &Path,
    title: &str,
    grid: &Grid<u32>,
    labels: &[String],
    tracks: &[Track],
    targets: &[TargetMark],
) -> Result<(), FigureError> {
    ensure_font()?;
    let plan = CategoryPlan::new(grid.as_slice(), labels);
    let layout = map_layout(grid.width(), grid.height(), plan.side_width(), plan.side_height());
    render_to_file(path, layout.size, |root| {
        draw_category_map(root, &layout, title, grid, &plan, tracks, targets)
    })
}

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

/// Box plot of named groups (e.g. ticks to mark all per policy): median, quartiles, whiskers
/// and outliers as dots.
///
/// Tukey's convention: the box spans the first to third quartile (linear interpolation between
/// order statistics), the thick line is the median, whiskers reach the most extreme values within
/// 1.5 IQR of the box, values beyond are outliers (hollow dots). Each group's name and sample
/// count are written under it; non-finite values are ignored; a group with no value reads
/// "no data".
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

// ---------------------------------------------------------------------------------------------
// Font, canvas and PNG output
// ---------------------------------------------------------------------------------------------

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// The embedded font, parsed once.
fn embedded_font() -> Option<&'static FontRef<'static>> {
    static FONT_REF: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT_REF
        .get_or_init(|| FontRef::try_from_slice(FONT_BYTES).ok())
        .as_ref()
}

/// Register the embedded font with plotters (its fallback text path and font lookups), once per
/// process, and check that it parses.
fn ensure_font() -> Result<(), FigureError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok && embedded_font().is_some() {
        Ok(())
    } else {
        Err(FigureError::Font)
    }
}

/// Lay out one line of `text` at pixel height `size` with the embedded font: calls `pixel(x, y,
/// coverage)` for every covered pixel, relative to the top-left of the text box (baseline at the
/// font's ascent), and returns the box size. Unlike plotters 0.3.7's ab_glyph path this keeps
/// each glyph's side bearing and sub-pixel position, so letters are evenly spaced.
fn layout_text(text: &str, size: f64, mut pixel: impl FnMut(i32, i32, f32)) -> (i32, i32) {
    let Some(font) = embedded_font() else {
        return (0, 0);
    };
    let scale = PxScale::from(size as f32);
    let scaled = font.as_scaled(scale);
    let ascent = scaled.ascent();
    let mut caret = 0.0f32;
    let mut prev = None;
    for ch in text.chars() {
        let id = scaled.glyph_id(ch);
        if let Some(p) = prev {
            caret += scaled.kern(p, id);
        }
        let glyph = id.with_scale_and_position(scale, ab_glyph::point(caret, ascent));
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            let (bx, by) = (b.min.x as i32, b.min.y as i32);
            outline.draw(|x, y, c| pixel(bx + x as i32, by + y as i32, c));
        }
        caret += scaled.h_advance(id);
        prev = Some(id);
    }
    (caret.ceil() as i32, (scaled.ascent() - scaled.descent()).ceil() as i32)
}

/// Plotters' bitmap backend with text drawn by [`layout_text`]; everything else is passed
/// through (keeping the bitmap backend's fast lines, rectangles and blits).
struct FigBackend<'a> {
    inner: BitMapBackend<'a>,
}

impl DrawingBackend for FigBackend<'_> {
    type ErrorType = BackendError;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.present()
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<TStyle: plotters_backend::BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<BackendError>> {
        let (w, h) = layout_text(text, style.size(), |_, _, _| {});
        Ok((w.max(0) as u32, h.max(0) as u32))
    }

    fn draw_text<TStyle: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<BackendError>> {
        let color = style.color();
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        let mut pixels = Vec::new();
        let (w, h) = layout_text(text, style.size(), |x, y, c| pixels.push((x, y, c)));
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Center => -w / 2,
            HPos::Right => -w,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -h / 2,
            VPos::Bottom => -h,
        };
        let trans = style.transform();
        let (cw, ch) = self.get_size();
        for (x, y, c) in pixels {
            let (tx, ty) = trans.transform(x + dx, y + dy);
            let (px, py) = (pos.0 + tx, pos.1 + ty);
            if c > 0.0 && px >= 0 && py >= 0 && px < cw as i32 && py < ch as i32 {
                let a = BackendColor {
                    alpha: color.alpha * f64::from(c.min(1.0)),
                    rgb: color.rgb,
                };
                self.inner.draw_pixel((px, py), a)?;
            }
        }
        Ok(())
    }
}

type Area<'a> = DrawingArea<FigBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, FigBackend<'b>, Cartesian2d<Axis, Axis>>;

/// A linear plotters coordinate over `lo..hi` with explicit tick positions (`major` get labels
/// and bold grid lines, `minor` light grid lines). Log axes are drawn as linear axes over
/// `log10` of the values.
#[derive(Debug, Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value - self.lo) / (self.hi - self.lo);
        let span = limit.1 - limit.0;
        if span == 0 || !t.is_finite() {
            return limit.0;
        }
        // Far-off values saturate instead of overflowing the pixel range.
        let px = (f64::from(span) * t + 1e-3).floor().clamp(-1e6, 1e6);
        limit.0 + px as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

const CHART_SIZE: (u32, u32) = (800, 480);
const NAN_GREY: [u8; 3] = [170, 170, 170];
const NONE_GREY: [u8; 3] = [232, 232, 232];
const EMPTY_FILL: [u8; 3] = [245, 245, 245];

/// Draw into an in-memory RGB canvas, then copy it into a PNG at `path`. Drawing never touches
/// the file, so a failed drawing leaves no half-written image behind.
fn render_to_file(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> Result<(), FigureError>,
) -> Result<(), FigureError> {
    let pixels = render_to_buffer(size, draw)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| FigureError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let image =
        BitMapElement::with_ref((0, 0), size, &pixels).ok_or(FigureError::Draw(DrawingAreaErrorKind::LayoutError))?;
    root.draw(&image)?;
    root.present()?;
    Ok(())
}

/// Draw into a fresh white RGB buffer of `size` (row-major, 3 bytes a pixel).
fn render_to_buffer(
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> Result<(), FigureError>,
) -> Result<Vec<u8>, FigureError> {
    ensure_font()?;
    let mut pixels = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = FigBackend {
            inner: BitMapBackend::with_buffer(&mut pixels, size),
        }
        .into_drawing_area();
        draw(&root)?;
        root.present()?;
    }
    Ok(pixels)
}

fn rgb((r, g, b): (u8, u8, u8)) -> RGBColor {
    RGBColor(r, g, b)
}

fn rgb3([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

fn font(size: f64) -> FontDesc<'static> {
    (FONT, size).into_font()
}

/// Width in pixels of `text` at `size`.
fn text_width(text: &str, size: f64) -> u32 {
    layout_text(text, size, |_, _, _| {}).0.max(0) as u32
}

/// `text`, cut and ended with "…" if it is wider than `max_w` at `size`.
fn fit_text(text: &str, max_w: u32, size: f64) -> String {
    if text_width(text, size) <= max_w {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    let mut n = chars.len();
    while n > 0 {
        n -= 1;
        let cut: String = chars[..n].iter().collect::<String>() + "…";
        if text_width(&cut, size) <= max_w {
            return cut;
        }
    }
    String::new()
}

/// The figure title, centred in the band `[0, band_h)` at the top; shrinks, then truncates, a
/// title too wide for the canvas.
fn draw_title(root: &Area, title: &str, band_h: i32) -> Result<(), FigureError> {
    let (w, _) = root.dim_in_pixel();
    let max_w = w.saturating_sub(24);
    let mut size = 20.0;
    while size > 14.0 && text_width(title, size) > max_w {
        size -= 1.0;
    }
    let text = fit_text(title, max_w, size);
    let style = font(size).color(&BLACK).pos(TextPos::new(HPos::Center, VPos::Center));
    root.draw_text(&text, &style, (w as i32 / 2, band_h / 2))?;
    Ok(())
}

/// Write "no data"-like notes centred in the plotting area of a chart.
fn draw_note(root: &Area, center: (i32, i32), text: &str) -> Result<(), FigureError> {
    let style = font(16.0)
        .color(&RGBColor(110, 110, 110))
        .pos(TextPos::new(HPos::Center, VPos::Center));
    root.draw_text(text, &style, center)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Colour maps
// ---------------------------------------------------------------------------------------------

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
fn palette_lut(palette: Palette) -> Vec<[u8; 3]> {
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
fn tint((r, g, b): (u8, u8, u8), amount: f64) -> [u8; 3] {
    let mix = |v: u8| (f64::from(v) + (255.0 - f64::from(v)) * amount).round() as u8;
    [mix(r), mix(g), mix(b)]
}

/// How much category fills are lightened so full-colour tracks stand out on them.
const CATEGORY_TINT: f64 = 0.45;

// ---------------------------------------------------------------------------------------------
// Axis ticks and number formatting
// ---------------------------------------------------------------------------------------------

/// One axis in plot space: linear values, or `log10` of the values for a log axis.
#[derive(Debug, Clone)]
struct AxisSpec {
    lo: f64,
    hi: f64,
    log: bool,
    major: Vec<f64>,
    minor: Vec<f64>,
    /// Tick step of a linear axis, for choosing decimals.
    step: f64,
}

impl AxisSpec {
    /// A linear axis over `[lo, hi]` (`lo < hi`) with about `target` ticks at 1-2-5 steps.
    fn linear(lo: f64, hi: f64, target: usize) -> Self {
        Self::linear_min_step(lo, hi, target, 0.0)
    }

    /// Like [`AxisSpec::linear`], with ticks at least `min_step` apart (1 for cell axes).
    fn linear_min_step(lo: f64, hi: f64, target: usize, min_step: f64) -> Self {
        let step = nice_step((hi - lo) / target.max(1) as f64).max(min_step);
        let mut major = Vec::new();
        let mut k = (lo / step).ceil();
        while k * step <= hi + step * 1e-9 && major.len() < 100 {
            major.push(k * step);
            k += 1.0;
        }
        AxisSpec {
            lo,
            hi,
            log: false,
            major,
            minor: Vec::new(),
            step,
        }
    }

    /// A logarithmic axis over values `[lo, hi]` (`0 < lo < hi`): decades, or 1-2-5 / 1…9
    /// mantissas when the range spans too few decades.
    fn log(lo: f64, hi: f64) -> Self {
        let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo {
            (lo, hi)
        } else {
            (1.0, 10.0)
        };
        let (llo, lhi) = (lo.log10(), hi.log10());
        let inside = |v: f64| v >= llo - 1e-9 && v <= lhi + 1e-9;
        let (d0, d1) = (llo.floor() as i32, lhi.ceil() as i32);
        let with_mantissas = |ms: &[f64]| -> Vec<f64> {
            (d0..=d1)
                .flat_map(|d| ms.iter().map(move |m| m.log10() + f64::from(d)))
                .filter(|&v| inside(v))
                .collect()
        };
        let decades = with_mantissas(&[1.0]);
        let (mut major, mut minor) = if decades.len() > 10 {
            // Many decades: label every `stride`-th (a 1-2-5 step), light lines at the others
            // while they are few enough to stay light.
            let stride = nice_step(decades.len() as f64 / 8.0).max(1.0).round() as i64;
            let (major, others): (Vec<f64>, Vec<f64>) =
                decades.iter().partition(|d| (d.round() as i64).rem_euclid(stride) == 0);
            (major, if decades.len() <= 60 { others } else { Vec::new() })
        } else {
            (decades, with_mantissas(&[2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]))
        };
        if major.len() < 3 {
            major = with_mantissas(&[1.0, 2.0, 5.0]);
            minor = with_mantissas(&[3.0, 4.0, 6.0, 7.0, 8.0, 9.0]);
        }
        if major.len() < 3 {
            major = with_mantissas(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            minor.clear();
        }
        if major.len() < 2 {
            // Less than a factor of ~1.1: plain linear ticks on the values, placed in log space.
            let lin = AxisSpec::linear(lo, hi, 4);
            major = lin.major.iter().map(|v| v.log10()).collect();
            minor.clear();
        }
        AxisSpec {
            lo: llo,
            hi: lhi,
            log: true,
            major,
            minor,
            step: 0.0,
        }
    }

    /// An axis over data values `[min, max]`, padded by `pad` of the span on each side, for a
    /// linear or log axis; handles a zero span and no data.
    fn for_data(extent: Option<(f64, f64)>, pad: f64, log: bool, target: usize) -> Self {
        if log {
            let (lo, hi) = match extent {
                Some((a, b)) if a > 0.0 && b > 0.0 => (a.log10(), b.log10()),
                _ => (0.0, 1.0),
            };
            let (lo, hi) = if hi - lo < 1e-9 {
                (lo - 0.5, hi + 0.5)
            } else {
                (lo - pad * (hi - lo), hi + pad * (hi - lo))
            };
            // Keep 10^lo and 10^hi normal, non-zero floats.
            let (lo, hi) = (lo.max(-300.0), hi.min(300.0));
            AxisSpec::log(10f64.powf(lo), 10f64.powf(hi.max(lo + 1e-6)))
        } else {
            let (lo, hi) = extent.unwrap_or((0.0, 1.0));
            let (lo, hi) = if hi - lo <= f64::EPSILON * lo.abs().max(hi.abs()).max(1e-300) {
                let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                (lo - d, hi + d)
            } else {
                (lo - pad * (hi - lo), hi + pad * (hi - lo))
            };
            AxisSpec::linear(lo, hi, target)
        }
    }

    /// The plotters coordinate with these ticks.
    fn coord(&self) -> Axis {
        Axis {
            lo: self.lo,
            hi: self.hi,
            major: self.major.clone(),
            minor: self.minor.clone(),
        }
    }

    /// Plot-space position of data value `v`, if it can be drawn on this axis.
    fn to_plot(&self, v: f64) -> Option<f64> {
        if !v.is_finite() {
            None
        } else if self.log {
            (v > 0.0).then(|| v.log10())
        } else {
            Some(v)
        }
    }

    /// Tick label for plot-space position `v`.
    fn label(&self, v: f64) -> String {
        if self.log {
            fmt_num(10f64.powf(v))
        } else {
            fmt_tick(v, self.step)
        }
    }

    /// Widest tick label, in pixels at `size`.
    fn max_label_width(&self, size: f64) -> u32 {
        self.major
            .iter()
            .map(|&v| text_width(&self.label(v), size))
            .max()
            .unwrap_or(0)
    }
}

/// The 1-2-5 × 10^k step nearest above `raw`.
fn nice_step(raw: f64) -> f64 {
    if !raw.is_finite() || raw <= 0.0 {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// A tick label on a linear axis with step `step`: as many decimals as the step needs,
/// scientific notation for very large or small magnitudes.
fn fmt_tick(v: f64, step: f64) -> String {
    if v.abs() < step * 1e-6 {
        return "0".to_string();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci(v);
    }
    // Steps are 1, 2 or 5 × 10^k, so this many decimals shows every tick exactly.
    let decimals = if step >= 1.0 {
        0
    } else {
        ((-step.log10() - 1e-9).ceil() as usize).min(8)
    };
    format!("{v:.decimals$}")
}

/// A number in at most four significant digits, scientific outside `[1e-3, 1e5)`.
fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci(v);
    }
    let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Scientific notation with a trimmed mantissa: `1e5`, `2.5e-4`.
fn fmt_sci(v: f64) -> String {
    let s = format!("{v:.2e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            format!("{m}e{e}")
        }
        None => s,
    }
}

/// Smallest and largest of the values, if any.
fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

// ---------------------------------------------------------------------------------------------
// Maps: layout, raster, overlays
// ---------------------------------------------------------------------------------------------

/// Pixel geometry of a map figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct MapLayout {
    /// Canvas size.
    size: (u32, u32),
    /// Top-left pixel of the plotting area (the cells).
    plot_origin: (i32, i32),
    /// Size of the plotting area in pixels.
    plot_size: (u32, u32),
    /// Left edge of the side panel (colour bar or legend).
    side_x: i32,
    /// Height available to the side panel, from the plot's top.
    side_h: u32,
}

const MAP_TITLE_H: u32 = 46;
const MAP_LEFT: u32 = 62;
const MAP_BOTTOM: u32 = 52;
const MAP_RIGHT_PAD: u32 = 14;
const MAP_SIDE_GAP: u32 = 18;
/// Largest side of the plotting area.
const MAP_BOX: f64 = 512.0;
/// Smallest side of the plotting area (only very elongated grids hit this and lose aspect).
const MAP_MIN_SIDE: u32 = 24;
/// Smallest height of a colour bar.
const MAP_MIN_BAR_H: u32 = 120;

/// Lay out a map of a `w × h` grid with a side panel `side_w` px wide that needs at least
/// `side_min_h` px of height: square cells, integer cell sizes when they fill most of the box,
/// otherwise fractional.
fn map_layout(w: usize, h: usize, side_w: u32, side_min_h: u32) -> MapLayout {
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

/// Build the cell-coordinate chart whose plotting area is exactly the layout's plot rectangle
/// and draw its axes (ticks and labels, no grid lines).
fn map_chart<'a, 'b>(root: &'a Area<'b>, layout: &MapLayout, w: usize, h: usize) -> Result<Chart<'a, 'b>, FigureError> {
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
#[allow(clippy::too_many_arguments)]
fn draw_map_body(
    root: &Area,
    layout: &MapLayout,
    title: &str,
    w: usize,
    h: usize,
    color: &dyn Fn(usize) -> [u8; 3],
    tracks: &[Track],
    targets: &[TargetMark],
) -> Result<(), FigureError> {
    draw_title(root, title, MAP_TITLE_H as i32)?;
    let (x0, y0) = layout.plot_origin;
    let (pw, ph) = layout.plot_size;
    let raster = map_raster(w, h, layout.plot_size, color);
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
    draw_overlays(&mut chart, tracks, targets)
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

/// Tracks (haloed polylines, start and end dots) and targets, with a legend in the plot.
fn draw_overlays<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    tracks: &[Track],
    targets: &[TargetMark],
) -> Result<(), FigureError> {
    let mut legend = false;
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

// ---------------------------------------------------------------------------------------------
// Heat maps and category maps
// ---------------------------------------------------------------------------------------------

const BAR_W: u32 = 20;
const SIDE_FONT: f64 = 13.0;

/// What [`heatmap`] needs besides the grid: the colour range and the colour bar's ticks.
struct HeatPlan {
    lut: Vec<[u8; 3]>,
    /// Finite minimum and maximum; `None` when the grid has no finite value.
    range: Option<(f64, f64)>,
    has_nan: bool,
    ticks: AxisSpec,
}

impl HeatPlan {
    fn new(grid: &Grid<f32>, palette: Palette) -> Self {
        let values = grid.as_slice();
        let range = extent(values.iter().filter(|v| v.is_finite()).map(|&v| f64::from(v)));
        let has_nan = values.iter().any(|v| v.is_nan());
        let ticks = match range {
            Some((lo, hi)) if hi > lo => AxisSpec::linear(lo, hi, 6),
            _ => AxisSpec::linear(0.0, 1.0, 1),
        };
        HeatPlan {
            lut: palette_lut(palette),
            range,
            has_nan,
            ticks,
        }
    }

    /// Whether all finite values are equal.
    fn flat(&self) -> bool {
        matches!(self.range, Some((lo, hi)) if hi <= lo)
    }

    /// Colour-bar label texts, for sizing the side panel.
    fn side_labels(&self) -> Vec<String> {
        let mut labels = match self.range {
            None => vec!["no finite value".to_string()],
            Some((lo, _)) if self.flat() => vec![fmt_num(lo), "(constant)".to_string()],
            Some(_) => self.ticks.major.iter().map(|&v| self.ticks.label(v)).collect(),
        };
        if self.has_nan {
            labels.push("NaN".to_string());
        }
        labels
    }

    fn side_width(&self) -> u32 {
        let label_w = self
            .side_labels()
            .iter()
            .map(|l| text_width(l, SIDE_FONT))
            .max()
            .unwrap_or(0);
        (BAR_W + 10 + label_w + 4).clamp(64, 200)
    }

    /// Colour of a value: palette position from the finite range (a flat grid takes the middle,
    /// infinities the ends), grey for NaN.
    fn color(&self, v: f32) -> [u8; 3] {
        if v.is_nan() {
            return NAN_GREY;
        }
        let t = match self.range {
            Some((lo, hi)) if hi > lo => (f64::from(v) - lo) / (hi - lo),
            _ if v == f32::INFINITY => 1.0,
            _ if v == f32::NEG_INFINITY => 0.0,
            _ => 0.5,
        };
        self.lut[(t.clamp(0.0, 1.0) * 255.0).round() as usize]
    }
}

fn draw_heatmap(
    root: &Area,
    layout: &MapLayout,
    title: &str,
    grid: &Grid<f32>,
    plan: &HeatPlan,
    tracks: &[Track],
    targets: &[TargetMark],
) -> Result<(), FigureError> {
    let values = grid.as_slice();
    let color = |i: usize| plan.color(values[i]);
    draw_map_body(
        root,
        layout,
        title,
        grid.width(),
        grid.height(),
        &color,
        tracks,
        targets,
    )?;
    if !grid.is_empty() {
        draw_colorbar(root, layout, plan)?;
    }
    Ok(())
}

/// The colour bar in the side panel: a gradient with ticks on its right, a flat bar for a
/// constant grid, and a NaN swatch below when there are NaN cells.
fn draw_colorbar(root: &Area, layout: &MapLayout, plan: &HeatPlan) -> Result<(), FigureError> {
    let bx = layout.side_x;
    let by = layout.plot_origin.1;
    let bh = layout.side_h;
    let label_style = font(SIDE_FONT)
        .color(&BLACK)
        .pos(TextPos::new(HPos::Left, VPos::Center));
    let frame = Rectangle::new([(bx, by), (bx + BAR_W as i32, by + bh as i32)], BLACK.stroke_width(1));
    match plan.range {
        Some((lo, hi)) if hi > lo => {
            let side_w = layout.size.0 as i32 - MAP_RIGHT_PAD as i32 - bx;
            let area = root.clone().shrink((bx, by), (side_w.max(BAR_W as i32 + 1) as u32, bh));
            let mut chart = ChartBuilder::on(&area)
                .set_label_area_size(LabelAreaPosition::Right, side_w - BAR_W as i32)
                .build_cartesian_2d(
                    Axis {
                        lo: 0.0,
                        hi: 1.0,
                        major: vec![],
                        minor: vec![],
                    },
                    plan.ticks.coord(),
                )?;
            let (xr, yr) = chart.plotting_area().get_pixel_range();
            let (gw, gh) = ((xr.end - xr.start).max(1) as u32, (yr.end - yr.start).max(1) as u32);
            let mut buf = Vec::with_capacity(gw as usize * gh as usize * 3);
            for r in 0..gh {
                let t = 1.0 - (f64::from(r) + 0.5) / f64::from(gh);
                let c = plan.lut[(t * 255.0).round().clamp(0.0, 255.0) as usize];
                for _ in 0..gw {
                    buf.extend_from_slice(&c);
                }
            }
            let image = BitMapElement::with_owned_buffer((xr.start, yr.start), (gw, gh), buf)
                .ok_or(FigureError::Draw(DrawingAreaErrorKind::LayoutError))?;
            root.draw(&image)?;
            let fy = |v: &f64| plan.ticks.label(*v);
            chart
                .configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .set_all_tick_mark_size(5)
                .axis_style(BLACK)
                .y_label_formatter(&fy)
                .label_style(font(SIDE_FONT))
                .draw()?;
            root.draw(&Rectangle::new(
                [(xr.start, yr.start), (xr.end, yr.end)],
                BLACK.stroke_width(1),
            ))?;
        }
        Some((lo, _)) => {
            let c = rgb3(plan.color(lo as f32));
            root.draw(&Rectangle::new(
                [(bx, by), (bx + BAR_W as i32, by + bh as i32)],
                c.filled(),
            ))?;
            root.draw(&frame)?;
            let mid = by + bh as i32 / 2;
            root.draw(&PathElement::new(
                vec![(bx + BAR_W as i32, mid), (bx + BAR_W as i32 + 5, mid)],
                BLACK.stroke_width(1),
            ))?;
            root.draw_text(&fmt_num(lo), &label_style, (bx + BAR_W as i32 + 8, mid))?;
            root.draw_text(
                "(constant)",
                &font(11.0)
                    .color(&RGBColor(90, 90, 90))
                    .pos(TextPos::new(HPos::Left, VPos::Center)),
                (bx + BAR_W as i32 + 8, mid + 16),
            )?;
        }
        None => {
            root.draw(&frame)?;
            root.draw_text(
                "no finite value",
                &label_style,
                (bx + BAR_W as i32 + 8, by + bh as i32 / 2),
            )?;
        }
    }
    if plan.has_nan {
        let y = by + bh as i32 + 14;
        root.draw(&Rectangle::new(
            [(bx, y), (bx + BAR_W as i32, y + 14)],
            rgb3(NAN_GREY).filled(),
        ))?;
        root.draw(&Rectangle::new(
            [(bx, y), (bx + BAR_W as i32, y + 14)],
            BLACK.stroke_width(1),
        ))?;
        root.draw_text("NaN", &label_style, (bx + BAR_W as i32 + 8, y + 7))?;
    }
    Ok(())
}

/// What [`category_map`] needs besides the grid: legend entries (fill colour and name).
struct CategoryPlan {
    entries: Vec<([u8; 3], String)>,
}

const NO_CLASS: u32 = u32::MAX;
/// Height of a class-legend row.
const LEGEND_ROW: i32 = 20;

impl CategoryPlan {
    fn new(values: &[u32], labels: &[String]) -> Self {
        let mut present = std::collections::BTreeSet::new();
        let mut has_none = false;
        for &v in values {
            if v == NO_CLASS {
                has_none = true;
            } else if v as usize >= labels.len() {
                present.insert(v);
            }
        }
        let mut entries: Vec<([u8; 3], String)> = labels
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let name = if l.is_empty() { format!("class {i}") } else { l.clone() };
                (class_fill(i as u32), name)
            })
            .collect();
        entries.extend(present.into_iter().map(|v| (class_fill(v), format!("class {v}"))));
        if has_none {
            entries.push((NONE_GREY, "none".to_string()));
        }
        CategoryPlan { entries }
    }

    /// Height the legend wants: a row per entry.
    fn side_height(&self) -> u32 {
        LEGEND_ROW as u32 * self.entries.len() as u32
    }

    fn side_width(&self) -> u32 {
        let label_w = self
            .entries
            .iter()
            .map(|(_, l)| text_width(l, SIDE_FONT))
            .max()
            .unwrap_or(0);
        (14 + 8 + label_w + 4).clamp(64, 220)
    }
}

/// Fill colour of class `v`: a tint of its category colour; light grey for none.
fn class_fill(v: u32) -> [u8; 3] {
    if v == NO_CLASS {
        NONE_GREY
    } else {
        tint(category_color(v as usize), CATEGORY_TINT)
    }
}

fn draw_category_map(
    root: &Area,
    layout: &MapLayout,
    title: &str,
    grid: &Grid<u32>,
    plan: &CategoryPlan,
    tracks: &[Track],
    targets: &[TargetMark],
) -> Result<(), FigureError> {
    let values = grid.as_slice();
    let color = |i: usize| class_fill(values[i]);
    draw_map_body(
        root,
        layout,
        title,
        grid.width(),
        grid.height(),
        &color,
        tracks,
        targets,
    )?;
    draw_class_legend(root, layout, plan)
}

/// The class legend in the side panel: a swatch and a name per class, as many as fit.
fn draw_class_legend(root: &Area, layout: &MapLayout, plan: &CategoryPlan) -> Result<(), FigureError> {
    const ROW: i32 = LEGEND_ROW;
    let x = layout.side_x;
    let y0 = layout.plot_origin.1;
    let side_w = (layout.size.0 as i32 - MAP_RIGHT_PAD as i32 - x).max(30) as u32;
    let max_rows = (layout.side_h as i32 / ROW).max(1) as usize;
    let n = plan.entries.len();
    let (shown, hidden) = if n > max_rows {
        (max_rows - 1, n - (max_rows - 1))
    } else {
        (n, 0)
    };
    let style = font(SIDE_FONT)
        .color(&BLACK)
        .pos(TextPos::new(HPos::Left, VPos::Center));
    for (row, (fill, name)) in plan.entries.iter().take(shown).enumerate() {
        let y = y0 + row as i32 * ROW;
        let swatch = [(x, y + 3), (x + 14, y + 17)];
        root.draw(&Rectangle::new(swatch, rgb3(*fill).filled()))?;
        root.draw(&Rectangle::new(swatch, BLACK.mix(0.7).stroke_width(1)))?;
        let text = fit_text(name, side_w.saturating_sub(24), SIDE_FONT);
        root.draw_text(&text, &style, (x + 22, y + 10))?;
    }
    if hidden > 0 {
        let y = y0 + shown as i32 * ROW;
        root.draw_text(&format!("… +{hidden} more"), &style, (x, y + 10))?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Charts
// ---------------------------------------------------------------------------------------------

const CHART_TITLE_H: u32 = 42;
const TICK_FONT: f64 = 13.0;
const DESC_FONT: f64 = 15.0;
const LEGEND_FONT: f64 = 13.0;

/// Build a chart below the title band with label areas sized to the tick labels, draw its light
/// grid, axes, tick labels, axis descriptions and frame.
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

fn draw_line_chart(
    root: &Area,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_y: bool,
) -> Result<(), FigureError> {
    draw_title(root, title, CHART_TITLE_H as i32)?;
    let usable = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!log_y || y > 0.0);
    let all = || series.iter().flat_map(|s| s.points.iter().filter(|p| usable(p)));
    let xs = AxisSpec::for_data(extent(all().map(|p| p.0)), 0.02, false, 8);
    let ys = AxisSpec::for_data(extent(all().map(|p| p.1)), 0.05, log_y, 6);
    let fx = |v: &f64| xs.label(*v);
    let mut chart = chart_frame(root, &xs, &ys, x_label, y_label, 0, &fx, true)?;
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
struct BoxStats {
    n: usize,
    q1: f64,
    median: f64,
    q3: f64,
    whisker_lo: f64,
    whisker_hi: f64,
    outliers: Vec<f64>,
}

impl BoxStats {
    /// Statistics of the finite values, `None` if there are none.
    fn new(values: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let pos = p * (v.len() - 1) as f64;
            let (i, f) = (pos.floor() as usize, pos.fract());
            let next = v[(i + 1).min(v.len() - 1)];
            v[i] + (next - v[i]) * f
        };
        let (q1, median, q3) = (q(0.25), q(0.5), q(0.75));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Width and height from a PNG file's signature and IHDR chunk.
    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).expect("the figure file was written");
        assert!(bytes.len() > 24, "PNG too short");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR", "IHDR chunk first");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    fn pixel(buf: &[u8], size: (u32, u32), (x, y): (i32, i32)) -> [u8; 3] {
        let i = (y as usize * size.0 as usize + x as usize) * 3;
        [buf[i], buf[i + 1], buf[i + 2]]
    }

    /// Canvas pixel at the centre of cell `p` of a `w × h` map laid out as `layout`.
    fn cell_px(layout: &MapLayout, w: usize, h: usize, p: Pos) -> (i32, i32) {
        let (x0, y0) = layout.plot_origin;
        let (pw, ph) = layout.plot_size;
        let px = x0 + ((f64::from(p.x) + 0.5) * f64::from(pw) / w as f64) as i32;
        let py = y0 + ph as i32 - 1 - ((f64::from(p.y) + 0.5) * f64::from(ph) / h as f64) as i32;
        (px, py)
    }

    fn heat_buffer(grid: &Grid<f32>, palette: Palette) -> (Vec<u8>, MapLayout, HeatPlan) {
        let plan = HeatPlan::new(grid, palette);
        let layout = map_layout(grid.width(), grid.height(), plan.side_width(), MAP_MIN_BAR_H);
        let buf = render_to_buffer(layout.size, |root| {
            draw_heatmap(root, &layout, "test", grid, &plan, &[], &[])
        })
        .expect("renders");
        (buf, layout, plan)
    }

    #[test]
    fn heatmap_writes_a_png_of_the_layout_size() {
        let dir = tempfile::tempdir().expect("temp dir");
        let grid = Grid::from_fn(64, 64, |x, y| (x * y) as f32);
        let path = dir.path().join("nested/heat.png");
        let track_pts = [Pos::new(1, 1), Pos::new(10, 1), Pos::new(10, 30)];
        let tracks = [Track {
            label: "agent 0".into(),
            color: category_color(0),
            points: &track_pts,
        }];
        let targets = [
            TargetMark {
                pos: Pos::new(5, 5),
                found: true,
            },
            TargetMark {
                pos: Pos::new(50, 40),
                found: false,
            },
        ];
        heatmap(&path, "belief", &grid, Palette::Viridis, &tracks, &targets).expect("heatmap");
        let plan = HeatPlan::new(&grid, Palette::Viridis);
        let layout = map_layout(64, 64, plan.side_width(), MAP_MIN_BAR_H);
        assert_eq!(png_size(&path), layout.size);
        let (w, h) = layout.size;
        assert!((600..=760).contains(&w) && (560..=700).contains(&h), "{w}×{h}");
    }

    #[test]
    fn heatmap_colours_low_and_high_cells_differently_with_origin_bottom_left() {
        // Only cell (0, 0) is high.
        let (w, h) = (20, 10);
        let grid = Grid::from_fn(w, h, |x, y| if x == 0 && y == 0 { 1.0 } else { 0.0 });
        let (buf, layout, plan) = heat_buffer(&grid, Palette::Viridis);
        let high = pixel(&buf, layout.size, cell_px(&layout, w, h, Pos::new(0, 0)));
        let low_top = pixel(&buf, layout.size, cell_px(&layout, w, h, Pos::new(0, 9)));
        let low_right = pixel(&buf, layout.size, cell_px(&layout, w, h, Pos::new(19, 0)));
        assert_ne!(high, low_top);
        assert_eq!(
            high, plan.lut[255],
            "the bottom-left cell is (0, 0), drawn at the top of the palette"
        );
        assert_eq!(low_top, plan.lut[0]);
        assert_eq!(low_right, plan.lut[0]);
        // Viridis: dark purple low, yellow high.
        assert!(high[0] > 200 && high[1] > 200 && high[2] < 80, "{high:?}");
        assert!(low_top[2] > low_top[1], "{low_top:?}");
    }

    #[test]
    fn map_plotting_area_is_the_laid_out_rectangle() {
        let layout = map_layout(30, 30, 80, MAP_MIN_BAR_H);
        let buf = render_to_buffer(layout.size, |root| {
            let chart = map_chart(root, &layout, 30, 30)?;
            let (xr, yr) = chart.plotting_area().get_pixel_range();
            assert_eq!((xr.start, yr.start), layout.plot_origin);
            assert_eq!(
                ((xr.end - xr.start) as u32, (yr.end - yr.start) as u32),
                layout.plot_size
            );
            // Cell edges: x = 0 at the left edge, y = 0 at the bottom edge.
            assert_eq!(chart.backend_coord(&(0.0, 30.0)), layout.plot_origin);
            Ok(())
        });
        assert!(buf.is_ok());
    }

    #[test]
    fn map_cells_are_square_and_non_square_grids_keep_their_aspect() {
        let sq = map_layout(64, 64, 80, MAP_MIN_BAR_H);
        assert_eq!(sq.plot_size.0, sq.plot_size.1);
        let sq = map_layout(256, 256, 80, MAP_MIN_BAR_H);
        assert_eq!(sq.plot_size.0, sq.plot_size.1);
        let wide = map_layout(40, 10, 80, MAP_MIN_BAR_H);
        assert_eq!(wide.plot_size.0, 4 * wide.plot_size.1);
        let tall = map_layout(10, 30, 80, MAP_MIN_BAR_H);
        assert_eq!(3 * tall.plot_size.0, tall.plot_size.1);
        assert_eq!(
            wide.size.0,
            MAP_LEFT + wide.plot_size.0 + MAP_SIDE_GAP + 80 + MAP_RIGHT_PAD
        );
    }

    #[test]
    fn heatmap_edge_cases_render_without_panicking() {
        let dir = tempfile::tempdir().expect("temp dir");
        let no_pts: [Pos; 0] = [];
        let one_pt = [Pos::new(100, -3)];
        let tracks = [
            Track {
                label: String::new(),
                color: (0, 0, 0),
                points: &no_pts,
            },
            Track {
                label: "off-grid".into(),
                color: (255, 0, 0),
                points: &one_pt,
            },
        ];
        let targets = [TargetMark {
            pos: Pos::new(-5, 400),
            found: true,
        }];
        let mut nan_inf = Grid::from_fn(8, 8, |x, _| x as f32);
        nan_inf.as_mut_slice()[3] = f32::NAN;
        nan_inf.as_mut_slice()[4] = f32::INFINITY;
        nan_inf.as_mut_slice()[5] = f32::NEG_INFINITY;
        let cases: Vec<(&str, Grid<f32>)> = vec![
            ("empty", Grid::filled(0, 0, 0.0)),
            ("zero-height", Grid::filled(5, 0, 0.0)),
            ("one-cell", Grid::filled(1, 1, 3.0)),
            ("constant", Grid::filled(16, 16, 0.25)),
            ("all-nan", Grid::filled(4, 4, f32::NAN)),
            ("all-inf", Grid::filled(4, 4, f32::INFINITY)),
            ("nan-inf", nan_inf),
            ("elongated", Grid::from_fn(1000, 3, |x, _| x as f32)),
            ("tiny-range", Grid::from_fn(6, 6, |x, _| 1.0 + x as f32 * 1e-6)),
            ("huge-values", Grid::from_fn(6, 6, |x, _| x as f32 * 1e30)),
        ];
        for (name, grid) in &cases {
            for palette in [Palette::Viridis, Palette::Magma, Palette::Categorical] {
                let path = dir.path().join(format!("{name}-{palette:?}.png"));
                heatmap(&path, name, grid, palette, &tracks, &targets)
                    .unwrap_or_else(|e| panic!("{name} {palette:?}: {e}"));
                let (w, h) = png_size(&path);
                assert!(w > 100 && h > 100, "{name}: {w}×{h}");
            }
        }
    }

    #[test]
    fn constant_grid_gets_one_colour_and_nan_is_grey() {
        let (buf, layout, plan) = heat_buffer(&Grid::filled(10, 10, 7.0), Palette::Magma);
        assert!(plan.flat());
        let a = pixel(&buf, layout.size, cell_px(&layout, 10, 10, Pos::new(0, 0)));
        let b = pixel(&buf, layout.size, cell_px(&layout, 10, 10, Pos::new(9, 9)));
        assert_eq!(a, b);
        assert_eq!(a, plan.lut[128]);
        let mut grid = Grid::from_fn(10, 10, |x, _| x as f32);
        grid[Pos::new(2, 3)] = f32::NAN;
        let (buf, layout, _) = heat_buffer(&grid, Palette::Viridis);
        assert_eq!(
            pixel(&buf, layout.size, cell_px(&layout, 10, 10, Pos::new(2, 3))),
            NAN_GREY
        );
    }

    #[test]
    fn category_map_writes_png_and_fills_classes() {
        let dir = tempfile::tempdir().expect("temp dir");
        let grid = Grid::from_fn(12, 8, |x, y| match (x / 4, y) {
            (_, 0) => NO_CLASS,
            (k, _) => k as u32 + if x == 11 { 5 } else { 0 },
        });
        let labels = vec!["drone".to_string(), "ground robot".to_string(), String::new()];
        let path = dir.path().join("cat.png");
        category_map(&path, "responsible kind", &grid, &labels, &[], &[]).expect("category map");
        let plan = CategoryPlan::new(grid.as_slice(), &labels);
        // Three labels, class 7 beyond them, and none.
        assert_eq!(plan.entries.len(), 5);
        assert_eq!(plan.entries[2].1, "class 2");
        assert_eq!(plan.entries[3].1, "class 7");
        assert_eq!(plan.entries[4].1, "none");
        let layout = map_layout(12, 8, plan.side_width(), plan.side_height());
        assert_eq!(png_size(&path), layout.size);
        let buf = render_to_buffer(layout.size, |root| {
            draw_category_map(root, &layout, "t", &grid, &plan, &[], &[])
        })
        .expect("renders");
        let at = |p| pixel(&buf, layout.size, cell_px(&layout, 12, 8, p));
        assert_eq!(at(Pos::new(0, 0)), NONE_GREY);
        assert_eq!(at(Pos::new(0, 1)), class_fill(0));
        assert_eq!(at(Pos::new(5, 1)), class_fill(1));
        assert_ne!(class_fill(0), class_fill(1));
        // Many classes, empty grid: still fine.
        let many: Vec<String> = (0..60).map(|i| format!("agent {i}")).collect();
        let path = dir.path().join("many.png");
        category_map(
            &path,
            "owners",
            &Grid::from_fn(30, 30, |x, _| x as u32),
            &many,
            &[],
            &[],
        )
        .expect("many classes");
        let path = dir.path().join("empty-cat.png");
        category_map(&path, "empty", &Grid::filled(0, 0, 0), &[], &[], &[]).expect("empty");
        png_size(&path);
    }

    #[test]
    fn line_chart_writes_800_by_480_and_handles_edge_cases() {
        let dir = tempfile::tempdir().expect("temp dir");
        let a: Vec<(f64, f64)> = (0..200)
            .map(|t| (f64::from(t), 100.0 * (-f64::from(t) / 40.0).exp()))
            .collect();
        let broken = [
            (0.0, 1.0),
            (1.0, f64::NAN),
            (2.0, 3.0),
            (3.0, 0.0),
            (4.0, -2.0),
            (5.0, 4.0),
        ];
        let single = [(3.0, 5.0)];
        let flat = [(0.0, 2.0), (10.0, 2.0)];
        let series = [
            Series {
                label: "greedy".into(),
                color: category_color(0),
                points: &a,
            },
            Series {
                label: "broken".into(),
                color: category_color(1),
                points: &broken,
            },
            Series {
                label: "single".into(),
                color: category_color(2),
                points: &single,
            },
            Series {
                label: "empty".into(),
                color: category_color(3),
                points: &[],
            },
        ];
        for log_y in [false, true] {
            let path = dir.path().join(format!("line-{log_y}.png"));
            line_chart(&path, "map error", "tick", "error", &series, log_y).expect("line chart");
            assert_eq!(png_size(&path), CHART_SIZE);
        }
        let cases: [(&str, &[Series]); 4] = [
            ("none", &[]),
            ("empty-series", &series[3..]),
            ("single", &series[2..3]),
            (
                "flat",
                &[Series {
                    label: String::new(),
                    color: (0, 0, 0),
                    points: &flat,
                }],
            ),
        ];
        for (name, s) in cases {
            for log_y in [false, true] {
                let path = dir.path().join(format!("{name}-{log_y}.png"));
                line_chart(&path, name, "x", "y", s, log_y).expect(name);
                assert_eq!(png_size(&path), CHART_SIZE);
            }
        }
    }

    #[test]
    fn box_plot_writes_png_and_handles_edge_cases() {
        let dir = tempfile::tempdir().expect("temp dir");
        let groups = vec![
            (
                "random".to_string(),
                (0..50).map(|i| f64::from(i % 17) * 10.0 + 300.0).collect(),
            ),
            ("lawnmower".to_string(), vec![250.0, 260.0, 255.0, 900.0]),
            ("single".to_string(), vec![100.0]),
            ("nothing".to_string(), vec![f64::NAN]),
        ];
        let path = dir.path().join("box.png");
        box_plot(&path, "ticks to mark all", "ticks", &groups).expect("box plot");
        assert_eq!(png_size(&path), CHART_SIZE);
        let path = dir.path().join("box-empty.png");
        box_plot(&path, "no groups", "ticks", &[]).expect("empty box plot");
        assert_eq!(png_size(&path), CHART_SIZE);
        let many: Vec<(String, Vec<f64>)> = (0..30)
            .map(|i| {
                (
                    format!("a rather long policy name {i}"),
                    vec![f64::from(i), 2.0 * f64::from(i)],
                )
            })
            .collect();
        let path = dir.path().join("box-many.png");
        box_plot(&path, "many", "", &many).expect("many groups");
        assert_eq!(png_size(&path), CHART_SIZE);
    }

    #[test]
    fn box_stats_follow_tukey() {
        let v: Vec<f64> = (1..=9).map(f64::from).collect();
        let s = BoxStats::new(&v).expect("stats");
        assert_eq!((s.q1, s.median, s.q3), (3.0, 5.0, 7.0));
        assert_eq!((s.whisker_lo, s.whisker_hi), (1.0, 9.0));
        assert!(s.outliers.is_empty());
        let mut w = v.clone();
        w.push(100.0);
        let s = BoxStats::new(&w).expect("stats");
        assert_eq!(s.outliers, vec![100.0]);
        assert_eq!(s.whisker_hi, 9.0);
        assert_eq!(BoxStats::new(&[f64::NAN]), None);
        let one = BoxStats::new(&[4.0]).expect("stats");
        assert_eq!((one.q1, one.median, one.q3, one.n), (4.0, 4.0, 4.0, 1));
    }

    #[test]
    fn loglog_fit_writes_png_and_handles_edge_cases() {
        let dir = tempfile::tempdir().expect("temp dir");
        let pts: Vec<(f64, f64)> = [2.0, 4.0, 8.0, 16.0, 32.0, 64.0]
            .iter()
            .map(|&n: &f64| (n, 5000.0 * n.powf(-0.8)))
            .collect();
        let path = dir.path().join("loglog.png");
        loglog_fit(&path, "scaling", "agents", "ticks", &pts, Some((-0.8, 5000.0))).expect("loglog");
        assert_eq!(png_size(&path), CHART_SIZE);
        type Case = (&'static str, Vec<(f64, f64)>, Option<(f64, f64)>);
        let cases: [Case; 5] = [
            ("fit-only", vec![], Some((1.0, 2.0))),
            ("nothing", vec![], None),
            ("single", vec![(10.0, 10.0)], Some((0.5, 3.0))),
            (
                "bad",
                vec![(0.0, 1.0), (-1.0, 2.0), (f64::NAN, 1.0)],
                Some((f64::NAN, -1.0)),
            ),
            (
                "narrow",
                vec![(20.0, 30.0), (40.0, 60.0), (80.0, 70.0)],
                Some((0.6, 5.0)),
            ),
        ];
        for (name, p, fit) in cases {
            let path = dir.path().join(format!("{name}.png"));
            loglog_fit(&path, name, "x", "y", &p, fit).expect(name);
            assert_eq!(png_size(&path), CHART_SIZE);
        }
    }

    #[test]
    fn axis_ticks_are_nice() {
        let lin = AxisSpec::linear(0.0, 10.0, 5);
        assert_eq!(lin.major, vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let log = AxisSpec::log(1.0, 1000.0);
        assert_eq!(log.major.len(), 4);
        assert_eq!(log.label(log.major[3]), "1000");
        // Less than a decade, no power of ten inside: still at least two ticks.
        let narrow = AxisSpec::log(20.0, 80.0);
        assert!(narrow.major.len() >= 2, "{:?}", narrow.major);
        let wide = AxisSpec::log(1e-200, 1e200);
        assert!(wide.major.len() <= 9 && wide.major.contains(&0.0), "{:?}", wide.major);
        assert!(wide.minor.is_empty());
        let very_narrow = AxisSpec::log(20.0, 21.0);
        assert!(very_narrow.major.len() >= 2, "{:?}", very_narrow.major);
        assert_eq!(fmt_tick(0.30000000000000004, 0.1), "0.3");
        assert_eq!(fmt_tick(-1e-17, 0.1), "0");
        assert_eq!(fmt_tick(2.5e6, 5e5), "2.5e6");
        assert_eq!(fmt_num(1e-5), "1e-5");
        assert_eq!(fmt_num(12345.678), "12346");
        assert_eq!(fmt_num(0.012345), "0.01235");
        let flat = AxisSpec::for_data(Some((2.0, 2.0)), 0.05, false, 5);
        assert!(flat.lo < 2.0 && flat.hi > 2.0);
        let none = AxisSpec::for_data(None, 0.05, true, 5);
        assert!(none.lo < none.hi);
    }

    #[test]
    fn category_colours_are_distinct() {
        let colours: Vec<_> = (0..40).map(category_color).collect();
        for i in 0..colours.len() {
            for j in 0..i {
                assert_ne!(colours[i], colours[j], "{i} and {j}");
            }
        }
        assert_eq!(category_color(0), (0, 114, 178));
    }

    #[test]
    fn long_text_is_cut_to_fit() {
        let s = fit_text("a very long label that will not fit", 60, 13.0);
        assert!(s.ends_with('…') && text_width(&s, 13.0) <= 60, "{s}");
        assert_eq!(fit_text("ok", 60, 13.0), "ok");
    }

    #[test]
    fn unwritable_path_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("a-file");
        std::fs::write(&file, b"x").expect("write");
        let err = heatmap(
            &file.join("x.png"),
            "t",
            &Grid::filled(2, 2, 0.0),
            Palette::Viridis,
            &[],
            &[],
        );
        assert!(matches!(err, Err(FigureError::Io { .. })), "{err:?}");
        let err = line_chart(&dir.path().join("x.unknown-format"), "t", "x", "y", &[], false);
        assert!(matches!(err, Err(FigureError::Draw(_))), "{err:?}");
    }

    /// A small deterministic generator for sample data.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Renders one of every figure into `/tmp/figs-sample/` for a person to look at:
    /// `cargo test --lib figures::tests::render_samples -- --ignored`.
    #[test]
    #[ignore]
    fn render_samples() {
        let out = Path::new("/tmp/figs-sample");
        let mut rng = Lcg(7);
        // Belief-like field: a few Gaussian bumps.
        let bumps: Vec<(f64, f64, f64)> = (0..5)
            .map(|_| (rng.next() * 96.0, rng.next() * 96.0, 4.0 + rng.next() * 10.0))
            .collect();
        let belief = Grid::from_fn(96, 96, |x, y| {
            bumps
                .iter()
                .map(|&(cx, cy, s)| (-((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / (2.0 * s * s)).exp())
                .sum::<f64>() as f32
        });
        let lawn: Vec<Pos> = (0..8)
            .flat_map(|row| {
                let y = 4 + row * 6;
                let xs: Vec<i32> = if row % 2 == 0 {
                    (4..44).collect()
                } else {
                    (4..44).rev().collect()
                };
                xs.into_iter().map(move |x| Pos::new(x, y))
            })
            .collect();
        let mut walk = vec![Pos::new(80, 10)];
        for _ in 0..300 {
            let p = *walk.last().expect("non-empty");
            let d = (rng.next() * 4.0) as i32;
            let (dx, dy) = [(1, 0), (-1, 0), (0, 1), (0, -1)][d as usize];
            walk.push(Pos::new((p.x + dx).clamp(0, 95), (p.y + dy).clamp(0, 95)));
        }
        let tracks = [
            Track {
                label: "drone 0 (lawnmower)".into(),
                color: category_color(1),
                points: &lawn,
            },
            Track {
                label: "robot 1 (random walk)".into(),
                color: category_color(4),
                points: &walk,
            },
        ];
        let targets = [
            TargetMark {
                pos: Pos::new(20, 16),
                found: true,
            },
            TargetMark {
                pos: Pos::new(70, 70),
                found: false,
            },
            TargetMark {
                pos: Pos::new(40, 80),
                found: false,
            },
            TargetMark {
                pos: Pos::new(84, 12),
                found: true,
            },
        ];
        heatmap(
            &out.join("heatmap-viridis.png"),
            "Target belief after 400 ticks",
            &belief,
            Palette::Viridis,
            &tracks,
            &targets,
        )
        .expect("heatmap");
        let info = Grid::from_fn(256, 256, |x, y| {
            ((x as f32 / 20.0).sin() * (y as f32 / 31.0).cos() + 1.0) * 0.005
        });
        let t0 = std::time::Instant::now();
        heatmap(
            &out.join("heatmap-magma-256.png"),
            "Information (256 × 256, magma)",
            &info,
            Palette::Magma,
            &[],
            &[],
        )
        .expect("heatmap 256");
        eprintln!("256×256 heat map: {:?}", t0.elapsed());
        let mut holes = Grid::from_fn(48, 20, |x, y| (x + y) as f32);
        for i in 0..40 {
            let p = Pos::new((i * 7) % 48, (i * 3) % 20);
            holes[p] = f32::NAN;
        }
        heatmap(
            &out.join("heatmap-nonsquare-nan.png"),
            "Non-square 48 × 20 with NaN cells",
            &holes,
            Palette::Viridis,
            &[],
            &[],
        )
        .expect("nan");
        heatmap(
            &out.join("heatmap-constant.png"),
            "Constant grid",
            &Grid::filled(32, 32, 0.5),
            Palette::Viridis,
            &[],
            &[],
        )
        .expect("constant");
        heatmap(
            &out.join("heatmap-empty.png"),
            "Empty grid",
            &Grid::filled(0, 0, 0.0),
            Palette::Viridis,
            &[],
            &[],
        )
        .expect("empty");
        let sites = [(10.0, 10.0), (50.0, 20.0), (30.0, 70.0), (80.0, 80.0), (85.0, 35.0)];
        let resp = Grid::from_fn(96, 96, |x, y| {
            if x < 3 {
                return NO_CLASS;
            }
            let d = |s: &(f64, f64)| (x as f64 - s.0).powi(2) + (y as f64 - s.1).powi(2);
            (0..sites.len())
                .min_by(|&a, &b| d(&sites[a]).total_cmp(&d(&sites[b])))
                .map_or(0, |k| (k % 3) as u32)
        });
        let kinds = vec![
            "drone".to_string(),
            "ground robot".to_string(),
            "fixed camera".to_string(),
        ];
        let kind_tracks = [
            Track {
                label: "drone 0".into(),
                color: category_color(0),
                points: &lawn,
            },
            Track {
                label: "robot 1".into(),
                color: category_color(1),
                points: &walk,
            },
        ];
        category_map(
            &out.join("category-responsible.png"),
            "Responsible kind per cell",
            &resp,
            &kinds,
            &kind_tracks,
            &targets,
        )
        .expect("category");
        let owners = Grid::from_fn(40, 24, |x, y| ((x / 10) + 4 * (y / 12)) as u32);
        let agent_names: Vec<String> = (0..8).map(|i| format!("agent {i}")).collect();
        category_map(
            &out.join("category-regions.png"),
            "Region ownership (40 × 24 tiles)",
            &owners,
            &agent_names,
            &[],
            &[],
        )
        .expect("regions");
        heatmap(
            &out.join("heatmap-categorical.png"),
            "Categorical palette on f32 classes",
            &owners.map(|&v| v as f32),
            Palette::Categorical,
            &[],
            &[],
        )
        .expect("categorical heatmap");
        let curves: Vec<Vec<(f64, f64)>> = (0..3)
            .map(|k| {
                (0..=500)
                    .map(|t| {
                        let t = f64::from(t);
                        (
                            t,
                            200.0 * (-(t / (60.0 + 50.0 * f64::from(k)))).exp() + 0.5 + 0.2 * rng.next(),
                        )
                    })
                    .collect()
            })
            .collect();
        let names = ["greedy information", "lawnmower", "random walk"];
        let series: Vec<Series> = curves
            .iter()
            .zip(names)
            .enumerate()
            .map(|(k, (c, n))| Series {
                label: n.to_string(),
                color: category_color(k),
                points: c,
            })
            .collect();
        line_chart(
            &out.join("line-log.png"),
            "Map error over time",
            "tick",
            "mean squared map error",
            &series,
            true,
        )
        .expect("line log");
        line_chart(
            &out.join("line-linear.png"),
            "Map error over time (linear y)",
            "tick",
            "mean squared map error",
            &series,
            false,
        )
        .expect("line linear");
        line_chart(&out.join("line-empty.png"), "No data", "tick", "error", &[], false).expect("line empty");
        let single = [(3.0, 7.0)];
        line_chart(
            &out.join("line-single.png"),
            "A single point",
            "tick",
            "error",
            &[Series {
                label: "one".into(),
                color: category_color(3),
                points: &single,
            }],
            true,
        )
        .expect("line single");
        let groups: Vec<(String, Vec<f64>)> = [
            "greedy information",
            "lawnmower",
            "random walk",
            "learned (PPO)",
            "no data",
        ]
        .iter()
        .enumerate()
        .map(|(k, n)| {
            let base = [420.0, 610.0, 1500.0, 380.0, 0.0][k];
            let vals = if k == 4 {
                vec![]
            } else {
                (0..40)
                    .map(|_| base * (0.7 + 0.6 * rng.next()) + if rng.next() > 0.93 { base } else { 0.0 })
                    .collect()
            };
            (n.to_string(), vals)
        })
        .collect();
        box_plot(
            &out.join("box.png"),
            "Ticks to mark all targets, 40 seeds per policy",
            "ticks",
            &groups,
        )
        .expect("box");
        let scaling: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0]
            .iter()
            .map(|&n: &f64| (n, 9000.0 * n.powf(-0.72) * (0.9 + 0.2 * rng.next())))
            .collect();
        loglog_fit(
            &out.join("loglog.png"),
            "Time to cover vs team size",
            "agents",
            "ticks to cover 95 %",
            &scaling,
            Some((-0.72, 9000.0)),
        )
        .expect("loglog");
        heatmap(
            &out.join("heatmap-all-nan.png"),
            "All NaN",
            &Grid::filled(10, 10, f32::NAN),
            Palette::Magma,
            &[],
            &[],
        )
        .expect("all nan");
        let many: Vec<String> = (0..40).map(|i| format!("agent {i}")).collect();
        category_map(
            &out.join("category-many.png"),
            "40 owners, legend cut to fit",
            &Grid::from_fn(40, 40, |x, y| ((x / 8) + 5 * (y / 5)) as u32),
            &many,
            &[],
            &[],
        )
        .expect("many");
        let many_groups: Vec<(String, Vec<f64>)> = (0..14)
            .map(|i| {
                let vals = (0..20).map(|_| f64::from(i) + rng.next() * 3.0).collect();
                (format!("a long policy name {i}"), vals)
            })
            .collect();
        box_plot(
            &out.join("box-many.png"),
            "Fourteen groups with long names",
            "value",
            &many_groups,
        )
        .expect("box many");
        let tiny = [(1e-200, 1e-250), (1e200, 1e250)];
        loglog_fit(
            &out.join("loglog-extreme.png"),
            "Extreme magnitudes",
            "x",
            "y",
            &tiny,
            Some((1.25, 1.0)),
        )
        .expect("extreme");
        let narrow = [(20.0, 30.0), (30.0, 41.0), (45.0, 55.0), (70.0, 68.0)];
        loglog_fit(
            &out.join("loglog-narrow.png"),
            "Narrow range (less than a decade)",
            "x",
            "y",
            &narrow,
            Some((0.6, 5.0)),
        )
        .expect("loglog narrow");
    }

    /// `cargo test --release --lib figures::tests::time_256 -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn time_256() {
        let dir = tempfile::tempdir().expect("temp dir");
        let grid = Grid::from_fn(256, 256, |x, y| (x as f32 * 0.1).sin() + (y as f32 * 0.07).cos());
        let path = dir.path().join("t.png");
        heatmap(&path, "warm-up", &grid, Palette::Viridis, &[], &[]).expect("heatmap");
        let n = 10;
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            heatmap(&path, "timing", &grid, Palette::Viridis, &[], &[]).expect("heatmap");
        }
        let per = t0.elapsed() / n;
        let plan = HeatPlan::new(&grid, Palette::Viridis);
        let layout = map_layout(256, 256, plan.side_width(), MAP_MIN_BAR_H);
        let t1 = std::time::Instant::now();
        for _ in 0..n {
            render_to_buffer(layout.size, |root| {
                draw_heatmap(root, &layout, "timing", &grid, &plan, &[], &[])
            })
            .expect("renders");
        }
        let draw = t1.elapsed() / n;
        println!("256×256 heat map: {per:?} per PNG file, {draw:?} drawing only");
    }
}
