//! Paper-style PNG figures: heat maps, category maps, line charts, box plots, scaling plots.
//!
//! Every function here renders one figure into a PNG file (the format follows the file
//! extension; use `.png`) and returns a [`FigureError`] instead of panicking on bad input or a
//! failed write. The parent folder of the output path is created when missing.
//!
//! * [`heatmap()`]: a per-cell quantity (belief, information, log-odds, ground truth) on its grid,
//!   cell `(0, 0)` at the bottom-left like a paper's map, square cells, a colour bar, and
//!   optional agent [`Track`]s and [`TargetMark`]s drawn on top.
//! * [`category_map`]: class indices per cell (which kind is responsible for a cell, which agent
//!   owns a tile) with a legend naming each class.
//! * [`line_chart`]: one or more [`Series`] over x, linear or logarithmic y.
//! * [`box_plot`]: the spread of named groups (Tukey boxes: quartiles, whiskers at 1.5 IQR,
//!   outliers as dots).
//! * [`loglog_fit`]: points on log–log axes with a fitted power law `y = a·x^b`.
//!
//! Maps are about 640 px on a side ([`heatmap()`] and [`category_map`] size the canvas to the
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
//!
//! # Layout
//!
//! - `mod.rs`: the public types ([`Track`], [`TargetMark`], [`Palette`], [`Series`]) and
//!   [`FigureError`]; the figure functions are re-exported from their files.
//! - `canvas`: the embedded font, the bitmap backend, rendering to a buffer or a PNG file, text
//!   helpers.
//! - `color`: the viridis and magma tables, [`category_color`], tints and greys.
//! - `ticks`: axis ticks and number formatting.
//! - `map`: what every map shares — layout, cell chart, raster, tracks and targets.
//! - `heatmap`: [`heatmap()`] and its colour bar.
//! - `category`: [`category_map`] and its class legend.
//! - `charts`: [`line_chart`], [`box_plot`] and [`loglog_fit`] over a shared frame.

mod canvas;
mod category;
mod charts;
mod color;
mod heatmap;
mod map;
#[cfg(test)]
mod tests;
mod ticks;

use std::path::PathBuf;

use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;

use crate::grid::{Grid, Pos};

pub use category::{category_map, category_map_over};
pub use charts::{box_plot, line_chart, loglog_fit};
pub use color::category_color;
pub use heatmap::{heatmap, heatmap_over, heatmap_pixels};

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

/// What a map draws over its cells: tracks, targets and decoys, and the canopy.
#[derive(Debug, Clone, Copy, Default)]
pub struct Overlay<'a> {
    /// Agents' trajectories.
    pub tracks: &'a [Track<'a>],
    /// Targets; `found` when marked.
    pub targets: &'a [TargetMark],
    /// Decoys, and other cells falsely marked: `found` when marked (a filled triangle), else a
    /// hollow one.
    pub decoys: &'a [TargetMark],
    /// Cells under canopy (1) or not (0), hatched; `None` draws none.
    pub cover: Option<&'a Grid<f32>>,
}

/// How [`heatmap()`] colours values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Palette {
    /// Perceptually uniform blue–green–yellow (matplotlib's viridis), with a colour bar.
    Viridis,
    /// Perceptually uniform black–purple–orange–cream (matplotlib's magma), with a colour bar.
    Magma,
    /// Values are class indices, coloured with [`category_color`] and named in a legend.
    ///
    /// Values are rounded to the nearest integer; negative or NaN means none. The legend names
    /// classes `0`, `1`, …; see [`category_map`] for names of your own.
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
    /// `(x, low, high)`: a band shaded under the line in its colour, e.g. the p10–p90 spread
    /// over seeds around a median; empty for none. A non-finite value breaks the band.
    pub band: &'a [(f64, f64, f64)],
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
