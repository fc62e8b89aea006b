//! [`Env`]: one world, its task and the scenario schedule, as sim-proc (training world) and eval-proc
//! (evaluation worlds) drive it.

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use common::rng::StreamRng;
use common::wire::Phase;

use crate::error::SimError;
use crate::robot::JointModel;
use crate::scenario::{Effects, Scenario};
use crate::tasks::quadruped_reach::{self, QuadrupedReach, ResetOptions};
use crate::tasks::{PushCube, Task, TransportBox, push_cube, transport_box};

/// The result of one control step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// The task's normalised dense reward.
    pub reward: f32,
    /// The episode ended by success or fail (ManiSkill: `terminated = success | fail`).
    pub terminated: bool,
    /// The episode reached its step limit (may coincide with `terminated`).
    pub truncated: bool,
    /// The task's success condition holds after this step.
    pub success: bool,
    /// The task's fail condition holds after this step (also set if the simulation diverged).
    pub fail: bool,
}

/// One world + task + scenario state.
///
/// The caller owns the random stream and the stream-step clock: per transition `t` it calls
/// [`Env::set_stream_step`]`(t)`, [`Env::reset`] when an episode must begin, then [`Env::step`]. The Env
/// draws only from the rng it is handed, at resets, so equal seeds and actions give bit-identical
/// trajectories, and every episode starts from the same physics state whatever came before.
pub struct Env {
    task: Task,
    scenario: Scenario,
    /// Stream step last set.
    t: u64,
    /// Which perturbations were active at `t` (effects are recomputed only when this changes).
    active: Vec<bool>,
    effects: Effects,
    /// The action that reached the robot in the last step (after the scenario).
    applied: Vec<f32>,
}

/// The evolving state of one task's world.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub enum TaskState {
    /// quadruped-reach.
    QuadrupedReach(Box<quadruped_reach::QuadrupedReachState>),
    /// push-cube.
    PushCube(Box<push_cube::PushCubeState>),
    /// transport-box.
    TransportBox(Box<transport_box::TransportBoxState>),
    /// An external world: its state lives in its own process and is not saved.
    External,
}

/// The evolving state of an [`Env`] (serde, for resume checkpoints).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct EnvState {
    /// Stream step last set.
    pub t: u64,
    /// The action that reached the robot in the last step.
    pub applied: Vec<f32>,
    /// The task's world.
    pub task: TaskState,
}

impl Env {
    /// Build the task's world with the scenario's schedule, at stream step 0, with the task's own joint
    /// model ([`Env::default_joint_model`]).
    pub fn new(task: &TaskConfig, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        Self::with_joint_model(task, scenario, Self::default_joint_model(task.name))
    }

    /// The joint model each task uses by default, chosen by measurement: impulse joints for the
    /// free-floating quadruped, multibody joints for the fixed-base arms ([`push_cube::JOINT_MODEL`],
    /// [`transport_box::JOINT_MODEL`]).
    pub fn default_joint_model(task: TaskName) -> JointModel {
        match task {
            TaskName::QuadrupedReach => JointModel::Impulse,
            TaskName::PushCube => push_cube::JOINT_MODEL,
            TaskName::TransportBox => transport_box::JOINT_MODEL,
            TaskName::External => JointModel::Impulse,
        }
    }

    /// [`Env::new`] with another joint model (kept for comparison).
    pub fn with_joint_model(
        task: &TaskConfig,
        scenario: &ScenarioConfig,
        joint_model: JointModel,
    ) -> Result<Env, SimError> {
        let steps = task.max_episode_steps();
        let t = match task.name {
            TaskName::QuadrupedReach => Task::QuadrupedReach(Box::new(QuadrupedReach::with_robot(
                quadruped_reach::URDF,
                std::path::Path::new(quadruped_reach::URDF_PATH),
                joint_model,
                steps,
            )?)),
            TaskName::PushCube => Task::PushCube(Box::new(PushCube::with_robot(
                push_cube::URDF,
                std::path::Path::new(push_cube::URDF_PATH),
                joint_model,
                steps,
            )?)),
            TaskName::TransportBox => Task::TransportBox(Box::new(TransportBox::with_robot(
                transport_box::URDF,
                std::path::Path::new(transport_box::URDF_PATH),
                joint_model,
                steps,
            )?)),
            TaskName::External => {
                return Err(SimError::External {
                    world: "external".into(),
                    message: "an external world runs in its own process (three-process runs only, not --in-process or evaluate)".into(),
                });
            }
        };
        Self::from_task(t, task.name, scenario)
    }

