use super::metrics::{ClaimTracker, DuplicateTracker};
use super::*;
use crate::grid::{Grid, Rect};
use proptest::prelude::*;

fn cs(agent: u32, tick: u64, tiles: &[(u32, f32)]) -> Claims {
    Claims {
        agent,
        kind: 0,
        tick,
        tiles: tiles.to_vec(),
    }
}

fn params() -> OwnershipParams {
    OwnershipParams::default()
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

// --- the claim table: a join-semilattice --------------------------------------------------

fn bid_value() -> impl Strategy<Value = f32> {
    // Small integers force ties; the continuous range the general case.
    prop_oneof![(0u8..4).prop_map(f32::from), 0.0f32..100.0]
}

/// Claim sets of agents 0..4 at ticks 0..4 (several versions of one agent among them), on
/// tiles 0..8, sorted by tile as on the wire.
fn claim_sets() -> impl Strategy<Value = Vec<Claims>> {
    prop::collection::vec(
        (0u32..4, 0u64..4, prop::collection::btree_map(0u32..8, bid_value(), 0..5)),
        0..10,
    )
    .prop_map(|v| {
        v.into_iter()
            .map(|(a, t, m)| cs(a, t, &m.into_iter().collect::<Vec<_>>()))
            .collect()
    })
}

fn table_of(sets: &[Claims]) -> ClaimTable {
    let mut t = ClaimTable::default();
    for c in sets {
        t.join(c);
    }
    t
}

/// The definition of the owner of a tile: among the latest set of every agent (greatest tick,
/// then greatest content), the claim with the highest bid, then the lowest agent id.
fn owners_by_definition(sets: &[Claims]) -> BTreeMap<u32, (u32, f32)> {
    let latest = table_of(sets);
    let mut out = BTreeMap::new();
    for t in 0..8u32 {
        let mut best: Option<(u32, f32)> = None;
        for c in latest.sets() {
            for &(tile, b) in &c.tiles {
                if tile == t && best.is_none_or(|x| b > x.1 || (b == x.1 && c.agent < x.0)) {
                    best = Some((c.agent, b));
                }
            }
        }
        if let Some(b) = best {
            out.insert(t, b);
        }
    }
    out
}

proptest! {
    #[test]
    fn merge_is_idempotent_commutative_and_associative(a in claim_sets(), b in claim_sets(), c in claim_sets()) {
        let (ta, tb, tc) = (table_of(&a), table_of(&b), table_of(&c));
        let mut aa = ta.clone();
        aa.merge(&ta);
        prop_assert_eq!(&aa, &ta);
        let mut ab = ta.clone();
        ab.merge(&tb);
        let mut ba = tb.clone();
        ba.merge(&ta);
        prop_assert_eq!(&ab, &ba);
        let mut ab_c = ab.clone();
        ab_c.merge(&tc);
        let mut bc = tb.clone();
        bc.merge(&tc);
        let mut a_bc = ta.clone();
        a_bc.merge(&bc);
        prop_assert_eq!(ab_c, a_bc);
    }

    #[test]
    fn the_best_bid_wins_whatever_the_order_and_repetition(sets in claim_sets(), seed in any::<u64>()) {
        let want = owners_by_definition(&sets);
        // Deliver in a shuffled order, some sets twice.
        let mut order: Vec<Claims> = sets.iter().chain(sets.iter().step_by(2)).cloned().collect();
        let mut r = crate::rng::stream(seed, crate::rng::Purpose::Policy, 0, 0, 0);
        for i in (1..order.len()).rev() {
            order.swap(i, rand::Rng::random_range(&mut r, 0..=i));
        }
        prop_assert_eq!(table_of(&order).owners(), want);
    }
}

#[test]
fn a_newer_set_replaces_an_older_one_and_stale_ones_lose() {
    let mut t = ClaimTable::default();
    assert!(t.join(&cs(1, 5, &[(0, 3.0), (1, 1.0)])));
    assert!(!t.join(&cs(1, 4, &[(2, 9.0)])), "an older version loses");
    assert!(!t.join(&cs(1, 5, &[(0, 3.0), (1, 1.0)])), "the same set again changes nothing");
    assert!(t.join(&cs(1, 6, &[(1, 0.5)])), "a newer one replaces it: tile 0 released");
    assert_eq!(t.owners().get(&0), None);
    assert_eq!(t.owners().get(&1), Some(&(1, 0.5)));
    // Ties go to the lower id; invalid bids never own.
    t.join(&cs(0, 6, &[(1, 0.5), (3, f32::NAN), (4, -1.0)]));
    assert_eq!(t.owners().get(&1), Some(&(0, 0.5)));
    assert_eq!(t.owners().get(&3), None);
    assert_eq!(t.owners().get(&4), None);
    assert_eq!(t.owners_except(0).get(&1), Some(&(1, 0.5)));
    assert_eq!(t.expire(0, |tick| tick < 7), vec![1]);
    assert_eq!(t.agents().collect::<Vec<_>>(), vec![0], "its own set never expires");
}

// --- one agent's negotiation ----------------------------------------------------------------

/// Four 2 × 2 tiles in a row, all of kind 0, rate 1 everywhere.
fn row_map() -> ResponsibleMap {
    map(4, 1, 2, 1, |_, _| 0, |_, _| 1.0)
}

#[test]
fn observe_takes_only_the_rosters_peers_of_its_kind_within_the_ttl() {
    let mut o = Ownership::new(0, 0, params(), &[0, 1, 2]);
    assert!(o.observe(&cs(1, 10, &[(0, 1.0)]), 10));
    assert!(!o.observe(&cs(0, 11, &[(0, 1.0)]), 11), "its own id");
    assert!(!o.observe(&cs(7, 11, &[(0, 1.0)]), 11), "not in the roster");
    let other_kind = Claims { kind: 1, ..cs(2, 11, &[]) };
    assert!(!o.observe(&other_kind, 11));
    assert!(!o.observe(&cs(2, 1, &[(0, 1.0)]), 40), "older than the ttl on arrival");
    assert!(!o.observe(&cs(1, 9, &[(1, 5.0)]), 12), "older than the set held");
    assert_eq!(o.live_peers(), vec![1]);
    assert_eq!(o.expire(40), Vec::<u32>::new());
    assert_eq!(o.expire(41), vec![1], "silent for more than the ttl");
}

#[test]
fn a_free_tile_is_taken_and_a_held_one_only_by_a_clearly_better_bid() {
    let m = row_map();
    // Agent 0 at the left end bids 4 / (1 + t / 50) on the four tiles.
    let mut o = Ownership::new(0, 0, params(), &[0, 1]);
    // Agent 1 holds tiles 0 and 1 with bids that agent 0 beats by less than, and more than, the
    // margin (1: twice the bid).
    o.observe(&cs(1, 0, &[(0, 2.5), (1, 1.5)]), 0);
    let c = o.rebid(Pos::new(0, 0), 1, &m, 0);
    let tiles: Vec<u32> = c.tiles.iter().map(|x| x.0).collect();
    assert_eq!(tiles, vec![1, 2], "tile 0 kept by its holder, 1 outbid, 2 free; the bundle is 2 of 4 tiles");
    // The bids are agent 0's own.
    assert_eq!(c.tiles[0].1, compute_bids(0, 0, Pos::new(0, 0), 1, &m, &params(), 0).tiles[1].1);
}

#[test]
fn a_held_tile_is_kept_while_its_claim_beats_every_rival() {
    let m = row_map();
    let p = OwnershipParams { bundle: 1, ..params() };
    // Agent 0 holds tile 3 at 2.0; a rival claim at 1.0 (made without hearing of it) loses.
    let mut o = Ownership::new(0, 0, p.clone(), &[0, 1]);
    o.adopt(cs(0, 0, &[(3, 2.0)]), 1);
    o.observe(&cs(1, 1, &[(3, 1.0)]), 1);
    let c = o.rebid(Pos::new(6, 0), 1, &m, 2);
    assert_eq!(c.tiles, vec![(3, 2.0)], "kept, at its old bid");
    // A rival at 3.0 beats the claim: the tile is the rival's, and agent 0's new bid of 4 is not
    // twice 3.0, so it takes tile 2 (bid 4 / (1 + 2 / 50)) instead.
    o.observe(&cs(1, 2, &[(3, 3.0)]), 2);
    let c = o.rebid(Pos::new(6, 0), 1, &m, 3);
    assert_eq!(c.tiles.iter().map(|x| x.0).collect::<Vec<_>>(), vec![2]);
    // A rival at 1.5 that took it while agent 0 was not heard: 4 is more than twice 1.5.
    let mut o = Ownership::new(0, 0, p, &[0, 1]);
    o.observe(&cs(1, 2, &[(3, 1.5)]), 2);
    assert_eq!(o.rebid(Pos::new(6, 0), 1, &m, 3).tiles, vec![(3, 4.0)]);
}

#[test]
fn a_renewed_claim_never_raises_its_bid() {
    let m = row_map();
    let mut o = Ownership::new(0, 0, OwnershipParams { bundle: 1, ..params() }, &[0]);
    // Held at 1.0; from (6, 0) the new bid on tile 3 is 4: renewed at 1.0.
    o.adopt(cs(0, 0, &[(3, 1.0)]), 1);
    assert_eq!(o.rebid(Pos::new(6, 0), 1, &m, 1).tiles, vec![(3, 1.0)]);
    // Held at 9.0 and now bidding 4: renewed at 4.
    let mut o = Ownership::new(0, 0, OwnershipParams { bundle: 1, ..params() }, &[0]);
    o.adopt(cs(0, 0, &[(3, 9.0)]), 1);
    assert_eq!(o.rebid(Pos::new(6, 0), 1, &m, 1).tiles, vec![(3, 4.0)]);
}

#[test]
fn a_held_tile_ranks_above_a_slightly_better_new_one() {
    let m = row_map();
    let mut o = Ownership::new(0, 0, OwnershipParams { bundle: 1, ..params() }, &[0]);
    o.adopt(cs(0, 0, &[(1, 1.0)]), 1);
    // From (0, 0) tile 0 bids 4 and tile 1 bids 4 / (1 + 2/50) ≈ 3.85: with the margin the
    // held tile 1 ranks 7.7 and stays.
    let c = o.rebid(Pos::new(0, 0), 1, &m, 1);
    assert_eq!(c.tiles.iter().map(|x| x.0).collect::<Vec<_>>(), vec![1]);
    let mut loose = Ownership::new(0, 0, OwnershipParams { bundle: 1, margin: 0.0, ..params() }, &[0]);
    loose.adopt(cs(0, 0, &[(1, 1.0)]), 1);
    let c = loose.rebid(Pos::new(0, 0), 1, &m, 1);
    assert_eq!(c.tiles.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0], "without hysteresis it swaps");
}

