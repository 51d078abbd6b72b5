//! The drawing surface: font, backend, coordinates, rendering and text helpers.
//!
//! The embedded font, a bitmap backend with evenly spaced text, the plotters coordinate with
//! explicit ticks, rendering to a buffer or a PNG file, and text helpers (widths, cutting to fit,
//! titles, notes).

use std::path::Path;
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

use super::{BackendError, FigureError};

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The embedded font, parsed once.
fn embedded_font() -> Option<&'static FontRef<'static>> {
    static FONT_REF: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT_REF
        .get_or_init(|| FontRef::try_from_slice(FONT_BYTES).ok())
        .as_ref()
}

/// Register the embedded font with plotters once per process, and check that it parses.
///
/// Plotters uses it for its fallback text path and its font lookups.
pub(super) fn ensure_font() -> Result<(), FigureError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok && embedded_font().is_some() {
        Ok(())
    } else {
        Err(FigureError::Font)
    }
}

/// Lay out one line of `text` at pixel height `size` with the embedded font; returns its box.
///
/// Calls `pixel(x, y, coverage)` for every covered pixel, relative to the top-left of the text
/// box (baseline at the font's ascent). Unlike plotters 0.3.7's ab_glyph path this keeps each
/// glyph's side bearing and sub-pixel position, so letters are evenly spaced.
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

/// Plotters' bitmap backend with text drawn by [`layout_text`].
///
/// Everything else is passed through, keeping the bitmap backend's fast lines, rectangles and
/// blits.
pub(super) struct FigBackend<'a> {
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

pub(super) type Area<'a> = DrawingArea<FigBackend<'a>, Shift>;
pub(super) type Chart<'a, 'b> = ChartContext<'a, FigBackend<'b>, Cartesian2d<Axis, Axis>>;

/// A linear plotters coordinate over `lo..hi` with explicit tick positions.
///
/// `major` ticks get labels and bold grid lines, `minor` ones light grid lines. Log axes are
/// drawn as linear axes over `log10` of the values.
#[derive(Debug, Clone)]
pub(super) struct Axis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) major: Vec<f64>,
    pub(super) minor: Vec<f64>,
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

/// Draw into an in-memory RGB canvas, then copy it into a PNG at `path`.
///
/// Drawing never touches the file, so a failed drawing leaves no half-written image behind.
pub(super) fn render_to_file(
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
pub(super) fn render_to_buffer(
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

pub(super) fn rgb((r, g, b): (u8, u8, u8)) -> RGBColor {
    RGBColor(r, g, b)
}

pub(super) fn rgb3([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

pub(super) fn font(size: f64) -> FontDesc<'static> {
    (FONT, size).into_font()
}

/// Width in pixels of `text` at `size`.
pub(super) fn text_width(text: &str, size: f64) -> u32 {
    layout_text(text, size, |_, _, _| {}).0.max(0) as u32
}

/// `text`, cut and ended with "…" if it is wider than `max_w` at `size`.
pub(super) fn fit_text(text: &str, max_w: u32, size: f64) -> String {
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

/// Draw the figure title, centred in the band `[0, band_h)` at the top.
///
/// A title too wide for the canvas is shrunk, then cut.
pub(super) fn draw_title(root: &Area, title: &str, band_h: i32) -> Result<(), FigureError> {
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
pub(super) fn draw_note(root: &Area, center: (i32, i32), text: &str) -> Result<(), FigureError> {
    let style = font(16.0)
        .color(&RGBColor(110, 110, 110))
        .pos(TextPos::new(HPos::Center, VPos::Center));
    root.draw_text(text, &style, center)?;
    Ok(())
}
