//! Whole runs in tasks mode: the default scenario, determinism, lossy links, three kinds.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use common::{comparable, dropped, load, run, scenario, DropCause, RunRecord};
use hetsearch::agent::{EachMessage, Intake, Mailbox, PeerSlots};
use hetsearch::consensus::SeqSet;
use hetsearch::runtime::tasks;
use hetsearch::transport::local::{Drained, LocalEndpoint, LocalNetwork};
use hetsearch::transport::TransportError;

#[test]
fn default_scenario_marks_every_target() {
    let r = run(scenario(&["report.figures=false"]));
    assert_eq!(
        r.ticks_to_mark_all().map(|_| ()),
        Some(()),
        "all targets marked: {:?}",
        r.marked_at
    );
    assert_eq!(r.false_marks, 0);
    assert!(r.lost.iter().all(|l| l.is_none()));
    let m = r.messages();
    // Deliveries are observations plus digests; every delivered observation is fused once.
    assert!(
        m.fused > 0 && m.fused <= m.delivered,
        "observations are shared and fused"
    );
    let e = r.final_error.expect("map error sampled");
    assert!(e.kl < 0.2, "the team learns the map: KL {}", e.kl);
}

#[test]
fn same_seed_same_results_other_seed_other_run() {
    let s = scenario(&[
        "report.figures=false",
        "comms.loss=0.2",
        "comms.delay=2",
        "max_ticks=120",
    ]);
    let a = comparable(&run(s.clone()));
    let b = comparable(&run(s));
    assert_eq!(a, b, "same seed, same results.json but for wall-clock fields");
    let c = comparable(&run(scenario(&[
        "report.figures=false",
        "comms.loss=0.2",
        "comms.delay=2",
        "max_ticks=120",
        "seed=8",
    ])));
    assert_ne!(a["belief_hash"], c["belief_hash"]);
    assert_ne!(a["targets"], c["targets"]);
}

/// With a finite radio range, a message a fast peer published before this agent drained and
/// one published after are counted alike: every run of the same seed on a 2-worker runtime gives
/// the same results.json and the same per-tick message counts.
#[test]
fn finite_range_counts_do_not_depend_on_scheduling() {
    let s = scenario(&[
        "report.figures=false",
        "comms.range=12",
        "team[0].count=6",
        "team[1].count=6",
        "world.start=\"spread\"",
        "max_ticks=80",
        "runtime.stop=\"max_ticks\"",
    ]);
    let counts = |r: &RunRecord| format!("{:?}", r.timeline);
    let first = run(s.clone());
    let (a, ta) = (comparable(&first), counts(&first));
    assert!(first.messages().dropped_total() > 0, "the range drops messages");
    for _ in 0..3 {
        let r = run(s.clone());
        assert_eq!(comparable(&r), a);
        assert_eq!(counts(&r), ta, "per-tick counts");
    }
}

/// The lossy scenario completes, and the share of (message, receiver) pairs dropped by Bernoulli
/// loss matches the configured rate: with n offered pairs, its binomial std is sqrt(0.25 / n);
/// the tolerance is 5 std.
#[test]
fn lossy_links_drop_at_the_configured_rate() {
    let r = run(load("configs/lossy.toml", &["report.figures=false"]));
    assert!(
        r.ticks_to_mark_all().is_some(),
        "lossy run completes: {:?}",
        r.marked_at
    );
    let m = r.messages();
    let offered = (m.delivered + m.dropped_total()) as f64;
    let burst = dropped(&r, DropCause::Burst) as f64;
    let loss = dropped(&r, DropCause::Loss) as f64;
    // Bernoulli loss applies to what survived the burst model.
    let rate = loss / (offered - burst);
    let tol = 5.0 * (0.25 / (offered - burst)).sqrt();
    assert!((rate - 0.5).abs() < tol, "loss rate {rate:.4} vs 0.5 ± {tol:.4}");
    assert!(burst > 0.0, "burst loss strikes too");
}

#[test]
fn total_loss_means_no_peer_observation_is_fused() {
    let r = run(scenario(&["report.figures=false", "comms.loss=1.0", "max_ticks=60"]));
    let m = r.messages();
    assert_eq!(m.fused, 0);
    assert_eq!(m.delivered, 0);
    assert!(m.sent > 0 && m.dropped_total() > 0);
    // Every agent's belief is then its own: the hashes all differ.
    let hashes: std::collections::BTreeSet<u64> = r.finals.iter().flatten().map(|f| f.belief_hash).collect();
    assert_eq!(hashes.len(), 4);
}

