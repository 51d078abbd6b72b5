//! The network value function: one hidden tanh layer, learned by SARSA(λ) with traces on every
//! weight, as TD-Gammon learned its value.
//!
//! `q(x) = w₂·tanh(W₁x + b₁) + b₂` for an input column `x` (one candidate move). [`Mlp::values`]
//! evaluates the nine moves of a tick as one matrix product; [`NetSarsa::update`] computes the
//! gradient of the previous move's value under the current weights, folds it into the
//! eligibility traces (`e ← γλe + ∇q`), and moves every weight by `α·δ·e`, with the TD error δ
//! clipped to ±[`DELTA_CLIP`] so that one surprising tick cannot throw the weights far.
//!
//! The parameters flatten to one vector ([`Mlp::params`]): `W₁` column-major (nalgebra's own
//! layout), then `b₁`, `w₂`, `b₂`. Training averages these vectors between episodes and model
//! files store them.

use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

use crate::rng::Rng;

/// Largest TD error one update applies, in reward units: above a confirmation's default reward
/// (20), so that with the default weights it bounds only what a diverging value would do.
pub const DELTA_CLIP: f64 = 100.0;

/// A one-hidden-layer perceptron with a scalar output.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    w1: DMatrix<f64>,
    b1: DVector<f64>,
    w2: DVector<f64>,
    b2: f64,
}

impl Mlp {
    /// Parameters of a network with `inputs` inputs and `hidden` hidden units.
    pub fn param_count(inputs: usize, hidden: usize) -> usize {
        crate::model::network_params(inputs, hidden)
    }

    /// A network with small random weights drawn from `rng`.
    ///
    /// `W₁` is uniform in ±1/√inputs (so a hidden unit starts in tanh's linear range), `w₂` in
    /// ±1/√hidden, the biases zero: a fresh network already prefers some moves to others, so its
    /// first episodes move instead of standing still on ties.
    pub fn random(inputs: usize, hidden: usize, rng: &mut Rng) -> Mlp {
        let a = 1.0 / (inputs.max(1) as f64).sqrt();
        let b = 1.0 / (hidden.max(1) as f64).sqrt();
        let w1 = DMatrix::from_fn(hidden, inputs, |_, _| rng.random_range(-a..=a));
        let w2 = DVector::from_fn(hidden, |_, _| rng.random_range(-b..=b));
        Mlp {
            w1,
            b1: DVector::zeros(hidden),
            w2,
            b2: 0.0,
        }
    }

    /// The network of `inputs` × `hidden` with these flattened parameters, if their count fits.
    pub fn from_params(inputs: usize, hidden: usize, params: &[f64]) -> Option<Mlp> {
        if params.len() != Self::param_count(inputs, hidden) || params.iter().any(|p| !p.is_finite()) {
            return None;
        }
        let (w1, rest) = params.split_at(hidden * inputs);
        let (b1, rest) = rest.split_at(hidden);
        let (w2, b2) = rest.split_at(hidden);
        Some(Mlp {
            w1: DMatrix::from_column_slice(hidden, inputs, w1),
            b1: DVector::from_column_slice(b1),
            w2: DVector::from_column_slice(w2),
            b2: b2[0],
        })
    }

    /// The parameters flattened: `W₁` column-major, `b₁`, `w₂`, `b₂`.
    pub fn params(&self) -> Vec<f64> {
        let mut p = Vec::with_capacity(self.w1.len() + 2 * self.b1.len() + 1);
        p.extend_from_slice(self.w1.as_slice());
        p.extend_from_slice(self.b1.as_slice());
        p.extend_from_slice(self.w2.as_slice());
        p.push(self.b2);
        p
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.w1.ncols()
    }

    /// Number of hidden units.
    pub fn hidden(&self) -> usize {
        self.w1.nrows()
    }

    /// The value of every column of `x` (inputs × n); `h` receives the hidden activations.
    pub fn values(&self, x: &DMatrix<f64>, h: &mut DMatrix<f64>, out: &mut Vec<f64>) {
        *h = &self.w1 * x;
        for mut col in h.column_iter_mut() {
            col += &self.b1;
            col.apply(|v| *v = v.tanh());
        }
        out.clear();
        out.extend(h.column_iter().map(|c| self.w2.dot(&c) + self.b2));
    }

