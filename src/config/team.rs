//! The `[[team]]` entries and the search policies they choose from.
//!
//! A [`TeamConfig`] is one group of agents of one kind and policy; [`PolicyKind`] is the registry
//! of policies, whose names derive from its variants.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// One group of agents in the team.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TeamConfig {
    /// The agents' kind: a built-in (`uav`, `ugv`, `beam`), a name under `agents/`, or a path.
    ///
    /// Required; [`super::load_kind`] says where it is looked for.
    pub kind: String,
    /// Number of agents in the group. Required; 1..=4096, and at most 4096 in the whole team.
    pub count: usize,
    /// The agents' search policy. Default `greedy`.
    #[serde(default = "d_policy")]
    pub policy: PolicyKind,
    /// A trained model file for the `td` policy, relative to the config file's folder.
    ///
    /// `hetsearch train` writes them; only `policy = "td"` takes one. Default none: the policy
    /// starts from a hand-written prior.
    #[serde(default)]
    pub model: Option<PathBuf>,
}

fn d_policy() -> PolicyKind {
    PolicyKind::Greedy
}

/// The search policies: the one list every policy name derives from.
///
/// A policy's name is its variant's, in lowercase (`td`, `ergodic`, ...): serde reads and writes
/// it in configs and reports, strum gives [`PolicyKind::name`], [`PolicyKind::parse`] and
/// [`PolicyKind::ALL`], and every message that lists the policies builds the list from `ALL`.
/// Adding a policy is a variant here and its arm in `policy::build`.
#[derive(
    Debug,
    Clone,
    Copy,
    Serialize,
    Deserialize,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    strum::IntoStaticStr,
    strum::EnumString,
    strum::VariantArray,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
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
    /// Every policy, in declaration order.
    pub const ALL: &'static [PolicyKind] = <PolicyKind as strum::VariantArray>::VARIANTS;

    /// The name used in configs, e.g. `td`.
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// Whether this build provides the policy.
    ///
    /// Every policy is compiled in; one behind a cargo feature would answer with its `cfg!`
    /// here, and a config choosing it would get an error listing the available ones.
    pub fn is_available(self) -> bool {
        true
    }

    /// The policy a config name stands for, if any.
    pub fn parse(name: &str) -> Option<PolicyKind> {
        name.parse().ok()
    }

    /// The names of every policy, comma-separated, for messages: `td, ergodic, ...`.
    pub fn names() -> String {
        Self::joined(|_| true)
    }

    /// The names of the policies this build provides, comma-separated, for messages.
    pub fn available_names() -> String {
        Self::joined(Self::is_available)
    }

    fn joined(keep: impl Fn(PolicyKind) -> bool) -> String {
        let names: Vec<&str> = Self::ALL.iter().copied().filter(|&p| keep(p)).map(Self::name).collect();
        names.join(", ")
    }
}
