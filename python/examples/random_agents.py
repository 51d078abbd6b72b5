"""Random agents in hetsearch's PettingZoo environment, one episode.

    pip install ./python
    python python/examples/random_agents.py [--seed 1] [--loss 0.3] [--controlled uav]

Python drives the controlled agents (here with uniformly random moves); the others run their
configured policies inside each step, and every message goes through the link model.
"""
import argparse

import numpy as np

import hetsearch


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--loss", type=float, default=0.3, help="comms.loss of every link")
    p.add_argument("--controlled", nargs="*", default=None, help="kind names or agent ids (default: all)")
    args = p.parse_args()

    env = hetsearch.parallel_env(overrides={"comms.loss": args.loss, "max_ticks": 500},
                                 controlled=args.controlled)
    obs, infos = env.reset(seed=args.seed)
    print("agents:", env.possible_agents)
    print("window channels:", env.channels, "shape:", obs[env.agents[0]]["window"].shape)
    rng = np.random.default_rng(args.seed)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {a: int(rng.integers(9)) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        for a, r in rewards.items():
            returns[a] += r
    results = env.results()
    print("ticks:", results["ticks"], "targets marked:", results["targets_marked"], "of", len(results["targets"]))
    for a, g in returns.items():
        print(f"{a}: return {g:.2f}, messages dropped {infos[a]['dropped']}")


if __name__ == "__main__":
    main()
