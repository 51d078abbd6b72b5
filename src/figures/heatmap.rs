//! Heat maps: a continuous palette over the cells, and the colour bar beside them.

use std::path::Path;

use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos as TextPos, VPos};

use super::canvas::{ensure_font, font, render_to_buffer, render_to_file, rgb3, text_width, Area, Axis};
use super::category::NO_CLASS;
use super::color::{palette_lut, NAN_GREY};
use super::map::{draw_map_body, map_layout, MapLayout, MAP_MIN_BAR_H, MAP_RIGHT_PAD, SIDE_FONT};
use super::ticks::{extent, fmt_num, AxisSpec};
use super::{FigureError, Overlay, Palette, TargetMark, Track};
use crate::grid::Grid;

/// A heat map of `grid`, cell (0,0) at the bottom-left like a paper's map.
///
/// Continuous palettes get a colour bar. Optional tracks are drawn as polylines in their colour
/// with a dot at the start and end, target marks as a filled circle (found) or a hollow cross
/// (missed).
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
    heatmap_over(
        path,
        title,
        grid,
        palette,
        &Overlay {
            tracks,
            targets,
            ..Overlay::default()
        },
    )
}

/// [`heatmap`] with decoys and canopy drawn too.
pub fn heatmap_over(path: &Path, title: &str, grid: &Grid<f32>, palette: Palette, overlay: &Overlay) -> Result<(), FigureError> {
    ensure_font()?;
    if palette == Palette::Categorical {
        let classes = grid.map(|&v| {
            if v.is_finite() && v > -0.5 {
                (v.round() as f64).min(f64::from(NO_CLASS - 1)) as u32
            } else {
                NO_CLASS
            }
        });
        return super::category::category_map_over(path, title, &classes, &[], overlay);
    }
    let plan = HeatPlan::new(grid, palette);
    let layout = map_layout(grid.width(), grid.height(), plan.side_width(), MAP_MIN_BAR_H);
    render_to_file(path, layout.size, |root| {
        draw_heatmap(root, &layout, title, grid, &plan, overlay)
    })
}

/// [`heatmap_over`] into memory: `(width, height, pixels)`, row-major RGB, 3 bytes a pixel.
///
/// A categorical palette is drawn as a continuous one (no legend).
pub fn heatmap_pixels(title: &str, grid: &Grid<f32>, palette: Palette, overlay: &Overlay) -> Result<(u32, u32, Vec<u8>), FigureError> {
    let plan = HeatPlan::new(grid, palette);
    let layout = map_layout(grid.width(), grid.height(), plan.side_width(), MAP_MIN_BAR_H);
    let pixels = render_to_buffer(layout.size, |root| draw_heatmap(root, &layout, title, grid, &plan, overlay))?;
    Ok((layout.size.0, layout.size.1, pixels))
}

const BAR_W: u32 = 20;

/// What [`heatmap`] needs besides the grid: the colour range and the colour bar's ticks.
pub(super) struct HeatPlan {
    pub(super) lut: Vec<[u8; 3]>,
    /// Finite minimum and maximum; `None` when the grid has no finite value.
    range: Option<(f64, f64)>,
    has_nan: bool,
    ticks: AxisSpec,
}

impl HeatPlan {
    pub(super) fn new(grid: &Grid<f32>, palette: Palette) -> Self {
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
    pub(super) fn flat(&self) -> bool {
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

    pub(super) fn side_width(&self) -> u32 {
        let label_w = self
            .side_labels()
            .iter()
            .map(|l| text_width(l, SIDE_FONT))
            .max()
            .unwrap_or(0);
        (BAR_W + 10 + label_w + 4).clamp(64, 200)
    }

    /// Colour of a value: its palette position in the finite range, grey for NaN.
    ///
    /// A flat grid takes the middle of the palette, infinities its ends.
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

pub(super) fn draw_heatmap(
    root: &Area,
    layout: &MapLayout,
    title: &str,
    grid: &Grid<f32>,
    plan: &HeatPlan,
    overlay: &Overlay,
) -> Result<(), FigureError> {
    let values = grid.as_slice();
    let color = |i: usize| plan.color(values[i]);
    draw_map_body(root, layout, title, grid.width(), grid.height(), &color, overlay)?;
    if !grid.is_empty() {
        draw_colorbar(root, layout, plan)?;
    }
    Ok(())
}

/// Draw the colour bar in the side panel: a gradient with ticks on its right.
///
/// A constant grid gets a flat bar; NaN cells add a NaN swatch below.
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
