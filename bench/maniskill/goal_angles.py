#!/usr/bin/env python3
"""Goal-shift diagnostic: do the shipped quadruped checkpoints "freeze" on far, off-axis goals in the real
ManiSkill3 too, or only in our world?

  python bench/maniskill/goal_angles.py [--reps 10] [--shifted 50] [--rerun] [--nice 15]
                                        [--replay-bin target/release/examples/replay]
                                        [--out-dir results/quadruped/diagnostics/goal-shift]

Goals (the same list on both sides, written to out/goal_angles/goals.json):
  * the grid: angle θ ∈ {0, 20, 35, 50, 60}° from the robot's heading (+x), distance r ∈ {2.5, 3.9} m,
    --reps identical goals per (θ, r) cell;
  * --shifted goals from the goal-shift scenario's shifted distribution, x ~ U(2, 3), y ~ U(2, 4),
    drawn with numpy.random.default_rng(0) (x for all goals first, then y).
For each checkpoint (ppo, ppo-ln), stochastic actions, one episode per goal:
  * ManiSkill: `ms.py eval --goals` (AnymalC-Reach-v1 as registered, CPU PhysX; episode i reset with seed
    i, then the goal placed and the observation recomputed); its own torch rng for the action noise;
  * ours: the `replay` example's policy mode (our task's world, standing keyframe at the origin, the
    goal set, our rng for the noise), every step recorded, from which the minimum distance is taken.
Per episode: success, fall, steps, final distance, minimum base-to-goal xy distance over the episode,
the base's final xy and its net displacement from the start. Printed: one markdown table per cell and
simulator (success, fall, mean min distance, mean displacement, mean steps). Raw outputs stay in
out/goal_angles/ (git-ignored; the ManiSkill files are reused unless --rerun); the compact summary
(every episode's numbers, no trajectories) goes to OUT_DIR/summary.json and the table to OUT_DIR/table.md.
Needs MS_ASSET_DIR (see README.md, Setup) and the prebuilt replay example (`cargo build --release -p
sim-proc --example replay`).
"""

import argparse
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
RAW = HERE / "out" / "goal_angles"
ANGLES = [0, 20, 35, 50, 60]
RADII = [2.5, 3.9]
CKPTS = [("ppo", False), ("ppo-ln", True)]
SIMS = ["ManiSkill", "ours"]


def make_goals(reps, shifted):
    goals, cells = [], []
    for th in ANGLES:
        for r in RADII:
            for _ in range(reps):
                goals.append([r * math.cos(math.radians(th)), r * math.sin(math.radians(th))])
                cells.append(f"r={r} θ={th}°")
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(2.0, 3.0, shifted), rng.uniform(2.0, 4.0, shifted)
    for x, y in zip(xs, ys):
        goals.append([float(x), float(y)])
        cells.append("shifted U(2,3)×U(2,4)")
    return goals, cells


def run_ours(binary, ck, ln, goals, nice):
    req = RAW / f"ours_{ck}.req.json"
    out = RAW / f"ours_{ck}.json"
    req.write_text(json.dumps({"policy": {"checkpoint": str(ROOT / f"checkpoints/quadruped-reach/{ck}.safetensors"),
                                          "layer_norm": ln, "mean_actions": False, "seed": 0, "goals": goals,
                                          "record": True}}))
    subprocess.run(["nice", "-n", str(nice), str(binary), str(req), str(out)], check=True)
    d = json.loads(out.read_text())
    rows = []
    for e in d["episodes"]:
        g, tr = e["goal"], e["trajectory"]
        start, end = tr[0]["base_pos"], tr[-1]["base_pos"]
        rows.append({"goal": g, "success": e["success"], "fail": e["fail"], "steps": e["steps"],
                     "final_distance": e["final_distance"],
                     "min_distance": min(math.hypot(g[0] - s["base_pos"][0], g[1] - s["base_pos"][1]) for s in tr),
                     "final_base_xy": end[:2], "start_base_xy": start[:2]})
    return rows


def run_ms(ck, ln, goals_file, n, nice, rerun):
    out = RAW / f"ms_{ck}.json"
    if rerun or not out.exists() or len(json.loads(out.read_text())["episodes"]) != n:
        cmd = ["nice", "-n", str(nice), sys.executable, str(HERE / "ms.py"), "eval", "--checkpoint",
               str(ROOT / f"checkpoints/quadruped-reach/{ck}.safetensors"), "--goals", str(goals_file),
               "--seed0", "0", "--out", str(out)] + (["--layer-norm"] if ln else [])
        subprocess.run(cmd, check=True)
    d = json.loads(out.read_text())
    return [{"goal": e["goal"], "success": e["success"], "fail": e["fail"], "steps": e["steps"],
             "final_distance": e["final_distance"], "min_distance": e["min_distance"],
             "final_base_xy": e["final_base_xy"], "start_base_xy": e["init"]["base_pos"][:2]}
            for e in d["episodes"]]


