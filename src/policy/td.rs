//! TD learning: each agent values its candidate moves and learns those values from its own
//! experience by SARSA(λ).
//!
//! At each decision the [`Td`] policy describes each of the nine moves (at the kind's speed) from
//! the agent's own [`View`] only, values them, and picks the best, or with probability ε a random
//! one; it then holds that move `td.hold` ticks (fewer if the move would leave the grid), and
//! learns from the held ticks as one semi-Markov transition (their rewards discounted to its
//! start, the next value by `γ^ticks`). The value function is `[td] value`:
//!
//! - `network` (default): a one-hidden-layer network ([`net`]) over an egocentric,
//!   multi-resolution view of the agent's own maps ([`inputs`]), learned by SARSA(λ) with traces
//!   on every weight. Without a model it starts from small random weights drawn from the run's
//!   seed: it knows nothing until trained (`hetsearch train`).
//! - `linear`: weights over 13 hand-made features ([`linear`]), starting without a model from
//!   the hand prior [`PRIOR`].
//!
//! The reward [`Td::reward`] is computed from the agent's [`Feedback`] and its view: the
//! information its own measurement gained, the targets it confirmed, region, boundary and step
//! terms, weighted by `[td.reward]`. With `td.learn = false` the weights stay as they started.

pub mod inputs;
pub mod linear;
pub mod net;

use std::collections::VecDeque;

use nalgebra::DMatrix;
use rand::Rng as _;

use super::Learned;
use super::{Feedback, Policy, View};
use crate::config::{RewardConfig, Scenario, TdConfig, ValueKind};
use crate::grid::{Move, Pos};
use crate::model::TdModel;
use crate::rng::{self, Purpose, Rng};

pub use inputs::{Ego, INPUTS, INPUT_SET};
pub use linear::{Features, HandFeatures, LinearSarsa, PRIOR};
pub use net::{Mlp, NetSarsa};

/// Own positions remembered for the trail inputs.
pub const TRAIL: usize = 20;

/// The value function and what it needs between ticks.
#[derive(Debug, Clone)]
enum Value {
    Linear {
        sarsa: LinearSarsa,
        hand: HandFeatures,
        /// This tick's features of each move.
        phis: Box<[Features; 9]>,
        /// Features of the move chosen last tick.
        prev: Option<Features>,
    },
    Network {
        sarsa: NetSarsa,
        ego: Box<Ego>,
        /// This tick's inputs (one column per move), hidden activations and values.
        x: DMatrix<f64>,
        h: DMatrix<f64>,
        q: Vec<f64>,
        /// Input of the move chosen last tick.
        prev: Option<Box<[f64; INPUTS]>>,
    },
}

/// The TD policy's state.
#[derive(Debug, Clone)]
pub struct Td {
    value: Value,
    /// ε for the next tick.
    epsilon: f64,
    epsilon_decay: f64,
    epsilon_min: f64,
    learn: bool,
    reward: RewardConfig,
    /// Ticks a chosen move is held (at least 1), and the move held now with its ticks left.
    hold: u32,
    held: Option<(usize, u32)>,
    /// The current segment's reward discounted to its start, its ticks, and `γ^ticks`.
    segment: f64,
    segment_ticks: u32,
    segment_discount: f64,
    gamma: f64,
    /// The maps were refreshed on a held tick: rebuild what depends on them at the next choice.
    stale: bool,
    trail: VecDeque<Pos>,
    total_reward: f64,
    updates: u64,
}

/// The network a TD agent of `kind` starts from without a model: small random weights from the
/// run's `seed`, the same for every agent of the kind.
pub fn fresh_network(seed: u64, kind: usize, hidden: usize) -> Mlp {
    Mlp::random(INPUTS, hidden, &mut rng::stream(seed, Purpose::Init, kind as u64, 0, 0))
}

impl Td {
    /// A linear TD policy with `config`'s parameters, starting from `weights` (one per feature).
    pub fn linear(config: &TdConfig, weights: &[f64]) -> Td {
        let sarsa = LinearSarsa::new(
            weights.to_vec(),
            config.alpha,
            config.gamma,
            config.lambda,
            config.trace,
        );
        Td::with_value(
            config,
            Value::Linear {
                sarsa,
                hand: HandFeatures::default(),
                phis: Box::new([[0.0; crate::model::FEATURES]; 9]),
                prev: None,
            },
        )
    }

    /// A network TD policy with `config`'s parameters, starting from `net`, in a run of
    /// `max_ticks` ticks with `targets` targets.
    pub fn network(config: &TdConfig, net: Mlp, max_ticks: u64, targets: usize) -> Td {
        Td::with_value(
            config,
            Value::Network {
                sarsa: NetSarsa::new(net, config.alpha, config.gamma, config.lambda),
                ego: Box::new(Ego::new(max_ticks, targets)),
                x: DMatrix::zeros(INPUTS, 9),
                h: DMatrix::zeros(0, 0),
                q: Vec::with_capacity(9),
                prev: None,
            },
        )
    }

    fn with_value(config: &TdConfig, value: Value) -> Td {
        Td {
            value,
            epsilon: config.epsilon,
            epsilon_decay: config.epsilon_decay,
            epsilon_min: config.epsilon_min,
            learn: config.learn,
            reward: config.reward.clone(),
            hold: config.hold.max(1),
            held: None,
            segment: 0.0,
            segment_ticks: 0,
            segment_discount: 1.0,
            gamma: config.gamma,
            stale: false,
            trail: VecDeque::with_capacity(TRAIL),
            total_reward: 0.0,
            updates: 0,
        }
    }

    /// Hold each chosen move `ticks` ticks (at least 1).
    pub fn holding(mut self, ticks: u32) -> Td {
        self.hold = ticks.max(1);
        self
    }

