#!/usr/bin/env python3
"""Where transport-box's return differs between ManiSkill's UnitreeG1TransportBox-v1 and our world.

  python bench/maniskill/box.py stages [--ckpt ppo] [--mode mean] [--world JSON]
      Closed loop: the ManiSkill episodes of out/ms_eval_transport-box_<ckpt>_<mode>.json (written by
      table.py / ms.py eval --task transport-box) against our world started from the same states with the
      same checkpoint: mean reward per step and how often each stage holds (facing the start table,
      box grasped, box over the destination), in 10-step bins, and the step the torso first faces the box;
      where the files have them, the torso angle and hand-box contact after step 30. --file: another
      ManiSkill file of that checkpoint and mode (e.g. one made with --sim-config).
  python bench/maniskill/box.py joint [--joints 0,1,2] [--steps 10] [--sim-config JSON] [--world JSON]
      Open loop, no contact: from the reset pose with zero velocity, one joint driven a = +1 (the rest
      a = 0) for K steps in both simulators: joint travel per step.
  python bench/maniskill/box.py replay [--ckpt ppo] [--episodes 10] [--sim-config JSON] [--world JSON]
      Open loop: ManiSkill's recorded mean actions replayed from the same starts in our world and (again)
      in ManiSkill, optionally under other solver settings: torso angle and reward per step compared.
"""

import argparse
import json
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import table  # noqa: E402

ROOT, OUT = table.ROOT, table.OUT
STAGES = ["facing", "grasped", "over destination"]


def ms_file(ckpt, mode):
    path = OUT / f"ms_eval_transport-box_{ckpt}_{mode}.json"
    if not path.exists():
        sys.exit(f"{path} missing: run table.py (or ms.py eval --task transport-box ... --out {path})")
    return json.loads(path.read_text())


def bins(rows, key, width=10, steps=100):
    """Per 10-step bin, the mean over episodes of rows[key] (per-step lists)."""
    out = []
    for b in range(0, steps, width):
        vals = [np.asarray(r[key][b:b + width], dtype=float) for r in rows if len(r[key]) > b]
        out.append(np.concatenate(vals).mean(axis=0) if vals else np.nan)
    return out


def first_facing(rows):
    firsts = [next((t for t, s in enumerate(r["stages"]) if s[0]), None) for r in rows]
    hit = [f for f in firsts if f is not None]
    return (np.mean(hit) if hit else float("nan")), len(hit)


def torso_line(rows, t0=30):
    """After step t0: how often the torso is facing, past either end of the window, and touching."""
    q = np.array([r["torso"][t0:] for r in rows if len(r["torso"]) > t0])
    st = np.array([[s[0] for s in r["stages"][t0:]] for r in rows if len(r["torso"]) > t0])
    touch = np.array([r["hand_touches_box"][t0:] for r in rows if len(r["torso"]) > t0])
    return (f"   steps {t0}+: torso q0 mean {q.mean():+.3f} (min {q.min():+.3f}, max {q.max():+.3f}); past -1.7 "
            f"{(q < -1.7).mean():.2f}, short of -1.4 {(q > -1.4).mean():.2f} of steps; a hand touches the box "
            f"{touch.mean():.2f} of steps ({touch[~st].mean() if (~st).any() else float('nan'):.2f} when not facing)")


def cmd_stages(args):
    m = json.loads(pathlib.Path(args.file).read_text()) if args.file else ms_file(args.ckpt, args.mode)
    ck_ln = dict(table.CKPTS)[args.ckpt]
    ours = table.arms({"task": "transport-box", "world": json.loads(args.world), "policy": {
        "checkpoint": str(ROOT / f"checkpoints/transport-box/{args.ckpt}.safetensors"), "layer_norm": ck_ln,
        "mean_actions": args.mode == "mean", "seed": 0, "record": True,
        "inits": [e["init"] for e in m["episodes"]]}})["episodes"]
    theirs = m["episodes"]
    n = len(theirs)
    for name, rows in [("ManiSkill", theirs), ("ours", ours)]:
        rets = np.array([r["return"] for r in rows])
        f, k = first_facing(rows)
        print(f"{name:<9} {n} episodes: return {rets.mean():.2f} ± {rets.std():.2f}; torso first faces the box at "
              f"step {f:.1f} (mean, {k}/{n} episodes)")
        print("   reward/step by 10-step bin: " + " ".join(f"{x:.3f}" for x in bins(rows, "rewards")))
        st = bins(rows, "stages")
        for i, s in enumerate(STAGES):
            print(f"   {s:<17} fraction:   " + " ".join(f"{x[i]:.2f}" for x in st))
        if "torso" in rows[0]:
            print(torso_line(rows))


