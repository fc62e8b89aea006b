#!/usr/bin/env python3
"""The real ManiSkill3 AnymalC-Reach-v1 on CPU, as the reference our quadruped world is compared with.

Subcommands (each writes JSON; see README.md in this directory):
  replay REQUEST OUT   run the episodes of REQUEST (same format as `cargo run -p sim-proc --example
                       replay`): from each `init` state and `goal`, apply `actions`, record every step.
  eval --checkpoint C [--layer-norm] [--mean] --episodes N [--seed0 S] --out OUT
                       N episodes of a shipped policy, episode i reset with seed S + i; success, fall,
                       final distance, the goals and the actions taken.

Environment: sim_backend physx_cpu, render_backend none, obs "state", control pd_joint_delta_pos,
one env. MS_ASSET_DIR must name a folder whose data/robots/anymal_c holds the ManiSkill-ANYmalC
assets (v0.1.1), because ManiSkill's downloader cannot reach its host here.
"""

import argparse
import json
import os
import sys

os.environ.setdefault("SAPIEN_NO_DISPLAY", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)

JOINTS = ["LF_HAA", "RF_HAA", "LH_HAA", "RH_HAA", "LF_HFE", "RF_HFE", "LH_HFE", "RH_HFE",
          "LF_KFE", "RF_KFE", "LH_KFE", "RH_KFE"]
FEET = ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"]
KNEES = ["LF_KFE", "RF_KFE", "LH_KFE", "RH_KFE"]


def _stub_render_material():
    """Without a Vulkan device `sapien.render.RenderMaterial()` raises, yet some builders create one
    even with no renderer (the goal sphere's colour). An inert stand-in changes no physics."""
    import sapien
    import sapien.pysapien.render
    import sapien.wrapper.urdf_loader

    class RenderMaterial:
        def __init__(self, *args, **kwargs):
            pass

        def __getattr__(self, name):
            return lambda *a, **k: None

        def __setattr__(self, name, value):
            object.__setattr__(self, name, value)

    sapien.render.RenderMaterial = RenderMaterial
    sapien.pysapien.render.RenderMaterial = RenderMaterial
    sapien.wrapper.urdf_loader.RenderMaterial = RenderMaterial


def make_env(sim_config=None):
    if "MS_ASSET_DIR" not in os.environ:
        sys.exit("set MS_ASSET_DIR to a folder whose data/robots/anymal_c holds ManiSkill-ANYmalC v0.1.1")
    _stub_render_material()
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the tasks)

    env = gym.make("AnymalC-Reach-v1", num_envs=1, sim_backend="physx_cpu", render_backend="none",
                   render_mode=None, obs_mode="state", control_mode="pd_joint_delta_pos",
                   **({"sim_config": sim_config} if sim_config else {}))
    return env


class Reach:
    """One AnymalC-Reach-v1 env with state get/set and per-step records."""

    def __init__(self, sim_config=None):
        self.env = make_env(sim_config)
        self.u = self.env.unwrapped
        self.robot = self.u.agent.robot
        names = [j.name for j in self.robot.get_active_joints()]
        assert names == JOINTS, names

    def obs(self):
        info = self.u.get_info()
        return self.u.get_obs(info)[0].cpu().numpy().astype(np.float32)

    def reset(self, seed):
        obs, _ = self.env.reset(seed=seed)
        return obs[0].cpu().numpy().astype(np.float32)

    def goal(self):
        return self.u.goal.pose.p[0, :2].cpu().numpy().tolist()

    def set_goal(self, xy):
        from mani_skill.utils.structs.pose import Pose
        self.u.goal.set_pose(Pose.create_from_pq(torch.tensor([[xy[0], xy[1], 0.0]], dtype=torch.float32)))

    def state(self):
        r = self.robot
        return {
            "base_pos": r.pose.p[0].tolist(),
            "base_quat": r.pose.q[0].tolist(),
            "base_linvel": r.root_linear_velocity[0].tolist(),
            "base_angvel": r.root_angular_velocity[0].tolist(),
            "qpos": r.get_qpos()[0].tolist(),
            "qvel": r.get_qvel()[0].tolist(),
        }

    def set_state(self, s):
        """Put the robot into state `s` (our JSON layout); the delta controller's targets follow qpos."""
        from mani_skill.utils.structs.pose import Pose
        r = self.robot
        t = lambda x: torch.tensor([x], dtype=torch.float32)  # noqa: E731
        r.set_root_pose(Pose.create_from_pq(t(s["base_pos"]), t(s["base_quat"])))
        r.set_qpos(t(s["qpos"]))
        r.set_qvel(t(s["qvel"]))
        r.set_root_linear_velocity(t(s["base_linvel"]))
        r.set_root_angular_velocity(t(s["base_angvel"]))
        self.u.agent.controller.reset()

    def record(self, reward=0.0, success=False, fail=False):
        r = self.robot
        feet = torch.linalg.norm(r.get_net_contact_forces(FEET)[0], dim=-1).tolist()
        base = float(torch.linalg.norm(r.get_net_contact_forces(["base"])[0], dim=-1).max())
        knees = float(torch.linalg.norm(r.get_net_contact_forces(KNEES)[0], dim=-1).max())
        d = float(np.linalg.norm(np.array(self.goal()) - r.pose.p[0, :2].cpu().numpy()))
        q = r.get_qpos()[0]
        dev = float(torch.linalg.norm(q - self.u.default_qpos.reshape(-1)))
        rec = self.state()
        rec.update({"foot_forces": feet, "base_force": base, "knee_contact": knees > 1.0, "distance": d,
                    "pose_deviation": dev, "reward": float(reward), "success": bool(success),
                    "fail": bool(fail)})
        return rec

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(torch.tensor([action], dtype=torch.float32))
        return (obs[0].cpu().numpy().astype(np.float32), float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), bool(info["success"][0]), bool(info["fail"][0]))


