"""The Python package's run and compare, against the CLI they mirror."""

import json
import os
import subprocess

import pytest

import hetsearch

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CLI = os.environ.get("HETSEARCH_CLI", os.path.join(ROOT, "target", "debug", "hetsearch"))
WALL_CLOCK = {"wall_seconds", "ticks_per_second", "startup_seconds"}


def comparable(r):
    """results.json without its wall-clock fields."""
    return {k: v for k, v in r.items() if k not in WALL_CLOCK}


def cli_results(tmp_path, *args):
    out = tmp_path / "cli"
    subprocess.run([CLI, "run", *args, "--set", "report.figures=false", "--out", str(out), "-q"], check=True)
    with open(out / "results.json") as f:
        return json.load(f)


def test_run_gives_the_cli_results_for_the_same_scenario_and_seed(tmp_path):
    over = {"comms.loss": 0.3, "team[0].count": 3, "report.figures": False}
    r = hetsearch.run(overrides=over, seed=5)
    cli = cli_results(tmp_path, "--seed", "5", "--set", "comms.loss=0.3", "--set", "team[0].count=3")
    assert comparable(r) == comparable(cli)
    assert r["ticks_to_mark_all"] is not None
    # The same seed gives the same run, another seed another.
    assert comparable(hetsearch.run(overrides=over, seed=5)) == comparable(r)
    assert comparable(hetsearch.run(overrides=over, seed=6)) != comparable(r)


def test_run_takes_a_scenario_file_and_string_overrides(tmp_path):
    config = os.path.join(ROOT, "configs", "three-kinds.toml")
    over = {"team[0].policy": "lawnmower", "max_ticks": 40, "report.figures": False}
    r = hetsearch.run(config, overrides=over, seed=2)
    cli = cli_results(tmp_path, config, "--seed", "2", "--set", 'team[0].policy="lawnmower"', "--set", "max_ticks=40")
    assert comparable(r) == comparable(cli)
    assert r["ticks"] == 40 or r["ticks_to_mark_all"] is not None


def test_bad_keys_and_values_raise_the_cli_message():
    with pytest.raises(ValueError) as e:
        hetsearch.run(overrides={"comms.loss": 1.5})
    assert str(e.value) == "default scenario: comms.loss: 1.5 is out of range; allowed 0..=1"
    out = subprocess.run([CLI, "run", "--set", "comms.loss=1.5"], capture_output=True, text=True)
    assert out.returncode != 0
    assert out.stderr.strip() == "error: " + str(e.value)
    with pytest.raises(ValueError, match="comms.nope"):
        hetsearch.run(overrides={"comms.nope": 1})
    with pytest.raises(ValueError, match="overrides"):
        hetsearch.run(overrides=["comms.loss=0.1"])
    with pytest.raises(ValueError, match="seed"):
        hetsearch.run(seed=-1)
    with pytest.raises(ValueError, match="no such file|No such file|cannot"):
        hetsearch.run("/nonexistent/scenario.toml")


def test_compare_writes_the_cli_table(tmp_path):
    over = {"world.width": 24, "world.height": 24, "world.targets": 2, "max_ticks": 120}
    r = hetsearch.compare(policies=["greedy", "random"], seeds=2, overrides=over, out=tmp_path / "py", jobs=1)
    assert len(r["rows"]) == 2
    assert {row["policy"] for row in r["rows"]} == {"greedy", "random"}
    args = ["compare", "--policies", "greedy,random", "--seeds", "2", "--out", str(tmp_path / "cli"), "--jobs", "1", "-q"]
    for k, v in over.items():
        args += ["--set", f"{k}={v}"]
    subprocess.run([CLI, *args], check=True, stdout=subprocess.DEVNULL)
    with open(tmp_path / "cli" / "compare.csv") as f:
        assert f.read() == open(tmp_path / "py" / "compare.csv").read()
    with pytest.raises(ValueError, match="--policies"):
        hetsearch.compare(policies=["nope"], seeds=1, out=tmp_path / "bad")
