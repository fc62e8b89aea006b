#!/usr/bin/env python3
"""Targeted probes behind the findings in README.md.

  python bench/maniskill/probe.py model
      ManiSkill's links merged as our URDF merges them (mass, COM, inertia about the COM, q = 0) next to
      sim-proc/assets/anymal_c.urdf, for the LF and RH legs; and every ManiSkill collision shape with its
      material, rest/contact offset and patch radius.
  python bench/maniskill/probe.py air [--world JSON] [--z 1.5]
      The robot held at base height z (1.5: no contact) and one joint driven +1 / -1: joint travel after
      1 and 3 control steps, ours against ManiSkill. Separates drive/articulation from contact effects.
  python bench/maniskill/probe.py ms-solver [--sim-config JSON]
      ManiSkill alone under other solver settings: travel of LF_KFE, LF_HFE, LF_HAA after one +1 step from
      the standing keyframe on the ground, and the base height after 60 zero-action steps.
"""

import argparse
import json
import pathlib
import sys
import xml.etree.ElementTree as ET

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import compare as c  # noqa: E402
import ms  # noqa: E402


def _zero_pose(reach):
    import torch
    from mani_skill.utils.structs.pose import Pose
    reach.robot.set_root_pose(Pose.create_from_pq(torch.tensor([[0, 0, 1.0]]), torch.tensor([[1.0, 0, 0, 0]])))
    reach.robot.set_qpos(torch.zeros(1, 12))


def cmd_model(args):
    from transforms3d.quaternions import quat2mat
    reach = ms.Reach()
    reach.reset(0)
    _zero_pose(reach)
    links = {lk.name: lk._objs[0] for lk in reach.robot.get_links()}
    groups = {"SHANK": ["SHANK", "shank_fixed", "FOOT"], "THIGH": ["THIGH", "thigh_fixed", "KFE"],
              "HIP": ["HIP", "hip_fixed", "HFE"]}

    def composite(names):
        parts, m_sum, c_sum = [], 0.0, np.zeros(3)
        for n in names:
            lk = links[n]
            cm = lk.entity_pose * lk.cmass_local_pose
            rot = quat2mat(cm.q)
            parts.append((lk.mass, np.array(cm.p), rot @ np.diag(lk.inertia) @ rot.T))
            m_sum += lk.mass
            c_sum += lk.mass * np.array(cm.p)
        com = c_sum / m_sum
        inertia = np.zeros((3, 3))
        for m, p, i in parts:
            d = p - com
            inertia += i + m * (d @ d * np.eye(3) - np.outer(d, d))
        return m_sum, com, inertia

    root = ET.parse(c.ROOT / "sim-proc/assets/anymal_c.urdf").getroot()
    ours = {lk.get("name"): lk for lk in root.findall("link")}
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}

    def origin(name):
        p = np.array([0, 0, 1.0])
        while name in joints:
            p = p + np.array([float(x) for x in joints[name].find("origin").get("xyz").split()])
            name = joints[name].find("parent").get("link")
        return p

    six = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])
    for leg in ["LF", "RH"]:
        for g, parts in groups.items():
            m, com, inertia = composite([f"{leg}_{x}" for x in parts])
            inn = ours[f"{leg}_{g}"].find("inertial")
            m2 = float(inn.find("mass").get("value"))
            c2 = np.array([float(x) for x in inn.find("origin").get("xyz").split()]) + origin(f"{leg}_{g}")
            a = inn.find("inertia").attrib
            i2 = np.array([[float(a["ixx"]), float(a["ixy"]), float(a["ixz"])],
                           [float(a["ixy"]), float(a["iyy"]), float(a["iyz"])],
                           [float(a["ixz"]), float(a["iyz"]), float(a["izz"])]])
            print(f"{leg}_{g}: mass ManiSkill {m:.4f} ours {m2:.4f}; COM max diff {np.abs(com - c2).max():.1e} m;"
                  f" inertia max diff {np.abs(inertia[six] - i2[six]).max():.1e} kg m2")
    for name, lk in links.items():
        for s in lk.get_collision_shapes():
            wp = lk.entity_pose * s.local_pose
            size = {k: round(float(np.max(getattr(s, k))), 4) for k in ["radius", "half_length", "half_size"]
                    if hasattr(s, k)}
            mat = s.physical_material
            print(f"{name:<9} {type(s).__name__.replace('PhysxCollisionShape', ''):<9} centre "
                  f"{np.round(np.array(wp.p) - [0, 0, 1.0], 4).tolist()} {size} friction {mat.static_friction:.2f}/"
                  f"{mat.dynamic_friction:.2f} restitution {mat.restitution:.1f} rest {s.rest_offset} "
                  f"contact {s.contact_offset:.3f} patch {s.patch_radius:.2f}")


def cmd_air(args):
    world = json.loads(args.world)
    init = dict(c.STANDING, base_pos=[0, 0, args.z])
    eps = []
    for j in range(12):
        for sign in (1.0, -1.0):
            a = [0.0] * 12
            a[j] = sign
            eps.append((c.JOINTS[j], sign, {"init": init, "goal": [2.5, 0], "actions": [a] * 3}))
    req = {"episodes": [e for *_, e in eps]}
    ours = c.rust(req, world)["episodes"]
    theirs = c.ms_replay(req)["episodes"]
    print(f"world {world}, base held at z = {args.z}: joint travel after 1 and 3 steps, ours | ManiSkill")
    worst = 0.0
    for (n, sign, _), o, t in zip(eps, ours, theirs):
        j = c.JOINTS.index(n)
        d1o, d1t = (x["steps"][1]["qpos"][j] - init["qpos"][j] for x in (o, t))
        d3o, d3t = (x["steps"][3]["qpos"][j] - init["qpos"][j] for x in (o, t))
        worst = max(worst, abs(d1o / d1t - 1))
        print(f"  {n:<7} {sign:+.0f}  d1 {d1o:+.4f} | {d1t:+.4f} ({(d1o / d1t - 1) * 100:+.0f} %)   d3 {d3o:+.4f} | {d3t:+.4f}")
    print(f"largest relative difference after one step: {worst * 100:.0f} %")


def cmd_ms_solver(args):
    cfg = json.loads(args.sim_config) if args.sim_config else None
    reach = ms.Reach(cfg)
    print(f"ManiSkill {reach.u.sim_config.scene_config}")
    for j in [8, 4, 0]:
        reach.reset(0)
        a = [0.0] * 12
        a[j] = 1.0
        q0 = reach.state()["qpos"][j]
        reach.step(a)
        print(f"  {ms.JOINTS[j]} +1, one step from standing: {reach.state()['qpos'][j] - q0:+.4f} rad")
    reach.reset(0)
    for _ in range(60):
        reach.step([0.0] * 12)
    print(f"  base z after 60 zero-action steps: {reach.state()['base_pos'][2]:.4f} m")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cmd", choices=["model", "air", "ms-solver"])
    p.add_argument("--world", default="{}")
    p.add_argument("--z", type=float, default=1.5)
    p.add_argument("--sim-config", default=None)
    args = p.parse_args()
    {"model": cmd_model, "air": cmd_air, "ms-solver": cmd_ms_solver}[args.cmd](args)


if __name__ == "__main__":
    main()
