//! Tests of the actor loop against its control topic.
//!
//! They cover who may send control, and what the world's messages must be.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use super::setup;
use crate::agent::{run_agent, AgentError, EachMessage};
use crate::config::Scenario;
use crate::grid::{Pos, Rect};
use crate::rng::{self, Purpose};
use crate::sensor::{Measurement, Sensor};
use crate::transport::local::{LocalEndpoint, LocalNetwork};
use crate::transport::{Endpoint, Member, Network, Topic};
use crate::wire::{self, Action, Control, DropCause, FinalReport};
use crate::world::World;

/// Agent 0's actions as the world receives them, one at a time.
struct Actions<E> {
    endpoint: E,
    queue: VecDeque<Action>,
}

impl<E: Endpoint> Actions<E> {
    /// The next action, waiting for it.
    async fn next(&mut self) -> Action {
        loop {
            if let Some(a) = self.queue.pop_front() {
                return a;
            }
            let queue = &mut self.queue;
            self.endpoint
                .drain(&mut |m| queue.extend(wire::decode::<Action>(m.bytes).ok()))
                .expect("drain");
            if self.queue.is_empty() {
                tokio::time::timeout(Duration::from_secs(10), self.endpoint.readable())
                    .await
                    .expect("an action in time")
                    .expect("readable");
            }
        }
    }
}

/// Control from another member than the world, or bad control from it, is refused and counted.
///
/// A control message from another member than the world is refused and counted; one from the world
/// with a footprint off the grid (which once panicked the agent, indexing its belief out of range)
/// or with non-finite readings or a tick out of order is refused and counted, and the agent goes
/// on: it acts on the world's valid measurements and stops only at the world's stop.
#[tokio::test(flavor = "current_thread")]
async fn control_from_a_non_world_or_off_the_grid_is_refused_and_the_agent_goes_on() {
    let (s, w, _) = setup();
    let net = LocalNetwork::new(crate::runtime::tasks::sizing(&s));
    let mut world = net
        .endpoint(Member::World, Some(Topic::Control(0)), None)
        .expect("world");
    let mut impostor = net
        .endpoint(Member::Agent(1), Some(Topic::Control(0)), None)
        .expect("impostor");
    let mut actions = Actions {
        endpoint: net
            .endpoint(Member::World, None, Some(Topic::Actions))
            .expect("actions"),
        queue: VecDeque::new(),
    };
    let control = net
        .endpoint(Member::Agent(0), Some(Topic::Actions), Some(Topic::Control(0)))
        .expect("control");
    let peers = net
        .endpoint(Member::Agent(0), Some(Topic::Peers), Some(Topic::Peers))
        .expect("peers");
    let agent = tokio::spawn(run_agent(s.clone(), 0, None, control, peers, EachMessage, None));
    assert!(matches!(actions.next().await, Action::Hello { agent: 0, .. }));

    let sensor = Sensor::new(&s.kinds[s.agents[0].kind].sensor);
    let measure = |tick: u64, m: Measurement| {
        wire::encode(&Control::Measure {
            version: wire::VERSION,
            tick,
            measurement: m,
            snapshot: false,
        peers_sent: Vec::new(),
        })
        .expect("encode")
    };
    let genuine = |tick: u64| sensor.measure(&w, Pos::new(5, 5), &mut rng::stream(1, Purpose::Test, 0, tick, 0));
    let stop = wire::encode(&Control::Stop {
        version: wire::VERSION,
        peers_sent: Vec::new(),
    }).expect("encode");
    // Not the world: a stop and a measurement.
    impostor.publish(&stop).expect("publish");
    impostor.publish(&measure(0, genuine(0))).expect("publish");
    // The world, but off the grid: the report's rectangle, far outside a 24 × 24 grid.
    let mut off = genuine(0);
    off.rect = Rect {
        x0: 1_000,
        y0: 1_000,
        x1: 1_009,
        y1: 1_009,
    };
    world.publish(&measure(0, off)).expect("publish");
    let mut nan = genuine(0);
    nan.readings[0] = f32::NAN;
    world.publish(&measure(0, nan)).expect("publish");
    world.publish(&measure(0, genuine(0))).expect("publish");
    assert!(matches!(actions.next().await, Action::Act { agent: 0, tick: 0, .. }));
    // A tick that does not follow the last one.
    world.publish(&measure(0, genuine(0))).expect("publish");
    world.publish(&measure(1, genuine(1))).expect("publish");
    assert!(matches!(actions.next().await, Action::Act { agent: 0, tick: 1, .. }));
    world.publish(&stop).expect("publish");
    let report: FinalReport = loop {
        if let Action::Final { report, .. } = actions.next().await {
            break *report;
        }
    };
    agent.await.expect("agent task").expect("agent ran to its stop");
    let d = &report.messages.dropped;
    assert_eq!(d.get(&DropCause::Forged), Some(&2), "{d:?}");
    assert_eq!(d.get(&DropCause::KindMismatch), Some(&1), "off the grid: {d:?}");
    assert_eq!(d.get(&DropCause::NonFinite), Some(&1), "{d:?}");
    assert_eq!(d.get(&DropCause::Replayed), Some(&1), "tick out of order: {d:?}");
}

