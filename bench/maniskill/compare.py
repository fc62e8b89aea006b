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
  python bench/maniskill/compare.py success [--world JSON] [--episodes N] [--checkpoint-dir D] [--tag T]
      Success / fall / final distance of the shipped ppo and ppo-ln policies in ManiSkill (from the
      `ms.py eval` files in out/) and in our world on the same goals, stochastic and mean actions.

  python bench/maniskill/compare.py speed [--world JSON]
      µs per control step of our world under the hold policy, against the task's world in the same run.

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


def cargo_example(example, request, stem):
    """Run a JSON request through one of sim-proc's examples; its JSON answer (files out/<stem>_*.json)."""
    OUT.mkdir(exist_ok=True)
    req, res = OUT / f"{stem}_request.json", OUT / f"{stem}_result.json"
    req.write_text(json.dumps(request))
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", str(ROOT / "target"))
    subprocess.run(["cargo", "run", "--quiet", "--release", "-p", "sim-proc", "--example", example, "--",
                    str(req), str(res)], cwd=ROOT, env=env, check=True)
    return json.loads(res.read_text())


def rust(request, world):
    """Run the request through our world (sim-proc/examples/replay.rs)."""
    return cargo_example("replay", dict(request, world=world), "rust")


_reach = None
MS_SIM_CONFIG = None  # ManiSkill SimConfig overrides (--ms-sim-config)


def maniskill():
    global _reach
    if _reach is None:
        import ms
        _reach = ms.Reach(MS_SIM_CONFIG)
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
    # joint-velocity error of each leg's joints, split by whether that foot touches the ground in
    # ManiSkill before the step (stance) or not (swing): drive error shows in swing, contact error in stance
    err_qd = np.array([np.array(o["steps"][1]["qvel"]) - np.array(ref["qvel"]) for o, (_, ref) in zip(ours, singles)])
    print("qvel RMS error per joint: " + " ".join(f"{n}={v:.3f}" for n, v in zip(JOINTS, np.sqrt((err_qd ** 2).mean(0)))))
    stance = []
    for (s, ref), t_prev in zip(singles, [None] + [r for _, r in singles[:-1]]):
        stance.append(np.array(t_prev["foot_forces"]) > 1.0 if t_prev is not None else np.zeros(4, bool))
    stance = np.array(stance)
    for leg in range(4):
        cols = [leg, 4 + leg, 8 + leg]
        e_st = err_qd[stance[:, leg]][:, cols]
        e_sw = err_qd[~stance[:, leg]][:, cols]
        rms = lambda e: float(np.sqrt((e ** 2).mean())) if e.size else float("nan")  # noqa: E731
        print(f"leg {JOINTS[leg][:2]}: qvel RMS error stance {rms(e_st):.3f} ({len(e_st)} steps), swing {rms(e_sw):.3f} ({len(e_sw)})")
    # foot contact (> 1 N) after the step: how often the two simulators disagree, and the joint-velocity
    # error of that leg when they agree and when they do not
    c_ms = np.array([np.array(ref["foot_forces"]) > 1.0 for _, ref in singles])
    c_us = np.array([np.array(o["steps"][1]["foot_forces"]) > 1.0 for o in ours])
    agree = c_ms == c_us
    leg_err = np.stack([np.sqrt((err_qd[:, [k, 4 + k, 8 + k]] ** 2).mean(1)) for k in range(4)], 1)
    print(f"foot contact after the step: ManiSkill {c_ms.mean() * 100:.1f} %, ours {c_us.mean() * 100:.1f} % of "
          f"foot-steps; disagree {100 - agree.mean() * 100:.1f} % (ManiSkill only {(c_ms & ~c_us).mean() * 100:.1f} %, "
          f"ours only {(~c_ms & c_us).mean() * 100:.1f} %); leg qvel RMS error where they agree "
          f"{np.sqrt((leg_err[agree] ** 2).mean()):.3f}, disagree {np.sqrt((leg_err[~agree] ** 2).mean()):.3f}")
    # joint-velocity error where ManiSkill ends the step at a joint limit (within 0.01 rad) or not
    q_next = np.array([ref["qpos"] for _, ref in singles])
    at_limit = (np.abs(q_next - LIMITS[:, 0]) < 0.01) | (np.abs(q_next - LIMITS[:, 1]) < 0.01)
    for name, mask in [("at a limit", at_limit), ("inside", ~at_limit)]:
        print(f"qvel RMS error, joint-steps {name} in ManiSkill after the step: "
              f"{np.sqrt((err_qd[mask] ** 2).mean()):.3f} ({mask.mean() * 100:.1f} % of joint-steps)")
    kfe_front = at_limit[:, 8:10]
    print(f"front KFE at a limit {kfe_front.mean() * 100:.1f} % of steps; their qvel RMS error there "
          f"{np.sqrt((err_qd[:, 8:10][kfe_front] ** 2).mean()):.3f}, elsewhere {np.sqrt((err_qd[:, 8:10][~kfe_front] ** 2).mean()):.3f}")
    # how far past the limits each simulator lets the joints go, one step from the same state
    ov_o = np.array([over_limits(o["steps"][1:])[0] for o in ours])
    ov_t = np.array([over_limits([ref])[0] for _, ref in singles])
    for name, ov in [("ours", ov_o), ("ManiSkill", ov_t)]:
        print(f"past a limit after the step, {name}: max {ov.max():.3f} rad, joint-steps > 0.05 rad "
              f"{(ov > 0.05).mean() * 100:.2f} %, HFE max {ov[:, 4:8].max():.3f}")