#[test]
fn the_automatic_bundle_shares_the_tiles_among_the_live_agents() {
    let m = map(4, 4, 2, 1, |_, _| 0, |_, _| 1.0);
    let mut o = Ownership::new(0, 0, params(), &[0, 1, 2, 3]);
    // Within the first ttl every roster member counts: 16 tiles / 4 agents.
    assert_eq!(o.rebid(Pos::new(0, 0), 1, &m, 0).tiles.len(), 4);
    // Past it, only the peers heard from: 16 / 2.
    o.observe(&cs(1, 40, &[]), 40);
    assert_eq!(o.live_agents(40), 2);
    assert_eq!(o.rebid(Pos::new(0, 0), 1, &m, 40).tiles.len(), 8);
}

#[test]
fn a_new_claim_counts_as_owned_only_after_it_stood() {
    let mut o = Ownership::new(0, 0, OwnershipParams { confirm: 5, ..params() }, &[0, 1]);
    o.set_tiles_width(4);
    o.adopt(cs(0, 9, &[(2, 1.0)]), 10);
    for now in 10..15 {
        o.refresh(now);
        assert!(o.owned_tiles().is_empty(), "tick {now}");
        assert!(o.unsettled(now));
    }
    assert!(o.unsettled(15), "a refresh is due at the tick it settles");
    o.refresh(15);
    assert_eq!(o.owned_tiles(), vec![2]);
    assert_eq!(o.owned(), vec![Pos::new(2, 0)]);
    assert!(!o.unsettled(16));
    // Renewed claims keep their standing; a tile added later stands on its own.
    o.adopt(cs(0, 15, &[(2, 1.0), (3, 1.0)]), 16);
    o.refresh(16);
    assert_eq!(o.owned_tiles(), vec![2]);
    // A better rival claim takes it at once, and the peer's tiles are known as the peer's.
    o.observe(&cs(1, 16, &[(2, 5.0)]), 16);
    o.refresh(16);
    assert!(o.owned_tiles().is_empty());
    assert_eq!(o.peer_owned(), vec![Pos::new(2, 0)]);
}