    /// The value of one input.
    pub fn value(&self, x: &[f64]) -> f64 {
        let x = DMatrix::from_column_slice(x.len(), 1, x);
        let (mut h, mut out) = (DMatrix::zeros(0, 0), Vec::with_capacity(1));
        self.values(&x, &mut h, &mut out);
        out[0]
    }
}

/// SARSA(λ) on an [`Mlp`]: the network and one eligibility trace per weight.
#[derive(Debug, Clone)]
pub struct NetSarsa {
    /// The network.
    pub net: Mlp,
    /// Traces, shaped as the network.
    e: Mlp,
    /// α, step size.
    pub alpha: f64,
    /// γ, discount.
    pub gamma: f64,
    /// λ, trace decay.
    pub lambda: f64,
}

impl NetSarsa {
    /// A learner starting from `net`, traces zero.
    pub fn new(net: Mlp, alpha: f64, gamma: f64, lambda: f64) -> NetSarsa {
        let e = Mlp {
            w1: DMatrix::zeros(net.hidden(), net.inputs()),
            b1: DVector::zeros(net.hidden()),
            w2: DVector::zeros(net.hidden()),
            b2: 0.0,
        };
        NetSarsa {
            net,
            e,
            alpha,
            gamma,
            lambda,
        }
    }

    /// Learn from one transition and return its (unclipped) TD error δ.
    ///
    /// From the move with input `x`, reward `r`, to the next chosen move whose value under the
    /// current weights is `next` (`None` at the end of an episode).
    pub fn update(&mut self, x: &[f64], r: f64, next: Option<f64>) -> f64 {
        self.update_held(x, r, next, 1)
    }

