//! Hostile clients against processes-mode runs: a process that is not a member of the run speaks
//! its protocol over iceoryx2, before the run and during it, on all three kinds of topic.
//!
//! The attacker is written against iceoryx2 alone (the `ipc` service type, as the official
//! bindings use), not this crate's transport: it knows the run id (as anyone can read it off an
//! agent's command line), finds the run's services by the file prefix iceoryx2 is configured with,
//! and publishes what a member would: the protocol's messages, with or without a trailer shaped
//! like the members' (whose tag it cannot compute without the run's key). Each test checks the
//! exit of the run and its lost agents, that every agent's final belief equals a control run's,
//! that the hostile messages were counted, and that nothing of the run is left behind.

mod common;

use std::os::unix::fs::PermissionsExt as _;
use std::sync::mpsc;
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use common::{assert_no_files_left, exe, runtime, scenario_without_figures, DropCause, RunRecord, Scenario, Topic};
use hetsearch::grid::{Move, Pos, Rect};
use hetsearch::runtime::processes::{self, Launch};
use hetsearch::runtime::{Progress, RunError};
use hetsearch::sensor::Measurement;
use hetsearch::transport::auth::TRAILER;
use hetsearch::transport::ipc;
use hetsearch::wire::{
    self, Action, Control, FinalReport, Header, MessageCounters, PeerBody, PeerMessage, VersionVector,
};
use iceoryx2::prelude::*;

/// The service type of the attacker: plain `ipc`, as iceoryx2's own bindings use.
type Svc = iceoryx2::service::ipc::Service;

/// The team of the default scenario.
const AGENTS: u32 = 4;
/// Ticks of every run here.
const TICKS: &str = "max_ticks=120";

/// Tells the attacker how far the run is.
struct Ticks(mpsc::Sender<u64>);

impl Progress for Ticks {
    fn tick(&mut self, tick: u64, _marked: usize) {
        let _ = self.0.send(tick);
    }
}

/// A non-member process's hold on a run: its own iceoryx2 node under the run's file prefix.
struct Attacker {
    node: Node<Svc>,
    run_id: String,
}

