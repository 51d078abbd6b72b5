//! The `[[faults]]` entries: agents killed or paused, sensors blinded, links cut, on purpose.
//!
//! [`FaultConfig`] is one fault; [`validate_faults`] checks each against the team and the run
//! length and names its key path (`faults[0].agent`).

use serde::{Deserialize, Serialize};

use super::check::check_range;
use super::ConfigError;

/// A fault injected on purpose (one `[[faults]]` entry); every key is required.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum FaultConfig {
    /// Kill agent `agent` at tick `tick` (SIGKILL in processes mode, task abort in tasks mode).
    Kill {
        /// Agent index, 0-based in team order. Required; 0..team size.
        agent: usize,
        /// Tick at which it dies. Required; 0..=max_ticks.
        tick: u64,
    },
    /// Agent `agent` stops answering for `ticks` ticks from `tick`.
    Pause {
        /// Agent index, 0-based in team order. Required; 0..team size.
        agent: usize,
        /// First silent tick. Required; 0..=max_ticks.
        tick: u64,
        /// Number of silent ticks. Required; 1..=max_ticks.
        ticks: u64,
    },
    /// Every sensor is off from tick `from` to `to` (exclusive): a quiet phase for consensus.
    ///
    /// Agents still move and talk, but measure nothing.
    Blind {
        /// First blind tick. Required.
        from: u64,
        /// First tick with sensing back. Required; greater than `from`.
        to: u64,
    },
    /// Cut every link between `groups[0]` and `groups[1]` from tick `from` to `to` (exclusive).
    Partition {
        /// Two disjoint, non-empty groups of agent indices (0-based, team order). Required.
        groups: [Vec<usize>; 2],
        /// First tick of the cut. Required.
        from: u64,
        /// First tick after it heals. Required; greater than `from`.
        to: u64,
    },
}

/// Check every fault against a team of `n` agents and a run of `max_ticks` ticks.
pub(super) fn validate_faults(faults: &[FaultConfig], n: usize, max_ticks: u64) -> Result<(), ConfigError> {
    let agent_range = format!("0..{n} (agents in team order)");
    for (i, f) in faults.iter().enumerate() {
        let p = format!("faults[{i}]");
        let check_agent = |a: usize| {
            if a < n {
                Ok(())
            } else {
                Err(ConfigError::new(
                    format!("{p}.agent"),
                    format!("{a} is out of range; allowed {agent_range}"),
                ))
            }
        };
        let check_tick = |t: u64| check_range(&format!("{p}.tick"), t as f64, 0.0, max_ticks as f64, "0..=max_ticks");
        match f {
            FaultConfig::Kill { agent, tick } => {
                check_agent(*agent)?;
                check_tick(*tick)?;
            }
            FaultConfig::Pause { agent, tick, ticks } => {
                check_agent(*agent)?;
                check_tick(*tick)?;
                check_range(
                    &format!("{p}.ticks"),
                    *ticks as f64,
                    1.0,
                    max_ticks as f64,
                    "1..=max_ticks",
                )?;
            }
            FaultConfig::Blind { from, to } => {
                if to <= from {
                    return Err(ConfigError::new(
                        format!("{p}.to"),
                        format!("{to} must be greater than from = {from}"),
                    ));
                }
            }
            FaultConfig::Partition { groups, from, to } => {
                for (g, group) in groups.iter().enumerate() {
                    if group.is_empty() {
                        return Err(ConfigError::new(
                            format!("{p}.groups[{g}]"),
                            "a group needs at least one agent",
                        ));
                    }
                    for (j, &a) in group.iter().enumerate() {
                        if a >= n {
                            return Err(ConfigError::new(
                                format!("{p}.groups[{g}][{j}]"),
                                format!("{a} is out of range; allowed {agent_range}"),
                            ));
                        }
                    }
                }
                if groups[0].iter().any(|a| groups[1].contains(a)) {
                    return Err(ConfigError::new(
                        format!("{p}.groups"),
                        "the two groups must be disjoint",
                    ));
                }
                if to <= from {
                    return Err(ConfigError::new(
                        format!("{p}.to"),
                        format!("{to} must be greater than from = {from}"),
                    ));
                }
            }
        }
    }
    Ok(())
}
