#!/usr/bin/env python3
"""Our quadruped world against the real ManiSkill3 AnymalC-Reach-v1, from identical states.

  python bench/maniskill/compare.py trajectories [--world JSON] [--policy-episodes K]
      Open-loop replays from ManiSkill's reset state: hold (zero actions, 60 steps), each joint +1 for
      20 steps, a scripted trot (100 steps), and the first K episodes of our shipped ppo policy's actions
      as recorded in ManiSkill (bench/maniskill/out/ms_eval_ppo_mean.json). Reports per quantity the
      first step where |ours - ManiSkill| exceeds a tolerance and the RMS difference.
  python bench/maniskill/compare.py onestep [--world JSON] [--policy-episodes K]
      Teacher forcing: for every step t of the recorded policy episodes, set our world to ManiSkill's
      state at t, apply action t, compare with ManiSkill's state at t+1 (the per-step model error,
      free of compounding). Also reports how far past their limits the joints go in each simulator.
  python bench/maniskill/compare.py success [--world JSON] [--episodes N]
      Success / fall / final distance of the shipped ppo and ppo-ln policies in ManiSkill (from the
      `ms.py eval` files in out/) and in our world on the same goals, stochastic and mean actions.

--world is passed to the Rust example (e.g. '{"joint_model": "multibody"}', '{"clamp_targets": true}',
'{"solver_iterations": 8}'); see sim-proc/examples/replay.rs.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
OUT = HERE / "out"
sys.path.insert(0, str(HERE))

JOINTS = ["LF_HAA", "RF_HAA", "LH_HAA", "RH_HAA", "LF_HFE", "RF_HFE", "LH_HFE", "RH_HFE",
          "LF_KFE", "RF_KFE", "LH_KFE", "RH_KFE"]
LIMITS = np.array([[-0.51, 0.49], [-0.49, 0.51], [-0.51, 0.49], [-0.49, 0.51],
                   [-0.1, 0.9], [-0.1, 0.9], [-0.9, 0.1], [-0.9, 0.1],
                   [-1.3, -0.3], [-1.3, -0.3], [0.3, 1.3], [0.3, 1.3]])
STANDING = {"base_pos": [0.0, 0.0, 0.545], "base_quat": [1.0, 0.0, 0.0, 0.0], "base_linvel": [0.0] * 3,
            "base_angvel": [0.0] * 3,
            "qpos": [0.03, -0.03, 0.03, -0.03, 0.4, 0.4, -0.4, -0.4, -0.8, -0.8, 0.8, 0.8], "qvel": [0.0] * 12}
# quantity -> tolerance for "the trajectories have parted"
TOL = {"qpos": 0.02, "qvel": 0.2, "base_pos": 0.01, "base_quat": 0.01, "base_linvel": 0.05,
       "base_angvel": 0.1, "foot_forces": 10.0, "distance": 0.02}


def rust(request, world):
    """Run the request through our world (sim-proc/examples/replay.rs)."""
    request = dict(request, world=world)
    OUT.mkdir(exist_ok=True)
    req, res = OUT / "rust_request.json", OUT / "rust_result.json"
    req.write_text(json.dumps(request))
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", str(ROOT / "target"))
    subprocess.run(["cargo", "run", "--quiet", "--release", "-p", "sim-proc", "--example", "replay", "--",
                    str(req), str(res)], cwd=ROOT, env=env, check=True)
    return json.loads(res.read_text())


_reach = None


def maniskill():
    global _reach
    if _reach is None:
        import ms
        _reach = ms.Reach()
    return _reach


def ms_replay(request):
    import ms
    return ms.replay(maniskill(), request)


def trot(steps=100, period=10, amp=1.0):
    """Diagonal pairs (LF+RH, RF+LH) swing HFE and KFE in antiphase: a crude open-loop trot."""
    out = []
    for t in range(steps):
        s = amp * np.sign(np.sin(2 * np.pi * t / period))
        a = np.zeros(12)
        for leg, phase in [(0, 1), (3, 1), (1, -1), (2, -1)]:
            sign = 1 if leg < 2 else -1  # hind legs bend the other way
            a[4 + leg] = phase * s * 0.6 * sign
            a[8 + leg] = -phase * s * 0.6 * sign
        out.append(a.tolist())
    return out


def scripted():
    eps = [("hold", [[0.0] * 12] * 60)]
    for j, name in enumerate(JOINTS):
        a = [0.0] * 12
        a[j] = 1.0
        eps.append((f"+1 {name}", [a] * 20))
    eps.append(("trot", trot()))
    return eps


def policy_episodes(k, file="ms_eval_ppo_mean.json"):
    path = OUT / file
    if not path.exists():
        sys.exit(f"{path} missing: run `ms.py eval --checkpoint checkpoints/quadruped-reach/ppo.safetensors --mean"
                 f" --episodes 100 --out {path}` first")
    rows = json.loads(path.read_text())["episodes"][:k]
    return [(f"ppo seed {r['seed']}", r["actions"], r["goal"], r) for r in rows]


def diff(a, b, key):
    x, y = np.array([s[key] for s in a], dtype=float), np.array([s[key] for s in b], dtype=float)
    n = min(len(x), len(y))
    d = np.abs(x[:n] - y[:n])
    if key == "base_quat":  # q and -q are the same rotation
        d = np.minimum(d, np.abs(x[:n] + y[:n]))
    return d.reshape(n, -1)


def report_pair(name, ours, theirs, per_joint=False):
    line = [f"{name:<16}"]
    firsts = {}
    for key, tol in TOL.items():
        d = diff(ours, theirs, key)
        if key == "foot_forces":  # at the reset both report a previous step's contacts
            d[0] = 0
        over = np.nonzero(d.max(axis=1) > tol)[0]
        first = int(over[0]) if len(over) else None
        firsts[key] = first
        rms = float(np.sqrt((d ** 2).mean()))
        line.append(f"{key}:{'-' if first is None else first:>4}/{rms:.3g}")
    print("  ".join(line))
    if per_joint:
        d = diff(ours, theirs, "qpos")
        print("    qpos RMS per joint: " + " ".join(f"{n}={v:.3f}" for n, v in zip(JOINTS, np.sqrt((d ** 2).mean(0)))))
    return firsts


def cmd_trajectories(args):
    world = json.loads(args.world)
    eps = [(n, a, [2.5, 0.0], None) for n, a in scripted()] + policy_episodes(args.policy_episodes)
    request = {"episodes": [{"init": STANDING, "goal": g, "actions": a} for _, a, g, _ in eps]}
    ours = rust(request, world)["episodes"]
    theirs = ms_replay(request)["episodes"]
    print(f"world {world}: first step past tolerance / RMS difference, per quantity (tolerances {TOL})")
    for (name, *_), o, t in zip(eps, ours, theirs):
        report_pair(name, o["steps"], t["steps"], per_joint=name.startswith("ppo"))
    # the single-joint responses, read as the first control step and the final value
    print("\nsingle joint, +1 for 20 steps: joint position after 1 step and after 20 (ours | ManiSkill), limit")
    for (name, *_), o, t in zip(eps, ours, theirs):
        if name.startswith("+1"):
            j = JOINTS.index(name[3:])
            q0 = STANDING["qpos"][j]
            print(f"  {name[3:]:<7} d1 {o['steps'][1]['qpos'][j] - q0:+.4f} | {t['steps'][1]['qpos'][j] - q0:+.4f}"
                  f"   q20 {o['steps'][-1]['qpos'][j]:+.4f} | {t['steps'][-1]['qpos'][j]:+.4f}   limit {LIMITS[j].tolist()}")
    for (name, *_), o, t in zip(eps, ours, theirs):
        if name in ("hold", "trot"):
            print(f"{name}: final base z ours {o['steps'][-1]['base_pos'][2]:.4f} ManiSkill {t['steps'][-1]['base_pos'][2]:.4f};"
                  f" final base xy ours {np.round(o['steps'][-1]['base_pos'][:2], 3).tolist()}"
                  f" ManiSkill {np.round(t['steps'][-1]['base_pos'][:2], 3).tolist()}")


def over_limits(traj):
    q = np.array([s["qpos"] for s in traj])
    return np.maximum(0, np.maximum(LIMITS[:, 0] - q, q - LIMITS[:, 1]))


def cmd_onestep(args):
    world = json.loads(args.world)
    eps = policy_episodes(args.policy_episodes)
    import ms
    reach = maniskill()
    # ManiSkill's own trajectories with full state at every step (replayed from its reset state)
    request = {"episodes": [{"init": STANDING, "goal": g, "actions": a} for _, a, g, _ in eps]}
    theirs = ms.replay(reach, request)["episodes"]
    singles = []
    for (_, acts, goal, _), t in zip(eps, theirs):
        steps = t["steps"]
        for i in range(len(steps) - 1):
            init = {k: steps[i][k] for k in STANDING}
            singles.append(({"init": init, "goal": goal, "actions": [acts[i]]}, steps[i + 1]))
    ours = rust({"episodes": [s for s, _ in singles]}, world)["episodes"]
    # ManiSkill set to its own state and stepped again: what state setting alone costs (contact warm start)
    check = ms.replay(reach, {"episodes": [s for s, _ in singles[:: max(1, len(singles) // 100)]]})["episodes"]
    print(f"world {world}: one control step from ManiSkill's state, {len(singles)} steps of "
          f"{len(eps)} ppo episodes; error of the next state against ManiSkill's")
    print(f"{'quantity':<12} {'RMS ours':>10} {'RMS MS-reset':>13} {'ManiSkill step RMS':>19}")
    for key in ["qpos", "qvel", "base_pos", "base_quat", "base_linvel", "base_angvel", "foot_forces"]:
        err = np.array([np.array(o["steps"][1][key]) - np.array(ref[key]) for o, (_, ref) in zip(ours, singles)])
        idx = list(range(0, len(singles), max(1, len(singles) // 100)))
        err_ms = np.array([np.array(c["steps"][1][key]) - np.array(singles[i][1][key]) for c, i in zip(check, idx)])
        change = np.array([np.array(ref[key]) - np.array(s["init"].get(key, ref[key])) for s, ref in singles]) \
            if key in STANDING else np.zeros(1)
        print(f"{key:<12} {np.sqrt((err ** 2).mean()):>10.4f} {np.sqrt((err_ms ** 2).mean()):>13.4f}"
              f" {np.sqrt((change ** 2).mean()):>19.4f}")
    err_v = np.array([np.array(o["steps"][1]["base_linvel"]) - np.array(ref["base_linvel"]) for o, (_, ref) in zip(ours, singles)])
    print(f"mean base velocity error per step (ours - ManiSkill), world xyz: {np.round(err_v.mean(0), 4).tolist()}")
    err_q = np.array([np.array(o["steps"][1]["qpos"]) - np.array(ref["qpos"]) for o, (_, ref) in zip(ours, singles)])
    print("qpos RMS error per joint: " + " ".join(f"{n}={v:.4f}" for n, v in zip(JOINTS, np.sqrt((err_q ** 2).mean(0)))))
    # how far past the limits each simulator lets the joints go, one step from the same state
    ov_o = np.array([over_limits(o["steps"][1:])[0] for o in ours])
    ov_t = np.array([over_limits([ref])[0] for _, ref in singles])
    for name, ov in [("ours", ov_o), ("ManiSkill", ov_t)]:
        print(f"past a limit after the step, {name}: max {ov.max():.3f} rad, joint-steps > 0.05 rad "
              f"{(ov > 0.05).mean() * 100:.2f} %, HFE max {ov[:, 4:8].max():.3f}")


def cmd_success(args):
    world = json.loads(args.world)
    rows = []
    for ck, ln in [("ppo", False), ("ppo-ln", True)]:
        for mode in ["stoch", "mean"]:
            path = OUT / f"ms_eval_{ck}_{mode}.json"
            if not path.exists():
                print(f"{path} missing (ms.py eval ...)")
                continue
            m = json.loads(path.read_text())
            eps = m["episodes"][: args.episodes]
            goals = [e["goal"] for e in eps]
            req = {"policy": {"checkpoint": str(ROOT / f"checkpoints/quadruped-reach/{ck}.safetensors"),
                              "layer_norm": ln, "mean_actions": mode == "mean", "seed": 0, "goals": goals}}
            o = rust(req, world)
            n = len(eps)
            ms_s = sum(e["success"] for e in eps) / n
            ms_f = sum(e["fail"] for e in eps) / n
            ms_d = sum(e["final_distance"] for e in eps) / n
            rows.append((ck, mode, n, ms_s, ms_f, ms_d, o["success_rate"], o["fall_rate"], o["mean_final_distance"]))
    print(f"world {world}; same goals (ManiSkill seeds 0..N-1) in both")
    print(f"{'policy':<8} {'actions':<7} {'N':>4} | {'MS success':>10} {'MS fall':>8} {'MS dist':>8} | "
          f"{'our success':>11} {'our fall':>8} {'our dist':>8}")
    for r in rows:
        print(f"{r[0]:<8} {r[1]:<7} {r[2]:>4} | {r[3]:>10.3f} {r[4]:>8.3f} {r[5]:>8.3f} | {r[6]:>11.3f} {r[7]:>8.3f} {r[8]:>8.3f}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cmd", choices=["trajectories", "onestep", "success"])
    p.add_argument("--world", default="{}", help="JSON world knobs for our side")
    p.add_argument("--policy-episodes", type=int, default=5)
    p.add_argument("--episodes", type=int, default=100)
    args = p.parse_args()
    {"trajectories": cmd_trajectories, "onestep": cmd_onestep, "success": cmd_success}[args.cmd](args)


if __name__ == "__main__":
    main()
