//! Version vectors: their search and their records' check.

use super::*;
use crate::wire::digest::{records_check, records_valid, search};

proptest::proptest! {
    /// A version vector's search finds what a scan of its sorted pairs finds.
    ///
    /// It keeps its pairs in order; the search finds agents present and absent.
    #[test]
    fn version_vector_search_equals_a_scan(
        agents in proptest::collection::btree_set(0u32..600, 0..80),
        prefixes in proptest::collection::vec(proptest::num::u64::ANY, 80),
        probe in 0u32..620,
    ) {
        let pairs: Vec<(u32, u64)> = agents.iter().zip(&prefixes).map(|(&a, &p)| (a, p)).collect();
        let v = VersionVector::from_pairs(&pairs);
        proptest::prop_assert_eq!(v.iter().collect::<Vec<_>>(), pairs.clone());
        proptest::prop_assert_eq!(v.len(), pairs.len());
        for a in pairs.iter().map(|p| p.0).chain([probe]) {
            proptest::prop_assert_eq!(v.get(a), pairs.iter().find(|p| p.0 == a).map(|p| p.1));
        }
    }
}

proptest::proptest! {
    /// The record check accepts exactly the digests whose agents are in the team, increasing.
    ///
    /// The agents must be strictly increasing; the check's one pass finds what the search
    /// finds.
    #[test]
    fn digest_records_are_valid_exactly_when_in_the_team_and_increasing(
        agents in proptest::collection::vec(0u32..8, 0..8),
        n in 0u32..8,
    ) {
        let pairs: Vec<(u32, u64)> = agents.iter().enumerate().map(|(i, &a)| (a, 10 + i as u64)).collect();
        let plain = agents.iter().all(|&a| a < n) && agents.windows(2).all(|w| w[0] < w[1]);
        let v = VersionVector::from_pairs(&pairs);
        let bytes = v.records();
        proptest::prop_assert_eq!(records_valid(bytes, n), plain);
        // One pass finds what the search finds, whenever the records are valid.
        for agent in 0..9 {
            let (valid, prefix) = records_check(bytes, n, agent);
            proptest::prop_assert_eq!(valid, plain);
            if valid {
                proptest::prop_assert_eq!(prefix, search(bytes, agent));
            }
        }
    }
}
