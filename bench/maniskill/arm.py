#!/usr/bin/env python3
"""Push cube's Panda arm: drive response per joint in ManiSkill's PushCube-v1 and in our world, and cost.

  python bench/maniskill/arm.py speed [--steps 3] [--sim-config JSON] [--world JSON]
      From the keyframe with zero velocity (identical in both), arm held (a = 0), gripper open, one arm
      joint driven a = +1 for K steps, each joint in turn: its travel after each step, ours | ManiSkill,
      and the ratio after the first step. Also prints the massless-drive limit 0.1·(1 − (1 + h·K/D)^−(0.05/h))
      for sub-step h = 10 ms / n (the drive discretised n times per physics step).
  python bench/maniskill/arm.py cost [--world JSON] [--steps 2000]
      µs per control step (hold policy) of our push-cube world with the knobs against the shipped
      settings, interleaved 3 times, best of each.

--sim-config: ManiSkill SimConfig overrides, e.g. '{"scene_config": {"solver_position_iterations": 60}}'.
--world: our world's knobs (sim-proc/examples/arms.rs), e.g. '{"solver_iterations": 4}'.
"""

import argparse
import json
import pathlib
import sys

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import table  # noqa: E402


def massless(n, k=1e3, d=1e2, dt=0.01, substeps=5, scale=0.1):
    """First-step travel of a massless joint under a PD drive discretised (implicit Euler) n times per step."""
    return scale * (1 - (1 + dt / n * k / d) ** -(substeps * n))


def cmd_speed(args):
    import ms
    arm = ms.Arm("push-cube", json.loads(args.sim_config) if args.sim_config else None)
    theirs = ms.arm_step(arm, range(7), args.steps)
    rest = theirs["rest"]
    eps = []
    for j in range(7):
        a = [0.0] * 8
        a[j] = 1.0
        a[7] = 1.0
        eps.append({"qpos": rest, "object": {"p": [0.0, 0.0, 0.02]}, "actions": [a] * args.steps})
    ours = table.arms({"task": "push-cube", "world": json.loads(args.world), "episodes": eps})["episodes"]
    sc = arm.u.sim_config.scene_config
    print(f"ManiSkill TGS {sc.solver_position_iterations}/{sc.solver_velocity_iterations}, ours {args.world}: "
          f"joint travel after each of {args.steps} steps at a = +1, ours | ManiSkill")
    for j, (o, t) in enumerate(zip(ours, theirs["tests"])):
        mine = [s["qpos"][j] - rest[j] for s in o["steps"][1:]]
        ref = [q[j] - rest[j] for q in t["qpos"][1:]]
        print(f"  panda_joint{j + 1}: " + "  ".join(f"{a:.5f}|{b:.5f}" for a, b in zip(mine, ref))
              + f"   first step ours/ManiSkill {mine[0] / ref[0]:.3f}")
    print("massless-drive limit of the first step for n drive updates per 10 ms: "
          + ", ".join(f"n={n}: {massless(n):.5f}" for n in (1, 2, 4, 15, 1000)))


def cmd_cost(args):
    world = json.loads(args.world)
    rows = {"shipped": [], "this": []}
    for _ in range(3):
        for name, w in [("shipped", {}), ("this", world)]:
            r = table.arms({"task": "push-cube", "world": w, "time_hold_steps": args.steps})
            rows[name].append(r["us_per_control_step"])
    s, t = min(rows["shipped"]), min(rows["this"])
    print(f"push-cube, world {world}: {t:.0f} µs per control step ({1e6 / t:.0f}/s), shipped {s:.0f} µs "
          f"({1e6 / s:.0f}/s); +{t - s:.0f} µs, ×{t / s:.2f}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cmd", choices=["speed", "cost"])
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--sim-config", default=None)
    p.add_argument("--world", default="{}")
    args = p.parse_args()
    if args.steps is None:
        args.steps = 3 if args.cmd == "speed" else 2000
    {"speed": cmd_speed, "cost": cmd_cost}[args.cmd](args)


if __name__ == "__main__":
    main()