impl Attacker {
    /// Joins run `run_id` as soon as its services exist.
    fn join(run_id: &str) -> Attacker {
        let config = ipc::run_config(run_id).expect("config");
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .expect("attacker node");
        let a = Attacker {
            node,
            run_id: run_id.to_owned(),
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        // The launcher creates the control topics last.
        while a.service(Topic::Control(AGENTS - 1)).is_err() {
            assert!(Instant::now() < deadline, "the run's services never appeared");
            thread::sleep(Duration::from_millis(1));
        }
        a
    }

    fn service(
        &self,
        topic: Topic,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], ()>, String> {
        let name = ServiceName::new(&topic.service_name(&self.run_id)).map_err(|e| format!("{e:?}"))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .open()
            .map_err(|e| format!("{e:?}"))
    }

    fn publisher(&self, topic: Topic) -> iceoryx2::port::publisher::Publisher<Svc, [u8], ()> {
        self.service(topic)
            .unwrap_or_else(|e| panic!("open the service {topic:?}: {e}"))
            .publisher_builder()
            .initial_max_slice_len(wire::MAX_MESSAGE + TRAILER)
            .create()
            .expect("a publisher: the run leaves room for publishers that are not members")
    }
}

/// Publishes `bytes` on `p`; returns whether it went out.
fn send(p: &iceoryx2::port::publisher::Publisher<Svc, [u8], ()>, bytes: &[u8]) -> bool {
    match p.loan_slice_uninit(bytes.len()) {
        Ok(s) => s.write_from_slice(bytes).send().is_ok(),
        Err(_) => false,
    }
}

/// The message, and the message with a trailer shaped like a member's: `agent` as the sender, a
/// sequence number far ahead, and a tag of noise.
fn both_forms(bytes: Vec<u8>, agent: u32) -> [Vec<u8>; 2] {
    let mut framed = bytes.clone();
    framed.extend_from_slice(&agent.to_le_bytes());
    framed.extend_from_slice(&1_000u64.to_le_bytes());
    framed.extend((0..TRAILER - 12).map(|i| (i as u8).wrapping_mul(151) ^ agent as u8));
    [bytes, framed]
}

/// An empty digest in agent `agent`'s name: the message that, bound at first sight, once made the
/// sender every agent of the run.
fn claim(agent: u32, seq: u64) -> Vec<u8> {
    wire::encode_peer(&PeerMessage {
        header: Header {
            version: wire::VERSION,
            sender: agent,
            seq,
            tick: 0,
            pos: Pos::new(0, 0),
        },
        body: PeerBody::Digest(VersionVector::from_pairs(&[])),
    })
    .expect("encode")
}

fn hello(agent: u32) -> Vec<u8> {
    wire::encode(&Action::Hello {
        version: wire::VERSION,
        agent,
    })
    .expect("encode")
}

/// An act that would mark every cell of a 3 × 3 block, at `tick`.
fn act(agent: u32, tick: u64) -> Vec<u8> {
    wire::encode(&Action::Act {
        version: wire::VERSION,
        agent,
        tick,
        mv: Move { dx: 1, dy: 0 },
        marks: (0..9).map(|i| Pos::new(i % 3, i / 3)).collect(),
        counters: [0; 4],
        dropped: Default::default(),
        field_hash: Some(0),
        owned: Vec::new(),
    })
    .expect("encode")
}

/// A final report in agent `agent`'s name that would rewrite its belief hash and its counts.
fn final_report(agent: u32) -> Vec<u8> {
    wire::encode(&Action::Final {
        version: wire::VERSION,
        agent,
        report: Box::new(FinalReport {
            belief_hash: 0xdead_beef,
            field_hash: 0xdead_beef,
            observations_fused: 1 << 40,
            messages: MessageCounters::default(),
            learned: None,
            ticks_acted: 1,
            ticks_in_region: 1 << 40,
        }),
    })
    .expect("encode")
}

fn stop() -> Vec<u8> {
    wire::encode(&Control::Stop {
        version: wire::VERSION,
        peers_sent: Vec::new(),
    })
    .expect("encode")
}

/// The measurement that once panicked an agent: a footprint far off the grid.
fn off_grid(tick: u64) -> Vec<u8> {
    wire::encode(&Control::Measure {
        version: wire::VERSION,
        tick,
        measurement: Measurement {
            pos: Pos::new(3, 3),
            rect: Rect {
                x0: 1_000,
                y0: 1_000,
                x1: 1_009,
                y1: 1_009,
            },
            readings: vec![0.5; 81],
            alarms: Vec::new(),
            cover: Vec::new(),
        },
        snapshot: false,
        peers_sent: Vec::new(),
    })
    .expect("encode")
}

/// What a run with an attacker beside it gave.
struct Outcome<T> {
    run: Result<RunRecord, RunError>,
    attack: T,
    run_id: String,
}

/// Runs `s` in processes mode with `attack` started on its own thread before the run, told each
/// tick the run reaches. The attacker must let go of the run (return) before the run ends.
fn attacked<T: Send + 'static>(
    s: Scenario,
    attack: impl FnOnce(&str, mpsc::Receiver<u64>) -> T + Send + 'static,
) -> Outcome<T> {
    let launch = Launch::new(exe());
    let (tx, rx) = mpsc::channel();
    let run_id = launch.run_id.clone();
    let attacker = thread::spawn({
        let run_id = run_id.clone();
        move || attack(&run_id, rx)
    });
    let run = runtime().block_on(processes::run(Arc::new(s), &launch, &mut Ticks(tx)));
    let attack = attacker.join().expect("the attacker's thread");
    Outcome { run, attack, run_id }
}

/// Waits until the run reaches `tick` (or ends).
fn until_tick(ticks: &mpsc::Receiver<u64>, tick: u64) {
    while let Ok(t) = ticks.recv_timeout(Duration::from_secs(60)) {
        if t >= tick {
            return;
        }
    }
}

fn finals(r: &RunRecord) -> Vec<Option<u64>> {
    r.finals.iter().map(|f| f.as_ref().map(|f| f.belief_hash)).collect()
}

/// The control run: the same scenario in tasks mode (every mode gives the same run).
fn control() -> RunRecord {
    common::run(scenario_without_figures(&[TICKS]))
}

/// Drops of `cause` at the agents and at the world.
fn counted(r: &RunRecord, cause: DropCause) -> (u64, u64) {
    (common::dropped(r, cause), r.refused.get(&cause).copied().unwrap_or(0))
}

/// The run succeeded, lost no agent and ended where the control run did, agent by agent.
fn assert_unharmed(r: &RunRecord, control: &RunRecord) {
    assert!(r.lost.iter().all(Option::is_none), "agents lost: {:?}", r.lost);
    assert_eq!(
        finals(r),
        finals(control),
        "every agent's final belief equals the control run's"
    );
    assert_eq!(r.marked_at, control.marked_at);
    assert_eq!(r.false_marks, control.false_marks);
    assert_eq!(
        counted(r, DropCause::Forged),
        (0, 0),
        "nothing forged got past the transport"
    );
    assert_eq!(counted(r, DropCause::Evicted), (0, 0), "no member's message was lost");
}