def cmd_success(args):
    world = json.loads(args.world)
    rows = []
    ck_dir = pathlib.Path(args.checkpoint_dir) if args.checkpoint_dir else ROOT / "checkpoints/quadruped-reach"
    for ck, ln in [("ppo", False), ("ppo-ln", True)]:
        for mode in ["stoch", "mean"]:
            path = OUT / f"ms_eval_{args.tag}{ck}_{mode}.json"
            if not path.exists():
                print(f"{path} missing (ms.py eval ...)")
                continue
            m = json.loads(path.read_text())
            eps = m["episodes"][: args.episodes]
            goals = [e["goal"] for e in eps]
            req = {"policy": {"checkpoint": str(ck_dir / f"{ck}.safetensors"),
                              "layer_norm": ln, "mean_actions": mode == "mean", "seed": 0, "goals": goals,
                              "record": True}}
            o = rust(req, world)
            ov = np.concatenate([over_limits(e["trajectory"]) for e in o["episodes"]])
            n = len(eps)
            ms_s = sum(e["success"] for e in eps) / n
            ms_f = sum(e["fail"] for e in eps) / n
            ms_d = sum(e["final_distance"] for e in eps) / n
            rows.append((ck, mode, n, ms_s, ms_f, ms_d, o["success_rate"], o["fall_rate"], o["mean_final_distance"],
                         ov.max(), (ov > 0.05).mean() * 100, sum(e["diverged"] for e in o["episodes"])))
    print(f"world {world}; same goals (ManiSkill seeds 0..N-1) in both")
    print(f"{'policy':<8} {'actions':<7} {'N':>4} | {'MS success':>10} {'MS fall':>8} {'MS dist':>8} | "
          f"{'our success':>11} {'our fall':>8} {'our dist':>8} | our joints past limits: max, % > 0.05 rad | diverged")
    for r in rows:
        print(f"{r[0]:<8} {r[1]:<7} {r[2]:>4} | {r[3]:>10.3f} {r[4]:>8.3f} {r[5]:>8.3f} | {r[6]:>11.3f} {r[7]:>8.3f} {r[8]:>8.3f}"
              f" | {r[9]:.3f} rad, {r[10]:.2f} % | {r[11]}")


def cmd_speed(args):
    world = json.loads(args.world)
    rows = {"shipped": [], "this": []}
    for _ in range(3):  # interleaved, so load from other work on the host hits both alike
        rows["shipped"].append(rust({"time_hold_steps": 3000}, {})["us_per_control_step"])
        rows["this"].append(rust({"time_hold_steps": 3000}, world)["us_per_control_step"])
    s, t = min(rows["shipped"]), min(rows["this"])
    print(f"world {world}: {t:.0f} µs per control step ({1e6 / t:.0f}/s), task's world {s:.0f} µs ({1e6 / s:.0f}/s);"
          f" cost ×{t / s:.2f}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cmd", choices=["trajectories", "onestep", "success", "speed"])
    p.add_argument("--world", default="{}", help="JSON world knobs for our side")
    p.add_argument("--policy-episodes", type=int, default=5)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--checkpoint-dir", default=None,
                   help="success: the ppo/ppo-ln checkpoints to run in our world (default checkpoints/quadruped-reach)")
    p.add_argument("--tag", default="",
                   help="success: read out/ms_eval_<tag><ppo|ppo-ln>_<stoch|mean>.json (e.g. 'v2-s1000-')")
    p.add_argument("--ms-sim-config", default=None,
                   help="ManiSkill SimConfig overrides as JSON for the ManiSkill side of trajectories/onestep")
    args = p.parse_args()
    global MS_SIM_CONFIG
    MS_SIM_CONFIG = json.loads(args.ms_sim_config) if args.ms_sim_config else None
    {"trajectories": cmd_trajectories, "onestep": cmd_onestep, "success": cmd_success, "speed": cmd_speed}[args.cmd](args)


if __name__ == "__main__":
    main()
