"""The PettingZoo environment: PettingZoo's own API and seed tests, the CLI's run when Python
takes the configured policy's moves, and bad input."""

import json
import os
import subprocess

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import hetsearch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CLI = os.environ.get("HETSEARCH_CLI", os.path.join(ROOT, "target", "debug", "hetsearch"))
THREE_KINDS = os.path.join(ROOT, "configs", "three-kinds.toml")
WALL_CLOCK = {"wall_seconds", "ticks_per_second", "startup_seconds"}
# Three kinds on a non-square grid, over lossy, delayed links of limited range.
LOSSY = {"world.width": 56, "world.height": 40, "comms.loss": 0.3, "comms.delay": 2, "comms.range": 30,
         "max_ticks": 400}


def comparable(r):
    return {k: v for k, v in r.items() if k not in WALL_CLOCK}


def cli_results(tmp_path, config, over, seed):
    """results.json of `hetsearch run` of the scenario with `over` as --set flags."""
    out = tmp_path / f"cli-{seed}"
    args = [CLI, "run", *([config] if config else []), "--seed", str(seed), "--out", str(out), "-q"]
    for flag in hetsearch.set_args(over):
        args += ["--set", flag]
    subprocess.run(args, check=True)
    with open(out / "results.json") as f:
        return json.load(f)


def test_pettingzoo_api_on_the_default_scenario():
    parallel_api_test(hetsearch.parallel_env(), num_cycles=1000)


def test_pettingzoo_api_on_three_kinds_non_square_and_lossy():
    parallel_api_test(hetsearch.parallel_env(THREE_KINDS, overrides=LOSSY), num_cycles=1000)


def test_pettingzoo_seed_test_on_the_default_scenario():
    parallel_seed_test(hetsearch.parallel_env)


def test_pettingzoo_seed_test_on_three_kinds_non_square_and_lossy():
    parallel_seed_test(lambda: hetsearch.parallel_env(THREE_KINDS, overrides=LOSSY))


def play_suggested(env, seed):
    """Step `env` to its end with each agent's own configured policy's moves; return results."""
    env.reset(seed=seed)
    steps = 0
    while env.agents:
        env.step(env.suggest())
        steps += 1
    r = env.results()
    assert r is not None and steps == r["ticks"]
    return r


def test_greedy_moves_driven_from_python_give_the_cli_run(tmp_path):
    over = {"comms.loss": 0.3, "team[0].policy": "greedy", "team[1].policy": "greedy", "report.figures": False}
    cli = comparable(cli_results(tmp_path, None, over, 7))
    for controlled in (None, ["uav", 3]):
        env = hetsearch.parallel_env(overrides=over, controlled=controlled)
        r = play_suggested(env, 7)
        assert r["ticks_to_mark_all"] is not None
        assert comparable(r) == cli


def test_three_kinds_driven_from_python_give_the_cli_run(tmp_path):
    over = dict(LOSSY, **{"team[1].policy": "greedy", "report.figures": False})
    env = hetsearch.parallel_env(THREE_KINDS, overrides=over, controlled=["beam", "uav_0", 2])
    assert env.possible_agents == ["uav_0", "ugv_2", "beam_4"]
    r = play_suggested(env, 3)
    assert comparable(r) == comparable(cli_results(tmp_path, THREE_KINDS, over, 3))


def test_observations_have_the_documented_shapes_and_stay_valid():
    env = hetsearch.parallel_env(THREE_KINDS, overrides=LOSSY, window=15)
    obs, infos = env.reset(seed=1)
    assert env.channels == ("target", "variance", "gain_rate", "responsible", "owned", "peers", "inside")
    for a in env.agents:
        o = obs[a]
        assert o["window"].shape == (7, 15, 15) and o["window"].dtype == np.float32
        assert o["vector"].shape == (3 + 3,) and o["vector"].dtype == np.float32
        assert env.observation_space(a).contains(o)
        assert not o["window"].flags.writeable
    first = {a: (obs[a]["window"].copy(), obs[a]["vector"].copy()) for a in env.agents}
    for _ in range(5):
        obs2, _, _, _, infos = env.step({a: 1 for a in env.agents})
    # Earlier observations are not overwritten by later steps.
    for a in env.agents:
        assert np.array_equal(obs[a]["window"], first[a][0])
        assert not np.array_equal(obs2[a]["vector"], first[a][1])
    # The kind one-hot, and the tick.
    assert list(obs2["beam_4"]["vector"][3:]) == [0.0, 0.0, 1.0]
    assert obs2["uav_0"]["vector"][2] == pytest.approx(5 / 400)
    # The window is centred on the agent: the inside channel is 1 exactly on the grid's cells.
    for a in env.agents:
        v = obs2[a]["vector"]
        x, y = round(float(v[0]) * 55), round(float(v[1]) * 39)
        i, j = np.meshgrid(np.arange(15), np.arange(15))
        expect = ((x - 7 + i >= 0) & (x - 7 + i < 56) & (y - 7 + j >= 0) & (y - 7 + j < 40)).astype(np.float32)
        assert np.array_equal(obs2[a]["window"][env.channels.index("inside")], expect)
    # Lossy links: the infos count drops by cause.
    assert all(infos[a]["dropped"].get("loss", 0) > 0 for a in env.agents)
    assert all(infos[a]["tick"] == 5 and not infos[a]["lost"] for a in env.agents)