#[test]
fn a_worse_claim_on_a_held_tile_is_answered_at_once() {
    let mut o = Ownership::new(0, 0, params(), &[0, 1]);
    o.adopt(cs(0, 0, &[(2, 3.0)]), 1);
    o.refresh(1);
    assert!(!o.take_defence());
    // A better claim is no challenge: the peer has the tile.
    o.observe(&cs(1, 1, &[(2, 4.0)]), 1);
    assert!(!o.take_defence());
    let mut o = Ownership::new(0, 0, params(), &[0, 1]);
    o.adopt(cs(0, 0, &[(2, 3.0)]), 1);
    o.refresh(1);
    o.observe(&cs(1, 1, &[(2, 1.0)]), 1);
    let answers = (0..5).filter(|_| o.take_defence()).count();
    assert_eq!(answers, usize::from(DEFENCES));
}

/// Agents of one kind negotiating over links that lose and delay claims while they move: with
/// lossless links no tile ever has two owners; with lossy ones conflicts are brief, and once the
/// agents stand still and the links heal, the claims converge on one owner for every tile.
#[test]
fn agents_moving_over_lossy_links_converge_on_one_owner_per_tile() {
    use rand::Rng as _;
    let m = map(8, 8, 4, 1, |_, _| 0, |x, y| 1.0 + ((x * 7 + y * 13) % 5) as f32);
    for (loss, delay) in [(0.0, 0), (0.5, 0), (0.3, 3)] {
        let n = 4u32;
        let roster: Vec<u32> = (0..n).collect();
        let mut agents: Vec<Ownership> = roster.iter().map(|&a| Ownership::new(a, 0, params(), &roster)).collect();
        let mut r = crate::rng::stream(7, crate::rng::Purpose::Policy, 99, 0, 0);
        // In flight: (arrival tick, receiver, claims).
        let mut flight: Vec<(u64, u32, Claims)> = Vec::new();
        let mut pending: Vec<Option<Claims>> = vec![None; n as usize];
        let mut conflict_ticks = 0;
        let ticks = 300u64;
        for tick in 0..ticks {
            // Deliver what arrives now.
            let (now, later): (Vec<_>, Vec<_>) = flight.drain(..).partition(|f| f.0 <= tick);
            flight = later;
            for (_, to, c) in now {
                agents[to as usize].observe(&c, tick);
            }
            let moving = tick < ticks - 60;
            let loss = if moving { loss } else { 0.0 };
            for a in 0..n as usize {
                let o = &mut agents[a];
                if let Some(c) = pending[a].take() {
                    o.adopt(c, tick);
                }
                o.expire(tick);
                let mut out = None;
                if tick % 5 == a as u64 % 5 {
                    // The agents circle the map; in the last 60 ticks they stand still.
                    let t = if moving { tick } else { ticks - 60 };
                    let pos = Pos::new(((t * 3 + a as u64 * 8) % 32) as i32, ((t + a as u64 * 8) % 32) as i32);
                    let c = o.rebid(pos, 1, &m, tick);
                    pending[a] = Some(c.clone());
                    out = Some(c);
                    o.clear_defence();
                } else if o.take_defence() {
                    out = o.own_claims().cloned();
                }
                o.refresh(tick);
                if let Some(c) = out {
                    for to in 0..n {
                        if to != a as u32 && !r.random_bool(loss) {
                            flight.push((tick + 1 + delay, to, c.clone()));
                        }
                    }
                }
            }
            let claims: Vec<(u32, Vec<u32>)> = agents.iter().map(|o| (o.me(), o.owned_tiles())).collect();
            let c = conflicts(&claims);
            if loss == 0.0 && delay == 0 && tick < ticks - 60 {
                assert_eq!(c, 0, "lossless, tick {tick}: {claims:?}");
            }
            conflict_ticks += usize::from(c > 0);
            if tick == ticks - 1 {
                assert_eq!(c, 0, "loss {loss}, delay {delay}: standing still, the claims converge");
                let owned: usize = claims.iter().map(|c| c.1.len()).sum();
                assert_eq!(owned, 64, "every tile has an owner: {claims:?}");
            }
        }
        assert!(conflict_ticks < ticks as usize / 4, "loss {loss}: {conflict_ticks} ticks with a conflict");
    }
}

