#!/usr/bin/env python3
"""Numbers for cbp-comparison.md, from committed files only (no training, stdlib only).

1. Success over steps for AdaptiveObGD vs AdaptiveObGD + CBP (Table 1 runs, seeds 0-2) and the
   rho 1e-5 diagnostic run, read from eval.csv.
2. The CBP replacement schedule per hidden layer. It does not depend on which units are picked:
   a unit replaced at update u is ineligible until update u + 1001, so
   |eligible(t)| = width - #replacements in updates t-1000 .. t-1, and the accumulator follows.
3. How many *pretrained* units per layer are gone by step t under three selection rules:
   pretrained-first (upper bound), uniform over the eligible set (expectation), and
   fresh-first / "nursery" (lower bound; what ranking by outgoing-weight magnitude alone tends
   towards, because a re-initialised unit's outgoing weights start at 0).

4. Outgoing-weight magnitudes of the pretrained checkpoint the runs start from
   (checkpoints/quadruped-reach/ppo.safetensors): how much of each layer's outgoing mass the
   ~101 units an outgoing-weight-only ranking replaces first carry, and the scale of the
   pretrained incoming rows against the bound new units are drawn from.

Run: python3 results/quadruped/diagnostics/cbp_evidence.py   (from the repository root)
"""
import csv
import json
import math
import struct
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
BL = ROOT / "results/archive/world-v1/quadruped/broken-leg"
DIAG = ROOT / "results/quadruped/diagnostics"
WIDTH, MATURITY = 256, 1000
STEPS = [0, 10_000, 20_000, 50_000, 100_000, 200_000, 300_000, 500_000]
REPORT = set(STEPS) | {2_000, 5_000, 150_000}


def read(path):
    with open(path) as f:
        return {int(r["step"]): float(r["success_rate"]) for r in csv.DictReader(f)}


def mean(xs):
    return sum(xs) / len(xs) if xs else float("nan")


def windows(s):
    warm = [v for k, v in s.items() if 10_000 <= k <= 500_000]
    early = [v for k, v in s.items() if 10_000 <= k <= 50_000]
    adapt = [v for k, v in s.items() if k - 1 >= 500_000]
    return mean(early), mean(warm), mean(adapt), max(adapt)


def schedule(rho, total, rule):
    """Per update t = 1..total: cumulative replacements and pretrained units lost, one layer."""
    acc = 0.0
    pre_alive = WIDTH                    # pretrained units never replaced (always eligible after m)
    fresh_mature = 0.0                   # re-initialised units that are mature again (expected count)
    fresh_young = deque()                # (update, count) of replacements not yet mature
    cum = 0
    out = {}
    for t in range(1, total + 1):
        while fresh_young and fresh_young[0][0] <= t - 1 - MATURITY:
            fresh_mature += fresh_young.popleft()[1]
        eligible = (pre_alive + fresh_mature) if t > MATURITY else 0
        if eligible > 0:
            acc += rho * round(eligible)
            if acc >= 1.0:
                n = min(int(acc), round(eligible))
                acc -= int(acc)
                if rule == "pretrained-first":
                    from_pre = min(n, pre_alive)
                elif rule == "fresh-first":
                    from_pre = max(0.0, n - fresh_mature)
                else:  # uniform
                    from_pre = n * pre_alive / eligible
                pre_alive -= from_pre
                fresh_mature -= n - from_pre
                fresh_young.append((t, n))
                cum += n
        if t in REPORT:
            out[t] = (cum, WIDTH - pre_alive)
    return out


