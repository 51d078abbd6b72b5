//! Figures for a person to look at, and a timing of the largest heat map.
//!
//! Both are ignored tests, run by hand.

use std::path::Path;

use crate::figures::canvas::render_to_buffer;
use crate::figures::category::NO_CLASS;
use crate::figures::heatmap::{draw_heatmap, HeatPlan};
use crate::figures::map::{map_layout, MAP_MIN_BAR_H};
use crate::figures::*;
use crate::grid::{Grid, Pos};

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

/// Renders one of every figure into `/tmp/figs-sample/` for a person to look at.
///
/// `cargo test --lib figures::tests::samples::render_samples -- --ignored`.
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
            band: &[],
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
            band: &[],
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

/// Times the 256 × 256 heat map, written to a PNG file and drawn only.
///
/// `cargo test --release --lib figures::tests::samples::time_256 -- --ignored --nocapture`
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
            draw_heatmap(root, &layout, "timing", &grid, &plan, &Default::default())
        })
        .expect("renders");
    }
    let draw = t1.elapsed() / n;
    println!("256×256 heat map: {per:?} per PNG file, {draw:?} drawing only");
}
