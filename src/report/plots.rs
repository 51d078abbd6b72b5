//! The run's figures: ground truth with trajectories, targets and decoys, the predicted maps and
//! the responsible map, and the timeline's charts; and the ground-truth figure of a run under way.

use std::collections::BTreeMap;
use std::path::Path;

use super::ReportError;
use crate::config::Scenario;
use crate::figures::{self, Overlay, Palette, Series, TargetMark, Track};
use crate::grid::{Grid, Pos};
use crate::runtime::episode::Tracks;
use crate::runtime::RunRecord;
use crate::world::World;

/// Every agent's trajectory as a figure's track, coloured by kind.
fn tracks_of<'a>(sc: &Scenario, trajectories: &'a [Vec<Pos>]) -> Vec<Track<'a>> {
    sc.agents
        .iter()
        .zip(trajectories)
        .map(|(a, points)| Track {
            label: format!("{} {}", sc.kinds[a.kind].name, a.id),
            color: figures::category_color(a.kind),
            points,
        })
        .collect()
}

/// The targets (found when marked) and the decoys, with any other cell marked without a target.
fn truth_marks(
    world: &World,
    marked_at: &[Option<u64>],
    false_marked: &BTreeMap<Pos, u64>,
) -> (Vec<TargetMark>, Vec<TargetMark>) {
    let targets = world
        .targets
        .iter()
        .zip(marked_at)
        .map(|(&pos, m)| TargetMark {
            pos,
            found: m.is_some(),
        })
        .collect();
    let decoys = world
        .decoys
        .iter()
        .map(|&pos| TargetMark {
            pos,
            found: false_marked.contains_key(&pos),
        })
        .chain(
            false_marked
                .keys()
                .filter(|p| !world.has_decoy[**p])
                .map(|&pos| TargetMark { pos, found: true }),
        )
        .collect();
    (targets, decoys)
}

fn truth_title(canopy_or_decoys: bool) -> &'static str {
    if canopy_or_decoys {
        "Ground truth: field, canopy, targets, decoys and trajectories"
    } else {
        "Ground truth, trajectories and targets"
    }
}

/// The ground-truth figure of a run under way, in memory: `(width, height, pixels)`, row-major
/// RGB, 3 bytes a pixel.
///
/// It is `ground_truth.png`'s figure from the scenario's world and the tracks so far (cells
/// marked without a target are not known until the run's record).
pub fn ground_truth_pixels(scenario: &Scenario, tracks: &Tracks) -> Result<(u32, u32, Vec<u8>), ReportError> {
    let cfg = &scenario.config;
    let world = World::generate(&cfg.world, cfg.seed);
    let trajectories = if tracks.trajectories.len() == scenario.team_size() {
        tracks.trajectories.clone()
    } else {
        scenario.agents.iter().map(|a| vec![a.start]).collect()
    };
    let marked_at = if tracks.marked_at.len() == world.targets.len() {
        tracks.marked_at.clone()
    } else {
        vec![None; world.targets.len()]
    };
    let (targets, decoys) = truth_marks(&world, &marked_at, &BTreeMap::new());
    let cover = (cfg.world.canopy.cover > 0.0).then_some(&world.canopy);
    let overlay = Overlay {
        tracks: &tracks_of(scenario, &trajectories),
        targets: &targets,
        decoys: &decoys,
        cover,
    };
    figures::heatmap_pixels(
        truth_title(cover.is_some() || !decoys.is_empty()),
        &world.field,
        Palette::Viridis,
        &overlay,
    )
    .map_err(|source| ReportError::Figure {
        name: "ground_truth".to_string(),
        source,
    })
}

