#!/usr/bin/env python3
"""Evaluate policies on held-out world seeds, paired by seed.

Each ARM is `LABEL=CONFIG[;KEY=VALUE;...]`: a scenario file and `--set` overrides. Every arm runs
on the same world seeds (tasks mode, release build, `hetsearch run`), two runs at a time. Prints
per arm the median ticks to mark every target (a run that did not counts at `max_ticks`), the
share that marked all, false marks, and per kind the share of time in its own responsible region
and of looks under canopy; then the first arm's median over each other arm's, with a paired
bootstrap 95% interval (seeds resampled together, 2,000 draws, fixed generator seed).

    benches/td_eval.py --seeds 2000001 40 --out runs/eval.csv \\
        'prior=configs/default-td.toml;td.value="linear";team[0].model=...' \\
        'learned=configs/default-td.toml'

Used for benches/README.md, "Training". Held-out seeds: 1..=20 (`compare`) and 2,000,000 up;
training worlds are 1,000,000 + training seed + episode.
"""

import argparse
import concurrent.futures as cf
import csv
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile

BIN = os.environ.get("HETSEARCH", "./target/release/hetsearch")


def run(config, sets, seed, tmp):
    out = os.path.join(tmp, f"{abs(hash((config, tuple(sets))))}-{seed}")
    cmd = [BIN, "run", config, "--seed", str(seed), "--set", "report.figures=false", "--out", out, "-q"]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "results.json")) as f:
        r = json.load(f)
    marked_all = r.get("ticks_to_mark_all") is not None
    return {
        "seed": seed,
        "ticks": r["ticks"],
        "all_marked": marked_all,
        "false_marks": r.get("false_marks", 0),
        "region": r.get("time_in_own_region", {}),
        "canopy": r.get("looks_under_canopy", {}),
    }


def median(v):
    return statistics.median(v) if v else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs=2, type=int, metavar=("FIRST", "N"), required=True)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", help="CSV of every run")
    ap.add_argument("arms", nargs="+")
    a = ap.parse_args()
    seeds = list(range(a.seeds[0], a.seeds[0] + a.seeds[1]))
    arms = []
    for spec in a.arms:
        label, rest = spec.split("=", 1)
        parts = rest.split(";")
        arms.append((label, parts[0], [p for p in parts[1:] if p]))
    results = {}
    with tempfile.TemporaryDirectory() as tmp, cf.ThreadPoolExecutor(a.jobs) as pool:
        futs = {pool.submit(run, cfg, sets, s, tmp): (label, s) for label, cfg, sets in arms for s in seeds}
        for f in cf.as_completed(futs):
            label, s = futs[f]
            results[(label, s)] = f.result()
    rows = []
    for label, _, _ in arms:
        rs = [results[(label, s)] for s in seeds]
        ticks = [r["ticks"] for r in rs]
        kinds = sorted({k for r in rs for k in r["region"]})
        extra = ", ".join(
            f"{k}: region {median([r['region'].get(k, 0) for r in rs]):.2f}"
            + (f" canopy {median([r['canopy'].get(k, 0) for r in rs]):.2f}" if rs[0]["canopy"] else "")
            for k in kinds
        )
        print(
            f"{label}: median ticks {median(ticks)} (p10 {sorted(ticks)[len(ticks) // 10]}, "
            f"p90 {sorted(ticks)[(9 * len(ticks)) // 10]}), all marked {sum(r['all_marked'] for r in rs)}/{len(rs)}, "
            f"false marks median {median([r['false_marks'] for r in rs])}; {extra}"
        )
        for r in rs:
            rows.append({"arm": label, **{k: r[k] for k in ("seed", "ticks", "all_marked", "false_marks")},
                         "region": json.dumps(r["region"]), "canopy": json.dumps(r["canopy"])})
    first = arms[0][0]
    rng = random.Random(12345)
    x = [results[(first, s)]["ticks"] for s in seeds]
    for base, _, _ in arms[1:]:
        b = [results[(base, s)]["ticks"] for s in seeds]
        ratio = median(x) / median(b)
        draws = []
        for _ in range(2000):
            idx = [rng.randrange(len(seeds)) for _ in seeds]
            draws.append(median([x[i] for i in idx]) / median([b[i] for i in idx]))
        draws.sort()
        wins = sum(xi < bi for xi, bi in zip(x, b))
        print(f"{first} / {base}: ratio of medians {ratio:.3f}, 95% CI {draws[49]:.3f}-{draws[1949]:.3f}; "
              f"faster on {wins}/{len(seeds)} seeds")
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