// --- bids ----------------------------------------------------------------------------------

#[test]
fn compute_bids_only_on_tiles_of_the_agents_kind() {
    // 4 × 3 tiles of 2 × 2 cells, kinds in a checkerboard.
    let m = map(4, 3, 2, 2, |x, y| ((x + y) % 2) as u8, |_, _| 1.0);
    for kind in 0..2 {
        let v = compute_bids(7, kind, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 3);
        assert_eq!((v.agent, v.kind, v.tick), (7, kind as u16, 3));
        let tiles: Vec<u32> = v.tiles.iter().map(|b| b.0).collect();
        assert_eq!(tiles, tiles_of_kind(&m, kind));
        assert_eq!(tiles.len(), 6);
        for t in tiles {
            assert_eq!(m.tile_kind(tile_pos(t, 4)), kind);
        }
        assert!(v.tiles.iter().all(|b| valid_bid(b.1)));
    }
    assert!(
        compute_bids(7, 5, Pos::new(0, 0), 1, &m, &OwnershipParams::default(), 3)
            .tiles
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
    assert_eq!(v.tiles[0], (0, 4.0));
    assert_eq!(v.tiles[1], (1, 2.0));
    for w in v.tiles.windows(2) {
        assert!(w[0].1 > w[1].1, "{:?}", v.tiles);
    }
    // Faster agents discount distance less.
    let fast = compute_bids(0, 0, Pos::new(0, 0), 2, &m, &p, 0);
    assert!(fast.tiles[3].1 > v.tiles[3].1);
    // From the far end the order reverses.
    let far = compute_bids(0, 0, Pos::new(7, 0), 1, &m, &p, 0);
    assert!(far.tiles[3].1 > far.tiles[0].1);
}

#[test]
fn compute_bids_keeps_at_most_max_bids_best_first() {
    let m = map(8, 8, 2, 1, |_, _| 0, |x, _| x as f32);
    let p = OwnershipParams {
        max_bids: 5,
        ..OwnershipParams::default()
    };
    let v = compute_bids(0, 0, Pos::new(15, 0), 1, &m, &p, 0);
    assert_eq!(v.tiles.len(), 5);
    assert!(v.tiles.windows(2).all(|w| w[0].0 < w[1].0), "sorted by tile index");
    let all = compute_bids(0, 0, Pos::new(15, 0), 1, &m, &OwnershipParams::default(), 0);
    assert_eq!(all.tiles.len(), 64);
    let mut best = all.tiles.clone();
    best.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut top: Vec<(u32, f32)> = best[..5].to_vec();
    top.sort_by_key(|b| b.0);
    assert_eq!(v.tiles, top);
}

#[test]
fn conflicts_and_orphans_count_tiles() {
    let claims = vec![(1, vec![0, 1, 2]), (2, vec![2, 3]), (3, vec![3, 2]), (4, vec![5])];
    assert_eq!(conflicts(&claims), 2); // tiles 2 and 3
    assert_eq!(conflicts(&[(1, vec![0, 0]), (1, vec![0])]), 0); // one agent twice is no conflict
    let live: BTreeSet<u32> = [1, 2].into_iter().collect();
    // Tiles 0..=6; live owners cover 0, 1, 2, 3; 4 nobody, 5 a dead agent, 6 nobody.
    assert_eq!(orphans(&[0, 1, 2, 3, 4, 5, 6, 6], &claims, &live), 3);
}

// --- team metrics ---------------------------------------------------------------------------

#[test]
fn the_tracker_times_conflicts_and_counts_hand_overs() {
    let mut t = ClaimTracker::new(2, 8);
    let c = |v: &[(usize, u32, &'static [u32])]| v.to_vec();
    // Tick 0: agent 1 owns tile 0; tick 1-2 agent 2 also claims it (a conflict of 2 ticks);
    // tick 3 agent 2 alone: one hand-over. Tile 5 of kind 1 is another kind's: no conflict
    // with agent 1's tile 5 of kind 0.
    assert_eq!(t.record(0, c(&[(0, 1, &[0, 5]), (1, 3, &[5])])).conflicts, 0);
    assert_eq!(t.record(1, c(&[(0, 1, &[0]), (0, 2, &[0])])).conflicts, 1);
    assert_eq!(t.record(2, c(&[(0, 1, &[0]), (0, 2, &[0])])).conflicts, 1);
    let now = t.record(3, c(&[(0, 2, &[0])]));
    assert_eq!((now.conflicts, now.handovers), (0, 1));
    // A conflict still open at the end counts up to the end.
    t.record(4, c(&[(0, 2, &[0]), (0, 1, &[0])]));
    let s = t.finish(8);
    assert_eq!(s.conflicts_seen, 2);
    assert_eq!(s.conflict_life_median, Some(3.0)); // lives 2 and 4
    assert_eq!(s.ticks_with_conflicts, 3);
    assert!((s.conflicts_mean - 3.0 / 5.0).abs() < 1e-12);
    assert_eq!(s.handovers, 1);
    assert_eq!(s.tiles_owned, 3); // (0, 0), (0, 5), (1, 5)
}

#[test]
fn duplicated_coverage_counts_cells_another_agent_of_the_kind_covered_earlier() {
    let mut d = DuplicateTracker::new(2, 10, 10);
    let r = |x0, y0, x1, y1| Rect { x0, y0, x1, y1 };
    // Tick 0: agents 0 and 1 (kind 0) overlap on 2 cells; the same tick is not "earlier".
    d.look(0, 0, r(0, 0, 2, 2));
    d.look(0, 1, r(1, 0, 3, 2));
    assert_eq!(d.end_tick(), 0.0);
    // Tick 1: agent 0 again on its own cells (not duplicated), agent 2 of kind 1 anywhere (its
    // kind never looked), agent 1 on agent 0's column x = 0 (2 of 4 cells duplicated).
    d.look(0, 0, r(0, 0, 1, 2));
    d.look(1, 2, r(0, 0, 3, 2));
    d.look(0, 1, r(0, 0, 2, 2));
    // Agent 1's cells: (0, y) agent 0's, (1, y) both agents' earlier: all 4 duplicated.
    assert!((d.end_tick() - 4.0 / 12.0).abs() < 1e-12);
    assert!((d.fraction() - 4.0 / 20.0).abs() < 1e-12);
    // A kind that does not exist is ignored.
    d.look(9, 0, r(0, 0, 1, 1));
    assert_eq!(d.end_tick(), 0.0);
}

#[test]
fn params_defaults_validation_and_serde() {
    let p: OwnershipParams = toml::from_str("").unwrap();
    assert_eq!(p, OwnershipParams::default());
    assert!(p.validate().is_ok());
    assert!(toml::from_str::<OwnershipParams>("tll = 3").is_err());
    for (bad, key) in [
        (OwnershipParams { ttl: 0, ..p.clone() }, "ownership.ttl"),
        (OwnershipParams { horizon: f64::NAN, ..p.clone() }, "ownership.horizon"),
        (OwnershipParams { max_bids: 0, ..p.clone() }, "ownership.max_bids"),
        (OwnershipParams { margin: -0.1, ..p.clone() }, "ownership.margin"),
        (OwnershipParams { confirm: 1001, ..p.clone() }, "ownership.confirm"),
    ] {
        assert_eq!(bad.validate().unwrap_err().path, key);
    }
}

#[test]
fn claims_round_trip() {
    let v = cs(3, 42, &[(0, 0.5), (7, 3.25)]);
    let json = serde_json::to_string(&v).unwrap();
    assert_eq!(serde_json::from_str::<Claims>(&json).unwrap(), v);
    let cfg = bincode::config::standard();
    let bytes = bincode::serde::encode_to_vec(&v, cfg).unwrap();
    let (back, _): (Claims, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!(back, v);
}
