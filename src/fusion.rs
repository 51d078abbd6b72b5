//! Fusion rules: merging several agents' field maps into one.
//!
//! A [`FieldMap`] is a mean and a variance per cell (an agent's predicted map, see
//! [`FieldMap::from_predicted`]). A [`FusionRule`] merges several of them, given the prior every
//! agent started from, into one map. Three rules are provided, the ones the report compares:
//!
//! * [`Mean`]: the plain average of the means (and of the variances);
//! * [`WeightedAverage`]: the report's rule, `weight[i] = Λ[i] / Σ Λ` per cell, where `Λ[i]` is
//!   agent `i`'s predicted precision `1/var` at the cell;
//! * [`Information`]: the information (Kalman) rule — precisions add and information (`Λ·mean`)
//!   adds, with the shared prior's duplicate copies subtracted so that it is counted once.
//!
//! [`FusionKind`] names the three in configs (`mean`, `weighted`, `information`) and builds the
//! right one; users may implement [`FusionRule`] for their own rules.
//!
//! Only the information rule is a Bayesian posterior, and only if the agents' maps hold
//! independent observations on top of the common prior: maps that share observations (e.g. after
//! an earlier exchange) would count those twice. The consensus layer avoids that by fusing
//! observations, which carry their (agent, sequence) identity, rather than maps.

use serde::{Deserialize, Serialize};

use crate::belief::Predicted;
use crate::grid::Grid;

/// A field estimate: mean and variance per cell.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldMap {
    /// Mean of the field per cell.
    pub mean: Grid<f32>,
    /// Variance per cell (`+∞` for "knows nothing"; must not be negative or NaN).
    pub var: Grid<f32>,
}

impl FieldMap {
    /// A map from its grids; `None` if the shapes differ.
    pub fn new(mean: Grid<f32>, var: Grid<f32>) -> Option<FieldMap> {
        (mean.width() == var.width() && mean.height() == var.height()).then_some(FieldMap { mean, var })
    }

    /// The same mean and variance on every cell.
    pub fn constant(width: usize, height: usize, mean: f32, var: f32) -> FieldMap {
        FieldMap {
            mean: Grid::filled(width, height, mean),
            var: Grid::filled(width, height, var),
        }
    }

    /// A map that knows nothing: zero precision (infinite variance) everywhere.
    ///
    /// As the prior of [`Information`], it fuses the inputs as fully independent estimates.
    pub fn uninformative(width: usize, height: usize) -> FieldMap {
        FieldMap::constant(width, height, 0.0, f32::INFINITY)
    }

    /// A copy of an agent's predicted map.
    pub fn from_predicted(p: &Predicted) -> FieldMap {
        FieldMap {
            mean: p.mean.clone(),
            var: p.var.clone(),
        }
    }

    /// The map as a [`Predicted`].
    pub fn into_predicted(self) -> Predicted {
        Predicted {
            mean: self.mean,
            var: self.var,
        }
    }

    /// Grid width.
    pub fn width(&self) -> usize {
        self.mean.width()
    }

    /// Grid height.
    pub fn height(&self) -> usize {
        self.mean.height()
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    /// Whether the map has no cell.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    /// Precision `1/var` at row-major cell `i` (0 for an infinite variance).
    #[inline]
    pub fn precision_at(&self, i: usize) -> f64 {
        1.0 / f64::from(self.var.as_slice()[i])
    }

    /// Information `mean/var` at row-major cell `i` (0 for an infinite variance).
    #[inline]
    pub fn information_at(&self, i: usize) -> f64 {
        let v = f64::from(self.var.as_slice()[i]);
        if v.is_infinite() {
            0.0
        } else {
            f64::from(self.mean.as_slice()[i]) / v
        }
    }

    /// Precision of every cell.
    pub fn precision_grid(&self) -> Grid<f32> {
        self.var.map(|&v| 1.0 / v)
    }

    fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize) -> (f64, f64)) -> FieldMap {
        let n = width * height;
        let mut mean = Vec::with_capacity(n);
        let mut var = Vec::with_capacity(n);
        for i in 0..n {
            let (m, v) = f(i);
            mean.push(m as f32);
            var.push(v as f32);
        }
        FieldMap {
            mean: Grid::from_vec(width, height, mean).unwrap_or_else(|| Grid::filled(width, height, 0.0)),
            var: Grid::from_vec(width, height, var).unwrap_or_else(|| Grid::filled(width, height, 0.0)),
        }
    }
}

