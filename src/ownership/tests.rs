use super::auction::{key, valid_bid, Stream};
use super::*;
use crate::grid::Grid;
use proptest::prelude::*;

fn bv(agent: u32, kind: u16, tick: u64, bids: &[(u32, f32)]) -> BidVector {
    BidVector {
        agent,
        kind,
        tick,
        bids: bids.to_vec(),
    }
}

fn params(bundle: usize, ttl: u64) -> OwnershipParams {
    OwnershipParams {
        bundle,
        ttl,
        ..OwnershipParams::default()
    }
}

/// The literal definition: rescan every remaining eligible bid for the maximum, award, repeat.
fn naive_greedy(bids: &[BidVector], capacity: usize) -> Assignment {
    let mut owner = BTreeMap::new();
    let mut load: BTreeMap<u32, usize> = BTreeMap::new();
    loop {
        let mut best: Option<(f32, u32, u32)> = None;
        for v in bids {
            if load.get(&v.agent).copied().unwrap_or(0) >= capacity {
                continue;
            }
            for &(t, b) in &v.bids {
                if !valid_bid(b) || owner.contains_key(&t) {
                    continue;
                }
                let better = match best {
                    None => true,
                    Some((bb, ba, bt)) => b.total_cmp(&bb).then(ba.cmp(&v.agent)).then(bt.cmp(&t)).is_gt(),
                };
                if better {
                    best = Some((b, v.agent, t));
                }
            }
        }
        match best {
            None => break,
            Some((_, a, t)) => {
                owner.insert(t, a);
                *load.entry(a).or_default() += 1;
            }
        }
    }
    Assignment { owner }
}

fn bid_value() -> impl Strategy<Value = f32> {
    // Small integers force ties; the continuous range the general case.
    prop_oneof![(0u8..4).prop_map(f32::from), 0.0f32..100.0]
}

/// 2–12 agents with distinct, non-dense ids, each bidding on a random subset of 1–64 tiles.
fn bid_sets() -> impl Strategy<Value = Vec<BidVector>> {
    (prop::collection::btree_set(0u32..1000, 2..=12), 1u32..=64).prop_flat_map(|(agents, ntiles)| {
        let agents: Vec<u32> = agents.into_iter().collect();
        let n = agents.len();
        prop::collection::vec(
            prop::collection::btree_map(0..ntiles, bid_value(), 0..=ntiles as usize),
            n,
        )
        .prop_map(move |maps| {
            agents
                .iter()
                .zip(maps)
                .map(|(&a, m)| BidVector {
                    agent: a,
                    kind: 0,
                    tick: 1,
                    bids: m.into_iter().collect(),
                })
                .collect()
        })
    })
}

/// A `tw × th` tile grid of `tile`-cell tiles with kinds `kinds(tx, ty)`.
///
/// Every kind's rate is `rate(x, y)`.
fn map(
    tw: usize,
    th: usize,
    tile: usize,
    nk: usize,
    kinds: impl Fn(usize, usize) -> u8,
    rate: impl Fn(usize, usize) -> f32,
) -> ResponsibleMap {
    let tiles = Grid::from_fn(tw, th, &kinds);
    ResponsibleMap {
        cells: Grid::from_fn(tw * tile, th * tile, |x, y| kinds(x / tile, y / tile)),
        tiles,
        tile,
        rates: (0..nk).map(|_| Grid::from_fn(tw * tile, th * tile, &rate)).collect(),
    }
}

// --- the auction ---------------------------------------------------------------------------

#[test]
fn greedy_hand_computed_three_agents_four_tiles() {
    let bids = vec![
        bv(0, 0, 1, &[(0, 10.0), (1, 9.0), (2, 8.0), (3, 1.0)]),
        bv(1, 0, 1, &[(0, 10.0), (1, 3.0), (2, 2.0), (3, 5.0)]),
        bv(2, 0, 1, &[(0, 1.0), (1, 1.0), (2, 7.0), (3, 4.0)]),
    ];
    assert_eq!(bundle_capacity(&bids, 0), 2); // ceil(4 / 3)
                                              // (10, a0, t0) wins the tie with (10, a1, t0); (9, a0, t1) fills a0; (8, a0, t2) is
                                              // skipped (a0 full); (7, a2, t2); (5, a1, t3) beats (4, a2, t3).
    let a = sequential_greedy(&bids, 2);
    let want: BTreeMap<u32, u32> = [(0, 0), (1, 0), (2, 2), (3, 1)].into_iter().collect();
    assert_eq!(a.owner, want);
    assert_eq!(a.tiles_of(0), vec![0, 1]);
    assert_eq!(a.owner_of(3), Some(1));
    assert_eq!(a.claims(), vec![(0, vec![0, 1]), (1, vec![3]), (2, vec![2])]);
    // Capacity 1: a0 takes t0, a2 takes t2, a1 takes t3; everyone is then full, so t1 stays
    // unassigned.
    let a1 = sequential_greedy(&bids, 1);
    let want1: BTreeMap<u32, u32> = [(0, 0), (2, 2), (3, 1)].into_iter().collect();
    assert_eq!(a1.owner, want1);
}

