#!/usr/bin/env python3
"""Why success drifts down while the stream learners learn: the training episodes of committed runs,
split by how they ended (README.md, "The warm-start drift").

For each complete run under results/quadruped/<scenario>/ that has an episodes.csv (or the run
directories given as arguments), and for each window of the stream, prints: the episodes, the share
that ended in success and in truncation (200 steps), and the mean return and length of each kind.
From eval.csv it adds the evaluation success and mean return at the start, over 10k-100k and over
400k-500k. Standard library only; run from the repository root:

    python3 results/quadruped/diagnostics/warm_start_drift.py [RUN_DIR ...]
"""
import csv
import json
import sys
from pathlib import Path

WINDOWS = [(0, 100_000), (100_000, 300_000), (300_000, 500_000), (500_000, 1_000_000), (1_000_000, 2_000_001)]
SCENARIOS = ["broken-leg", "goal-shift", "slippery-floor"]


def complete_runs(root):
    for scenario in SCENARIOS:
        for run in sorted((root / scenario).glob("*/[0-9]*")):
            meta = run / "run.json"
            if (run / "episodes.csv").exists() and meta.exists() and json.loads(meta.read_text()).get("status") == "complete":
                yield run


def mean(xs):
    return sum(xs) / len(xs) if xs else float("nan")


def episode_table(run):
    rows = list(csv.DictReader(open(run / "episodes.csv")))
    print("| window | episodes | success | truncated | return, success | length, success | return, truncated | reward/step, truncated |")
    print("|---|---|---|---|---|---|---|---|")
    for lo, hi in WINDOWS:
        w = [r for r in rows if lo <= int(r["end_step"]) < hi]
        if not w:
            continue
        succ = [r for r in w if r["success"] == "1"]
        trunc = [r for r in w if r["truncated"] == "1" and r["success"] != "1"]
        ret = lambda rs: mean([float(r["return"]) for r in rs])
        length = lambda rs: mean([float(r["length"]) for r in rs])
        print(f"| {lo // 1000}k–{min(hi, 2_000_000) // 1000}k | {len(w)} | {len(succ) / len(w):.2f} | {len(trunc) / len(w):.2f} "
              f"| {ret(succ):.1f} | {length(succ):.0f} | {ret(trunc):.1f} | {ret(trunc) / length(trunc):.2f} |")


def eval_summary(run):
    rows = [r for r in csv.DictReader(open(run / "eval.csv"))]
    at = lambda lo, hi, k: mean([float(r[k]) for r in rows if lo <= int(r["step"]) <= hi])
    print(f"evaluations (success / mean return): step 0 {at(0, 0, 'success_rate'):.2f} / {at(0, 0, 'mean_return'):.1f}; "
          f"10k–100k {at(10_000, 100_000, 'success_rate'):.2f} / {at(10_000, 100_000, 'mean_return'):.1f}; "
          f"400k–500k {at(400_000, 500_000, 'success_rate'):.2f} / {at(400_000, 500_000, 'mean_return'):.1f}")


def main():
    runs = [Path(a) for a in sys.argv[1:]] or list(complete_runs(Path("results/quadruped")))
    for run in runs:
        print(f"\n### {run}\n")
        eval_summary(run)
        print()
        episode_table(run)


if __name__ == "__main__":
    main()
