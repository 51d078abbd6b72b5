//! The common map: every observation counted exactly once, lost ones repaired, never more
//! confident than the centralised filter.

mod common;

use common::RunRecord;

/// A run of the default scenario, without figures and until `max_ticks`, with `set` applied.
fn run(set: &[&str]) -> RunRecord {
    let mut all = vec!["runtime.stop=\"max_ticks\""];
    all.extend(set);
    common::run(common::scenario_without_figures(&all))
}

fn common_hash(r: &RunRecord) -> u64 {
    r.common.field_hash()
}

fn agents_equal_to_common(r: &RunRecord) -> usize {
    let c = common_hash(r);
    r.finals.iter().flatten().filter(|f| f.field_hash == c).count()
}

/// With loss 0.5 and delay 5, after a quiet phase (sensors off) every agent's map is identical
/// to the centralised fusion of all observations.
#[test]
fn lossy_delayed_links_converge_after_a_quiet_phase() {
    let r = run(&[
        "comms.loss=0.5",
        "comms.delay=5",
        "comms.jitter=2",
        "max_ticks=400",
        "faults=[{ kind = \"blind\", from = 80, to = 400 }]",
    ]);
    let m = r.messages();
    assert!(m.dropped_total() > 0 && m.repair_bytes > 0);
    assert_eq!(agents_equal_to_common(&r), 4, "every map equals the common map");
    let fused: Vec<u64> = r.finals.iter().flatten().map(|f| f.observations_fused).collect();
    assert_eq!(fused, vec![4 * 80; 4], "each agent holds all 320 observations, once");
}

/// Without repair, the same lossy run does not converge: the repair is what makes it.
#[test]
fn without_repair_lossy_links_do_not_converge() {
    let r = run(&[
        "comms.loss=0.5",
        "comms.delay=5",
        "max_ticks=200",
        "consensus.repair=false",
        "faults=[{ kind = \"blind\", from = 80, to = 200 }]",
    ]);
    assert_eq!(agents_equal_to_common(&r), 0);
}

/// Under loss, partitions and heal cycles, no agent's cell is ever more confident than the
/// centralised filter over the same observations; and once converged, 1,000 ticks of gossip
/// with sensing off leave every map unchanged (still equal to the common map).
#[test]
fn never_more_confident_than_the_centralised_filter_and_gossip_changes_nothing() {
    let r = run(&[
        "comms.loss=0.3",
        "comms.burst={ enter = 0.1, leave = 0.3, loss = 0.9 }",
        "max_ticks=1300",
        "faults=[{ kind = \"partition\", groups = [[0, 1], [2, 3]], from = 10, to = 40 }, { kind = \"partition\", groups = [[0], [1, 2, 3]], from = 60, to = 90 }, { kind = \"partition\", groups = [[0, 2], [1, 3]], from = 110, to = 140 }, { kind = \"blind\", from = 150, to = 1300 }]",
    ]);
    let central = r.common.reading_precision();
    assert_eq!(r.maps.len(), 4);
    for (a, maps) in &r.maps {
        for (i, (&p, &c)) in maps.precision.as_slice().iter().zip(central.as_slice()).enumerate() {
            assert!(p <= c, "agent {a} cell {i}: precision {p} above the centralised {c}");
        }
    }
    assert_eq!(
        agents_equal_to_common(&r),
        4,
        "converged, and 1,150 quiet ticks changed nothing"
    );
    let div = r
        .timeline
        .iter()
        .rev()
        .take(1000)
        .filter_map(|t| t.divergence)
        .fold(0.0f64, f64::max);
    assert!(div < 1e-6, "no divergence during the last 1,000 quiet ticks: {div}");
}

/// Where the history is exhausted, a conservative summary (covariance intersection) brings an
/// agent closer to the common map without ever making any cell more precise than the
/// centralised filter.
#[test]
fn summaries_cover_exhausted_history_conservatively() {
    let base = [
        "comms.loss=0.6",
        "comms.delay=5",
        "consensus.history=4",
        "max_ticks=300",
        "faults=[{ kind = \"blind\", from = 150, to = 300 }]",
    ];
    let with = run(&base);
    let mut off = base.to_vec();
    off.push("consensus.summary=false");
    let without = run(&off);
    // The runs diverge (beliefs steer the agents), so each is compared with its own common map.
    let closeness = |r: &RunRecord| -> f64 {
        let central = r.common.reading_precision();
        let mut total = 0.0;
        for (a, maps) in &r.maps {
            for (i, (&p, &c)) in maps.precision.as_slice().iter().zip(central.as_slice()).enumerate() {
                assert!(
                    p <= c * (1.0 + 1e-6),
                    "agent {a} cell {i}: precision {p} above the centralised {c}"
                );
                if c > 0.0 {
                    total += f64::from(p / c);
                }
            }
        }
        total / (r.maps.len() * central.len()) as f64
    };
    let (cw, co) = (closeness(&with), closeness(&without));
    assert!(
        cw > co + 0.01,
        "summaries bring maps closer to the common map: {cw:.3} vs {co:.3}"
    );
    assert!(with.messages().repair_bytes > without.messages().repair_bytes);
}