def replay(reach, request):
    out = []
    for ep in request["episodes"]:
        reach.reset(0)
        reach.set_goal(ep["goal"])
        reach.set_state(ep["init"])
        steps = [reach.record()]
        for a in ep["actions"]:
            _, r, term, _, succ, fail = reach.step(a)
            steps.append(reach.record(r, succ, fail))
            if ep.get("stop_on_terminate") and term:
                break
        out.append({"steps": steps})
    return {"episodes": out}


class Actor(torch.nn.Module):
    """The shipped actor: obs 35 -> 3 x (Linear 256 [-> LayerNorm] -> tanh) -> Linear 12, plus a
    state-independent log-std; tensor names as the Rust checkpoints store them (actor_mean.*)."""

    def __init__(self, layer_norm, obs_dim=35, act_dim=12, hidden=256):
        super().__init__()
        self.layer_norm = layer_norm
        self.fc1 = torch.nn.Linear(obs_dim, hidden)
        self.fc2 = torch.nn.Linear(hidden, hidden)
        self.fc3 = torch.nn.Linear(hidden, hidden)
        self.fc4 = torch.nn.Linear(hidden, act_dim)
        if layer_norm:
            self.ln1, self.ln2, self.ln3 = (torch.nn.LayerNorm(hidden, eps=1e-5) for _ in range(3))
        self.logstd = torch.nn.Parameter(torch.zeros(1, act_dim))

    def forward(self, x):
        for i, fc in enumerate([self.fc1, self.fc2, self.fc3], start=1):
            x = fc(x)
            if self.layer_norm:
                x = getattr(self, f"ln{i}")(x)
            x = torch.tanh(x)
        return self.fc4(x)


def load_actor(path, layer_norm):
    from safetensors.torch import load_file
    tensors = load_file(path)
    actor = Actor(layer_norm)
    state = {k[len("actor_mean."):]: v for k, v in tensors.items() if k.startswith("actor_mean.")}
    state["logstd"] = tensors["actor_logstd"].reshape(1, -1)
    actor.load_state_dict(state, strict=True)
    return actor.eval()


def evaluate(reach, actor, episodes, seed0=0, mean=False, record=False):
    gen = torch.Generator().manual_seed(seed0)
    rows = []
    for i in range(episodes):
        obs = reach.reset(seed0 + i)
        goal = reach.goal()
        init = reach.state()
        actions, traj = [], [reach.record()] if record else []
        while True:
            with torch.no_grad():
                mu = actor(torch.from_numpy(obs)[None])[0]
                a = mu if mean else mu + torch.exp(actor.logstd[0]) * torch.randn(12, generator=gen)
            a = a.tolist()
            obs, r, term, trunc, succ, fail = reach.step(a)
            actions.append(a)
            if record:
                traj.append(reach.record(r, succ, fail))
            if term or trunc:
                break
        d = float(np.linalg.norm(obs[33:35]))
        row = {"seed": seed0 + i, "goal": goal, "init": init, "success": succ, "fail": fail,
               "steps": len(actions), "final_distance": d, "actions": actions}
        if record:
            row["trajectory"] = traj
        rows.append(row)
    n = max(episodes, 1)
    return {"success_rate": sum(r["success"] for r in rows) / n, "fall_rate": sum(r["fail"] for r in rows) / n,
            "mean_final_distance": sum(r["final_distance"] for r in rows) / n, "episodes": rows}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("replay")
    r.add_argument("request")
    r.add_argument("out")
    e = sub.add_parser("eval")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--layer-norm", action="store_true")
    e.add_argument("--mean", action="store_true")
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--seed0", type=int, default=0)
    e.add_argument("--record", action="store_true")
    e.add_argument("--out", required=True)
    for q in (r, e):
        q.add_argument("--sim-config", default=None,
                       help='ManiSkill SimConfig overrides as JSON, e.g. \'{"scene_config": '
                            '{"solver_position_iterations": 32, "solver_velocity_iterations": 4}}\'')
    args = p.parse_args()
    reach = Reach(json.loads(args.sim_config) if args.sim_config else None)
    if args.cmd == "replay":
        with open(args.request) as f:
            result = replay(reach, json.load(f))
    else:
        actor = load_actor(args.checkpoint, args.layer_norm)
        result = evaluate(reach, actor, args.episodes, args.seed0, args.mean, args.record)
        print(f"success {result['success_rate']:.3f} fall {result['fall_rate']:.3f} "
              f"final distance {result['mean_final_distance']:.3f} m ({args.episodes} episodes)")
    with open(args.out, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()
