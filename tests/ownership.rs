//! Region ownership in whole runs: claims driven through lossy, delayed and partitioned links
//! while the agents move, and what ownership buys (less duplicated coverage, the ground vehicles
//! under the trees).
//!
//! The bounds are the ones `benches/README.md` ("Region ownership") measures over 20 seeds:
//! conflicting tiles per tick at most 1 at loss 0.3 and 2 at loss 0.5, a conflict's median life at
//! most two bid rounds (10 ticks).

mod common;

use common::RunRecord;
use hetsearch::report::Results;

/// Two bid rounds at the default `ownership.bid_every` of 5 ticks.
const TWO_ROUNDS: f64 = 10.0;

/// `configs/seed-4x8-128.toml` (4 uavs, 8 ugvs, canopy and decoys) with world seed `seed`, for
/// 300 ticks whatever is found, ownership on, `set` applied.
fn run(seed: u64, set: &[&str]) -> RunRecord {
    let seed = format!("seed={seed}");
    let mut all = vec![
        seed.as_str(),
        "report.figures=false",
        "max_ticks=300",
        "runtime.stop=\"max_ticks\"",
        "ownership.enabled=true",
    ];
    all.extend(set);
    common::run(common::load("configs/seed-4x8-128.toml", &all))
}

#[test]
fn conflicts_stay_rare_and_short_under_loss_while_agents_move() {
    for (loss, bound) in [("comms.loss=0.3", 1.0), ("comms.loss=0.5", 2.0)] {
        for seed in [11, 12, 13] {
            let r = run(seed, &[loss]);
            let o = Results::from_record(&r).ownership;
            assert!(
                o.conflicts_mean <= bound,
                "{loss}, seed {seed}: {} conflicting tiles per tick (bound {bound})",
                o.conflicts_mean
            );
            let life = o.conflict_life_median.unwrap_or(0.0);
            assert!(
                life <= TWO_ROUNDS,
                "{loss}, seed {seed}: median conflict life {life} ticks"
            );
            assert!(o.conflicts_seen > 0, "{loss}, seed {seed}: loss makes some conflicts");
            assert!(o.handovers > 0, "tiles change hands as the search moves on");
        }
    }
}

#[test]
fn delayed_links_do_not_leave_a_tile_with_two_owners() {
    for seed in [11, 12] {
        let r = run(seed, &["comms.loss=0.3", "comms.delay=5"]);
        let o = Results::from_record(&r).ownership;
        assert!(o.conflicts_mean <= 1.0, "seed {seed}: {}", o.conflicts_mean);
        assert!(
            o.conflict_life_median.unwrap_or(0.0) <= TWO_ROUNDS,
            "seed {seed}: {o:?}"
        );
    }
}

#[test]
fn lossless_links_never_give_a_tile_two_owners() {
    let r = run(11, &[]);
    assert!(r.timeline.iter().all(|t| t.conflicts == 0), "no conflict at any tick");
    let o = Results::from_record(&r).ownership;
    assert!(o.tiles_claimed.values().sum::<usize>() > 0, "tiles are owned: {o:?}");
    assert!(o.bytes_per_agent_tick > 0.0, "claims are sent: {o:?}");
}

/// A partition splits the negotiation, so both halves claim the same tiles; once it heals the
/// claims reach everyone again and, while the agents keep moving, every conflict ends within
/// a standing time and two bid rounds.
#[test]
fn conflicts_end_soon_after_a_partition_heals() {
    let r = run(
        11,
        &["faults=[{ kind = \"partition\", groups = [[0, 1, 4, 5, 6, 7], [2, 3, 8, 9, 10, 11]], from = 20, to = 150 }]"],
    );
    let during = r
        .timeline
        .iter()
        .filter(|t| (40..150).contains(&t.tick))
        .map(|t| t.conflicts)
        .max();
    assert!(during.unwrap_or(0) > 0, "both halves claim the same tiles");
    // Standing time 8, two rounds of 5, one tick to deliver.
    let settled = 150 + 8 + 10 + 1;
    let late: Vec<(u64, usize)> = r
        .timeline
        .iter()
        .filter(|t| t.tick >= settled && t.conflicts > 0)
        .map(|t| (t.tick, t.conflicts))
        .collect();
    assert!(late.is_empty(), "conflicts after tick {settled}: {late:?}");
}

/// Ownership cuts the footprint area an agent spends where another agent of its kind already
/// looked, over the same 300 ticks of the same worlds.
#[test]
fn ownership_cuts_duplicated_coverage() {
    let seeds = [11, 12, 13];
    let mean = |on: bool| {
        let set = if on {
            "ownership.enabled=true"
        } else {
            "ownership.enabled=false"
        };
        seeds
            .iter()
            .map(|&s| run(s, &["comms.loss=0.3", set]).duplicated)
            .sum::<f64>()
            / seeds.len() as f64
    };
    let (with, without) = (mean(true), mean(false));
    assert!(with > 0.0 && without > 0.0);
    assert!(
        with <= 0.92 * without,
        "duplicated coverage {with:.3} with ownership against {without:.3} without"
    );
}

/// Kill 2 of 8 agents mid-run: every tile they held has a live owner again within the TTL plus
/// the standing time and a bid round, conflicts are zero throughout with lossless links, and the
/// search completes.
#[test]
fn killed_agents_tiles_are_renegotiated_within_ttl() {
    let ttl = 30;
    let r = common::run(common::scenario_without_figures(&[
        "runtime.stop=\"max_ticks\"",
        "ownership.enabled=true",
        "team[0].count=4",
        "team[1].count=4",
        "max_ticks=1500",
        "faults=[{ kind = \"kill\", agent = 5, tick = 40 }, { kind = \"kill\", agent = 6, tick = 40 }]",
    ]));
    assert!(
        r.ticks_to_mark_all().is_some(),
        "the search completes: {:?}",
        r.marked_at
    );
    assert_eq!(
        r.reassignments.len(),
        2,
        "both lost agents held tiles: {:?}",
        r.reassignments
    );
    let bound = ttl + 8 /* confirm */ + 5 /* bid_every */ + 2;
    for x in &r.reassignments {
        let at = x.reassigned_at.expect("re-owned");
        assert!(
            at - x.lost_at <= bound,
            "agent {} tiles re-owned after {} ticks (bound {bound})",
            x.agent,
            at - x.lost_at
        );
    }
    assert!(
        r.timeline.iter().all(|t| t.conflicts == 0),
        "lossless links: no conflicts"
    );
    assert_eq!(r.timeline.last().map(|t| t.orphans), Some(0));
}
