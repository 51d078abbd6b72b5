#!/usr/bin/env python3
"""Environment stepping speed, random actions: DSSE against hetsearch's PettingZoo env.

    python3 benches/dsse_bench.py [--runs 5] [--steps N] [--points a,b] [--only dsse|hetsearch]
                                  [--hetsearch-python PATH] [--json FILE]

Compares, in agent-steps per second, DSSE (the PyPI package `DSSE`, "drone swarm search
environment", a PettingZoo ParallelEnv) with `hetsearch.parallel_env`, both stepped through the
standard PettingZoo parallel API with uniformly random actions, at two points:

    a: 4 agents on 64×64     (hetsearch: 2 UAVs + 2 UGVs),   2000 steps a run
    b: 32 agents on 128×128  (hetsearch: 16 UAVs + 16 UGVs),  300 steps a run

hetsearch's env is its default scenario (targets, decoys and canopy as shipped) with the world
size, team counts, `random` policies and `max_ticks` overridden; DSSE's is its default search
environment (one drifting person) with the grid size and drone count set.

Set-up, done by the script itself on every invocation: DSSE is installed into
`target/bench-dsse-venv` (pinned to the version whose constructor this script was written
against; a no-op once there); hetsearch is installed from `python/` with `pip install ./python`
as a release build into `target/bench-hetsearch-venv` (maturin builds in `python/target`: the
first build takes minutes, later ones only rebuild what changed) — unless `--hetsearch-python
PATH` names an interpreter that can already `import hetsearch` (and numpy), which is then used
as it is. Both venvs are made with `python3 -m venv` when missing.

Protocol: for each point, `--runs` runs of each side, alternating DSSE and hetsearch (the order
flipping from run to run, so that a drift of the machine weighs on both alike). Run i of either
side uses seed i. Each run is a fresh subprocess in that side's venv (this script, re-invoked with
`--worker`), which builds the env, resets it with the seed, pre-draws all actions from a seeded
numpy Generator, then takes 20 untimed warm-up steps (`WARMUP_STEPS`) and `--steps` timed ones. Only
the `step` calls are timed (not resets, not building the action dicts); an env whose agents are
all done is reset, untimed, and stepping goes on. Each side's step limit (DSSE's
`timestep_limit`, hetsearch's `max_ticks`) is the run's length, so no episode is cut short by it
within a run. The worker prints one JSON line: agent_steps, seconds, resets, version.

What the numbers mean: agent-steps/s = (sum over timed steps of the number of agents given an
action in that step) / (seconds spent inside `step`). The table gives each side's median over
its runs with the min–max, and hetsearch ÷ DSSE as the median (min–max) of the per-run-pair
ratios. DSSE's step has a fixed per-step cost (it recomputes its grid-sized probability map
every step) besides its per-agent Python loop, so its agent-steps/s rises with the team size.
`--json FILE` saves every run's raw record. Workers run with `OPENBLAS_NUM_THREADS=1` (numpy's
idle BLAS threads would otherwise spin on a core); hetsearch's own workers are those of
`hetsearch run` (one thread up to 12 agents, one per core above).
"""
import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time
from importlib.metadata import version

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DSSE_REQUIREMENT = "DSSE==1.1.9"
DSSE_VENV = os.path.join(ROOT, "target", "bench-dsse-venv")
HETSEARCH_VENV = os.path.join(ROOT, "target", "bench-hetsearch-venv")
WARMUP_STEPS = 20
SIDES = ("dsse", "hetsearch")

# point -> (agents, grid side, default timed steps a run)
POINTS = {"a": (4, 64, 2000), "b": (32, 128, 300)}


# ---- worker: one run in the side's own interpreter ----

