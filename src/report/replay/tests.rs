//! Tests of the replay: what a run records, and files that are not this build's replay.

use std::sync::Arc;

use super::*;
use crate::config::Scenario;
use crate::wire::{DropCause, DropCounts};

/// A tasks-mode run of the default scenario with these `--set` overrides, with its replay (the
/// view's tests record theirs here too).
pub(crate) fn recorded(sets: &[&str]) -> (Arc<Scenario>, crate::runtime::RunRecord, Replay) {
    let sets: Vec<String> = sets.iter().map(|&s| s.into()).collect();
    let s = Arc::new(Scenario::default_with(&sets).expect("scenario"));
    let mut rec = Recorder::new(&s);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let record = rt
        .block_on(crate::runtime::tasks::run(s.clone(), &mut rec))
        .expect("run");
    (s, record, rec.finish())
}

/// A run's replay holds every tick with the world's positions and counts, and a snapshot at
/// every sample tick; written and read back, it is the same replay.
#[test]
fn a_recorded_run_has_every_tick_and_sample_and_reads_back_the_same() {
    let (s, record, replay) = recorded(&["max_ticks=45", "report.every=10", "runtime.stop=\"max_ticks\""]);
    let n = s.team_size();
    assert_eq!(replay.ticks.len() as u64, record.ticks);
    for (a, track) in record.trajectories.iter().enumerate() {
        let last = track.last().expect("a track");
        let at_end = replay.ticks.last().expect("a tick").pos[a];
        assert_eq!([last.x as u16, last.y as u16], at_end, "agent {a}'s last position");
    }
    let sent: u64 = replay
        .ticks
        .iter()
        .flat_map(|t| t.messages.iter().map(|m| u64::from(m[0])))
        .sum();
    assert_eq!(
        sent,
        record.timeline.last().expect("a row").sent,
        "sent deltas add up to the timeline's total"
    );
    let ticks: Vec<u64> = replay.snapshots.iter().map(|s| s.tick).collect();
    assert_eq!(ticks, vec![0, 10, 20, 30, 40]);
    let cells = s.config.world.width * s.config.world.height;
    for snap in &replay.snapshots {
        assert_eq!(snap.mean.len(), cells);
        assert!(!snap.agents.is_empty() && snap.agents.len() <= n);
        assert!(snap.responsible.iter().all(|&k| (k as usize) < s.kinds.len()));
    }
    assert_eq!(replay.header.targets.len(), s.config.world.targets);
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = write(dir.path(), &replay).expect("write");
    assert!(bytes > 0);
    assert_eq!(read(&dir.path().join(FILE)).expect("read"), replay);
}

/// Each tick's drops come by cause: a partition's only while it holds, the link's loss
/// throughout, each agent's causes adding up to its drops that tick, and no more than the
/// agents' final reports count.
#[test]
fn drops_are_recorded_per_tick_by_cause() {
    let (s, record, replay) = recorded(&[
        "max_ticks=40",
        "runtime.stop=\"max_ticks\"",
        "comms.loss=0.3",
        r#"faults=[{ kind = "partition", groups = [[0, 1], [2, 3]], from = 10, to = 20 }]"#,
    ]);
    let n = s.team_size();
    let mut total = DropCounts::default();
    for t in &replay.ticks {
        let mut per_agent = vec![0u64; n];
        for &(a, cause, count) in &t.dropped_by_cause {
            assert!(count > 0, "tick {}: a zero is not recorded", t.tick);
            per_agent[a as usize] += u64::from(count);
            total.add(cause, u64::from(count));
            if cause == DropCause::Partition {
                assert!((10..=20).contains(&t.tick), "a partition drop at tick {}", t.tick);
            }
        }
        let drops: Vec<u64> = t.messages.iter().map(|m| u64::from(m[2])).collect();
        assert_eq!(per_agent, drops, "tick {}: causes add up to each agent's drops", t.tick);
    }
    assert!(total.count(DropCause::Partition) > 0, "the partition dropped messages");
    assert!(total.count(DropCause::Loss) > 0, "the lossy link dropped messages");
    let mut finals = DropCounts::default();
    for f in record.finals.iter().flatten() {
        for (cause, k) in f.messages.dropped.iter() {
            finals.add(cause, k);
        }
    }
    for cause in DropCause::ALL {
        assert!(
            total.count(cause) <= finals.count(cause),
            "{cause:?}: at most the final count"
        );
    }
}

/// A file that is not a replay, a replay of another version, and damaged bytes are each one
/// clear error, never a panic.
#[test]
fn foreign_old_and_damaged_replays_are_refused_with_their_reason() {
    let (_, _, replay) = recorded(&["max_ticks=5"]);
    let good = to_bytes(&replay).expect("bytes");
    assert!(matches!(
        from_bytes(b"{\"json\": true}", "r"),
        Err(ReplayError::Foreign(_))
    ));
    assert!(matches!(from_bytes(b"", "r"), Err(ReplayError::Foreign(_))));
    let mut old = good.clone();
    old[8..10].copy_from_slice(&0u16.to_le_bytes());
    let e = from_bytes(&old, "r").expect_err("old version");
    assert!(matches!(e, ReplayError::Version { found: 0, .. }), "{e}");
    assert!(e.to_string().contains("version 0"), "{e}");
    for cut in [11, good.len() / 2, good.len() - 1] {
        assert!(
            matches!(from_bytes(&good[..cut], "r"), Err(ReplayError::Damaged(..))),
            "cut at {cut}"
        );
    }
    let mut longer = good.clone();
    longer.push(0);
    assert!(matches!(from_bytes(&longer, "r"), Err(ReplayError::Damaged(..))));
    // Decodes, but a position off the grid: refused, so the view never indexes out of range.
    let mut off = replay.clone();
    off.ticks[0].pos[0] = [u16::MAX, 0];
    assert!(matches!(
        from_bytes(&to_bytes(&off).expect("bytes"), "r"),
        Err(ReplayError::Damaged(..))
    ));
}

/// Unset, `report.replay` records small runs and not large ones; set, it is obeyed.
#[test]
fn replay_is_on_for_small_runs_off_for_large_and_as_set() {
    let s =
        |sets: &[&str]| Scenario::default_with(&sets.iter().map(|&x| x.into()).collect::<Vec<_>>()).expect("scenario");
    assert!(
        enabled(&s(&[])),
        "the default scenario: {} bytes",
        estimated_bytes(&s(&[]))
    );
    let big = s(&[
        "world.width=1024",
        "world.height=1024",
        "max_ticks=100000",
        "report.every=1",
    ]);
    assert!(!enabled(&big), "{} bytes", estimated_bytes(&big));
    assert!(enabled(&s(&[
        "world.width=1024",
        "world.height=1024",
        "max_ticks=100000",
        "report.every=1",
        "report.replay=true"
    ])));
    assert!(!enabled(&s(&["report.replay=false"])));
}