#[test]
fn greedy_ties_go_to_lower_agent_id_then_lower_tile() {
    // Vectors deliberately out of agent order.
    let bids = vec![
        bv(9, 0, 1, &[(4, 5.0)]),
        bv(3, 0, 1, &[(4, 5.0)]),
        bv(7, 0, 1, &[(4, 5.0)]),
    ];
    assert_eq!(sequential_greedy(&bids, 1).owner_of(4), Some(3));
    // One agent, two equal bids, room for one: the lower tile index.
    let one = vec![bv(1, 0, 1, &[(2, 1.0), (6, 1.0)])];
    assert_eq!(sequential_greedy(&one, 1).tiles_of(1), vec![2]);
    // A higher bid beats a lower id.
    let higher = vec![bv(0, 0, 1, &[(0, 1.0)]), bv(5, 0, 1, &[(0, 1.5)])];
    assert_eq!(sequential_greedy(&higher, 1).owner_of(0), Some(5));
}

#[test]
fn invalid_bids_are_ignored() {
    let bids = vec![
        bv(0, 0, 1, &[(0, f32::NAN), (1, -1.0), (2, f32::INFINITY)]),
        bv(1, 0, 1, &[(0, 0.5), (1, 0.0), (2, -0.0)]),
    ];
    let a = sequential_greedy(&bids, 4);
    assert_eq!(a.tiles_of(0), Vec::<u32>::new());
    assert_eq!(a.tiles_of(1), vec![0, 1, 2]);
    assert_eq!(bundle_capacity(&bids, 0), 3); // one valid bidder, three tiles
}

#[test]
fn capacity_zero_or_no_bids_assigns_nothing() {
    let bids = vec![bv(0, 0, 1, &[(0, 1.0)])];
    assert!(sequential_greedy(&bids, 0).is_empty());
    assert!(sequential_greedy(&[], 3).is_empty());
    assert_eq!(bundle_capacity(&[], 0), 0);
    assert_eq!(bundle_capacity(&bids, 5), 5);
}

#[test]
fn sort_key_order_is_total_cmp_order() {
    let vals = [0.0f32, -0.0, 1e-40, 1e-3, 0.5, 1.0, 2.0, 1e30, f32::MAX];
    let norm = |v: f32| if v == 0.0 { 0.0 } else { v }; // −0 and +0 are the same bid
    for &x in &vals {
        for &y in &vals {
            // Ascending key order is descending bid order.
            assert_eq!(key(x, 0).cmp(&key(y, 0)), norm(y).total_cmp(&norm(x)), "{x} vs {y}");
        }
    }
    assert!(key(1.0, 3) < key(1.0, 4), "then lower tile");
    assert!(key(2.0, u32::MAX) < key(1.0, 0), "bid first");
}

#[test]
fn stream_yields_keys_in_ascending_order() {
    let mut keys: Vec<u64> = (0..257u64)
        .map(|i| i.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 50)
        .collect();
    let mut want = keys.clone();
    want.sort_unstable();
    let mut st = Stream {
        pos: 0,
        sorted: 0,
        end: keys.len(),
        chunk: 3,
        agent: 0,
    };
    let mut got = Vec::new();
    while let Some(k) = st.peek(&mut keys) {
        got.push(k);
        st.pos += 1;
    }
    assert_eq!(got, want);
}

#[test]
fn an_agent_split_over_two_vectors_shares_one_bundle() {
    let bids = vec![
        bv(1, 0, 1, &[(0, 5.0)]),
        bv(2, 0, 1, &[(0, 1.0), (1, 1.0)]),
        bv(1, 0, 1, &[(1, 4.0)]),
    ];
    let a = sequential_greedy(&bids, 1);
    assert_eq!(a, naive_greedy(&bids, 1));
    assert_eq!((a.owner_of(0), a.owner_of(1)), (Some(1), Some(2)));
}