    /// An external world ([`crate::external`]) under `scenario` (action masks and scales only).
    pub fn external(world: crate::external::ExternalWorld, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        Self::from_task(Task::External(Box::new(world)), TaskName::External, scenario)
    }

    /// The failure an external world's last reset or step kept ([`crate::external::ExternalWorld::take_error`]);
    /// always `None` for the built-in tasks. Callers check it after each reset and step.
    pub fn take_error(&mut self) -> Option<SimError> {
        match &mut self.task {
            Task::External(w) => w.take_error(),
            _ => None,
        }
    }

    /// Wrap an already built task (e.g. on a custom URDF) with a scenario. Perturbations the task has no
    /// counterpart for are refused: ground friction and payloads on the arms, goal offsets on
    /// transport-box (which has no goal).
    pub fn from_task(task: Task, name: TaskName, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        let act_dim = match &task {
            Task::QuadrupedReach(_) => quadruped_reach::ACT_DIM,
            Task::PushCube(_) => push_cube::ACT_DIM,
            Task::TransportBox(_) => transport_box::ACT_DIM,
            Task::External(w) => w.act_dim(),
        };
        let scenario = Scenario::new(scenario, name, act_dim)?;
        scenario.check_supported(&task)?;
        let mut env = Env {
            task,
            active: Vec::new(),
            effects: Effects::none(act_dim),
            applied: vec![0.0; act_dim],
            scenario,
            t: 0,
        };
        env.set_stream_step(0);
        Ok(env)
    }

    /// Observation size.
    pub fn obs_dim(&self) -> usize {
        match &self.task {
            Task::QuadrupedReach(_) => quadruped_reach::OBS_DIM,
            Task::PushCube(_) => push_cube::OBS_DIM,
            Task::TransportBox(_) => transport_box::OBS_DIM,
            Task::External(w) => w.obs_dim(),
        }
    }

    /// Action size.
    pub fn act_dim(&self) -> usize {
        self.applied.len()
    }

    /// Make the world what transition `t` (0-based stream step) sees: masks, scales, friction, payload
    /// and motor strength take effect at once; goal offsets are latched at the next reset.
    pub fn set_stream_step(&mut self, t: u64) {
        self.t = t;
        let changed = self.active.len() != self.scenario.perturbations().len()
            || self.scenario.active_at(t).zip(&self.active).any(|(now, was)| now != *was);
        if changed {
            self.active.clear();
            self.active.extend(self.scenario.active_at(t));
            self.effects = self.scenario.effects_at(t);
            match &mut self.task {
                Task::QuadrupedReach(q) => q.set_effects(&self.effects),
                Task::PushCube(p) => p.set_effects(&self.effects),
                Task::TransportBox(b) => b.set_effects(&self.effects),
                // Masks and scales act on the action in `step`; the world has nothing else to change.
                Task::External(_) => {}
            }
        }
    }

    /// Everything that changes while the world runs (a resume checkpoint's world part).
    pub fn state(&self) -> EnvState {
        let task = match &self.task {
            Task::QuadrupedReach(q) => TaskState::QuadrupedReach(Box::new(q.state())),
            Task::PushCube(p) => TaskState::PushCube(Box::new(p.state())),
            Task::TransportBox(b) => TaskState::TransportBox(Box::new(b.state())),
            Task::External(_) => TaskState::External,
        };
        EnvState { t: self.t, applied: self.applied.clone(), task }
    }

