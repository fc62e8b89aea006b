#!/usr/bin/env python3
"""MuJoCo baseline for `cargo bench -p sim-proc`: the same robot description, another engine.

Loads sim-proc/assets/anymal_c.urdf with MuJoCo's URDF compiler and, through the MjSpec model-editing
API, adds what the rapier world has (docs/tasks/common.md, docs/tasks/quadruped-reach.md):
  * a floor plane at z = 0 and a free joint on the base, base at z = 0.545 in the standing keyframe;
  * the gravity arrangement: only the original base link's 6.222 kg feel gravity (legs gravcomp = 1,
    the composite base gravcomp = 1 - 6.222/26.37317; MuJoCo applies it at the composite COM);
  * position actuators per joint, kp = 80, kv = 2, force limit 100 N m;
  * friction: MuJoCo combines by max, so the feet get 1.15 (= PhysX's average of 2.0 and 0.3) and
    everything else 0.3, which gives every pair the coefficient the rapier world uses;
  * no self-collisions (robot geoms only collide with the floor);
  * 100 Hz physics (timestep 0.01), 20 Hz control (5 mj_step per control step), integrator implicitfast.

It then times the hold policy (target = q + clip(q_stand - q, +-0.225), the same as the Rust benchmark)
in episodes of 200 control steps, and prints one JSON object (with --json) or a short report.

Not a test. Requires `pip install mujoco numpy`.
"""

import argparse
import json
import pathlib
import statistics
import time

import mujoco
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
URDF = ROOT / "sim-proc" / "assets" / "anymal_c.urdf"

JOINTS = ["LF_HAA", "RF_HAA", "LH_HAA", "RH_HAA", "LF_HFE", "RF_HFE", "LH_HFE", "RH_HFE",
          "LF_KFE", "RF_KFE", "LH_KFE", "RH_KFE"]
STANDING = np.array([0.03, -0.03, 0.03, -0.03, 0.4, 0.4, -0.4, -0.4, -0.8, -0.8, 0.8, 0.8])
BASE_LINK_MASS = 6.222
BASE_COMPOSITE_MASS = 26.37317
ACTION_SCALE = 0.225
SUBSTEPS = 5
EPISODE = 200


def build_model():
    spec = mujoco.MjSpec.from_file(str(URDF))
    spec.option.timestep = 0.01
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    floor = spec.worldbody.add_geom()
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 1.0]
    floor.friction = [0.3, 0.005, 0.0001]
    floor.contype = 0
    floor.conaffinity = 1
    base = spec.body("base")
    base.pos = [0.0, 0.0, 0.545]
    base.add_freejoint()
    for body in spec.bodies:
        if body.name == "world":
            continue
        body.gravcomp = 1.0 - BASE_LINK_MASS / BASE_COMPOSITE_MASS if body.name == "base" else 1.0
    for geom in spec.geoms:
        if geom is floor or geom.type == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        geom.contype = 1
        geom.conaffinity = 0
        # Foot spheres are the only spheres in the description.
        is_foot = geom.type == mujoco.mjtGeom.mjGEOM_SPHERE
        geom.friction = [1.15 if is_foot else 0.3, 0.005, 0.0001]
    for name in JOINTS:
        act = spec.add_actuator()
        act.name = name
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=80.0, kv=2.0)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-100.0, 100.0]
    model = spec.compile()
    return model


def reset(model, data, qadr):
    mujoco.mj_resetData(model, data)
    data.qpos[0:3] = [0.0, 0.0, 0.545]
    data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    data.qpos[qadr] = STANDING
    mujoco.mj_forward(model, data)


def run(model, data, qadr, steps):
    """`steps` hold-policy control steps (reset every 200); returns (seconds, seconds inside mj_step, base z)."""
    reset(model, data, qadr)
    in_step = 0.0
    t0 = time.perf_counter()
    for i in range(steps):
        if i % EPISODE == 0 and i > 0:
            reset(model, data, qadr)
        q = data.qpos[qadr]
        data.ctrl[:] = q + np.clip(STANDING - q, -ACTION_SCALE, ACTION_SCALE)
        s = time.perf_counter()
        mujoco.mj_step(model, data, SUBSTEPS)
        in_step += time.perf_counter() - s
    return time.perf_counter() - t0, in_step, float(data.qpos[2])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--steps", type=int, default=2000, help="control steps per repeat")
    ap.add_argument("--repeats", type=int, default=11)
    args = ap.parse_args()

    model = build_model()
    data = mujoco.MjData(model)
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in JOINTS])
    # Standing check: 200 hold steps from the keyframe.
    _, _, z200 = run(model, data, qadr, EPISODE)
    run(model, data, qadr, 400)  # warm-up
    per_step, per_engine = [], []
    for _ in range(args.repeats):
        total, engine, _ = run(model, data, qadr, args.steps)
        per_step.append(total / args.steps * 1e6)
        per_engine.append(engine / args.steps * 1e6)
    result = {
        "engine": f"mujoco {mujoco.__version__}",
        "us_per_control_step": statistics.median(per_step),
        "us_per_control_step_mj_step_only": statistics.median(per_engine),
        "control_steps_per_s": 1e6 / statistics.median(per_step),
        "repeats": args.repeats,
        "steps_per_repeat": args.steps,
        "base_z_after_200_hold_steps": z200,
        "nbody": model.nbody,
        "ngeom": model.ngeom,
        "nu": model.nu,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:36s} {v}")


if __name__ == "__main__":
    main()
