"""hetsearch from Python: a PettingZoo environment, runs and comparisons of heterogeneous
multi-agent search.

    >>> env = hetsearch.parallel_env()      # a PettingZoo ParallelEnv: see hetsearch.env

    >>> import hetsearch
    >>> r = hetsearch.run(overrides={"comms.loss": 0.3}, seed=4)
    >>> r["ticks_to_mark_all"]

`overrides` are keys exactly as `hetsearch run --set` takes them, with Python values: strings
become TOML strings, booleans and numbers TOML literals, lists arrays and dicts inline tables
(`{"team[0].policy": "td", "team[0].count": 4, "faults": [{"kind": "kill", "agent": 1, "tick": 9}]}`).
A bad key or value raises `ValueError` with the CLI's one-line message.
"""

import csv
import json
import os

from . import _hetsearch

__all__ = ["run", "compare", "set_args", "parallel_env", "MOVES"]


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        # A JSON string is a TOML basic string.
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        # An inline table; its keys are bare or quoted TOML keys.
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise ValueError(f"override value {v!r}: expected a string, a number, a boolean, or a list or dict of them")


def set_args(overrides):
    """The `KEY=VALUE` strings `--set` takes, from a dict of overrides (or None)."""
    if overrides is None:
        return []
    if not isinstance(overrides, dict):
        raise ValueError(f"overrides: expected a dict of keys to values, not {type(overrides).__name__}")
    out = []
    for k, v in overrides.items():
        if not isinstance(k, str):
            raise ValueError(f"override key {k!r}: expected a string")
        out.append(f"{k}={_toml_value(v)}")
    return out


def _path(config):
    return None if config is None else os.fspath(config)


def run(config=None, *, overrides=None, seed=None):
    """Run a scenario (default: the built-in default) in tasks mode; return results.json as a dict.

    The same scenario and seed give the same dict as `hetsearch run`'s results.json, wall-clock
    fields aside. No files are written.
    """
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise ValueError(f"seed: {seed!r} is not a non-negative integer")
    return json.loads(_hetsearch.run_json(_path(config), set_args(overrides), seed))


def compare(config=None, *, policies=(), seeds=10, seed_base=1, teams=("mixed",),
            budgets=(25, 50, 100, 200), overrides=None, out, jobs=None):
    """Compare policies on held-out seeds as `hetsearch compare` does.

    Writes compare.md and compare.csv into `out` and returns {"table": the markdown table,
    "rows": compare.csv as a list of dicts}.
    """
    table = _hetsearch.compare_table(
        os.fspath(out), _path(config), list(policies), int(seeds), int(seed_base), list(teams),
        [int(b) for b in budgets], set_args(overrides), jobs)
    with open(os.path.join(os.fspath(out), "compare.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    return {"table": table, "rows": rows}


from .env import MOVES, parallel_env  # noqa: E402  (it imports this module's helpers)
