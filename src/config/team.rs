//! The `[[team]]` entries and the search policies they choose from.
//!
//! A [`TeamConfig`] is one group of agents of one kind and policy; [`PolicyKind`] names the
//! policies.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// One group of agents in the team.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TeamConfig {
    /// A built-in kind (`uav`, `ugv`, `beam`), a name under `agents/`, or a path to a kind file.
    pub kind: String,
    /// Number of agents. 1..=4096.
    pub count: usize,
    /// Search policy. Default `greedy`.
    #[serde(default = "d_policy")]
    pub policy: PolicyKind,
    /// A trained model file for the `td` policy (`hetsearch train` writes them), relative to
    /// the config file's folder. Default none: the policy starts from a hand-written prior.
    #[serde(default)]
    pub model: Option<PathBuf>,
}

fn d_policy() -> PolicyKind {
    PolicyKind::Greedy
}

/// The search policies, by name.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// Temporal-difference learning over move features.
    Td,
    /// Spectral multiscale coverage.
    Ergodic,
    /// Heat-equation-driven area coverage.
    Hedac,
    /// Toward the highest information-gain rate of the agent's kind.
    Greedy,
    /// Boustrophedon sweep at the footprint width.
    Lawnmower,
    /// Uniformly random moves.
    Random,
}

impl PolicyKind {
    /// Every policy, in a fixed order.
    pub const ALL: [PolicyKind; 6] = [
        PolicyKind::Td,
        PolicyKind::Ergodic,
        PolicyKind::Hedac,
        PolicyKind::Greedy,
        PolicyKind::Lawnmower,
        PolicyKind::Random,
    ];

    /// The name used in configs.
    pub fn name(self) -> &'static str {
        match self {
            PolicyKind::Td => "td",
            PolicyKind::Ergodic => "ergodic",
            PolicyKind::Hedac => "hedac",
            PolicyKind::Greedy => "greedy",
            PolicyKind::Lawnmower => "lawnmower",
            PolicyKind::Random => "random",
        }
    }

    /// Whether this build provides the policy.
    pub fn is_available(self) -> bool {
        matches!(
            self,
            PolicyKind::Td
                | PolicyKind::Ergodic
                | PolicyKind::Hedac
                | PolicyKind::Greedy
                | PolicyKind::Lawnmower
                | PolicyKind::Random
        )
    }

    /// Parse a config name.
    pub fn parse(s: &str) -> Option<PolicyKind> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}
