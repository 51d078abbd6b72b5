"""hetsearch as a PettingZoo `ParallelEnv`: put your own learner on its agents.

    >>> import hetsearch
    >>> env = hetsearch.parallel_env(overrides={"comms.loss": 0.3})
    >>> obs, infos = env.reset(seed=1)
    >>> obs, rewards, terminations, truncations, infos = env.step(
    ...     {a: env.action_space(a).sample() for a in env.agents})

Python drives the `controlled` agents (default: all); the others run their configured policies
inside the step. Everything else is `hetsearch run`: the world, peers, the link model (loss,
delay, range, bandwidth) and consensus. Python only replaces the policy.

Agents are named `"<kind>_<id>"` (`"uav_0"`, `"ugv_2"`), the id being the agent's place in the
team; `possible_agents` are the controlled ones, fixed by the scenario.

Observation (the agent's own belief only, never the truth): a dict of
- `"window"`: `float32[channels, side, side]`, an egocentric window of its maps centred on it
  (`[c, j, i]` is cell `(x - side//2 + i, y - side//2 + j)`), channels in `env.channels` order:
  `target` (P(target) of the cell, not a decoy), `variance` (predicted field variance),
  `gain_rate` (its kind's information gain rate, nats per tick), `responsible` (1 where its kind
  is responsible), `owned` (1 on tiles it owns), `canopy` (1 where it knows of canopy; only in a
  world with canopy), `peers` (peers last heard at the cell), `inside` (1 inside the grid; beyond
  the edge every channel is 0). `side` is the `window` argument (default 31).
- `"vector"`: `float32[3 + kinds]`: `x / (width - 1)`, `y / (height - 1)`, `tick / max_ticks`,
  then its kind one-hot.

Action: `Discrete(9)`, an index into `MOVES` (0 stays; 1-8 the eight neighbours, at the kind's
speed). Targets are marked by the agent's belief, as in every run: no mark action is needed.

Reward: the TD policy's reward of the tick its last move led to, from the `[td.reward]` keys:
`region * r + info * g + confirm * c - boundary * b - step` (`r` +1 in a cell its kind is
responsible for, +1 more on a tile it owns, -1 in another kind's; `g` the information its
measurement gained per footprint cell; `c` the targets it confirmed; `b` 1 if the move tried to
leave the grid). The step that ends the episode has reward 0: the world ends it before measuring.

`terminations` are true when every target is marked, `truncations` at `max_ticks` (and for an
agent the world declared lost). `infos[agent]`: `tick`, `sent`, `delivered`, `fused`, `dropped`
(cause to count: `loss`, `range`, `bandwidth`, ...), `lost`, and `acting` (false while a fault
pauses it: its action is then ignored and its observation is the last one). When the episode has
ended, `env.results()` is its `results.json`.

`reset(seed=s)` is reproducible: the same seed gives the same observations, rewards and results.
Without a seed, the first reset uses the scenario's seed and each later one the next seed.

Observations are numpy views of one `bytes` object per step that Rust writes once (no further
copy): they are read-only, and stay valid after later steps.
"""

import functools
import json
import os

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _hetsearch

__all__ = ["parallel_env", "HetsearchParallelEnv", "MOVES"]