    /// Continue from [`Self::state`] of an Env built from the same config: the scenario's effects at
    /// the saved stream step are set first (they are a function of the step), then the evolving state
    /// is copied in.
    pub fn restore_state(&mut self, s: &EnvState) -> Result<(), SimError> {
        if s.applied.len() != self.applied.len() {
            return Err(SimError::State(format!(
                "{} action values saved, this task has {}",
                s.applied.len(),
                self.applied.len()
            )));
        }
        self.set_stream_step(s.t);
        match (&mut self.task, &s.task) {
            (Task::QuadrupedReach(q), TaskState::QuadrupedReach(st)) => q.restore_state(st)?,
            (Task::PushCube(p), TaskState::PushCube(st)) => p.restore_state(st)?,
            (Task::TransportBox(b), TaskState::TransportBox(st)) => b.restore_state(st)?,
            (Task::External(_), _) => {
                return Err(SimError::State(
                    "an external world's state lives in its own process; it cannot be restored from a checkpoint"
                        .into(),
                ));
            }
            _ => return Err(SimError::State("the saved world is of another task".into())),
        }
        self.applied.copy_from_slice(&s.applied);
        Ok(())
    }

    /// The stream step last set.
    pub fn stream_step(&self) -> u64 {
        self.t
    }

    /// Adaptation iff any perturbation is active at the current stream step.
    pub fn phase(&self) -> Phase {
        if self.active.iter().any(|&a| a) { Phase::Adaptation } else { Phase::WarmStart }
    }

    /// The scenario's effects at the current stream step.
    pub fn effects(&self) -> &Effects {
        &self.effects
    }

    /// The scenario schedule.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// New episode, in place (no rebuild); random draws (goal, qpos noise, object pose) come from `rng`.
    pub fn reset(&mut self, rng: &mut StreamRng) -> &[f32] {
        match &mut self.task {
            Task::QuadrupedReach(q) => q.reset(rng),
            Task::PushCube(p) => p.reset(rng),
            Task::TransportBox(b) => b.reset(rng),
            Task::External(w) => w.reset(rng),
        }
    }

    /// [`Env::reset`] with the quadruped's overrides (e.g. tip the robot over, or put the goal next to
    /// it). The manipulation tasks take their own options through [`Env::push_cube_mut`] and
    /// [`Env::transport_box_mut`]; handing them quadruped options is a programming error.
    ///
    /// # Panics
    /// If the task is not `quadruped-reach` and `options` are not the defaults.
    pub fn reset_with(&mut self, rng: &mut StreamRng, options: &ResetOptions) -> &[f32] {
        if !matches!(self.task, Task::QuadrupedReach(_)) {
            assert_eq!(*options, ResetOptions::default(), "quadruped ResetOptions given to another task");
        }
        match &mut self.task {
            Task::QuadrupedReach(q) => q.reset_with(rng, options),
            Task::PushCube(p) => p.reset(rng),
            Task::TransportBox(b) => b.reset(rng),
            Task::External(w) => w.reset(rng),
        }
    }

    /// One control step: the scenario turns the intended action into the applied one (clip, then mask
    /// and scale), the task's drives act for its substeps, and reward and termination follow.
    pub fn step(&mut self, intended_action: &[f32]) -> StepOutcome {
        assert_eq!(intended_action.len(), self.applied.len(), "action length must be act_dim()");
        self.effects.apply_to_action(intended_action, &mut self.applied);
        let (reward, terminated, truncated, success, fail) = match &mut self.task {
            Task::QuadrupedReach(q) => {
                let r = q.step(&self.applied);
                (r.reward, r.terminated, r.truncated, r.success, r.fail)
            }
            Task::PushCube(p) => {
                let r = p.step(&self.applied);
                (r.reward, r.terminated, r.truncated, r.success, r.fail)
            }
            Task::TransportBox(b) => {
                let r = b.step(&self.applied);
                (r.reward, r.terminated, r.truncated, r.success, r.fail)
            }
            Task::External(w) => {
                let r = w.step(&self.applied);
                (r.reward, r.terminated, r.truncated, r.success, false)
            }
        };
        StepOutcome { reward, terminated, truncated, success, fail }
    }