impl From<Predicted> for FieldMap {
    fn from(p: Predicted) -> FieldMap {
        FieldMap {
            mean: p.mean,
            var: p.var,
        }
    }
}

impl From<&Predicted> for FieldMap {
    fn from(p: &Predicted) -> FieldMap {
        FieldMap::from_predicted(p)
    }
}

/// Why maps could not be fused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FusionError {
    /// A map's shape differs from the prior's.
    #[error("map {index} is {got:?} cells, the prior is {want:?}")]
    ShapeMismatch {
        /// Index of the offending map in the input slice.
        index: usize,
        /// Its `(width, height)`.
        got: (usize, usize),
        /// The prior's `(width, height)`.
        want: (usize, usize),
    },
}

/// A rule that merges several agents' field maps into one.
pub trait FusionRule {
    /// The rule's name, as in configs.
    fn name(&self) -> &str;

    /// Merge `maps`, all of which started from `prior`. Fusing no map gives the prior.
    fn fuse(&self, maps: &[&FieldMap], prior: &FieldMap) -> Result<FieldMap, FusionError>;
}

fn check_shapes(maps: &[&FieldMap], prior: &FieldMap) -> Result<(), FusionError> {
    let want = (prior.width(), prior.height());
    for (index, m) in maps.iter().enumerate() {
        let got = (m.width(), m.height());
        if got != want || m.var.width() != want.0 || m.var.height() != want.1 {
            return Err(FusionError::ShapeMismatch { index, got, want });
        }
    }
    if prior.var.width() != want.0 || prior.var.height() != want.1 {
        return Err(FusionError::ShapeMismatch {
            index: usize::MAX,
            got: (prior.var.width(), prior.var.height()),
            want,
        });
    }
    Ok(())
}

/// The plain average: mean of the means, mean of the variances.
///
/// It ignores how certain each agent is; the report's baseline.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Mean;

impl FusionRule for Mean {
    fn name(&self) -> &str {
        "mean"
    }

    fn fuse(&self, maps: &[&FieldMap], prior: &FieldMap) -> Result<FieldMap, FusionError> {
        check_shapes(maps, prior)?;
        if maps.is_empty() {
            return Ok(prior.clone());
        }
        let k = maps.len() as f64;
        Ok(FieldMap::from_fn(prior.width(), prior.height(), |i| {
            let (mut m, mut v) = (0.0f64, 0.0f64);
            for map in maps {
                m += f64::from(map.mean.as_slice()[i]);
                v += f64::from(map.var.as_slice()[i]);
            }
            (m / k, v / k)
        }))
    }
}

/// The report's weighted average: each agent's mean weighted by its predicted precision.
///
/// Per cell, `weight[i] = Λ[i] / Σ_j Λ[j]` with `Λ[i]` agent `i`'s predicted precision, and mean
/// `Σ weight[i]·mean[i]`. The variance is the same convex combination of the variances,
/// `Σ weight[i]·var[i] = k / Σ Λ` (k maps): a conservative figure that, unlike the information
/// rule, does not shrink as more agents agree. Where every input has zero precision the weights are
/// equal. The mean equals the information rule's without the prior correction (the prior then
/// counts k times in the weights, once in the result).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WeightedAverage;

impl FusionRule for WeightedAverage {
    fn name(&self) -> &str {
        "weighted"
    }

