//! The information an agent's own measurement gained: the raw material of a reward.

use crate::belief::Belief;

/// Per footprint cell: field precision and target probability.
pub(super) fn footprint_state(b: &Belief, rect: crate::grid::Rect) -> Vec<(f64, f64)> {
    rect.cells()
        .map(|c| (1.0 / b.posterior(c).var, b.target_probability(c)))
        .collect()
}

/// Nats gained between two footprint states.
///
/// Per cell, the field's entropy reduction `½·ln(Λ'/Λ)` plus the target belief's divergence
/// KL(q' ‖ q) — which, unlike an entropy difference, never counts an alarm (a rise in q) as lost
/// information.
pub(super) fn information_gained(before: &[(f64, f64)], after: &[(f64, f64)]) -> f64 {
    let kl = |a: f64, b: f64| {
        let (a, b) = (a.clamp(1e-12, 1.0 - 1e-12), b.clamp(1e-12, 1.0 - 1e-12));
        a * (a / b).ln() + (1.0 - a) * ((1.0 - a) / (1.0 - b)).ln()
    };
    before
        .iter()
        .zip(after)
        .map(|(&(p0, q0), &(p1, q1))| {
            let field = if p0 > 0.0 && p1 > 0.0 {
                0.5 * (p1 / p0).ln()
            } else {
                0.0
            };
            field.max(0.0) + kl(q1, q0).max(0.0)
        })
        .filter(|g| g.is_finite())
        .sum()
}