def make_dsse(point, limit, seed):
    """DSSE's env for `point`, with its step limit at `limit`."""
    import random

    import numpy as np

    # DSSE initialises pygame even when not rendering: keep SDL off any display or sound device.
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    # DSSE ignores reset's seed: its person placement and drift draw from the global generators.
    random.seed(seed)
    np.random.seed(seed)
    agents, grid, _ = POINTS[point]
    # Its constructor prints its pre-render settings; stdout is for the result line only.
    with open(os.devnull, "w") as devnull, contextlib.redirect_stdout(devnull):
        from DSSE import DroneSwarmSearch

        # Drones start on the top row, (0, 0), (1, 0), ...: 32 fit on 128 columns. The person
        # (one, the default) starts mid-grid, away from them, so that an episode rarely ends early.
        env = DroneSwarmSearch(
            grid_size=grid,
            render_mode="ansi",
            drone_amount=agents,
            person_initial_position=(grid // 2, grid // 2),
            timestep_limit=limit,
        )
    return env, version("DSSE")


def make_hetsearch(point, limit, seed):
    """hetsearch's env for `point`, with its step limit at `limit` (its seed goes to reset)."""
    import hetsearch

    agents, grid, _ = POINTS[point]
    overrides = {
        "world.width": grid,
        "world.height": grid,
        "team[0].count": agents // 2,
        "team[1].count": agents // 2,
        "team[0].policy": "random",
        "team[1].policy": "random",
        "max_ticks": limit,
    }
    return hetsearch.parallel_env(overrides=overrides), version("hetsearch")


def worker(side, point, steps, seed):
    """Time `steps` steps of `side`'s env at `point`; print one JSON line."""
    import numpy as np

    total = WARMUP_STEPS + steps
    env, ver = {"dsse": make_dsse, "hetsearch": make_hetsearch}[side](point, total, seed)
    env.reset(seed=seed)
    n_actions = env.action_space(env.agents[0]).n
    actions = np.random.default_rng(seed).integers(0, n_actions, size=(total, len(env.agents))).tolist()
    agent_steps, seconds, resets = 0, 0.0, 0
    for i, row in enumerate(actions):
        if not env.agents:
            env.reset()
            resets += 1
        step = dict(zip(env.agents, row))
        t0 = time.perf_counter()
        env.step(step)
        t1 = time.perf_counter()
        if i >= WARMUP_STEPS:
            agent_steps += len(step)
            seconds += t1 - t0
    print(json.dumps({"side": side, "point": point, "seed": seed, "steps": steps,
                      "agent_steps": agent_steps, "seconds": seconds, "resets": resets, "version": ver}))


# ---- driver ----

def pip_install(python, *requirements):
    subprocess.run([python, "-m", "pip", "install", "-q", "--disable-pip-version-check", *requirements],
                   check=True)


def venv_python(path):
    """The interpreter of the venv at `path`, made first if missing."""
    python = os.path.join(path, "bin", "python")
    if not os.path.exists(python):
        subprocess.run([sys.executable, "-m", "venv", path], check=True)
    return python


def interpreters(args):
    """side -> interpreter to run its workers, installing what each needs."""
    out = {}
    if args.only in (None, "dsse"):
        out["dsse"] = venv_python(DSSE_VENV)
        pip_install(out["dsse"], DSSE_REQUIREMENT, "numpy")
    if args.only in (None, "hetsearch"):
        if args.hetsearch_python:
            out["hetsearch"] = args.hetsearch_python
        else:
            out["hetsearch"] = venv_python(HETSEARCH_VENV)
            # pyproject.toml builds the dev profile; a speed comparison wants release.
            pip_install(out["hetsearch"], "numpy", os.path.join(ROOT, "python"),
                        "--config-settings=build-args=--profile release")
    return out


def run_worker(python, side, point, steps, seed):
    # numpy's OpenBLAS keeps worker threads spinning after any call, which on a small machine
    # take a core from the stepping; neither side uses BLAS while stepping.
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(
        [python, os.path.abspath(__file__), "--worker", side, "--point", point,
         "--steps", str(steps), "--seed", str(seed)],
        check=True, stdout=subprocess.PIPE, text=True, env=env)
    record = json.loads(out.stdout)
    record["agent_steps_per_second"] = record["agent_steps"] / record["seconds"]
    return record


def spread(values, fmt):
    return f"{fmt.format(statistics.median(values))} ({fmt.format(min(values))}–{fmt.format(max(values))})"


def table(records, points, sides, runs, steps_of):
    rate = {(r["point"], r["side"]): [] for r in records}
    for r in records:
        rate[(r["point"], r["side"])].append(r["agent_steps_per_second"])
    names = {"dsse": "DSSE", "hetsearch": "hetsearch"}
    head = ["point"] + [f"{names[s]} agent-steps/s" for s in sides]
    if len(sides) == 2:
        head.append("hetsearch ÷ DSSE")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in points:
        agents, grid, _ = POINTS[p]
        row = [f"{p}: {agents} agents, {grid}×{grid}, {steps_of(p)} steps"]
        row += [spread(rate[(p, s)], "{:,.0f}") for s in sides]
        if len(sides) == 2:
            ratios = [h / d for h, d in zip(rate[(p, "hetsearch")], rate[(p, "dsse")])]
            row.append(spread(ratios, "{:.2f}"))
        lines.append("| " + " | ".join(row) + " |")
    versions = ", ".join(f"{names[s]} {next(r['version'] for r in records if r['side'] == s)}" for s in sides)
    return (f"{versions}; median (min–max) of {runs} runs a side, random actions, "
            f"{WARMUP_STEPS} untimed warm-up steps a run\n\n" + "\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5, help="runs of each side at each point (default 5)")
    ap.add_argument("--steps", type=int,
                    help="timed steps a run, at every point (default: %s)"
                    % ", ".join(f"{n} at {p}" for p, (_, _, n) in POINTS.items()))
    ap.add_argument("--points", default=",".join(POINTS), help="comma-separated points (default a,b)")
    ap.add_argument("--only", choices=SIDES, help="run one side only")
    ap.add_argument("--hetsearch-python", metavar="PATH",
                    help="interpreter that can already import hetsearch and numpy (skips its venv)")
    ap.add_argument("--json", metavar="FILE", help="save every run's raw record here")
    ap.add_argument("--worker", choices=SIDES, help=argparse.SUPPRESS)
    ap.add_argument("--point", choices=POINTS, help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()

    def steps_of(p):
        return args.steps if args.steps is not None else POINTS[p][2]

    if args.worker:
        worker(args.worker, args.point, steps_of(args.point), args.seed)
        return
    points = args.points.split(",")
    if any(p not in POINTS for p in points):
        ap.error(f"--points: expected a comma-separated subset of {','.join(POINTS)}")
    if args.runs < 1 or (args.steps is not None and args.steps < 1):
        ap.error("--runs and --steps must be at least 1")

    pythons = interpreters(args)
    sides = [s for s in SIDES if s in pythons]
    records = []
    for p in points:
        for i in range(args.runs):
            for side in sides if i % 2 == 0 else sides[::-1]:
                r = run_worker(pythons[side], side, p, steps_of(p), i)
                r["run"] = i
                records.append(r)
                print(f"point {p}, {side} run {i + 1}/{args.runs}: {r['agent_steps_per_second']:,.0f} "
                      f"agent-steps/s ({r['seconds'] / r['steps'] * 1e6:,.1f} µs a step, "
                      f"{r['resets']} resets)", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            points_used = {p: {"agents": POINTS[p][0], "grid": POINTS[p][1], "steps": steps_of(p)} for p in points}
            json.dump({"warmup_steps": WARMUP_STEPS, "points": points_used, "runs": records}, f, indent=1)
    print(table(records, points, sides, args.runs, steps_of))


if __name__ == "__main__":
    main()
