//! Drop causes, drop counts, and the learned weights a final report carries.

use super::*;
use crate::policy::Learned;

/// A learned-weights report is usable only when bounded and finite.
#[test]
fn learned_reports_must_be_bounded_and_finite() {
    let ok = Learned {
        weights: vec![0.5; 13],
        reward: 1.0,
        updates: 3,
    };
    assert!(ok.is_valid());
    let long = Learned {
        weights: vec![0.0; crate::policy::MAX_WEIGHTS + 1],
        ..ok.clone()
    };
    assert!(!long.is_valid());
    let nan = Learned {
        weights: vec![f64::NAN],
        ..ok.clone()
    };
    assert!(!nan.is_valid());
    let inf = Learned {
        reward: f64::INFINITY,
        ..ok
    };
    assert!(!inf.is_valid());
}

#[test]
fn causes_are_listed_once_in_order() {
    for (i, c) in DropCause::ALL.iter().enumerate() {
        assert_eq!(c.index(), i, "{c:?}");
    }
    assert!(DropCause::ALL.windows(2).all(|w| w[0] < w[1]));
}

/// Counts from a peer near `u64::MAX` saturate when totalled or added, never overflow.
#[test]
fn counts_from_a_peer_saturate() {
    let mut d = DropCounts::default();
    d.add(DropCause::Loss, u64::MAX);
    d.add(DropCause::Range, 5);
    assert_eq!(d.total(), u64::MAX);
    let huge = MessageCounters {
        sent: u64::MAX,
        fused: u64::MAX - 1,
        dropped: d,
        ..MessageCounters::default()
    };
    let mut sum = huge.clone();
    sum.add(&huge);
    assert_eq!((sum.sent, sum.fused, sum.dropped_total()), (u64::MAX, u64::MAX, u64::MAX));
    assert_eq!(sum.dropped.count(DropCause::Range), 10);
}

proptest::proptest! {
    /// Drop counts behave as the map of causes to non-zero counts they stand for.
    ///
    /// They read, add and serialise (JSON and bincode) as that map does.
    #[test]
    fn drop_counts_behave_as_a_map_of_causes(adds in proptest::collection::vec((0usize..15, 0u64..1000), 0..40)) {
        let mut counts = DropCounts::default();
        let mut map = std::collections::BTreeMap::<DropCause, u64>::new();
        for &(i, n) in &adds {
            let c = DropCause::ALL[i];
            counts.add(c, n);
            if n > 0 {
                *map.entry(c).or_insert(0) += n;
            }
        }
        proptest::prop_assert_eq!(counts.to_map(), map.clone());
        proptest::prop_assert_eq!(counts.total(), map.values().sum::<u64>());
        for c in DropCause::ALL {
            proptest::prop_assert_eq!(counts.get(&c), map.get(&c));
        }
        let json = serde_json::to_string(&counts).map_err(fail)?;
        proptest::prop_assert_eq!(&json, &serde_json::to_string(&map).map_err(fail)?);
        let back: DropCounts = serde_json::from_str(&json).map_err(fail)?;
        proptest::prop_assert_eq!(&back, &counts);
        let bytes = bincode::serde::encode_to_vec(&counts, config()).map_err(fail)?;
        proptest::prop_assert_eq!(&bytes, &bincode::serde::encode_to_vec(&map, config()).map_err(fail)?);
        let (back, _): (DropCounts, usize) = bincode::serde::decode_from_slice(&bytes, config()).map_err(fail)?;
        proptest::prop_assert_eq!(back, counts);
    }
}