def main():
    runs = {
        "adaptive-obgd": [BL / f"quadruped-broken-leg-adaptive-obgd/{s}/eval.csv" for s in range(3)],
        "adaptive-obgd+cbp rho 5e-4": [BL / f"quadruped-broken-leg-adaptive-obgd-cbp/{s}/eval.csv" for s in range(3)],
        "adaptive-obgd+cbp rho 1e-5": [DIAG / "quadruped-broken-leg-adaptive-obgd-cbp-rho1e-5/0/eval.csv"],
    }
    print("## Success rate at selected steps (per seed)\n")
    print("| run | seed | " + " | ".join(f"{s // 1000}k" for s in STEPS) + " | mean 10k-50k | mean 10k-500k | mean after change | max after change |")
    print("|---|---|" + "---|" * (len(STEPS) + 4))
    series = {}
    for name, paths in runs.items():
        for seed, p in enumerate(paths):
            s = read(p)
            series[(name, seed)] = s
            e, w, a, m = windows(s)
            cells = " | ".join(f"{s.get(k, float('nan')):.2f}" for k in STEPS)
            print(f"| {name} | {seed} | {cells} | {e:.3f} | {w:.3f} | {a:.3f} | {m:.2f} |")

    print("\n## Replacement schedule per hidden layer (256 units, maturity 1000)\n")
    print("cum = replacements so far in one layer; lost = pretrained units of that layer re-initialised at least once.\n")
    print("| rho | step | cum | lost, pretrained-first | lost, uniform | lost, fresh-first |")
    print("|---|---|---|---|---|---|")
    sched = {}
    for rho in (5e-4, 1e-5):
        res = {r: schedule(rho, 500_000, r) for r in ("pretrained-first", "uniform", "fresh-first")}
        sched[rho] = res
        for k in [2_000, 5_000, 10_000, 50_000, 100_000, 150_000, 500_000]:
            c = res["uniform"][k][0]
            pf, un, ff = (res[r][k][1] for r in ("pretrained-first", "uniform", "fresh-first"))
            print(f"| {rho:g} | {k // 1000}k | {c} | {pf:.0f} | {un:.0f} | {ff:.0f} |")

    print("\n## Success against cumulative replacements per layer (warm start)\n")
    print("| run | step | cum replacements / layer | success (mean over seeds) |")
    print("|---|---|---|---|")
    for name, rho in (("adaptive-obgd+cbp rho 5e-4", 5e-4), ("adaptive-obgd+cbp rho 1e-5", 1e-5)):
        seeds = [k for k in series if k[0] == name]
        for step in (10_000, 20_000, 50_000, 100_000, 150_000, 200_000, 500_000):
            sr = mean([series[k][step] for k in seeds])
            print(f"| {name} | {step // 1000}k | {sched[rho]['uniform'][step][0]} | {sr:.2f} |")
    checkpoint_stats()


def tensors(path):
    b = path.read_bytes()
    n = struct.unpack("<Q", b[:8])[0]
    head = json.loads(b[8 : 8 + n])
    out = {}
    for k, v in head.items():
        if k == "__metadata__":
            continue
        lo, hi = v["data_offsets"]
        flat = struct.unpack(f"<{(hi - lo) // 4}f", b[8 + n + lo : 8 + n + hi])
        rows, cols = (v["shape"] + [1])[:2]
        out[k] = [flat[r * cols : (r + 1) * cols] for r in range(rows)]
    return out


def checkpoint_stats():
    t = tensors(ROOT / "checkpoints/quadruped-reach/ppo.safetensors")
    print("\n## Pretrained checkpoint: outgoing-weight magnitude per hidden unit\n")
    print("out_mag_i = mean_k |W_out[k,i]| (the factor SEED ranks by, as coded). "
          "share(101 smallest) = their part of the layer's total out_mag. "
          "in-row rms = rms of the pretrained incoming weights; new rows are U(+-b), rms b/sqrt(3).\n")
    print("| net | layer | out_mag min | median | max | share(101 smallest) | in-row rms (pretrained) | new-row rms |")
    print("|---|---|---|---|---|---|---|---|")
    for net, names in (("actor", ["fc1", "fc2", "fc3", "fc4"]), ("critic", ["fc1", "fc2", "fc3", "value"])):
        pre = "actor_mean" if net == "actor" else "critic"
        for l in range(3):
            w_in = t[f"{pre}.{names[l]}.weight"]
            w_out = t[f"{pre}.{names[l + 1]}.weight"]
            mag = sorted(mean([abs(row[i]) for row in w_out]) for i in range(len(w_in)))
            share = sum(mag[:101]) / sum(mag)
            rms_in = math.sqrt(mean([w * w for row in w_in for w in row]))
            bound = 5 / 3 * math.sqrt(3 / len(w_in[0]))
            print(f"| {net} | {l + 1} | {mag[0]:.4f} | {mag[len(mag) // 2]:.4f} | {mag[-1]:.4f} | {share:.3f} "
                  f"| {rms_in:.3f} | {bound / math.sqrt(3):.3f} |")


if __name__ == "__main__":
    main()