/// The checks of a control message on their own.
///
/// The blind measurement the world sends is valid, every bad one has its cause.
#[test]
fn validate_control_names_each_cause() {
    let (s, w, _) = setup();
    let sensor = Sensor::new(&s.kinds[s.agents[0].kind].sensor);
    let m = sensor.measure(&w, Pos::new(5, 5), &mut rng::stream(1, Purpose::Test, 0, 0, 0));
    let c = |tick, measurement| Control::Measure {
        version: wire::VERSION,
        tick,
        measurement,
        snapshot: false,
        peers_sent: Vec::new(),
    };
    let check = |ctl: &Control, last| wire::validate_control(ctl, &s, 0, last);
    assert_eq!(check(&c(0, m.clone()), None), Ok(()));
    assert_eq!(check(&c(3, m.clone()), Some(2)), Ok(()));
    assert_eq!(check(&c(2, m.clone()), Some(2)), Err(DropCause::Replayed));
    let blind = Measurement {
        pos: Pos::new(5, 5),
        rect: Rect {
            x0: 5,
            y0: 5,
            x1: 5,
            y1: 5,
        },
        readings: Vec::new(),
        alarms: Vec::new(),
        cover: Vec::new(),
    };
    assert_eq!(check(&c(0, blind.clone()), None), Ok(()));
    let mut off = blind;
    off.pos = Pos::new(-1, 5);
    assert_eq!(check(&c(0, off), None), Err(DropCause::OutOfRange));
    let mut few = m.clone();
    few.readings.pop();
    assert_eq!(check(&c(0, few), None), Err(DropCause::OutOfRange));
    let mut alarm = m.clone();
    alarm.alarms = vec![u32::MAX];
    assert_eq!(check(&c(0, alarm), None), Err(DropCause::OutOfRange));
    let (wd, h) = (s.config.world.width, s.config.world.height);
    let prior = |rows: [u32; 2], v: f32| Control::Prior {
        version: wire::VERSION,
        rows,
        mean: vec![0.1; (rows[1].saturating_sub(rows[0])) as usize * wd],
        var: vec![v; (rows[1].saturating_sub(rows[0])) as usize * wd],
    };
    assert_eq!(check(&prior([0, 2], 1.0), None), Ok(()));
    assert_eq!(check(&prior([0, h as u32 + 1], 1.0), None), Err(DropCause::OutOfRange));
    assert_eq!(check(&prior([0, 2], f32::INFINITY), None), Err(DropCause::NonFinite));
    assert_eq!(check(&prior([0, 2], -1.0), None), Err(DropCause::NonFinite));
    let old = Control::Stop {
        version: wire::VERSION + 1,
        peers_sent: Vec::new(),
    };
    assert_eq!(check(&old, None), Err(DropCause::Version));
    let short = Control::Stop {
        version: wire::VERSION,
        peers_sent: vec![0; s.team_size() - 1],
    };
    assert_eq!(check(&short, None), Err(DropCause::OutOfRange), "peer counts not one per agent");
}

/// Agent 0 running in a task, with the world's ends of its control and action topics and agent
/// 1's end of the peer topic.
struct Rig {
    scenario: Arc<Scenario>,
    world: World,
    control: LocalEndpoint,
    peer: LocalEndpoint,
    actions: Actions<LocalEndpoint>,
    agent: tokio::task::JoinHandle<Result<(), AgentError>>,
}