    /// [`NetSarsa::update`] for a move held `ticks` ticks (a semi-Markov step): `r` is the
    /// segment's reward discounted to its start, the next value is discounted by `γ^ticks` and
    /// the traces decay by `(γλ)^ticks`.
    pub fn update_held(&mut self, x: &[f64], r: f64, next: Option<f64>, ticks: u32) -> f64 {
        let (mut discount, mut decay) = (1.0, 1.0);
        for _ in 0..ticks.max(1) {
            discount *= self.gamma;
            decay *= self.gamma * self.lambda;
        }
        let n = &self.net;
        let xv = DVector::from_column_slice(x);
        let mut h = &n.w1 * &xv;
        h += &n.b1;
        h.apply(|v| *v = v.tanh());
        let q = n.w2.dot(&h) + n.b2;
        let delta = r + next.map_or(0.0, |v| discount * v) - q;
        // ∂q/∂b₁ = w₂ ⊙ (1 − h²); ∂q/∂W₁ = that ⊗ x; ∂q/∂w₂ = h; ∂q/∂b₂ = 1.
        let g1 = n.w2.zip_map(&h, |w, h| w * (1.0 - h * h));
        let e = &mut self.e;
        e.w1.ger(1.0, &g1, &xv, decay);
        e.b1 *= decay;
        e.b1 += &g1;
        e.w2 *= decay;
        e.w2 += &h;
        e.b2 = decay * e.b2 + 1.0;
        let step = self.alpha * delta.clamp(-DELTA_CLIP, DELTA_CLIP);
        let net = &mut self.net;
        net.w1 += step * &e.w1;
        net.b1 += step * &e.b1;
        net.w2 += step * &e.w2;
        net.b2 += step * e.b2;
        delta
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng as _;

    fn net() -> Mlp {
        Mlp::random(5, 4, &mut Rng::seed_from_u64(3))
    }

    #[test]
    fn params_round_trip_and_refuse_a_wrong_count() {
        let n = net();
        let p = n.params();
        assert_eq!(p.len(), Mlp::param_count(5, 4));
        assert_eq!(Mlp::from_params(5, 4, &p), Some(n));
        assert_eq!(Mlp::from_params(4, 5, &p[1..]), None);
        let mut bad = p.clone();
        bad[2] = f64::NAN;
        assert_eq!(Mlp::from_params(5, 4, &bad), None);
    }

    /// The batched values equal a plain-loop forward pass of each column.
    #[test]
    fn batched_values_match_a_hand_forward_pass() {
        let n = net();
        let x = DMatrix::from_fn(5, 3, |i, j| (i as f64 * 0.3 - j as f64 * 0.2).sin());
        let (mut h, mut out) = (DMatrix::zeros(0, 0), Vec::new());
        n.values(&x, &mut h, &mut out);
        for j in 0..3 {
            let mut q = n.b2;
            for u in 0..4 {
                let mut z = n.b1[u];
                for i in 0..5 {
                    z += n.w1[(u, i)] * x[(i, j)];
                }
                q += n.w2[u] * z.tanh();
            }
            assert!((out[j] - q).abs() < 1e-12, "{} != {q}", out[j]);
            assert!((n.value(x.column(j).as_slice()) - q).abs() < 1e-12);
        }
    }

    /// The update's step follows the analytic gradient: a small step on a fresh trace moves q by
    /// α·δ·|∇q|², which a finite difference of the weights confirms.
    #[test]
    fn one_update_moves_the_value_along_its_gradient() {
        let x = [0.2, -0.4, 0.9, 0.1, 0.5];
        let mut s = NetSarsa::new(net(), 1e-4, 0.9, 0.5);
        let before = s.net.value(&x);
        let p0 = s.net.params();
        let delta = s.update(&x, 1.0, None);
        assert!((delta - (1.0 - before)).abs() < 1e-12);
        let p1 = s.net.params();
        // The trace after one step is ∇q, so p1 − p0 = α·δ·∇q.
        let grad: Vec<f64> = p0.iter().zip(&p1).map(|(a, b)| (b - a) / (1e-4 * delta)).collect();
        for (i, g) in grad.iter().enumerate() {
            let mut up = p0.clone();
            up[i] += 1e-6;
            let mut down = p0.clone();
            down[i] -= 1e-6;
            let fd = (Mlp::from_params(5, 4, &up).expect("fits").value(&x)
                - Mlp::from_params(5, 4, &down).expect("fits").value(&x))
                / 2e-6;
            assert!((g - fd).abs() < 1e-5, "weight {i}: {g} vs {fd}");
        }
        let sq: f64 = grad.iter().map(|g| g * g).sum();
        let after = s.net.value(&x);
        assert!((after - before - 1e-4 * delta * sq).abs() < 1e-6);
    }

    /// TD(0) on a two-state chain learns the values a closed form gives.
    ///
    /// State a (input [1, 0]) → b ([0, 1]) with reward 0, b → end with reward 1: V(b) = 1,
    /// V(a) = γ.
    #[test]
    fn td_learns_a_two_state_chain() {
        let mut s = NetSarsa::new(Mlp::random(2, 8, &mut Rng::seed_from_u64(9)), 0.05, 0.9, 0.0);
        for _ in 0..4000 {
            let vb = s.net.value(&[0.0, 1.0]);
            s.update(&[1.0, 0.0], 0.0, Some(vb));
            s.update(&[0.0, 1.0], 1.0, None);
        }
        assert!((s.net.value(&[0.0, 1.0]) - 1.0).abs() < 0.02);
        assert!((s.net.value(&[1.0, 0.0]) - 0.9).abs() < 0.02);
    }

    /// Clipping bounds the step of a huge TD error, not its report.
    #[test]
    fn a_huge_error_is_reported_whole_and_applied_clipped() {
        let x = [1.0, 0.0, 0.0, 0.0, 0.0];
        let mut a = NetSarsa::new(net(), 1e-3, 0.9, 0.0);
        let mut b = a.clone();
        let q = a.net.value(&x);
        let d = a.update(&x, 1e6, None);
        assert!((d - (1e6 - q)).abs() < 1e-6);
        b.update(&x, DELTA_CLIP + q, None);
        assert_eq!(a.net, b.net);
    }
}
