use super::*;
use proptest::prelude::*;

fn set_of(pairs: &[(u32, u64)]) -> SeqSet {
    let mut s = SeqSet::new();
    for &(a, n) in pairs {
        s.insert(a, n);
    }
    s
}

proptest! {
    /// A `SeqSet` agrees with a plain set of pairs, over inserts and summary prefixes in any order.
    ///
    /// It agrees on what each insert returns, membership, size, prefixes, the version vector, and
    /// equality (two sets are equal exactly when their pairs are).
    #[test]
    fn seqset_is_the_set_of_its_pairs(
        a in proptest::collection::vec((0u32..6, proptest::prop_oneof![4 => 0u64..12, 1 => (u64::MAX - 3)..=u64::MAX]), 0..80),
        b in proptest::collection::vec((0u32..6, 0u64..12), 0..80),
    ) {
        let mut s = SeqSet::new();
        let mut model = BTreeSet::new();
        for (k, &(x, n)) in a.iter().enumerate() {
            if k % 9 == 8 && n < 100 {
                // Now and then a summary's prefix instead.
                s.insert_prefix(x, n / 2);
                model.extend((0..n / 2).map(|m| (x, m)));
            } else {
                prop_assert_eq!(s.insert(x, n), model.insert((x, n)));
            }
        }
        prop_assert_eq!(s.len(), model.len() as u64);
        prop_assert_eq!(s.is_empty(), model.is_empty());
        let mut vv = Vec::new();
        for x in 0..7u32 {
            let p = (0..).take_while(|&n| model.contains(&(x, n))).count() as u64;
            prop_assert_eq!(s.prefix(x), p);
            if p > 0 {
                vv.push((x, p));
            }
            for n in (0..13).chain((u64::MAX - 4)..=u64::MAX) {
                prop_assert_eq!(s.contains(x, n), model.contains(&(x, n)));
            }
        }
        prop_assert_eq!(s.version_vector(), vv);
        let sorted: Vec<(u32, u64)> = model.iter().cloned().collect();
        prop_assert_eq!(&s, &set_of(&sorted), "the same set, built in order, is equal");
        let other_model: BTreeSet<(u32, u64)> = b.iter().cloned().collect();
        prop_assert_eq!(s == set_of(&b), model == other_model);
    }

    /// Merge laws: idempotent, commutative, associative.
    ///
    /// Also, any order of insertion, with duplicates, gives the same set.
    #[test]
    fn seqset_is_a_crdt(
        a in proptest::collection::vec((0u32..4, 0u64..40), 0..60),
        b in proptest::collection::vec((0u32..4, 0u64..40), 0..60),
        c in proptest::collection::vec((0u32..4, 0u64..40), 0..60),
    ) {
        let (sa, sb, sc) = (set_of(&a), set_of(&b), set_of(&c));
        let mut aa = sa.clone();
        aa.merge(&sa);
        prop_assert_eq!(&aa, &sa);
        let mut ab = sa.clone();
        ab.merge(&sb);
        let mut ba = sb.clone();
        ba.merge(&sa);
        prop_assert_eq!(&ab, &ba);
        let mut ab_c = ab.clone();
        ab_c.merge(&sc);
        let mut bc = sb.clone();
        bc.merge(&sc);
        let mut a_bc = sa.clone();
        a_bc.merge(&bc);
        prop_assert_eq!(&ab_c, &a_bc);
        let mut rev: Vec<(u32, u64)> = a.iter().rev().cloned().collect();
        rev.extend(a.iter().cloned());
        prop_assert_eq!(set_of(&rev), sa.clone());
        for &(x, n) in &a {
            prop_assert!(sa.contains(x, n));
        }
    }
}

proptest! {
    /// Near the top of the number space, the set agrees with a model.
    ///
    /// There a run would end past `u64::MAX`. Inserts and summary prefixes in any order are checked
    /// against a model (a prefix count and a set of numbers), for what inserts return, membership,
    /// size, the prefix, and equality with the same set built another way.
    #[test]
    fn seqset_holds_the_top_numbers(
        ops in proptest::collection::vec((proptest::bool::weighted(0.2), 0u64..8), 0..40),
    ) {
        let top = |k: u64| u64::MAX - k;
        let mut s = SeqSet::new();
        let mut below: u128 = 0;
        let mut model = BTreeSet::new();
        for &(is_prefix, k) in &ops {
            if is_prefix {
                s.insert_prefix(0, top(k));
                below = below.max(u128::from(top(k)));
            } else {
                let fresh = u128::from(top(k)) >= below && !model.contains(&top(k));
                prop_assert_eq!(s.insert(0, top(k)), fresh);
                model.insert(top(k));
            }
        }
        let held = |n: u64| u128::from(n) < below || model.contains(&n);
        for k in 0..10 {
            prop_assert_eq!(s.contains(0, top(k)), held(top(k)));
        }
        let extra = model.iter().filter(|&&n| u128::from(n) >= below).count() as u128;
        prop_assert_eq!(u128::from(s.len()), (below + extra).min(u128::from(u64::MAX)));
        let mut p = below;
        while p <= u128::from(u64::MAX) && model.contains(&(p as u64)) {
            p += 1;
        }
        prop_assert_eq!(u128::from(s.prefix(0)), p.min(u128::from(u64::MAX)));
        let mut t = SeqSet::new();
        t.insert_prefix(0, below.min(u128::from(u64::MAX)) as u64);
        for &n in model.iter().rev() {
            t.insert(0, n);
        }
        prop_assert_eq!(&s, &t);
    }
}

/// The largest `u64`, and a prefix that covers all but it, are held without overflow.
///
/// Numbers come from peers, so any `u64` is one.
#[test]
fn the_largest_numbers_are_held_without_overflow() {
    let mut s = SeqSet::new();
    assert!(s.insert(2, u64::MAX));
    assert!(s.insert(2, u64::MAX - 1));
    assert!(!s.insert(2, u64::MAX));
    assert!(s.contains(2, u64::MAX - 1) && !s.contains(2, u64::MAX - 2));
    assert_eq!((s.len(), s.prefix(2)), (2, 0));
    s.insert_prefix(2, u64::MAX);
    assert_eq!(s.prefix(2), u64::MAX, "all numbers, saturated");
    assert_eq!(s.len(), u64::MAX);
    assert!(!s.insert(2, u64::MAX) && !s.insert(2, 0));
    let mut t = SeqSet::new();
    t.insert_prefix(2, u64::MAX - 1);
    assert!(t.insert(2, u64::MAX - 1) && t.insert(2, u64::MAX));
    assert_eq!(t.version_vector(), vec![(2, u64::MAX)]);
}

#[test]
fn prefix_advances_over_contiguous_numbers() {
    let mut s = SeqSet::new();
    assert!(s.insert(1, 2));
    assert_eq!(s.prefix(1), 0);
    assert!(s.insert(1, 0));
    assert!(s.insert(1, 1));
    assert_eq!(s.prefix(1), 3);
    assert!(!s.insert(1, 1), "a duplicate is refused");
    assert_eq!(s.version_vector(), vec![(1, 3)]);
    assert_eq!(s.len(), 3);
}
