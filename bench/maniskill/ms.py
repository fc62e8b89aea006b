#!/usr/bin/env python3
"""The real ManiSkill3 on CPU, as the reference our worlds are compared with: AnymalC-Reach-v1
(quadruped-reach), PushCube-v1 (push-cube), UnitreeG1TransportBox-v1 (transport-box).

Subcommands (each writes JSON; see README.md in this directory):
  replay REQUEST OUT   run the episodes of REQUEST (same format as `cargo run -p sim-proc --example
                       replay`): from each `init` state and `goal`, apply `actions`, record every step.
  eval [--task T] --checkpoint C [--layer-norm] [--mean] --episodes N [--seed0 S] --out OUT
                       N episodes of a shipped policy, episode i reset with seed S + i. Quadruped (the
                       default task): success, fall, final distance, the goals and the actions taken.
                       push-cube / transport-box: success, fail, return (sum of the normalised dense
                       reward, as our sidecars count it) mean and std, each episode's initial state
                       (qpos, object pose, goal) and actions.
  arm-step --task push-cube [--joint J] [--steps K] --out OUT
                       The Panda at its keyframe with zero velocity, arm held (a = 0), joint J (all 7
                       if omitted) driven a = +1 for K steps: qpos after each step.

Environment: sim_backend physx_cpu, render_backend none, obs "state", control pd_joint_delta_pos,
one env. For the quadruped MS_ASSET_DIR must name a folder whose data/robots/anymal_c holds the
ManiSkill-ANYmalC assets (v0.1.1), because ManiSkill's downloader cannot reach its host here; the
Panda and the G1 come with the wheel.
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
# our task name -> ManiSkill env id
ENV_IDS = {"quadruped-reach": "AnymalC-Reach-v1", "push-cube": "PushCube-v1",
           "transport-box": "UnitreeG1TransportBox-v1"}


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


def make_env(sim_config=None, task="quadruped-reach"):
    if task == "quadruped-reach" and "MS_ASSET_DIR" not in os.environ:
        sys.exit("set MS_ASSET_DIR to a folder whose data/robots/anymal_c holds ManiSkill-ANYmalC v0.1.1")
    _stub_render_material()
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the tasks)

    env = gym.make(ENV_IDS[task], num_envs=1, sim_backend="physx_cpu", render_backend="none",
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

    def base_distance(self):
        """xy distance from the base to the goal."""
        return float(np.linalg.norm(np.array(self.goal()) - self.robot.pose.p[0, :2].cpu().numpy()))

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
    hidden, obs_dim = tensors["actor_mean.fc1.weight"].shape
    actor = Actor(layer_norm, obs_dim=obs_dim, act_dim=tensors["actor_logstd"].numel(), hidden=hidden)
    state = {k[len("actor_mean."):]: v for k, v in tensors.items() if k.startswith("actor_mean.")}
    state["logstd"] = tensors["actor_logstd"].reshape(1, -1)
    actor.load_state_dict(state, strict=True)
    return actor.eval()


def evaluate(reach, actor, episodes, seed0=0, mean=False, record=False, goals=None):
    """`goals` (a list of [x, y]): one episode per goal (`episodes` is then ignored), reset with seed
    seed0 + i and the goal moved to goals[i] before the first observation; each row then also has the
    minimum base-to-goal xy distance over the episode (start state included) and the base's final xy."""
    gen = torch.Generator().manual_seed(seed0)
    if goals is not None:
        episodes = len(goals)
    rows = []
    for i in range(episodes):
        obs = reach.reset(seed0 + i)
        if goals is not None:
            reach.set_goal(goals[i])
            obs = reach.obs()  # the reset observation still holds the drawn goal
            assert np.allclose(obs[31:33], goals[i], atol=1e-5), (obs[31:33], goals[i])
            min_d = reach.base_distance()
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
            if goals is not None:
                min_d = min(min_d, reach.base_distance())
            if term or trunc:
                break
        d = float(np.linalg.norm(obs[33:35]))
        row = {"seed": seed0 + i, "goal": goal, "init": init, "success": succ, "fail": fail,
               "steps": len(actions), "final_distance": d, "actions": actions}
        if goals is not None:
            row["min_distance"] = min_d
            row["final_base_xy"] = reach.robot.pose.p[0, :2].tolist()
        if record:
            row["trajectory"] = traj
        rows.append(row)
    n = max(episodes, 1)
    return {"success_rate": sum(r["success"] for r in rows) / n, "fall_rate": sum(r["fail"] for r in rows) / n,
            "mean_final_distance": sum(r["final_distance"] for r in rows) / n, "episodes": rows}