#[test]
fn three_kinds_on_a_non_square_grid() {
    let r = run(load(
        "configs/three-kinds.toml",
        &["report.figures=false", "max_ticks=300"],
    ));
    assert_eq!(r.scenario.kinds.len(), 3);
    assert!(r.trajectories.iter().all(|t| t.iter().all(|p| p.x < 80 && p.y < 48)));
    assert!(
        r.marked_at.iter().any(|m| m.is_some()),
        "some target found in 300 ticks"
    );
}

/// Faults on purpose in tasks mode: an aborted task is noticed and reported with its tick; a
/// paused agent is skipped and comes back; a partition cuts exactly the links between its groups
/// while it lasts, and the run completes after it heals.
#[test]
fn kill_pause_and_partition_in_tasks_mode() {
    let r = run(scenario(&[
            "report.figures=false",
            "faults=[{ kind = \"kill\", agent = 3, tick = 15 }, { kind = \"pause\", agent = 2, tick = 5, ticks = 20 }, { kind = \"partition\", groups = [[0], [1, 2]], from = 0, to = 40 }]",
        ],
    ));
    // An aborted task stops at its next await that actually waits, which can be a tick or two
    // after the abort when messages are already queued for it.
    let lost = r.lost[3].as_ref().expect("agent 3 lost");
    assert!((15..=20).contains(&lost.0), "lost at {}", lost.0);
    assert!(r.lost[2].is_none(), "a pause is not a loss");
    assert_eq!(
        r.trajectories[2].len() as u64,
        r.ticks + 1 - 20,
        "paused agent skipped 20 ticks"
    );
    assert!(
        r.ticks_to_mark_all().is_some(),
        "the survivors finish: {:?}",
        r.marked_at
    );
    let cut = dropped(&r, DropCause::Partition);
    // Four directed links are cut for 40 ticks, each carrying one observation per tick and a
    // digest every 5th tick (fewer while agent 2 is paused).
    assert!(cut > 100 && cut <= 4 * 48, "partition drops: {cut}");
}

/// `agent::BySegment` (what tasks mode runs), counting the segments it takes in whole.
#[derive(Clone)]
struct CountingSegments(Arc<AtomicUsize>);

impl Intake<LocalEndpoint<PeerSlots>> for CountingSegments {
    fn take_in(
        &mut self,
        peers: &mut LocalEndpoint<PeerSlots>,
        mailbox: &mut Mailbox,
        now: u64,
        fused: Option<&SeqSet>,
    ) -> Result<usize, TransportError> {
        let segments = &self.0;
        peers.drain_segments(|d| match d {
            Drained::One(e) => mailbox.receive(e.into(), now, fused),
            Drained::Segment(s) => {
                segments.fetch_add(1, Ordering::Relaxed);
                mailbox.receive_segment(&s, now, fused)
            }
        })
    }
}

/// A team of 300 with a radio range, whose receivers share each message's parse and count most
/// messages out of range a log segment at a time (as tasks mode does), runs
/// exactly as when every message is received one by one and parsed by each receiver
/// (`EachMessage`, as any transport allows): the same results.json and the same per-tick
/// counts.
#[test]
fn receiving_by_blocks_gives_the_run_of_receiving_one_by_one() {
    let s = Arc::new(scenario(&[
        "report.figures=false",
        "world.width=96",
        "world.height=96",
        "team[0].count=150",
        "team[1].count=150",
        "comms.range=10",
        "max_ticks=12",
        "runtime.stop=\"max_ticks\"",
    ]));
    let rt = common::runtime();
    let sizing = common::sizing(&s);
    let segments = Arc::new(AtomicUsize::new(0));
    let by_segment = rt
        .block_on(tasks::run_on(
            s.clone(),
            LocalNetwork::<PeerSlots>::with_slots(sizing),
            CountingSegments(segments.clone()),
            &mut (),
        ))
        .expect("run");
    // Any transport's way: every message on its own, each receiver parsing it for itself.
    let one_by_one = rt
        .block_on(tasks::run_on(
            s.clone(),
            LocalNetwork::new(sizing),
            EachMessage,
            &mut (),
        ))
        .expect("run");
    assert!(
        segments.load(Ordering::Relaxed) > 0,
        "the agents received whole segments"
    );
    let (a, b) = (comparable(&by_segment), comparable(&one_by_one));
    assert_eq!(a, b, "results.json");
    assert_eq!(
        format!("{:?}", by_segment.timeline),
        format!("{:?}", one_by_one.timeline),
        "per-tick counts"
    );
    assert!(a["messages"]["dropped_by_cause"]["range"]
        .as_u64()
        .is_some_and(|n| n > 0));
}