def test_canopy_channel_only_in_a_world_with_canopy():
    assert "canopy" in hetsearch.parallel_env().channels
    assert "canopy" not in hetsearch.parallel_env(overrides={"world.canopy.cover": 0.0}).channels


def test_rewards_follow_the_td_reward_keys():
    # With only the step cost, every reward of a running episode is minus it.
    keys = {"td.reward.region": 0, "td.reward.info": 0, "td.reward.confirm": 0, "td.reward.boundary": 0,
            "td.reward.step": 0.25}
    env = hetsearch.parallel_env(overrides=keys)
    env.reset(seed=2)
    _, rewards, _, _, _ = env.step({a: 3 for a in env.agents})
    assert rewards == {a: -0.25 for a in env.agents}
    # Information is rewarded: the default weights give a first step above the step cost.
    env = hetsearch.parallel_env()
    env.reset(seed=2)
    _, rewards, _, _, _ = env.step({a: 1 for a in env.agents})
    assert any(r > 0 for r in rewards.values())


def test_a_lost_agent_is_truncated_and_a_paused_one_not_acting():
    faults = [{"kind": "kill", "agent": 1, "tick": 4}, {"kind": "pause", "agent": 2, "tick": 2, "ticks": 3}]
    env = hetsearch.parallel_env(overrides={"faults": faults, "max_ticks": 30})
    env.reset(seed=1)
    acting = []
    for t in range(6):
        obs, _, term, trunc, infos = env.step({a: 1 for a in env.agents})
        acting.append(infos["ugv_2"]["acting"])
        if t == 3:
            assert trunc["uav_1"] and infos["uav_1"]["lost"] and not term["uav_1"]
    assert "uav_1" not in env.agents and "ugv_2" in env.agents
    assert acting == [True, False, False, False, True, True]


def test_render_gives_the_ground_truth_figure():
    env = hetsearch.parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.shape[0] > 100 and first.shape[1] > 100 and first.std() > 10
    for _ in range(20):
        env.step({a: 1 for a in env.agents})
    assert not np.array_equal(env.render(), first)  # the trajectories have grown
    assert hetsearch.parallel_env().render() is None


def test_bad_actions_raise_and_change_nothing():
    env = hetsearch.parallel_env(overrides={"max_ticks": 50})
    twin = hetsearch.parallel_env(overrides={"max_ticks": 50})
    env.reset(seed=3)
    twin.reset(seed=3)
    good = {a: 2 for a in env.agents}
    bad = [
        (dict(good, uav_0=9), "out of range"),
        (dict(good, uav_0=-1), "out of range"),
        (dict(good, uav_0=1.5), "not an integer"),
        (dict(good, uav_0=True), "not an integer"),
        ({a: 2 for a in env.agents[1:]}, "no action for uav_0"),
        (dict(good, ugv_9=1), "not an agent"),
        ([2, 2, 2, 2], "expected a dict"),
    ]
    for actions, message in bad:
        with pytest.raises(ValueError, match=message):
            env.step(actions)
    a = env.step(good)
    b = twin.step(good)
    assert all(np.array_equal(a[0][k]["window"], b[0][k]["window"]) for k in env.agents)
    assert a[1:] == b[1:]


def test_bad_scenarios_and_arguments_raise_the_cli_message():
    with pytest.raises(ValueError) as e:
        hetsearch.parallel_env(overrides={"comms.loss": 1.5})
    assert str(e.value) == "default scenario: comms.loss: 1.5 is out of range; allowed 0..=1"
    with pytest.raises(ValueError, match="comms.nope"):
        hetsearch.parallel_env(overrides={"comms.nope": 1})
    with pytest.raises(ValueError, match="controlled"):
        hetsearch.parallel_env(controlled=["tank"])
    with pytest.raises(ValueError, match="controlled: agent 7"):
        hetsearch.parallel_env(controlled=[7])
    with pytest.raises(ValueError, match="window"):
        hetsearch.parallel_env(window=4)
    with pytest.raises(ValueError, match="render_mode"):
        hetsearch.parallel_env(render_mode="human")
    with pytest.raises(ValueError, match="seed"):
        hetsearch.parallel_env().reset(seed=-2)


def test_the_random_agents_example_runs_an_episode():
    import subprocess
    import sys

    example = os.path.join(ROOT, "python", "examples", "random_agents.py")
    out = subprocess.run([sys.executable, example, "--seed", "2", "--controlled", "uav"],
                         capture_output=True, text=True, check=True).stdout
    assert "agents: ['uav_0', 'uav_1']" in out
    assert "ticks: " in out and "uav_1: return" in out
