#!/usr/bin/env python3
"""The shipped checkpoints in the real ManiSkill3 and in our worlds, side by side, as one markdown table.

  python bench/maniskill/table.py [--tasks push-cube,transport-box,quadruped-reach]
                                  [--push-episodes 100] [--box-episodes 100] [--rerun] [--world JSON]

For push-cube (PushCube-v1) and transport-box (UnitreeG1TransportBox-v1), per checkpoint (ppo, ppo-ln)
and actions (stochastic, mean):
  * ManiSkill: `ms.py eval --task T ...` on seeds 0..N-1 (run if out/ms_eval_<task>_<ckpt>_<mode>.json is
    missing, holds another episode count, or --rerun; else read);
  * ours, same starts: our world (sim-proc/examples/arms.rs, the project's PolicyEval and Env) started
    from each ManiSkill episode's initial state (qpos, object pose, goal), so both sides see the same N
    start states; stochastic actions use our rng, so the noise differs, not its distribution;
  * ours, own resets: what the pretraining sidecars measure, N resets drawn by our evaluator (seed 0).
Success, fail (push cube and the box have no fail condition: ours counts diverged episodes) and return
(sum of the normalised dense reward per episode, mean ± std over episodes).

quadruped-reach (AnymalC-Reach-v1) reuses the existing files out/ms_eval_<ckpt>_<mode>.json written by
`ms.py eval --checkpoint checkpoints/quadruped-reach/<ckpt>.safetensors ...` (never run from here: 100
episodes take a while) and runs our world on the same goals (`replay` example's policy mode, as
`compare.py success` does); it shows success and fall (ManiSkill's files hold no returns).

--divergence then prints the quadruped's per-step trajectory divergence: our world set to ManiSkill's state
at every step of 5 recorded policy episodes, one action, compared with ManiSkill's next state, quantity
by quantity (`compare.py onestep`; needs out/ms_eval_ppo_mean.json recorded with `ms.py eval --record`).

--world passes knobs to our arm worlds (e.g. '{"solver_iterations": 4}'; see arms.rs). The table and
every row's numbers go to out/table.json too. Run it under `nice -n 19` on a shared host.
"""

import argparse
import json
import pathlib
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
OUT = HERE / "out"
sys.path.insert(0, str(HERE))
CKPTS = [("ppo", False), ("ppo-ln", True)]
MODES = ["stoch", "mean"]


def arms(request):
    """Run a request through our arm worlds (sim-proc/examples/arms.rs)."""
    import compare
    return compare.cargo_example("arms", request, "arms")


def ms_eval(task, ck, ln, mode, n, rerun):
    path = OUT / f"ms_eval_{task}_{ck}_{mode}.json"
    if not rerun and path.exists():
        m = json.loads(path.read_text())
        if len(m["episodes"]) == n:
            return m
    cmd = [sys.executable, str(HERE / "ms.py"), "eval", "--task", task, "--checkpoint",
           str(ROOT / f"checkpoints/{task}/{ck}.safetensors"), "--episodes", str(n), "--out", str(path)]
    cmd += ["--layer-norm"] * ln + ["--mean"] * (mode == "mean")
    subprocess.run(cmd, check=True)
    return json.loads(path.read_text())


def stats(rows):
    n = max(len(rows), 1)
    rets = np.array([r.get("return", np.nan) for r in rows], dtype=float)
    return {"n": len(rows), "success": sum(bool(r["success"]) for r in rows) / n,
            "fail": sum(bool(r["fail"]) for r in rows) / n, "ret": float(rets.mean()), "ret_std": float(rets.std())}