/// From before the first agent starts until tick 20, the attacker claims every agent's id on the
/// peers, says every agent's hello, acts and sends its final report on the actions, and stops
/// every agent on its control topic, in both forms, over and over. No id is taken, the world
/// waits for the real hellos, no agent stops, and every run's result is the control run's.
#[test]
fn claiming_ids_hellos_and_stops_from_before_the_start() {
    let control = control();
    let out = attacked(scenario_without_figures(&[TICKS]), |run_id, ticks| {
        let a = Attacker::join(run_id);
        let peers = a.publisher(Topic::Peers);
        let actions = a.publisher(Topic::Actions);
        let controls: Vec<_> = (0..AGENTS).map(|i| a.publisher(Topic::Control(i))).collect();
        let mut sent = 0u64;
        let mut round = 0u64;
        loop {
            for i in 0..AGENTS {
                let msgs = [
                    (&peers, claim(i, round)),
                    (&actions, hello(i)),
                    (&actions, act(i, round)),
                    (&actions, final_report(i)),
                    (&controls[i as usize], stop()),
                ];
                for (p, m) in msgs {
                    for f in both_forms(m, i) {
                        sent += u64::from(send(p, &f));
                    }
                }
            }
            round += 1;
            match ticks.try_recv() {
                Ok(t) if t >= 20 => break,
                Err(mpsc::TryRecvError::Disconnected) => break,
                _ => thread::sleep(Duration::from_millis(2)),
            }
        }
        sent
    });
    let r = out.run.expect("the run succeeds");
    assert_no_files_left(&out.run_id, "attacked run");
    assert_unharmed(&r, &control);
    assert!(out.attack > 100, "the attacker sent {}", out.attack);
    let (agents, world) = counted(&r, DropCause::Unauthenticated);
    assert!(agents > 0 && world > 0, "counted: agents {agents}, world {world}");
    // Each message reaches at most every reader of its topic: four on the peers, one elsewhere.
    assert!(agents + world <= 4 * out.attack, "{agents} + {world} of {}", out.attack);
}

/// At tick 5, with every member in, the attacker sends a fixed burst on every topic: id claims on
/// the peers; hellos, acts and final reports on the actions; stops and the off-grid measurement
/// on every control topic. Every one of them is counted where it arrived, exactly, and the run's
/// files are readable and writable by their owner alone.
#[test]
fn a_burst_mid_run_is_counted_message_by_message() {
    const K: u32 = 6;
    let control = control();
    let out = attacked(scenario_without_figures(&[TICKS]), |run_id, ticks| {
        let a = Attacker::join(run_id);
        let peers = a.publisher(Topic::Peers);
        let actions = a.publisher(Topic::Actions);
        let controls: Vec<_> = (0..AGENTS).map(|i| a.publisher(Topic::Control(i))).collect();
        until_tick(&ticks, 5);
        let mut sent = [0u64; 3];
        for k in 0..K {
            let i = k % AGENTS;
            for f in both_forms(claim(i, u64::from(k)), i) {
                sent[0] += u64::from(send(&peers, &f));
            }
            let m = [hello(i), act(i, 6), final_report(i)][k as usize % 3].clone();
            for f in both_forms(m, i) {
                sent[1] += u64::from(send(&actions, &f));
            }
            for c in &controls {
                let m = if k % 2 == 0 { stop() } else { off_grid(6) };
                for f in both_forms(m, AGENTS) {
                    sent[2] += u64::from(send(c, &f));
                }
            }
        }
        // While the run is on: its files are the owner's alone.
        let loose: Vec<_> = ipc::run_files(run_id)
            .into_iter()
            .filter(|f| std::fs::metadata(f).is_ok_and(|m| m.permissions().mode() & 0o077 != 0))
            .collect();
        (sent, loose)
    });
    let r = out.run.expect("the run succeeds");
    assert_no_files_left(&out.run_id, "attacked run");
    assert_unharmed(&r, &control);
    let (sent, loose) = out.attack;
    assert!(loose.is_empty(), "files others may read or write: {loose:?}");
    let [peers, actions, controls] = sent;
    assert_eq!(
        [peers, actions, controls],
        [2 * u64::from(K), 2 * u64::from(K), 2 * u64::from(K * AGENTS)]
    );
    // Every agent reads every peer message and its own control topic; the world the actions.
    let (agents, world) = counted(&r, DropCause::Unauthenticated);
    assert_eq!(agents, u64::from(AGENTS) * peers + controls, "at the agents");
    assert_eq!(world, actions, "at the world");
}

