//! Category maps: a class per cell in light tints, and the legend naming each class.
//!
//! A class is, say, the kind responsible for a cell or the agent owning its tile.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos as TextPos, VPos};

use super::canvas::{ensure_font, fit_text, font, render_to_file, rgb3, text_width, Area};
use super::color::{category_color, tint, CATEGORY_TINT, NONE_GREY};
use super::map::{draw_map_body, map_layout, MapLayout, MAP_RIGHT_PAD, SIDE_FONT};
use super::{FigureError, Overlay, TargetMark, Track};
use crate::grid::Grid;

/// A categorical map, with a legend giving `labels[i]` per class.
///
/// For example the responsible map (which kind is responsible for each cell) or region ownership
/// (which agent owns each tile). Values are class indices (u32::MAX = none).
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
    category_map_over(
        path,
        title,
        grid,
        labels,
        &Overlay {
            tracks,
            targets,
            ..Overlay::default()
        },
    )
}

/// [`category_map`] with decoys and canopy drawn too.
pub fn category_map_over(path: &Path, title: &str, grid: &Grid<u32>, labels: &[String], overlay: &Overlay) -> Result<(), FigureError> {
    ensure_font()?;
    let plan = CategoryPlan::new(grid.as_slice(), labels);
    let layout = map_layout(grid.width(), grid.height(), plan.side_width(), plan.side_height());
    render_to_file(path, layout.size, |root| {
        draw_category_map(root, &layout, title, grid, &plan, overlay)
    })
}

/// What [`category_map`] needs besides the grid: legend entries (fill colour and name).
pub(super) struct CategoryPlan {
    pub(super) entries: Vec<([u8; 3], String)>,
}

pub(super) const NO_CLASS: u32 = u32::MAX;
/// Height of a class-legend row.
const LEGEND_ROW: i32 = 20;

impl CategoryPlan {
    pub(super) fn new(values: &[u32], labels: &[String]) -> Self {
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
    pub(super) fn side_height(&self) -> u32 {
        LEGEND_ROW as u32 * self.entries.len() as u32
    }

    pub(super) fn side_width(&self) -> u32 {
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
pub(super) fn class_fill(v: u32) -> [u8; 3] {
    if v == NO_CLASS {
        NONE_GREY
    } else {
        tint(category_color(v as usize), CATEGORY_TINT)
    }
}

pub(super) fn draw_category_map(
    root: &Area,
    layout: &MapLayout,
    title: &str,
    grid: &Grid<u32>,
    plan: &CategoryPlan,
    overlay: &Overlay,
) -> Result<(), FigureError> {
    let values = grid.as_slice();
    let color = |i: usize| class_fill(values[i]);
    draw_map_body(root, layout, title, grid.width(), grid.height(), &color, overlay)?;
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