impl Rig {
    /// Agent 0 of the test scenario, started, its hello taken.
    async fn start() -> Self {
        let (scenario, world, _) = setup();
        let net = LocalNetwork::new(crate::runtime::tasks::sizing(&scenario));
        let control = net
            .endpoint(Member::World, Some(Topic::Control(0)), None)
            .expect("world");
        let peer = net.endpoint(Member::Agent(1), Some(Topic::Peers), None).expect("peer");
        let mut actions = Actions {
            endpoint: net
                .endpoint(Member::World, None, Some(Topic::Actions))
                .expect("actions"),
            queue: VecDeque::new(),
        };
        let agent_control = net
            .endpoint(Member::Agent(0), Some(Topic::Actions), Some(Topic::Control(0)))
            .expect("control");
        let peers = net
            .endpoint(Member::Agent(0), Some(Topic::Peers), Some(Topic::Peers))
            .expect("peers");
        let agent = tokio::spawn(run_agent(
            scenario.clone(),
            0,
            None,
            agent_control,
            peers,
            EachMessage,
            None,
        ));
        assert!(matches!(actions.next().await, Action::Hello { agent: 0, .. }));
        Self {
            scenario,
            world,
            control,
            peer,
            actions,
            agent,
        }
    }

    /// The world measures agent 0 at (5, 5) for `tick`, with these peer counts.
    fn measure(&mut self, tick: u64, peers_sent: Vec<u64>) {
        let s = &self.scenario;
        let sensor = Sensor::new(&s.kinds[s.agents[0].kind].sensor);
        let m = sensor.measure(&self.world, Pos::new(5, 5), &mut rng::stream(1, Purpose::Test, 0, tick, 0));
        let bytes = wire::encode(&Control::Measure {
            version: wire::VERSION,
            tick,
            measurement: m,
            snapshot: false,
            peers_sent,
        })
        .expect("encode");
        self.control.publish(&bytes).expect("publish");
    }

    /// The world stops agent 0, which must end without an error.
    async fn stop(mut self, peers_sent: Vec<u64>) {
        let bytes = wire::encode(&Control::Stop {
            version: wire::VERSION,
            peers_sent,
        })
        .expect("encode");
        self.control.publish(&bytes).expect("publish");
        self.agent.await.expect("agent task").expect("agent ran to its stop");
    }
}

/// Told how many peer messages its peers published, an agent takes them in before it acts.
///
/// The world's measurement for tick 1 says agent 1 had published one message; that message
/// comes only after the measurement (as in hosts mode, where the world's control can overtake a
/// peer's message). The agent's action at tick 1 counts it delivered; without the counts, it
/// acts at once and counts nothing.
#[tokio::test(flavor = "current_thread")]
async fn an_agent_takes_in_the_peer_messages_the_world_counted_before_it_acts() {
    let mut r = Rig::start().await;
    let n = r.scenario.team_size();
    r.measure(0, vec![0; n]);
    let Action::Act { counters, .. } = r.actions.next().await else {
        panic!("an action at tick 0");
    };
    assert_eq!(counters[1], 0, "nothing delivered yet");
    let mut sent = vec![0; n];
    sent[1] = 1;
    r.measure(1, sent.clone());
    tokio::time::sleep(Duration::from_millis(300)).await;
    let message = super::observation(&r.scenario, &r.world, 1, 0, 0);
    r.peer
        .publish(&wire::encode_peer(&message).expect("encode"))
        .expect("publish");
    let Action::Act { tick: 1, counters, .. } = r.actions.next().await else {
        panic!("an action at tick 1");
    };
    assert_eq!(counters[1], 1, "agent 1's message of tick 0, delivered at tick 1");
    r.stop(sent).await;
}

/// An agent's action carries its drops by cause, adding up to the drops it counts.
///
/// A peer's garbage before tick 0 is a malformed drop in the act at tick 0; a message of another
/// protocol version before tick 1 is a version drop in the act at tick 1, beside the first.
#[tokio::test(flavor = "current_thread")]
async fn an_action_carries_the_agents_drops_by_cause() {
    let mut r = Rig::start().await;
    r.peer.publish(b"not a message at all").expect("publish");
    r.measure(0, Vec::new());
    let Action::Act { counters, dropped, .. } = r.actions.next().await else {
        panic!("an action at tick 0");
    };
    assert_eq!(dropped.count(DropCause::Malformed), 1, "{dropped:?}");
    assert_eq!(counters[2], dropped.total());
    let mut other = wire::encode_peer(&super::observation(&r.scenario, &r.world, 1, 0, 0)).expect("encode");
    other[0] = wire::VERSION + 1;
    r.peer.publish(&other).expect("publish");
    r.measure(1, Vec::new());
    let Action::Act { tick: 1, counters, dropped, .. } = r.actions.next().await else {
        panic!("an action at tick 1");
    };
    assert_eq!(dropped.count(DropCause::Malformed), 1, "{dropped:?}");
    assert_eq!(dropped.count(DropCause::Version), 1, "{dropped:?}");
    assert_eq!(counters[2], 2);
    r.stop(Vec::new()).await;
}