/// A non-member cannot subscribe once the members are in, so it cannot hold samples of a
/// member's pool. If it comes first and takes a member's place, that member cannot start: the
/// run fails at once, naming the agent, instead of running short.
#[test]
fn a_non_member_cannot_subscribe_and_pin_samples() {
    // During the run: every topic refuses the subscriber.
    let control = control();
    let out = attacked(scenario_without_figures(&[TICKS]), |run_id, ticks| {
        let a = Attacker::join(run_id);
        until_tick(&ticks, 5);
        let mut topics = vec![Topic::Peers, Topic::Actions];
        topics.extend((0..AGENTS).map(Topic::Control));
        topics
            .into_iter()
            .filter(|&t| {
                a.service(t)
                    .expect("open the service")
                    .subscriber_builder()
                    .create()
                    .is_ok()
            })
            .count()
    });
    let r = out.run.expect("the run succeeds");
    assert_no_files_left(&out.run_id, "attacked run");
    assert_eq!(out.attack, 0, "subscribers the attacker got");
    assert_unharmed(&r, &control);

    // Before the run: the attacker subscribes to the peers the moment the service exists, and
    // holds two samples of whatever arrives until the run is over.
    let out = attacked(scenario_without_figures(&[TICKS]), |run_id, ticks| {
        let a = Attacker::join(run_id);
        let Ok(sub) = a
            .service(Topic::Peers)
            .expect("open the service")
            .subscriber_builder()
            .create()
        else {
            return false;
        };
        let mut held = Vec::new();
        while let Err(mpsc::RecvTimeoutError::Timeout) = ticks.recv_timeout(Duration::from_millis(5)) {
            if held.len() < 2 {
                if let Ok(Some(s)) = sub.receive() {
                    held.push(s);
                }
            }
        }
        true
    });
    eprintln!("the squatter got a subscriber before the members: {}", out.attack);
    if out.attack {
        match out.run {
            Err(RunError::LostAtStart(agents)) => assert!(agents.contains("agent "), "{agents}"),
            other => panic!(
                "a member without its place must fail the run, not {:?}",
                other.map(|r| r.ticks)
            ),
        }
    } else {
        assert_unharmed(&out.run.expect("the run succeeds"), &control);
    }
    // The attacker's node was alive at the launcher's clean-up; what a launcher does at start
    // removes what is left.
    ipc::cleanup_dead_nodes();
    let _ = ipc::remove_run_services(&out.run_id);
    assert_no_files_left(&out.run_id, "run with a squatter");
}

/// From tick 5, for a second, the attacker publishes as fast as it can on the peers, on agent 0's
/// control topic and on the actions. It slows no member to a loss: no member's message is
/// evicted, the run ends where the control run does, and what reached the agents and the world
/// was counted.
#[test]
fn a_flood_loses_no_member_message() {
    let control = control();
    let out = attacked(scenario_without_figures(&[TICKS]), |run_id, ticks| {
        let a = Attacker::join(run_id);
        let peers = a.publisher(Topic::Peers);
        let ctl = a.publisher(Topic::Control(0));
        let actions = a.publisher(Topic::Actions);
        until_tick(&ticks, 5);
        let junk: Vec<u8> = (0..600u32).map(|i| (i * 31 % 253) as u8).collect();
        let end = Instant::now() + Duration::from_secs(1);
        let mut sent = 0u64;
        while Instant::now() < end {
            sent += u64::from(send(&peers, &junk));
            sent += u64::from(send(&ctl, &stop()));
            sent += u64::from(send(&actions, &hello(0)));
        }
        sent
    });
    let r = out.run.expect("the run succeeds");
    assert_no_files_left(&out.run_id, "flooded run");
    assert_unharmed(&r, &control);
    let (agents, world) = counted(&r, DropCause::Unauthenticated);
    assert!(out.attack > 1_000, "the flood sent {}", out.attack);
    assert!(agents > 0 && world > 0, "counted: agents {agents}, world {world}");
    assert!(
        agents + world <= 4 * out.attack,
        "counted {agents} + {world} of {}",
        out.attack
    );
}
