//! Tests of the figures: sizes, pixels, layouts, edge cases, ticks, text and box statistics.
//!
//! Pixel colours are read at known cells; edge cases must render rather than panic.

use std::path::Path;

use super::canvas::{fit_text, render_to_buffer, text_width};
use super::category::{class_fill, draw_category_map, CategoryPlan, NO_CLASS};
use super::charts::{BoxStats, CHART_SIZE};
use super::color::{NAN_GREY, NONE_GREY};
use super::heatmap::{draw_heatmap, HeatPlan};
use super::map::{map_chart, map_layout, MapLayout, MAP_LEFT, MAP_MIN_BAR_H, MAP_RIGHT_PAD, MAP_SIDE_GAP};
use super::ticks::{fmt_num, fmt_tick, AxisSpec};
use super::*;
use crate::grid::Grid;

mod samples;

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
        draw_heatmap(root, &layout, "test", grid, &plan, &Default::default())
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
        draw_category_map(root, &layout, "t", &grid, &plan, &Default::default())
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
            band: &[],
        },
        Series {
            label: "broken".into(),
            color: category_color(1),
            points: &broken,
            band: &[],
        },
        Series {
            label: "single".into(),
            color: category_color(2),
            points: &single,
            band: &[],
        },
        Series {
            label: "empty".into(),
            color: category_color(3),
            points: &[],
            band: &[],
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
                band: &[],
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

/// A series' band is shaded in its colour under the line, over the band's span only; without a
/// band the same chart has no such shade. The axes take in the band's edges.
#[test]
fn a_band_is_shaded_between_its_edges() {
    static BAND: [(f64, f64, f64); 3] = [(0.0, 2.0, 8.0), (5.0, 1.0, 9.0), (10.0, 2.0, 8.0)];
    let line = [(0.0, 5.0), (10.0, 5.0)];
    let color = category_color(0);
    let render = |band: &'static [(f64, f64, f64)]| {
        let series = [Series {
            label: "median".into(),
            color,
            points: &line,
            band,
        }];
        render_to_buffer(CHART_SIZE, |root| {
            super::charts::draw_line_chart(root, "band", "x", "y", &series, false)
        })
        .expect("renders")
    };
    let tint = |c: u8| (f64::from(c) * super::charts::BAND_ALPHA + 255.0 * (1.0 - super::charts::BAND_ALPHA)) as i32;
    let want = [tint(color.0), tint(color.1), tint(color.2)];
    let tinted = |buf: &[u8]| {
        buf.chunks_exact(3)
            .filter(|p| p.iter().zip(want).all(|(&v, w)| (i32::from(v) - w).abs() <= 3))
            .count()
    };
    let (with, without) = (render(&BAND), render(&[]));
    let plot = (CHART_SIZE.0 * CHART_SIZE.1) as usize;
    assert!(tinted(&with) > plot / 10, "band pixels: {}", tinted(&with));
    assert_eq!(tinted(&without), 0, "no band, no shade");
}