def aggregate(rows):
    disp = [math.hypot(r["final_base_xy"][0] - r["start_base_xy"][0], r["final_base_xy"][1] - r["start_base_xy"][1])
            for r in rows]
    return {"episodes": len(rows),
            "success": float(np.mean([r["success"] for r in rows])),
            "fall": float(np.mean([r["fail"] for r in rows])),
            "min_distance": float(np.mean([r["min_distance"] for r in rows])),
            "final_distance": float(np.mean([r["final_distance"] for r in rows])),
            "displacement": float(np.mean(disp)),
            "steps": float(np.mean([r["steps"] for r in rows]))}


def compact(rows):
    """Per-episode numbers, rounded, for the committed summary."""
    r3 = lambda v: [round(float(x), 3) for x in v]  # noqa: E731
    return [{"goal": r3(r["goal"]), "success": bool(r["success"]), "fail": bool(r["fail"]), "steps": r["steps"],
             "final_distance": round(r["final_distance"], 3), "min_distance": round(r["min_distance"], 3),
             "final_base_xy": r3(r["final_base_xy"])} for r in rows]


def table(summary, cell_names):
    lines = ["| policy | goal cell | episodes | success: ManiSkill / ours | fall: ManiSkill / ours "
             "| min distance (m): ManiSkill / ours | displacement (m): ManiSkill / ours | steps: ManiSkill / ours |",
             "|---|---|---|---|---|---|---|---|"]
    for ck, _ in CKPTS:
        for c in cell_names:
            a, b = summary[ck]["cells"][c]["ManiSkill"], summary[ck]["cells"][c]["ours"]
            lines.append(f"| {ck} | {c} | {a['episodes']} | {a['success']:.2f} / {b['success']:.2f} | "
                         f"{a['fall']:.2f} / {b['fall']:.2f} | {a['min_distance']:.2f} / {b['min_distance']:.2f} | "
                         f"{a['displacement']:.2f} / {b['displacement']:.2f} | {a['steps']:.0f} / {b['steps']:.0f} |")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--shifted", type=int, default=50)
    p.add_argument("--rerun", action="store_true", help="run ManiSkill again even if its outputs exist")
    p.add_argument("--nice", type=int, default=15)
    p.add_argument("--replay-bin", default=str(ROOT / "target/release/examples/replay"))
    p.add_argument("--out-dir", default=str(ROOT / "results/quadruped/diagnostics/goal-shift"))
    args = p.parse_args()
    if "MS_ASSET_DIR" not in os.environ:
        sys.exit("set MS_ASSET_DIR (see bench/maniskill/README.md, Setup)")
    RAW.mkdir(parents=True, exist_ok=True)
    goals, cells = make_goals(args.reps, args.shifted)
    goals_file = RAW / "goals.json"
    if goals_file.exists() and json.loads(goals_file.read_text()) != goals:
        args.rerun = True  # another goal list: the ManiSkill files are stale
    goals_file.write_text(json.dumps(goals))
    cell_names = list(dict.fromkeys(cells))
    summary = {"goals": goals, "cells_of_goals": cells, "reps": args.reps, "shifted": args.shifted,
               "actions": "stochastic", "ms_seeds": "episode i reset with seed i; torch Generator seed 0",
               "ours_seed": 0}
    for ck, ln in CKPTS:
        per_sim = {"ManiSkill": run_ms(ck, ln, goals_file, len(goals), args.nice, args.rerun),
                   "ours": run_ours(args.replay_bin, ck, ln, goals, args.nice)}
        for s, rows in per_sim.items():
            assert len(rows) == len(goals), s
            assert np.allclose([r["goal"] for r in rows], goals, atol=1e-5), f"{s}: goals differ"
        summary[ck] = {"cells": {c: {s: aggregate([r for r, cc in zip(per_sim[s], cells) if cc == c]) for s in SIMS}
                                 for c in cell_names},
                       "episodes": {s: compact(per_sim[s]) for s in SIMS}}
    md = table(summary, cell_names)
    print(md)
    out = pathlib.Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, separators=(",", ":")))
    (out / "table.md").write_text(md + "\n")


if __name__ == "__main__":
    main()