    /// One control step holding the current drive targets (the task's `hold_targets`): what a world
    /// does while its action is late. Not a transition.
    pub fn hold_targets(&mut self) {
        match &mut self.task {
            Task::QuadrupedReach(q) => q.hold_targets(),
            Task::PushCube(p) => p.hold_targets(),
            Task::TransportBox(b) => b.hold_targets(),
            // A world in another process runs its own control loop; nothing to hold from here.
            Task::External(_) => {}
        }
    }

    /// The current observation.
    pub fn obs(&self) -> &[f32] {
        match &self.task {
            Task::QuadrupedReach(q) => q.obs(),
            Task::PushCube(p) => p.obs(),
            Task::TransportBox(b) => b.obs(),
            Task::External(w) => w.obs(),
        }
    }

    /// The action that reached the robot in the last step (after clip, mask and scale).
    pub fn applied_action(&self) -> &[f32] {
        &self.applied
    }

    /// An action that holds the robot in its rest pose (the quadruped: drive back to standing; the
    /// arms: drive back to the reset keyframe, the Panda's gripper open).
    pub fn hold_action(&self) -> Vec<f32> {
        match &self.task {
            Task::QuadrupedReach(q) => q.hold_action().to_vec(),
            Task::PushCube(p) => p.hold_action().to_vec(),
            Task::TransportBox(b) => b.hold_action().to_vec(),
            Task::External(w) => vec![0.0; w.act_dim()],
        }
    }

    /// Base (root link) position, world, m.
    pub fn base_position(&self) -> [f32; 3] {
        match &self.task {
            Task::QuadrupedReach(q) => q.base_position(),
            Task::PushCube(p) => p.base_position(),
            Task::TransportBox(b) => b.base_position(),
            Task::External(_) => [0.0; 3],
        }
    }

    /// Driven joint positions in qpos order, rad (m for the Panda's fingers). This is the action order,
    /// except on push-cube, whose 9 qpos entries take 8 actions (both fingers follow action 7).
    pub fn joint_positions(&self) -> Vec<f32> {
        match &self.task {
            Task::QuadrupedReach(q) => q.joint_positions().to_vec(),
            Task::PushCube(p) => p.joint_positions().to_vec(),
            Task::TransportBox(b) => b.joint_positions().to_vec(),
            Task::External(_) => Vec::new(),
        }
    }

    /// The task, for task-specific inspection.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The quadruped task, if that is the task.
    pub fn quadruped(&self) -> Option<&QuadrupedReach> {
        match &self.task {
            Task::QuadrupedReach(q) => Some(q),
            _ => None,
        }
    }

    /// The quadruped task, mutable (e.g. for [`QuadrupedReach::set_state`]), if that is the task.
    pub fn quadruped_mut(&mut self) -> Option<&mut QuadrupedReach> {
        match &mut self.task {
            Task::QuadrupedReach(q) => Some(q),
            _ => None,
        }
    }

    /// The push-cube task, if that is the task.
    pub fn push_cube(&self) -> Option<&PushCube> {
        match &self.task {
            Task::PushCube(p) => Some(p),
            _ => None,
        }
    }

    /// The push-cube task, mutable (e.g. for [`PushCube::reset_with`]), if that is the task.
    pub fn push_cube_mut(&mut self) -> Option<&mut PushCube> {
        match &mut self.task {
            Task::PushCube(p) => Some(p),
            _ => None,
        }
    }

    /// The transport-box task, if that is the task.
    pub fn transport_box(&self) -> Option<&TransportBox> {
        match &self.task {
            Task::TransportBox(b) => Some(b),
            _ => None,
        }
    }

    /// The transport-box task, mutable (e.g. for [`TransportBox::reset_with`]), if that is the task.
    pub fn transport_box_mut(&mut self) -> Option<&mut TransportBox> {
        match &mut self.task {
            Task::TransportBox(b) => Some(b),
            _ => None,
        }
    }
}