    /// The policy of an agent of kind `kind` whose team entry's model is `model`.
    ///
    /// The model was checked against the scenario's `[td]` architecture when it was loaded
    /// ([`crate::model::load_entry`]); one that still does not fit is ignored, as if absent.
    pub fn for_agent(scenario: &Scenario, kind: usize, model: Option<&TdModel>) -> Td {
        let td = &scenario.config.td;
        match td.value {
            ValueKind::Linear => {
                let w = model
                    .filter(|m| m.weights.len() == PRIOR.len())
                    .map_or(&PRIOR[..], |m| m.weights.as_slice());
                Td::linear(td, w)
            }
            ValueKind::Network => {
                let hidden = td.hidden as usize;
                let net = model
                    .and_then(|m| Mlp::from_params(INPUTS, hidden, &m.weights))
                    .unwrap_or_else(|| fresh_network(scenario.config.seed, kind, hidden));
                let w = &scenario.config.world;
                Td::network(td, net, scenario.config.max_ticks, w.targets)
            }
        }
    }

    /// The current weights (the network's flattened parameters).
    pub fn weights(&self) -> Vec<f64> {
        match &self.value {
            Value::Linear { sarsa, .. } => sarsa.w.clone(),
            Value::Network { sarsa, .. } => sarsa.net.params(),
        }
    }

    /// The reward of a tick: region, measurement, boundary and step terms.
    pub fn reward(&self, fb: &Feedback, view: &View<'_>) -> f64 {
        super::reward(&self.reward, fb, view)
    }

    /// The values of the nine moves this tick ([`Move::ALL`] order), and what the learner keeps of
    /// each.
    fn evaluate(&mut self, view: &View<'_>) -> [f64; 9] {
        let mut q = [0.0; 9];
        if std::mem::take(&mut self.stale) {
            match &mut self.value {
                Value::Linear { hand, .. } => hand.invalidate(),
                Value::Network { ego, .. } => ego.invalidate(),
            }
        }
        match &mut self.value {
            Value::Linear { sarsa, hand, phis, .. } => {
                **phis = hand.features(view, &self.trail);
                for (qi, phi) in q.iter_mut().zip(phis.iter()) {
                    *qi = sarsa.value(phi);
                }
            }
            Value::Network {
                sarsa,
                ego,
                x,
                h,
                q: out,
                ..
            } => {
                ego.inputs(view, &self.trail, x);
                sarsa.net.values(x, h, out);
                q.copy_from_slice(&out[..9]);
            }
        }
        q
    }

    /// This tick's ε, decayed for the next one.
    ///
    /// A running product rather than `powf`, so that the schedule is plain arithmetic and the
    /// same on every machine.
    fn next_epsilon(&mut self) -> f64 {
        let now = self.epsilon.max(self.epsilon_min);
        self.epsilon = now * self.epsilon_decay;
        now
    }
}

impl Td {
    fn remember(&mut self, pos: Pos) {
        if self.trail.len() == TRAIL {
            self.trail.pop_front();
        }
        self.trail.push_back(pos);
    }

    fn started(&self) -> bool {
        match &self.value {
            Value::Linear { prev, .. } => prev.is_some(),
            Value::Network { prev, .. } => prev.is_some(),
        }
    }
}

impl Policy for Td {
    fn select(&mut self, view: &View<'_>, rng: &mut Rng) -> Move {
        if let Some((c, left)) = self.held {
            let mv = Move::ALL[c];
            if left > 0 && !mv.leaves_grid(view.pos, view.speed, view.width, view.height) {
                self.held = Some((c, left - 1));
                self.stale |= view.refreshed;
                self.remember(view.pos);
                return mv;
            }
        }
        let q = self.evaluate(view);
        let explore = rng.random::<f64>() < self.next_epsilon();
        let choice = if explore {
            rng.random_range(0..Move::ALL.len())
        } else {
            let mut best = (f64::NEG_INFINITY, 0);
            for (i, &v) in q.iter().enumerate() {
                if v > best.0 {
                    best = (v, i);
                }
            }
            best.1
        };
        // The segment that ends now: its discounted reward and length.
        let (r, ticks) = (self.segment, self.segment_ticks);
        (self.segment, self.segment_ticks, self.segment_discount) = (0.0, 0, 1.0);
        let learn = self.learn && ticks > 0;
        match &mut self.value {
            Value::Linear { sarsa, phis, prev, .. } => {
                if let (true, Some(p)) = (learn, prev.as_ref()) {
                    sarsa.update_held(p, r, Some(&phis[choice]), ticks);
                    self.updates += 1;
                }
                *prev = Some(phis[choice]);
            }
            Value::Network { sarsa, x, prev, .. } => {
                if let (true, Some(p)) = (learn, prev.as_ref()) {
                    sarsa.update_held(&p[..], r, Some(q[choice]), ticks);
                    self.updates += 1;
                }
                let mut col = prev.take().unwrap_or_else(|| Box::new([0.0; INPUTS]));
                col.copy_from_slice(x.column(choice).as_slice());
                *prev = Some(col);
            }
        }
        self.held = Some((choice, self.hold - 1));
        self.remember(view.pos);
        Move::ALL[choice]
    }

    fn learn(&mut self, feedback: &Feedback, view: &View<'_>) {
        if !self.started() {
            return;
        }
        let r = self.reward(feedback, view);
        self.total_reward += r;
        self.segment += self.segment_discount * r;
        self.segment_discount *= self.gamma;
        self.segment_ticks += 1;
    }

    fn wants_information(&self) -> bool {
        true
    }

    fn learned(&self) -> Option<Learned> {
        Some(Learned {
            weights: self.weights(),
            reward: self.total_reward,
            updates: self.updates,
        })
    }
}
