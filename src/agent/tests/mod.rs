//! Tests of the agent's actor loop, mailbox and step, and the builders they share.
//!
//! The tests are in `actor.rs`, `mailbox.rs` and `step.rs`.

use std::sync::Arc;

use crate::config::Scenario;
use crate::grid::Pos;
use crate::rng::{self, Purpose};
use crate::sensor::{Observation, Sensor};
use crate::transport::{Message, Origin};
use crate::wire::{self, Header, PeerBody, PeerMessage};
use crate::world::{Prior, World};

use super::Incoming;

mod actor;
mod mailbox;
mod step;

pub(super) fn setup() -> (Arc<Scenario>, World, Prior) {
    setup_with(&["world.width=24", "world.height=24"])
}

/// The default scenario with these `--set` overrides, its world and its prior.
pub(super) fn setup_with(sets: &[&str]) -> (Arc<Scenario>, World, Prior) {
    let sets: Vec<String> = sets.iter().map(|&x| x.into()).collect();
    let s = Arc::new(Scenario::default_with(&sets).expect("scenario"));
    let w = World::generate(&s.config.world, s.config.seed);
    let b = &s.config.belief;
    let p = w.prior(s.config.world.prior, b.prior_mean, b.prior_var, 0.3, 1);
    (s, w, p)
}

pub(super) fn observation(s: &Scenario, w: &World, sender: u32, seq: u64, tick: u64) -> PeerMessage {
    observation_at(s, w, sender, seq, tick, Pos::new(5, 5))
}

/// An observation by `sender` measured at (5, 5), with `pos` in its header.
///
/// Its kind is one of the team's kinds, cycling past the team.
pub(super) fn observation_at(s: &Scenario, w: &World, sender: u32, seq: u64, tick: u64, pos: Pos) -> PeerMessage {
    let kind = s.agents[sender as usize % s.team_size()].kind;
    let sensor = Sensor::new(&s.kinds[kind].sensor);
    let m = sensor.measure(
        w,
        Pos::new(5, 5),
        &mut rng::stream(1, Purpose::Test, u64::from(sender), seq, 0),
    );
    PeerMessage {
        header: Header {
            version: wire::VERSION,
            sender,
            seq,
            tick,
            pos,
        },
        body: PeerBody::Observation(
            Observation {
                agent: sender,
                kind: kind as u16,
                number: seq,
                tick,
                measurement: m,
            }
            .into(),
        ),
    }
}

/// `bytes` from `origin`, as a transport that keeps nothing beside them hands them.
pub(super) fn incoming(origin: Origin, bytes: &[u8]) -> Incoming<'_> {
    Incoming::from(Message { origin, bytes })
}
