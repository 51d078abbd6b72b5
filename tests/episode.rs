//! Episodes stepped from outside (what the Python environment drives): the configured policy's
//! moves given back give the run `hetsearch run` gives; other moves another; bad moves change
//! nothing.

mod common;

use hetsearch::policy::observation::ObsLayout;
use hetsearch::runtime::episode::{Episode, EpisodeError};
use hetsearch::{Move, Scenario};

fn start(s: &Scenario, controlled: &[u32]) -> Episode {
    let layout = ObsLayout::new(s, 11).expect("layout");
    Episode::start(s.clone(), controlled, layout).expect("episode")
}

/// Step to the end with the moves `pick` chooses from the suggestions.
fn play(e: &mut Episode, mut pick: impl FnMut(Option<Move>) -> Option<Move>) -> u64 {
    let mut steps = 0;
    while e.record().is_none() {
        let moves: Vec<Option<Move>> = e.suggest().expect("suggest").into_iter().map(&mut pick).collect();
        e.step(&moves).expect("step");
        steps += 1;
    }
    steps
}

#[test]
fn suggested_moves_given_back_give_the_tasks_mode_run_under_loss() {
    let s = common::scenario_without_figures(&["comms.loss=0.3", "comms.delay=2", "seed=4"]);
    let expected = common::comparable(&common::run(s.clone()));
    for controlled in [vec![0, 1, 2, 3], vec![1, 3]] {
        let mut e = start(&s, &controlled);
        let steps = play(&mut e, |m| m);
        let r = e.record().expect("ended");
        assert_eq!(steps, r.ticks);
        assert_eq!(common::comparable(r), expected, "controlled {controlled:?}");
    }
}

#[test]
fn other_moves_give_another_run_and_every_agent_stays_put_when_told() {
    let s = common::scenario_without_figures(&["max_ticks=30", "seed=4"]);
    let mut e = start(&s, &[0, 1, 2, 3]);
    play(&mut e, |m| m.map(|_| Move::STAY));
    let r = e.record().expect("ended");
    assert!(r.trajectories.iter().all(|t| t.windows(2).all(|w| w[0] == w[1])));
    assert_ne!(common::comparable(r), common::comparable(&common::run(s)));
}

#[test]
fn moves_that_do_not_fit_are_refused_and_change_nothing() {
    let s = common::scenario_without_figures(&["max_ticks=40", "seed=2"]);
    let mut e = start(&s, &[0, 2]);
    let mut twin = start(&s, &[0, 2]);
    let good = [Some(Move::ALL[1]), Some(Move::ALL[3])];
    for bad in [
        vec![Some(Move::ALL[1])],
        vec![Some(Move::ALL[1]), None],
        vec![None, None],
    ] {
        assert!(matches!(e.step(&bad), Err(EpisodeError::Moves(_))), "{bad:?}");
    }
    e.step(&good).expect("step");
    twin.step(&good).expect("step");
    for i in 0..2 {
        let (a, b) = (e.latest(i).expect("decided"), twin.latest(i).expect("decided"));
        assert_eq!(
            (a.tick, &a.window, &a.vector, a.reward),
            (b.tick, &b.window, &b.vector, b.reward)
        );
    }
    assert!(matches!(
        Episode::start(s.clone(), &[9], ObsLayout::new(&s, 11).expect("layout")),
        Err(EpisodeError::UnknownAgent(9, 4))
    ));
}
