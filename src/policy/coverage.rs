//! What the coverage policies (`ergodic`, `hedac`) share: target densities and heading moves.
//!
//! They share the target density they spread effort over, and the mapping of a continuous
//! heading onto the nine grid moves.
//!
//! [`target_density`] builds the density from the agent's own maps only — its responsible map's
//! gain rate for its kind, or its predicted mean × variance ([`TargetDensity`]) — normalised to
//! sum 1 (uniform when the maps carry no mass). [`heading_move`] snaps a direction to the nearest
//! of the 8 king moves.

use super::View;
use crate::config::TargetDensity;
use crate::grid::Move;

/// tan(67.5°): beyond this ratio of its components, a heading snaps to the axis move.
const TAN_67_5: f64 = 2.414_213_562_373_095;

/// Fill `out` with the agent's target density over the grid, row-major, summing to 1.
///
/// Non-finite or negative cell values count as 0; a grid without mass gives the uniform density.
pub fn target_density(view: &View<'_>, which: TargetDensity, out: &mut Vec<f64>) {
    let n = view.width * view.height;
    out.clear();
    match which {
        TargetDensity::Gain => match view.responsible.rate(view.kind) {
            Some(rate) if rate.len() == n => out.extend(rate.as_slice().iter().map(|&r| f64::from(r))),
            _ => out.resize(n, 1.0),
        },
        TargetDensity::Uncertainty => {
            let (mean, var) = (&view.predicted.mean, &view.predicted.var);
            if mean.len() == n && var.len() == n {
                out.extend(
                    mean.as_slice()
                        .iter()
                        .zip(var.as_slice())
                        .map(|(&m, &v)| f64::from(m.max(0.0)) * f64::from(v)),
                );
            } else {
                out.resize(n, 1.0);
            }
        }
    }
    let mut total = 0.0;
    for v in out.iter_mut() {
        if !(v.is_finite() && *v > 0.0) {
            *v = 0.0;
        }
        total += *v;
    }
    if total > 0.0 && total.is_finite() {
        let inv = 1.0 / total;
        out.iter_mut().for_each(|v| *v *= inv);
    } else {
        let u = 1.0 / n.max(1) as f64;
        out.iter_mut().for_each(|v| *v = u);
    }
}

/// The king move nearest in angle to the heading `(hx, hy)`; `None` for a zero or non-finite one.
///
/// `x` runs along columns, `y` along rows.
pub fn heading_move(hx: f64, hy: f64) -> Option<Move> {
    if !(hx.is_finite() && hy.is_finite()) || (hx == 0.0 && hy == 0.0) {
        return None;
    }
    let (ax, ay) = (hx.abs(), hy.abs());
    let dx = if ay > TAN_67_5 * ax { 0 } else { hx.signum() as i8 };
    let dy = if ax > TAN_67_5 * ay { 0 } else { hy.signum() as i8 };
    Some(Move { dx, dy })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headings_snap_to_the_nearest_of_eight_moves() {
        assert_eq!(heading_move(1.0, 0.1), Some(Move { dx: 1, dy: 0 }));
        assert_eq!(heading_move(-1.0, -0.9), Some(Move { dx: -1, dy: -1 }));
        assert_eq!(heading_move(0.2, -1.0), Some(Move { dx: 0, dy: -1 }));
        assert_eq!(heading_move(0.5, 1.0), Some(Move { dx: 1, dy: 1 }));
        assert_eq!(heading_move(0.0, 0.0), None);
        assert_eq!(heading_move(f64::NAN, 1.0), None);
    }
}

/// A hand-built agent view over a fixed map, for driving the coverage policies in unit tests.
#[cfg(test)]
pub(super) mod fixture {
    use crate::policy::PeerTable;

    use crate::belief::{Belief, Predicted};
    use crate::decompose::ResponsibleMap;
    use crate::grid::{Grid, Pos};
    use crate::policy::View;
    use crate::world::Prior;

    /// A fixed map: the gain rate is two Gaussian blobs over a low plateau.
    pub struct Fixture {
        pub width: usize,
        pub height: usize,
        pub belief: Belief,
        pub predicted: Predicted,
        pub responsible: ResponsibleMap,
        pub peers: PeerTable,
    }

    impl Fixture {
        pub fn new(width: usize, height: usize) -> Self {
            let blob = |x: usize, y: usize, cx: f32, cy: f32, s: f32| {
                let (dx, dy) = (x as f32 - cx, y as f32 - cy);
                (-(dx * dx + dy * dy) / (2.0 * s * s)).exp()
            };
            let (w, h) = (width as f32, height as f32);
            let field = Grid::from_fn(width, height, |x, y| {
                0.05 + blob(x, y, 0.25 * w, 0.7 * h, 0.12 * w) + 0.7 * blob(x, y, 0.75 * w, 0.3 * h, 0.08 * w)
            });
            let prior = Prior {
                mean: field.clone(),
                var: Grid::filled(width, height, 0.1),
            };
            Fixture {
                width,
                height,
                belief: Belief::new(&prior, 0.001, 0.99),
                predicted: Predicted {
                    mean: field.clone(),
                    var: Grid::filled(width, height, 0.1),
                },
                responsible: ResponsibleMap {
                    cells: Grid::filled(width, height, 0),
                    tiles: Grid::filled(width.div_ceil(8), height.div_ceil(8), 0),
                    tile: 8,
                    rates: vec![field],
                },
                peers: PeerTable::new(),
            }
        }

        /// The view of agent 0 (kind 0, speed `speed`, footprint half-width `radius`) at `pos`.
        pub fn view(&self, tick: u64, pos: Pos, speed: u32, radius: i32) -> View<'_> {
            View {
                id: 0,
                tick,
                pos,
                kind: 0,
                speed,
                radius,
                rank: (0, 1),
                width: self.width,
                height: self.height,
                belief: &self.belief,
                predicted: &self.predicted,
                responsible: &self.responsible,
                refreshed: tick == 0,
                owned_tiles: &[],
                peer_tiles: &[],
                peers: &self.peers,
            }
        }
    }
}