class Arm:
    """One PushCube-v1 or UnitreeG1TransportBox-v1 env: reset, step, and the state our replays start from."""

    def __init__(self, task, sim_config=None):
        self.task = task
        self.env = make_env(sim_config, task)
        self.u = self.env.unwrapped
        self.robot = self.u.agent.robot
        self.obj = self.u.obj if task == "push-cube" else self.u.box
        self.joints = [j.name for j in self.robot.get_active_joints()]

    def reset(self, seed):
        obs, _ = self.env.reset(seed=seed)
        return obs[0].cpu().numpy().astype(np.float32)

    def obs(self):
        info = self.u.get_info()
        return self.u.get_obs(info)[0].cpu().numpy().astype(np.float32)

    def state(self):
        """What our `arms` example's `episodes` take: qpos, the object's pose (wxyz) and push cube's goal."""
        s = {"qpos": self.robot.get_qpos()[0].tolist(),
             "object": {"p": self.obj.pose.p[0].tolist(), "q": self.obj.pose.q[0].tolist()}}
        if self.task == "push-cube":
            s["goal"] = self.u.goal_region.pose.p[0, :2].tolist()
        return s

    def set_qpos(self, qpos):
        """Joints to `qpos` at rest; the delta controller's targets follow."""
        t = torch.tensor([qpos], dtype=torch.float32)
        self.robot.set_qpos(t)
        self.robot.set_qvel(torch.zeros_like(t))
        self.u.agent.controller.reset()

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(torch.tensor([action], dtype=torch.float32))
        fail = bool(info["fail"][0]) if "fail" in info else False
        return (obs[0].cpu().numpy().astype(np.float32), float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), bool(info["success"][0]), fail, info)


def evaluate_arm(arm, actor, episodes, seed0=0, mean=False, record=False):
    """N seeded episodes (seed seed0 + i), ending on success (ManiSkill terminates on it) or truncation."""
    gen = torch.Generator().manual_seed(seed0)
    act_dim = actor.logstd.shape[1]
    rows = []
    for i in range(episodes):
        obs = arm.reset(seed0 + i)
        row = {"seed": seed0 + i, "init": arm.state(), "obs0": obs.tolist()}
        actions, rewards, stages = [], [], []
        while True:
            with torch.no_grad():
                mu = actor(torch.from_numpy(obs)[None])[0]
                a = mu if mean else mu + torch.exp(actor.logstd[0]) * torch.randn(act_dim, generator=gen)
            a = a.tolist()
            obs, r, term, trunc, succ, fail, info = arm.step(a)
            actions.append(a)
            rewards.append(r)
            if arm.task == "transport-box":
                row.setdefault("torso", []).append(float(arm.robot.get_qpos()[0, 0]))
                row.setdefault("hand_touches_box", []).append(bool(info["left_hand_hit_box"][0] | info["right_hand_hit_box"][0]))
                stages.append([bool(info[k][0]) for k in ("facing_table_with_box", "box_grasped",
                                                          "box_at_correct_table_xy")])
            if term or trunc:
                break
        row.update({"success": succ, "fail": fail, "return": sum(rewards), "steps": len(actions),
                    "rewards": rewards, "actions": actions})
        if stages:
            row["stages"] = stages
        rows.append(row)
    n = max(episodes, 1)
    rets = np.array([r["return"] for r in rows])
    return {"success_rate": sum(r["success"] for r in rows) / n, "fail_rate": sum(r["fail"] for r in rows) / n,
            "mean_return": float(rets.mean()), "std_return": float(rets.std()), "episodes": rows}