proptest! {
    #[test]
    fn greedy_matches_naive_reference(bids in bid_sets(), cap in 1usize..6) {
        let naive = naive_greedy(&bids, cap);
        prop_assert_eq!(&sequential_greedy(&bids, cap), &naive);
        // Also with the automatic capacity, and with the buffers reused.
        let mut scratch = Scratch::default();
        let auto = bundle_capacity(&bids, 0);
        prop_assert_eq!(&greedy(bids.iter(), 0, &mut scratch), &naive_greedy(&bids, auto));
        prop_assert_eq!(&greedy(bids.iter(), cap, &mut scratch), &naive);
        // Tile indices too large for the dense slot table take the sparse path.
        let mut sparse = bids.clone();
        for v in &mut sparse {
            v.bids.iter_mut().for_each(|b| b.0 = b.0 * 100_003 + 7);
        }
        let spread = |a: &Assignment| Assignment {
            owner: a.owner.iter().map(|(&t, &o)| (t * 100_003 + 7, o)).collect(),
        };
        prop_assert_eq!(sequential_greedy(&sparse, cap), spread(&naive));
    }

    #[test]
    fn greedy_respects_capacity(bids in bid_sets(), cap in 1usize..6) {
        let a = sequential_greedy(&bids, cap);
        for (agent, tiles) in a.bundles() {
            prop_assert!(tiles.len() <= cap, "agent {} owns {} > {}", agent, tiles.len(), cap);
        }
        // Every award is to a bidder of that tile.
        for (&t, &agent) in &a.owner {
            let v = bids.iter().find(|v| v.agent == agent).unwrap();
            prop_assert!(v.bids.iter().any(|b| b.0 == t));
        }
    }

    #[test]
    fn greedy_assigns_every_bid_tile_when_capacity_suffices(
        bids in bid_sets(),
        n in 1usize..12,
        ntiles in 1u32..64,
        seed in any::<u64>(),
    ) {
        // Sparse bids, capacity ≥ the number of tiles: every tile with a bid is assigned.
        let bid_tiles: BTreeSet<u32> = bids.iter().flat_map(|v| v.bids.iter().map(|b| b.0)).collect();
        let a = sequential_greedy(&bids, bid_tiles.len().max(1));
        prop_assert_eq!(a.owner.keys().copied().collect::<BTreeSet<_>>(), bid_tiles);
        // Everyone bids on every tile and total capacity ≥ tiles (the automatic capacity):
        // every tile is assigned.
        let full: Vec<BidVector> = (0..n as u32)
            .map(|a| BidVector {
                agent: a,
                kind: 0,
                tick: 0,
                bids: (0..ntiles).map(|t| (t, ((seed ^ u64::from(a * 64 + t)).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as f32)).collect(),
            })
            .collect();
        let cap = bundle_capacity(&full, 0);
        prop_assert!(cap * n >= ntiles as usize);
        prop_assert_eq!(sequential_greedy(&full, cap).len(), ntiles as usize);
    }

    #[test]
    fn lossless_sharing_every_agent_matches_central_greedy(bids in bid_sets(), bundle in 0usize..4) {
        let p = params(bundle, 30);
        let central = sequential_greedy(&bids, bundle_capacity(&bids, bundle));
        let mut claims = Vec::new();
        for mine in &bids {
            let mut o = Ownership::new(mine.agent, 0, p.clone());
            o.set_own(mine.clone());
            for peer in &bids {
                o.observe(peer, 1);
            }
            prop_assert_eq!(o.live_peers().len(), bids.len() - 1);
            prop_assert_eq!(o.assign(), &central);
            claims.push((mine.agent, o.owned_tiles()));
        }
        prop_assert_eq!(conflicts(&claims), 0);
        let live: BTreeSet<u32> = bids.iter().map(|v| v.agent).collect();
        let assigned: Vec<u32> = central.owner.keys().copied().collect();
        prop_assert_eq!(orphans(&assigned, &claims, &live), 0);
        let union: usize = claims.iter().map(|c| c.1.len()).sum();
        prop_assert_eq!(union, central.len());
    }

    #[test]
    fn same_inputs_in_any_observation_order_give_the_same_assignment(
        (bids, order_a, order_b) in bid_sets().prop_flat_map(|bids| {
            // Every peer's vector is delivered three times (an older one, the current one, a
            // same-tick rival with other content) among duplicates, in two random orders.
            let mut deliveries = Vec::new();
            for v in &bids[1..] {
                let mut old = v.clone();
                old.tick = 0;
                old.bids.push((999, 50.0));
                let mut rival = v.clone();
                rival.bids.retain(|b| b.0 % 2 == 0);
                deliveries.extend([old, v.clone(), rival, v.clone()]);
            }
            let a = Just(deliveries.clone()).prop_shuffle();
            let b = Just(deliveries).prop_shuffle();
            (Just(bids), a, b)
        }),
    ) {
        let run = |order: &[BidVector]| {
            let mut o = Ownership::new(bids[0].agent, 0, params(0, 30));
            o.set_own(bids[0].clone());
            for v in order {
                o.observe(v, 1);
            }
            o.assign().clone()
        };
        prop_assert_eq!(run(&order_a), run(&order_b));
    }
}

// --- negotiation state ---------------------------------------------------------------------

#[test]
fn silent_peer_expires_and_its_tiles_go_to_survivors() {
    let mut o = Ownership::new(1, 0, params(0, 10));
    o.set_tiles_width(2);
    o.set_own(bv(1, 0, 0, &[(0, 9.0), (1, 8.0), (2, 1.0), (3, 1.0)]));
    o.observe(&bv(2, 0, 0, &[(0, 1.0), (1, 1.0), (2, 2.0), (3, 2.0)]), 0);
    o.observe(&bv(3, 0, 0, &[(2, 9.0), (3, 9.0)]), 0);
    let before = o.assign().clone();
    assert_eq!(before.tiles_of(3), vec![2, 3]);
    assert_eq!(before.tiles_of(1), vec![0, 1]);
    assert_eq!(o.owned(), vec![Pos::new(0, 0), Pos::new(1, 0)]);

    // Peer 2 keeps talking, peer 3 falls silent.
    o.set_own(bv(1, 0, 15, &[(0, 9.0), (1, 8.0), (2, 1.0), (3, 1.0)]));
    assert!(o.observe(&bv(2, 0, 15, &[(0, 1.0), (1, 1.0), (2, 2.0), (3, 2.0)]), 15));
    assert_eq!(o.expire(15), vec![3]);
    assert_eq!(o.live_peers(), vec![2]);
    let after = o.assign().clone();
    assert_eq!(after.tiles_of(3), Vec::<u32>::new());
    assert_eq!(after.tiles_of(2), vec![2, 3]);
    assert_eq!(after.tiles_of(1), vec![0, 1]);
    let live: BTreeSet<u32> = [1, 2].into_iter().collect();
    assert_eq!(orphans(&[0, 1, 2, 3], &after.claims(), &live), 0);
}

#[test]
fn peer_heard_within_ttl_is_kept() {
    let mut o = Ownership::new(1, 0, params(0, 10));
    o.set_own(bv(1, 0, 5, &[(0, 1.0)]));
    assert!(o.observe(&bv(2, 0, 5, &[(1, 1.0)]), 5));
    assert_eq!(o.expire(15), Vec::<u32>::new()); // age 10 = ttl: kept
    assert_eq!(o.live_peers(), vec![2]);
    assert_eq!(o.assign().owner_of(1), Some(2));
    assert_eq!(o.expire(16), vec![2]); // age 11 > ttl: dropped
    assert!(o.live_peers().is_empty());
    assert_eq!(o.assign().owner_of(1), None);
    // A late delivery of that old vector does not resurrect the peer.
    assert!(!o.observe(&bv(2, 0, 5, &[(1, 1.0)]), 16));
    assert!(o.live_peers().is_empty());
}

#[test]
fn observe_keeps_only_newer_vectors() {
    let mut o = Ownership::new(1, 0, params(0, 100));
    assert!(o.observe(&bv(2, 0, 7, &[(0, 1.0)]), 7));
    assert!(!o.observe(&bv(2, 0, 3, &[(0, 9.0)]), 8)); // older
    assert!(!o.observe(&bv(2, 0, 7, &[(0, 1.0)]), 8)); // duplicate
    assert_eq!(o.assign().owner_of(0), Some(2));
    assert!(o.observe(&bv(2, 0, 8, &[(1, 1.0)]), 8)); // newer replaces: tile 0 is given up
    assert_eq!(o.assign().owner_of(0), None);
    assert_eq!(o.assign().owner_of(1), Some(2));
    assert!(!o.observe(&bv(1, 0, 9, &[(5, 1.0)]), 9)); // own id echoed
}

#[test]
fn bids_of_another_kind_are_ignored() {
    let mut o = Ownership::new(1, 0, params(0, 30));
    o.set_own(bv(1, 0, 1, &[(0, 1.0), (1, 1.0)]));
    assert!(!o.observe(&bv(2, 1, 1, &[(0, 100.0), (1, 100.0)]), 1));
    assert!(o.live_peers().is_empty());
    let a = o.assign();
    assert_eq!(a.tiles_of(1), vec![0, 1]);
    assert_eq!(a.tiles_of(2), Vec::<u32>::new());
}

// --- bids ----------------------------------------------------------------------------------

#[test]
fn compute_bids_only_on_tiles_of_the_agents_kind() {
    // 4 × 3 tiles of 2 × 2 cells, kinds in a checkerboard.
    let m = map(4, 3, 2, 2, |x, y| ((x + y) % 2) as u8, |_, _| 1.0);
    for kind in 0..2 {
        let v = compute_bids(7, kind, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 3);
        assert_eq!((v.agent, v.kind, v.tick), (7, kind as u16, 3));
        let tiles: Vec<u32> = v.bids.iter().map(|b| b.0).collect();
        assert_eq!(tiles, tiles_of_kind(&m, kind));
        assert_eq!(tiles.len(), 6);
        for t in tiles {
            assert_eq!(m.tile_kind(tile_pos(t, 4)), kind);
        }
        assert!(v.bids.iter().all(|b| valid_bid(b.1)));
    }
    assert!(
        compute_bids(7, 5, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 3)
            .bids
            .is_empty()
    );
}

#[test]
fn compute_bids_prefers_the_nearer_tile_of_equal_value() {
    let m = map(4, 1, 2, 1, |_, _| 0, |_, _| 1.0);
    let p = OwnershipParams {
        horizon: 2.0,
        ..OwnershipParams::default()
    };
    let v = compute_bids(0, 0, Pos::new(0, 0), 1, &m, &p, 0);
    // Value 4 (four cells at rate 1); tile 1's centre cell (2, 0) is 2 ticks away at speed 1:
    // 4 / (1 + 2 / 2) = 2.
    assert_eq!(v.bids[0], (0, 4.0));
    assert_eq!(v.bids[1], (1, 2.0));
    for w in v.bids.windows(2) {
        assert!(w[0].1 > w[1].1, "{:?}", v.bids);
    }
    // Faster agents discount distance less.
    let fast = compute_bids(0, 0, Pos::new(0, 0), 2, &m, &p, 0);
    assert!(fast.bids[3].1 > v.bids[3].1);
    // From the far end the order reverses.
    let far = compute_bids(0, 0, Pos::new(7, 0), 1, &m, &p, 0);
    assert!(far.bids[3].1 > far.bids[0].1);
}

#[test]
fn compute_bids_keeps_at_most_max_bids_best_first() {
    let m = map(8, 8, 2, 1, |_, _| 0, |x, _| x as f32);
    let p = OwnershipParams {
        max_bids: 5,
        ..OwnershipParams::default()
    };
    let v = compute_bids(0, 0, Pos::new(15, 0), 1, &m, &p, 0);
    assert_eq!(v.bids.len(), 5);
    assert!(v.bids.windows(2).all(|w| w[0].0 < w[1].0), "sorted by tile index");
    let all = compute_bids(0, 0, Pos::new(15, 0), 1, &m, &OwnershipParams::default(), 0);
    assert_eq!(all.bids.len(), 64);
    let mut best = all.bids.clone();
    best.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut top: Vec<(u32, f32)> = best[..5].to_vec();
    top.sort_by_key(|b| b.0);
    assert_eq!(v.bids, top);
}

#[test]
fn ownership_bid_feeds_the_assignment() {
    let m = map(2, 2, 4, 1, |_, _| 0, |_, _| 1.0);
    let mut o = Ownership::new(3, 0, OwnershipParams::default());
    let v = o.bid(Pos::new(7, 7), 1, &m, 4).clone();
    assert_eq!(v.bids.len(), 4);
    o.observe(
        &compute_bids(4, 0, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 4),
        4,
    );
    o.assign();
    // Capacity ceil(4 / 2) = 2, tile centres (1, 1), (5, 1), (1, 5), (5, 5), value 16 each.
    // Agent 4 at (0, 0) wins tile 0 (distance 1), agent 3 at (7, 7) tile 3 (distance 2);
    // agent 4 bids 16 / 1.1 on tiles 1 and 2 against agent 3's 16 / 1.12, takes tile 1 and
    // is full; agent 3 gets tile 2.
    assert_eq!(o.owned(), vec![Pos::new(0, 1), Pos::new(1, 1)]);
    assert_eq!(o.assignment().tiles_of(4), vec![0, 1]);
}

// --- metrics, parameters, encoding ---------------------------------------------------------

#[test]
fn conflicts_and_orphans_count_tiles() {
    let claims = vec![(1, vec![0, 1, 2]), (2, vec![2, 3]), (3, vec![3, 2]), (4, vec![5])];
    assert_eq!(conflicts(&claims), 2); // tiles 2 and 3
    assert_eq!(conflicts(&[(1, vec![0, 0]), (1, vec![0])]), 0); // one agent twice is no conflict
    let live: BTreeSet<u32> = [1, 2].into_iter().collect();
    // Tiles 0..=6; live owners cover 0, 1, 2, 3; 4 nobody, 5 a dead agent, 6 nobody.
    assert_eq!(orphans(&[0, 1, 2, 3, 4, 5, 6, 6], &claims, &live), 3);
}

#[test]
fn params_defaults_validation_and_serde() {
    let p: OwnershipParams = toml::from_str("").unwrap();
    assert_eq!(p, OwnershipParams::default());
    assert!(p.validate().is_ok());
    assert!(toml::from_str::<OwnershipParams>("tll = 3").is_err());
    let bad = OwnershipParams { ttl: 0, ..p.clone() };
    assert_eq!(bad.validate().unwrap_err().path, "ownership.ttl");
    let bad = OwnershipParams {
        horizon: f64::NAN,
        ..p.clone()
    };
    assert_eq!(bad.validate().unwrap_err().path, "ownership.horizon");
    let bad = OwnershipParams { max_bids: 0, ..p };
    assert_eq!(bad.validate().unwrap_err().path, "ownership.max_bids");
}

#[test]
fn bid_vector_round_trips() {
    let v = bv(3, 1, 42, &[(0, 0.5), (7, 3.25)]);
    let json = serde_json::to_string(&v).unwrap();
    assert_eq!(serde_json::from_str::<BidVector>(&json).unwrap(), v);
    let cfg = bincode::config::standard();
    let bytes = bincode::serde::encode_to_vec(&v, cfg).unwrap();
    let (back, _): (BidVector, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!(back, v);
}

/// Timing check, meaningful in release: `cargo test --release --lib ownership -- --ignored`.
#[test]
#[ignore]
fn assign_16_agents_1024_tiles_is_cheap() {
    let hash = |a: u32, t: u32| ((u64::from(a * 1024 + t)).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as f32;
    let m = map(32, 32, 4, 1, |_, _| 0, |x, y| 1.0 + ((x * 7 + y * 13) % 5) as f32);
    let p = OwnershipParams {
        max_bids: 1024,
        ..OwnershipParams::default()
    };
    type Case<'a> = (&'a str, Box<dyn Fn(u32) -> BidVector + 'a>);
    let cases: [Case; 3] = [
        (
            "independent random bids",
            Box::new(|a| BidVector {
                agent: a,
                kind: 0,
                tick: 1,
                bids: (0..1024u32).map(|t| (t, hash(a, t))).collect(),
            }),
        ),
        (
            "identical bids (everyone wants the same tiles)",
            Box::new(|a| BidVector {
                agent: a,
                kind: 0,
                tick: 1,
                bids: (0..1024u32).map(|t| (t, hash(0, t))).collect(),
            }),
        ),
        (
            "compute_bids, agents on a 4 x 4 lattice",
            Box::new(|a| {
                let pos = Pos::new((a % 4 * 32 + 16) as i32, (a / 4 * 32 + 16) as i32);
                compute_bids(a, 0, pos, 1, &m, &p, 1)
            }),
        ),
    ];
    for (name, vec_of) in &cases {
        let mut o = Ownership::new(0, 0, p.clone());
        o.set_own(vec_of(0));
        for a in 1..16 {
            o.observe(&vec_of(a), 1);
        }
        assert_eq!(o.assign().len(), 1024);
        // The fastest of many runs, to see through other load on the machine.
        let per = (0..200)
            .map(|_| {
                let t0 = std::time::Instant::now();
                std::hint::black_box(o.assign());
                t0.elapsed()
            })
            .min()
            .unwrap();
        eprintln!("assign, 16 agents x 1024 tiles, {name}: {per:?} (fastest of 200)");
        if !cfg!(debug_assertions) {
            assert!(per < std::time::Duration::from_millis(1), "{per:?}");
        }
    }
}
