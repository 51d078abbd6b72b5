#!/usr/bin/env python3
"""Two hetsearch binaries back to back, in alternating pairs, on one `hetsearch run` command.

    benches/pairs.py BEFORE AFTER PAIRS [--set key=value ...]

Each pair runs both binaries once (`run --quiet --out DIR --set report.figures=false` plus the
given arguments), the order alternating from pair to pair so that a drift of the machine weighs
on both alike. Prints the median ticks/s of each and the median (and range) of the per-pair
ratio AFTER / BEFORE.
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile


def ticks_per_second(binary, extra):
    with tempfile.TemporaryDirectory() as d:
        subprocess.run(
            [binary, "run", "--quiet", "--out", d, "--set", "report.figures=false"] + extra,
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        with open(os.path.join(d, "results.json")) as f:
            return json.load(f)["ticks_per_second"]


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    before, after, pairs, extra = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
    b, a = [], []
    for i in range(pairs):
        order = [(before, b), (after, a)] if i % 2 == 0 else [(after, a), (before, b)]
        for binary, into in order:
            into.append(ticks_per_second(binary, extra))
    ratios = [x / y for x, y in zip(a, b)]
    print(
        "before median %.1f  after median %.1f  ratio median %.3f (%.3f-%.3f), %d pairs"
        % (statistics.median(b), statistics.median(a), statistics.median(ratios), min(ratios), max(ratios), pairs)
    )


if __name__ == "__main__":
    main()