def cmd_joint(args):
    import ms
    arm = ms.Arm("transport-box", json.loads(args.sim_config) if args.sim_config else None)
    arm.reset(0)
    rest = arm.robot.get_qpos()[0].tolist()
    joints = [int(j) for j in args.joints.split(",")]
    ms_q, eps = [], []
    for j in joints:
        a = [0.0] * 25
        a[j] = 1.0
        arm.reset(0)
        arm.set_qpos(rest)
        qs = [arm.robot.get_qpos()[0].tolist()]
        for _ in range(args.steps):
            arm.step(a)
            qs.append(arm.robot.get_qpos()[0].tolist())
        ms_q.append(qs)
        eps.append({"qpos": rest, "object": arm.state()["object"], "actions": [a] * args.steps})
    ours = table.arms({"task": "transport-box", "world": json.loads(args.world), "episodes": eps})["episodes"]
    print(f"ManiSkill {arm.u.sim_config.scene_config.solver_position_iterations}/"
          f"{arm.u.sim_config.scene_config.solver_velocity_iterations} iterations, ours {args.world}: "
          f"travel of the driven joint after each step, ours | ManiSkill")
    for j, qs, o in zip(joints, ms_q, ours):
        q0 = rest[j]
        mine = [s["qpos"][j] - q0 for s in o["steps"][1:]]
        theirs = [q[j] - q0 for q in qs[1:]]
        print(f"  {arm.joints[j]:<26} " + "  ".join(f"{a:+.4f}|{b:+.4f}" for a, b in zip(mine, theirs)))


def cmd_replay(args):
    import ms
    m = ms_file(args.ckpt, "mean")["episodes"][: args.episodes]
    eps = [dict(e["init"], actions=e["actions"]) for e in m]
    ours = table.arms({"task": "transport-box", "world": json.loads(args.world), "episodes": eps})["episodes"]
    arm = ms.Arm("transport-box", json.loads(args.sim_config) if args.sim_config else None)
    again = []
    for e in m:
        arm.reset(e["seed"])
        q0, rew = [], []
        for a in e["actions"]:
            _, r, *_ = arm.step(a)
            q0.append(float(arm.robot.get_qpos()[0, 0]))
            rew.append(r)
        again.append({"q0": q0, "rewards": rew})
    print(f"{len(m)} episodes of {args.ckpt}'s ManiSkill mean actions replayed open loop; ManiSkill here "
          f"{args.sim_config or 'as registered'}, ours {args.world}")
    ours_q0 = [[s["qpos"][0] for s in o["steps"][1:]] for o in ours]
    ours_r = [[s["reward"] for s in o["steps"][1:]] for o in ours]
    for name, q, r in [("ManiSkill recorded", [None] * len(m), [e["rewards"] for e in m]),
                       ("ManiSkill replayed", [a["q0"] for a in again], [a["rewards"] for a in again]),
                       ("ours", ours_q0, ours_r)]:
        rs = np.array([sum(x) for x in r])
        line = f"  {name:<19} return {rs.mean():6.2f} ± {rs.std():.2f}"
        if q[0] is not None:
            qa = np.array(q)
            line += "  torso q0 at steps 5/10/20/40: " + " ".join(f"{qa[:, t].mean():+.3f}" for t in (4, 9, 19, 39))
        print(line)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cmd", choices=["stages", "joint", "replay"])
    p.add_argument("--ckpt", default="ppo", choices=["ppo", "ppo-ln"])
    p.add_argument("--mode", default="mean", choices=["stoch", "mean"])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--file", default=None, help="stages: another ms.py eval file of the box (same ckpt/mode)")
    p.add_argument("--joints", default="0,1,2")
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--sim-config", default=None, help="ManiSkill SimConfig overrides as JSON")
    p.add_argument("--world", default="{}", help="JSON world knobs for our side (arms.rs)")
    args = p.parse_args()
    {"stages": cmd_stages, "joint": cmd_joint, "replay": cmd_replay}[args.cmd](args)


if __name__ == "__main__":
    main()