pub(super) fn write_figures(dir: &Path, r: &RunRecord) -> Result<(), ReportError> {
    let sc = &r.scenario;
    let fig = |name: &str, res: Result<(), figures::FigureError>| {
        res.map_err(|source| ReportError::Figure {
            name: name.to_string(),
            source,
        })
    };
    let tracks = tracks_of(sc, &r.trajectories);
    let (targets, decoys) = truth_marks(&r.world, &r.marked_at, &r.false_marked);
    let cover = (r.scenario.config.world.canopy.cover > 0.0).then_some(&r.world.canopy);
    let overlay = |tracks, targets| Overlay {
        tracks,
        targets,
        decoys: &decoys,
        cover,
    };
    fig(
        "ground_truth",
        figures::heatmap_over(
            &dir.join("ground_truth.png"),
            truth_title(cover.is_some() || !decoys.is_empty()),
            &r.world.field,
            Palette::Viridis,
            &overlay(&tracks, &targets),
        ),
    )?;
    if let Some((id, maps)) = r.maps.iter().next() {
        fig(
            "predicted_mean",
            figures::heatmap(
                &dir.join("predicted_mean.png"),
                &format!("Predicted mean (agent {id})"),
                &maps.mean,
                Palette::Viridis,
                &[],
                &targets,
            ),
        )?;
        fig(
            "predicted_var",
            figures::heatmap(
                &dir.join("predicted_var.png"),
                &format!("Predicted variance (agent {id})"),
                &maps.var,
                Palette::Magma,
                &[],
                &[],
            ),
        )?;
        let labels: Vec<String> = sc.kinds.iter().map(|k| k.name.clone()).collect();
        let resp: Grid<u32> = maps.responsible.map(|&k| u32::from(k));
        fig(
            "responsible",
            figures::category_map_over(
                &dir.join("responsible.png"),
                &format!("Responsible map (agent {id})"),
                &resp,
                &labels,
                &overlay(&tracks, &targets),
            ),
        )?;
    }
    let kl: Vec<(f64, f64)> = r
        .timeline
        .iter()
        .filter_map(|t| t.kl.map(|k| (t.tick as f64, k)))
        .collect();
    let rmse: Vec<(f64, f64)> = r
        .timeline
        .iter()
        .filter_map(|t| t.rmse.map(|k| (t.tick as f64, k)))
        .collect();
    fig(
        "map_error",
        figures::line_chart(
            &dir.join("map_error.png"),
            "Map error over time",
            "tick",
            "error",
            &[
                Series {
                    label: "KL (nats)".into(),
                    color: figures::category_color(0),
                    points: &kl,
                    band: &[],
                },
                Series {
                    label: "RMSE".into(),
                    color: figures::category_color(1),
                    points: &rmse,
                    band: &[],
                },
            ],
            false,
        ),
    )?;
    if sc.config.ownership.enabled && !r.claims.is_empty() {
        let t = sc.config.decompose.tile;
        let (w, h) = (r.world.width(), r.world.height());
        let tw = w.div_ceil(t);
        let mut owner = Grid::filled(w, h, u32::MAX);
        for (&a, tiles) in &r.claims {
            if r.lost[a as usize].is_some() {
                continue;
            }
            for &ti in tiles {
                let (tx, ty) = ((ti as usize % tw) * t, (ti as usize / tw) * t);
                for y in ty..(ty + t).min(h) {
                    for x in tx..(tx + t).min(w) {
                        owner[Pos::new(x as i32, y as i32)] = a;
                    }
                }
            }
        }
        let labels: Vec<String> = sc
            .agents
            .iter()
            .map(|a| format!("{} {}", sc.kinds[a.kind].name, a.id))
            .collect();
        fig(
            "ownership",
            figures::category_map(
                &dir.join("ownership.png"),
                "Region ownership (final claims)",
                &owner,
                &labels,
                &tracks,
                &targets,
            ),
        )?;
    }
    let div: Vec<(f64, f64)> = r
        .timeline
        .iter()
        .filter_map(|t| t.divergence.map(|d| (t.tick as f64, d)))
        .collect();
    fig(
        "divergence",
        figures::line_chart(
            &dir.join("divergence.png"),
            "Largest divergence from the common map",
            "tick",
            "RMS difference of predicted means",
            &[Series {
                label: "max over sampled agents".into(),
                color: figures::category_color(2),
                points: &div,
                band: &[],
            }],
            false,
        ),
    )?;
    Ok(())
}