#: The nine moves as (dx, dy) unit steps, in action order; an agent moves `speed` cells a tick.
MOVES = ((0, 0), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


def parallel_env(config=None, *, overrides=None, controlled=None, render_mode=None, window=31):
    """A PettingZoo `ParallelEnv` of a scenario (default: the built-in default scenario).

    `overrides`: keys exactly as `hetsearch run --set` takes them (`{"comms.loss": 0.3}`).
    `controlled`: which agents Python drives, as kind names and agent ids (or names such as
    `"uav_0"`); default all. `render_mode`: `None` or `"rgb_array"` (the ground-truth figure).
    `window`: the observation window's side, an odd number of cells in 3..=255.
    """
    return HetsearchParallelEnv(config, overrides=overrides, controlled=controlled,
                                render_mode=render_mode, window=window)


class HetsearchParallelEnv(ParallelEnv):
    """See the module documentation."""

    metadata = {"name": "hetsearch_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, config=None, *, overrides=None, controlled=None, render_mode=None, window=31):
        from . import set_args, _path

        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} is not one of None, 'rgb_array'")
        if isinstance(window, bool) or not isinstance(window, int):
            raise ValueError(f"window: {window!r} is not an odd number of cells in 3..=255")
        self.render_mode = render_mode
        self._config = _path(config)
        self._set = set_args(overrides)
        self._window = window
        team, self._base_seed, side, channels, highs, vlen = _hetsearch.RawEpisode.describe(
            self._config, self._set, window)
        self._names = {i: f"{kind}_{i}" for i, kind in team}
        self._kinds = list(dict.fromkeys(kind for _, kind in team))
        self._ids = self._resolve(controlled, team)
        self.possible_agents = [self._names[i] for i in self._ids]
        self._index = {name: k for k, name in enumerate(self.possible_agents)}
        self.agents = []
        self._episode = None
        self._seed = None
        self.channels = tuple(channels)
        self._shape = (len(channels), side, side)
        self._vlen = vlen
        high = np.broadcast_to(np.array(highs, dtype=np.float32)[:, None, None], self._shape)
        self._obs_space = spaces.Dict({
            "window": spaces.Box(0.0, high.copy(), self._shape, np.float32),
            "vector": spaces.Box(0.0, 1.0, (vlen,), np.float32),
        })
        self._act_space = spaces.Discrete(9)

    def _resolve(self, controlled, team):
        ids = [i for i, _ in team]
        if controlled is None:
            return ids
        if isinstance(controlled, (str, int)):
            controlled = [controlled]
        chosen = set()
        for c in controlled:
            if isinstance(c, bool) or not isinstance(c, (str, int)):
                raise ValueError(f"controlled: {c!r} is not a kind name, an agent id or an agent name")
            if isinstance(c, int):
                if c not in self._names:
                    raise ValueError(f"controlled: agent {c} is not in the team of {len(ids)}")
                chosen.add(c)
            elif c in self._kinds:
                chosen |= {i for i, k in team if k == c}
            elif c in self._names.values():
                chosen |= {i for i, n in self._names.items() if n == c}
            else:
                raise ValueError(f"controlled: {c!r} is not a kind ({', '.join(self._kinds)}) "
                                 f"or an agent name")
        if not chosen:
            raise ValueError("controlled: no agent chosen")
        return sorted(chosen)

    def _start(self, seed):
        return _hetsearch.RawEpisode(self._config, self._set + [f"seed={seed}"], self._ids, self._window)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        self._check_name(agent)
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        self._check_name(agent)
        return self._act_space

    def _check_name(self, agent):
        if agent not in self._index:
            raise ValueError(f"agent {agent!r} is not one of {self.possible_agents}")

    def reset(self, seed=None, options=None):
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed: {seed!r} is not a non-negative integer")
            self._seed = int(seed)
        elif self._seed is None:
            self._seed = self._base_seed
        else:
            self._seed += 1
        self._episode = None
        self._episode = self._start(self._seed)
        self.agents = list(self.possible_agents)
        self._done = set()
        obs, rewards, infos = self._read()
        return obs, infos

    def _read(self):
        e = self._episode
        k = len(self._ids)
        win = np.frombuffer(e.windows(), dtype=np.float32).reshape((k,) + self._shape)
        vec = np.frombuffer(e.vectors(), dtype=np.float32).reshape((k, self._vlen))
        status = e.status()
        obs, rewards, infos = {}, {}, {}
        for i, name in enumerate(self.possible_agents):
            tick, reward, deciding, lost, traffic = status[i]
            obs[name] = {"window": win[i], "vector": vec[i]}
            rewards[name] = float(reward)
            infos[name] = dict(traffic, tick=tick, lost=lost, acting=deciding)
        self._status = status
        return obs, rewards, infos

    def step(self, actions):
        if self._episode is None:
            raise RuntimeError("step() before reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a dict of agent names to actions, not {type(actions).__name__}")
        for name in actions:
            if name not in self._index:
                raise ValueError(f"action for {name!r}: not an agent of this environment "
                                 f"({', '.join(self.possible_agents)})")
            if name not in self.agents:
                raise ValueError(f"action for {name!r}: the agent is done")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        moves = [None] * len(self._ids)
        for name, a in actions.items():
            if isinstance(a, (bool, np.bool_)) or not isinstance(a, (int, np.integer)) and not (
                    isinstance(a, np.ndarray) and a.shape == () and np.issubdtype(a.dtype, np.integer)):
                raise ValueError(f"action for {name!r}: {a!r} is not an integer in 0..=8")
            a = int(a)
            if not 0 <= a <= 8:
                raise ValueError(f"action for {name!r}: {a} is out of range; allowed 0..=8")
            i = self._index[name]
            if self._status[i][2]:
                moves[i] = a
        self._episode.step(moves)
        obs, rewards, infos = self._read()
        ended, found = self._episode.ended()
        terminations, truncations = {}, {}
        for name in self.agents:
            i = self._index[name]
            lost = self._status[i][3]
            if ended:
                rewards[name] = 0.0
            terminations[name] = bool(ended and found)
            truncations[name] = bool((ended and not found) or lost)
        live = list(self.agents)
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        keep = set(live)
        pick = lambda d: {a: v for a, v in d.items() if a in keep}
        return pick(obs), pick(rewards), terminations, truncations, pick(infos)

    def suggest(self):
        """The action each deciding agent's own configured policy would take now.

        A dict of agent names to actions; taking them gives the run `hetsearch run` gives.
        """
        if self._episode is None:
            raise RuntimeError("suggest() before reset()")
        moves = self._episode.suggest()
        return {name: moves[self._index[name]] for name in self.agents
                if moves[self._index[name]] is not None}

    def results(self):
        """The ended episode's `results.json` as a dict, or None while it runs."""
        if self._episode is None:
            return None
        text = self._episode.results_json()
        return None if text is None else json.loads(text)

    def render(self):
        """With `render_mode="rgb_array"`: the ground-truth figure so far, `uint8[h, w, 3]`."""
        if self.render_mode is None:
            return None
        if self._episode is None:
            raise RuntimeError("render() before reset()")
        h, w, px = self._episode.render()
        return np.frombuffer(px, dtype=np.uint8).reshape((h, w, 3))

    def close(self):
        self._episode = None
        self.agents = []