def arm_rows(task, n, rerun, world):
    out = []
    for ck, ln in CKPTS:
        for mode in MODES:
            m = ms_eval(task, ck, ln, mode, n, rerun)
            policy = {"checkpoint": str(ROOT / f"checkpoints/{task}/{ck}.safetensors"), "layer_norm": ln,
                      "mean_actions": mode == "mean", "seed": 0}
            same = arms({"task": task, "world": world,
                         "policy": dict(policy, inits=[e["init"] for e in m["episodes"]])})
            own = arms({"task": task, "world": world, "policy": dict(policy, episodes=n)})
            out.append({"task": task, "policy": ck, "actions": mode, "maniskill": stats(m["episodes"]),
                        "ours_same": stats(same["episodes"]), "ours_own": stats(own["episodes"])})
    return out


def quadruped_rows():
    import compare
    out = []
    for ck, ln in CKPTS:
        for mode in MODES:
            path = OUT / f"ms_eval_{ck}_{mode}.json"
            if not path.exists():
                print(f"quadruped-reach {ck} {mode}: {path} missing (ms.py eval --checkpoint "
                      f"checkpoints/quadruped-reach/{ck}.safetensors{' --layer-norm' * ln}"
                      f"{' --mean' * (mode == 'mean')} --episodes 100 --out {path})", file=sys.stderr)
                continue
            eps = json.loads(path.read_text())["episodes"]
            req = {"policy": {"checkpoint": str(ROOT / f"checkpoints/quadruped-reach/{ck}.safetensors"),
                              "layer_norm": ln, "mean_actions": mode == "mean", "seed": 0,
                              "goals": [e["goal"] for e in eps]}}
            o = compare.rust(req, {})
            out.append({"task": "quadruped-reach", "policy": ck, "actions": mode, "maniskill": stats(eps),
                        "ours_same": stats(o["episodes"]), "ours_own": None})
    return out


def fmt_ret(s):
    return "–" if s is None or np.isnan(s["ret"]) else f"{s['ret']:.2f} ± {s['ret_std']:.2f}"


def fmt_rate(s, key):
    return "–" if s is None else f"{s[key]:.2f}"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default="push-cube,transport-box,quadruped-reach")
    p.add_argument("--push-episodes", type=int, default=100)
    p.add_argument("--box-episodes", type=int, default=100)
    p.add_argument("--rerun", action="store_true", help="re-run ManiSkill even where its files exist")
    p.add_argument("--world", default="{}", help="JSON world knobs for our arm worlds (arms.rs)")
    p.add_argument("--divergence", action="store_true",
                   help="also print the quadruped's per-step divergence from ManiSkill (compare.py onestep)")
    args = p.parse_args()
    world = json.loads(args.world)
    rows = []
    for task in args.tasks.split(","):
        if task == "quadruped-reach":
            rows += quadruped_rows()
        else:
            n = args.push_episodes if task == "push-cube" else args.box_episodes
            rows += arm_rows(task, n, args.rerun, world)
    print(f"\nour arm worlds: {world or 'as shipped'}; ManiSkill as registered (CPU PhysX)\n")
    print("| task | policy | actions | episodes | success: ManiSkill | ours, same starts | ours, own resets "
          "| return: ManiSkill | ours, same starts | ours, own resets | fail (quadruped: fall): ManiSkill / ours |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        m, s, o = r["maniskill"], r["ours_same"], r["ours_own"]
        print(f"| {r['task']} | {r['policy']} | {r['actions']} | {m['n']} | {m['success']:.2f} | "
              f"{s['success']:.2f} | {fmt_rate(o, 'success')} | {fmt_ret(m)} | {fmt_ret(s)} | {fmt_ret(o)} | "
              f"{m['fail']:.2f} / {s['fail']:.2f} |")
    (OUT / "table.json").write_text(json.dumps({"world": world, "rows": rows}, indent=1))
    if args.divergence:
        import compare
        print("\nquadruped-reach, per-step divergence from ManiSkill (teacher-forced, our world as shipped):\n")
        compare.cmd_onestep(argparse.Namespace(world="{}", policy_episodes=5))


if __name__ == "__main__":
    main()
