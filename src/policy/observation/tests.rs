use super::*;
use crate::config::Scenario;
use crate::grid::Pos;
use crate::policy::coverage::fixture::Fixture;
use crate::policy::PeerState;

fn layout(side: usize) -> ObsLayout {
    ObsLayout {
        side,
        channels: vec![
            Channel::Target,
            Channel::Variance,
            Channel::GainRate,
            Channel::Responsible,
            Channel::Owned,
            Channel::Peers,
            Channel::Inside,
        ],
        kinds: 2,
        max_ticks: 100,
    }
}

fn observed(l: &ObsLayout, view: &View<'_>) -> (Vec<f32>, Vec<f32>) {
    let mut window = vec![f32::NAN; l.window_len()];
    let mut vector = vec![f32::NAN; l.vector_len()];
    observe(l, view, &mut window, &mut vector);
    (window, vector)
}

#[test]
fn the_window_is_the_agents_own_maps_centred_on_it_and_zero_beyond_the_edge() {
    let f = Fixture::new(20, 12);
    let l = layout(7);
    let pos = Pos { x: 1, y: 9 };
    let view = f.view(10, pos, 1, 2);
    let (win, vec) = observed(&l, &view);
    let plane = 49;
    let at = |c: usize, i: usize, j: usize| win[c * plane + j * 7 + i];
    for j in 0..7 {
        for i in 0..7 {
            let (x, y) = (pos.x - 3 + i as i32, pos.y - 3 + j as i32);
            let inside = (0..20).contains(&x) && (0..12).contains(&y);
            assert_eq!(at(6, i, j), f32::from(inside), "inside at ({x}, {y})");
            if inside {
                let c = Pos { x, y };
                assert_eq!(at(0, i, j), f.belief.target_probability(c) as f32);
                assert_eq!(at(1, i, j), f.predicted.var[c]);
                assert_eq!(at(2, i, j), f.responsible.rates[0][c]);
                assert_eq!(at(3, i, j), 1.0);
            } else {
                for c in 0..6 {
                    assert_eq!(at(c, i, j), 0.0);
                }
            }
        }
    }
    assert_eq!(vec, vec![1.0 / 19.0, 9.0 / 11.0, 0.1, 1.0, 0.0]);
}

#[test]
fn peers_and_owned_tiles_are_counted_where_they_are() {
    let mut f = Fixture::new(32, 32);
    for (id, x, y) in [(1, 16, 16), (2, 16, 16), (3, 18, 14), (4, 30, 30)] {
        f.peers.insert(
            id,
            PeerState {
                pos: Pos { x, y },
                tick: 3,
                kind: 1,
            },
        );
    }
    let l = layout(9);
    let owned = [Pos { x: 2, y: 2 }];
    let mut view = f.view(3, Pos { x: 16, y: 16 }, 1, 2);
    view.owned_tiles = &owned;
    let (win, _) = observed(&l, &view);
    let peers = &win[5 * 81..6 * 81];
    assert_eq!(peers[4 * 9 + 4], 2.0, "two peers at the agent's own cell");
    assert_eq!(peers[2 * 9 + 6], 1.0, "one at (18, 14)");
    assert_eq!(
        peers.iter().sum::<f32>(),
        3.0,
        "the one at (30, 30) is outside the window"
    );
    // Tile (2, 2) of 8 cells is cells 16..24 × 16..24: the window's part from the agent on.
    let own = &win[4 * 81..5 * 81];
    for j in 0..9 {
        for i in 0..9 {
            assert_eq!(own[j * 9 + i], f32::from(i >= 4 && j >= 4), "owned at ({i}, {j})");
        }
    }
}

#[test]
fn the_layout_has_a_canopy_channel_only_with_canopy_and_an_odd_side() {
    let with = Scenario::default_with(&[]).expect("default");
    let without = Scenario::default_with(&["world.canopy.cover=0".to_string()]).expect("no canopy");
    let l = ObsLayout::new(&with, 31).expect("layout");
    assert!(l.channels.contains(&Channel::Canopy));
    assert_eq!(l.window_len(), l.channels.len() * 31 * 31);
    assert_eq!(l.vector_len(), 3 + with.kinds.len());
    let l0 = ObsLayout::new(&without, 31).expect("layout");
    assert_eq!(l0.channels.len() + 1, l.channels.len());
    assert!(!l0.channels.contains(&Channel::Canopy));
    for bad in [0, 1, 4, 30, 257] {
        assert!(ObsLayout::new(&with, bad).is_none(), "side {bad}");
    }
}