    fn fuse(&self, maps: &[&FieldMap], prior: &FieldMap) -> Result<FieldMap, FusionError> {
        check_shapes(maps, prior)?;
        if maps.is_empty() {
            return Ok(prior.clone());
        }
        let k = maps.len() as f64;
        Ok(FieldMap::from_fn(prior.width(), prior.height(), |i| {
            let (mut sl, mut se) = (0.0f64, 0.0f64);
            for map in maps {
                sl += map.precision_at(i);
                se += map.information_at(i);
            }
            if sl > 0.0 && sl.is_finite() {
                (se / sl, k / sl)
            } else {
                // No agent knows anything here (or one is certain): fall back to the plain average.
                let (mut m, mut v) = (0.0f64, 0.0f64);
                for map in maps {
                    m += f64::from(map.mean.as_slice()[i]);
                    v += f64::from(map.var.as_slice()[i]);
                }
                (m / k, v / k)
            }
        }))
    }
}

/// The information (Kalman) rule.
///
/// Per cell, `Λ = Λ0 + Σ (Λ[i] − Λ0)` and `η = η0 + Σ (η[i] − η0)`, mean `η/Λ`, variance `1/Λ`,
/// where `(Λ0, η0)` is the shared prior's precision and information and `η = Λ·mean`. With an
/// [`FieldMap::uninformative`] prior it is the product of the inputs' Gaussians. An input that is
/// no more certain than the prior at a cell (`Λ[i] ≤ Λ0`) adds nothing there, so the fused
/// precision never falls below any input's. Commutative and associative (up to rounding): fusing in
/// stages gives the same map as fusing at once.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Information;

impl FusionRule for Information {
    fn name(&self) -> &str {
        "information"
    }

    fn fuse(&self, maps: &[&FieldMap], prior: &FieldMap) -> Result<FieldMap, FusionError> {
        check_shapes(maps, prior)?;
        Ok(FieldMap::from_fn(prior.width(), prior.height(), |i| {
            let l0 = prior.precision_at(i);
            let e0 = prior.information_at(i);
            let (mut dl, mut de) = (0.0f64, 0.0f64);
            for map in maps {
                let l = map.precision_at(i);
                if l > l0 {
                    dl += l - l0;
                    de += map.information_at(i) - e0;
                }
            }
            let l = l0 + dl;
            let e = e0 + de;
            if l > 0.0 && l.is_finite() {
                (e / l, 1.0 / l)
            } else if l > 0.0 {
                // Some input is certain: its mean is the answer.
                let m = maps
                    .iter()
                    .find(|m| m.precision_at(i).is_infinite())
                    .map_or(f64::from(prior.mean.as_slice()[i]), |m| f64::from(m.mean.as_slice()[i]));
                (m, 0.0)
            } else {
                (f64::from(prior.mean.as_slice()[i]), f64::INFINITY)
            }
        }))
    }
}

/// The fusion rules by name, as configs spell them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FusionKind {
    /// [`Mean`].
    Mean,
    /// [`WeightedAverage`].
    Weighted,
    /// [`Information`].
    #[default]
    Information,
}

impl FusionKind {
    /// Every kind, in order.
    pub const ALL: [FusionKind; 3] = [FusionKind::Mean, FusionKind::Weighted, FusionKind::Information];

    /// The rule this kind names.
    pub fn rule(self) -> Box<dyn FusionRule + Send + Sync> {
        match self {
            FusionKind::Mean => Box::new(Mean),
            FusionKind::Weighted => Box::new(WeightedAverage),
            FusionKind::Information => Box::new(Information),
        }
    }

    /// The config name: `mean`, `weighted` or `information`.
    pub fn as_str(self) -> &'static str {
        match self {
            FusionKind::Mean => "mean",
            FusionKind::Weighted => "weighted",
            FusionKind::Information => "information",
        }
    }
}

impl std::fmt::Display for FusionKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for FusionKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        FusionKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| format!("unknown fusion rule `{s}` (allowed: mean, weighted, information)"))
    }
}

impl FusionRule for FusionKind {
    fn name(&self) -> &str {
        self.as_str()
    }

    fn fuse(&self, maps: &[&FieldMap], prior: &FieldMap) -> Result<FieldMap, FusionError> {
        match self {
            FusionKind::Mean => Mean.fuse(maps, prior),
            FusionKind::Weighted => WeightedAverage.fuse(maps, prior),
            FusionKind::Information => Information.fuse(maps, prior),
        }
    }
}

#[cfg(test)]
mod tests;