def arm_step(arm, joints, steps):
    """Push cube's Panda at its keyframe, zero velocity, one arm joint at a = +1, the others a = 0."""
    from mani_skill.agents.robots.panda.panda import Panda
    rest = Panda.keyframes["rest"].qpos.tolist()
    out = []
    for j in joints:
        arm.reset(0)
        arm.set_qpos(rest)
        qs = [arm.robot.get_qpos()[0].tolist()]
        a = [0.0] * 8
        a[j] = 1.0
        a[7] = 1.0  # gripper open (0.04 m), as at the keyframe
        for _ in range(steps):
            arm.step(a)
            qs.append(arm.robot.get_qpos()[0].tolist())
        out.append({"joint": j, "qpos": qs})
    return {"rest": rest, "tests": out}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("replay")
    r.add_argument("request")
    r.add_argument("out")
    e = sub.add_parser("eval")
    e.add_argument("--task", choices=list(ENV_IDS), default="quadruped-reach")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--layer-norm", action="store_true")
    e.add_argument("--mean", action="store_true")
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--seed0", type=int, default=0)
    e.add_argument("--record", action="store_true")
    e.add_argument("--goals", default=None,
                   help="quadruped: JSON file with a list of [x, y]; one episode per goal (placed after "
                        "the seeded reset), --episodes ignored; rows add min_distance and final_base_xy")
    e.add_argument("--out", required=True)
    s = sub.add_parser("arm-step")
    s.add_argument("--task", choices=["push-cube"], default="push-cube")
    s.add_argument("--joint", type=int, default=None, help="arm joint 0-6 (default: each in turn)")
    s.add_argument("--steps", type=int, default=3)
    s.add_argument("--out", required=True)
    for q in (r, e, s):
        q.add_argument("--sim-config", default=None,
                       help='ManiSkill SimConfig overrides as JSON, e.g. \'{"scene_config": '
                            '{"solver_position_iterations": 32, "solver_velocity_iterations": 4}}\'')
    args = p.parse_args()
    sim_config = json.loads(args.sim_config) if args.sim_config else None
    if args.cmd == "arm-step":
        arm = Arm(args.task, sim_config)
        result = arm_step(arm, range(7) if args.joint is None else [args.joint], args.steps)
        result["scene_config"] = str(arm.u.sim_config.scene_config)
    elif args.cmd == "eval" and args.task != "quadruped-reach":
        arm = Arm(args.task, sim_config)
        actor = load_actor(args.checkpoint, args.layer_norm)
        result = evaluate_arm(arm, actor, args.episodes, args.seed0, args.mean, args.record)
        result["joints"] = arm.joints  # qpos order
        result["action_joints"] = [j.name for j in arm.u.agent.controller.joints]  # action order
        print(f"{args.task}: success {result['success_rate']:.3f} fail {result['fail_rate']:.3f} return "
              f"{result['mean_return']:.2f} ± {result['std_return']:.2f} ({args.episodes} episodes)")
    elif args.cmd == "replay":
        with open(args.request) as f:
            result = replay(Reach(sim_config), json.load(f))
    else:
        actor = load_actor(args.checkpoint, args.layer_norm)
        goals = None
        if args.goals:
            with open(args.goals) as f:
                goals = [[float(x), float(y)] for x, y in json.load(f)]
        result = evaluate(Reach(sim_config), actor, args.episodes, args.seed0, args.mean, args.record, goals)
        print(f"success {result['success_rate']:.3f} fall {result['fall_rate']:.3f} "
              f"final distance {result['mean_final_distance']:.3f} m ({len(result['episodes'])} episodes)")
    with open(args.out, "w") as f:
        json.dump(result, f)

if __name__ == "__main__":
    main()
