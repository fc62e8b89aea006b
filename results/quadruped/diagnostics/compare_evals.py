#!/usr/bin/env python3
"""Two runs' evaluations side by side (README.md, "Our learner in the real ManiSkill3"): success at
every evaluation step both have, and per window the mean and max success and the mean return.
Standard library only; run from the repository root:

    python3 results/quadruped/diagnostics/compare_evals.py RUN_DIR_A RUN_DIR_B [--every 50000] [--windows 0,100000,300000,600000]
"""
import argparse
import csv
from pathlib import Path


def evals(run):
    return {int(r["step"]): r for r in csv.DictReader(open(Path(run) / "eval.csv"))}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--every", type=int, default=50_000, help="print the row of every this many steps")
    ap.add_argument("--windows", default="0,100000,300000,600000", help="window edges (steps)")
    x = ap.parse_args()
    a, b = evals(x.a), evals(x.b)
    both = sorted(set(a) & set(b))
    print(f"A = {x.a}\nB = {x.b}\n")
    print("| step | success A | success B | return A | return B |")
    print("|---|---|---|---|---|")
    for s in both:
        if s % x.every == 0 or s == both[-1]:
            print(f"| {s // 1000}k | {float(a[s]['success_rate']):.2f} | {float(b[s]['success_rate']):.2f} "
                  f"| {float(a[s]['mean_return']):.1f} | {float(b[s]['mean_return']):.1f} |")
    edges = [int(e) for e in x.windows.split(",")]
    print("\n| window (step > lo, ≤ hi) | evaluations | mean success A | mean success B | max A | max B |")
    print("|---|---|---|---|---|---|")
    for lo, hi in zip(edges, edges[1:]):
        w = [s for s in both if lo < s <= hi]
        if not w:
            continue
        sa = [float(a[s]["success_rate"]) for s in w]
        sb = [float(b[s]["success_rate"]) for s in w]
        print(f"| {lo // 1000}k–{hi // 1000}k | {len(w)} | {sum(sa) / len(sa):.3f} | {sum(sb) / len(sb):.3f} "
              f"| {max(sa):.2f} | {max(sb):.2f} |")


if __name__ == "__main__":
    main()
