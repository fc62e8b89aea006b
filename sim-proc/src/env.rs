//! [`Env`]: one world, its task and the scenario schedule, as sim-proc (training world) and eval-proc
//! (evaluation worlds) drive it.

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use common::wire::Phase;
use nn::rng::StreamRng;

use crate::error::SimError;
use crate::robot::JointModel;
use crate::scenario::{Effects, Scenario};
use crate::tasks::quadruped_reach::{QuadrupedReach, ResetOptions};
use crate::tasks::{self, PushCube, Task, TaskState, TransportBox};

pub use crate::tasks::StepOutcome;

/// One world + task + scenario state.
///
/// The caller owns the random stream and the stream-step clock: per transition `t` it calls
/// [`Env::set_stream_step`]`(t)`, [`Env::reset`] when an episode must begin, then [`Env::step`]. The Env
/// draws only from the rng it is handed, at resets, so equal seeds and actions give bit-identical
/// trajectories, and every episode starts from the same physics state whatever came before.
pub struct Env {
    task: Box<dyn Task>,
    scenario: Scenario,
    /// Stream step last set.
    t: u64,
    /// Which perturbations were active at `t` (effects are recomputed only when this changes).
    active: Vec<bool>,
    effects: Effects,
    /// The action that reached the robot in the last step (after the scenario).
    applied: Vec<f32>,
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

    /// The joint model each task uses by default ([`tasks::default_joint_model`]).
    pub fn default_joint_model(task: TaskName) -> JointModel {
        tasks::default_joint_model(task)
    }

    /// [`Env::new`] with another joint model (kept for comparison).
    pub fn with_joint_model(
        task: &TaskConfig,
        scenario: &ScenarioConfig,
        joint_model: JointModel,
    ) -> Result<Env, SimError> {
        Self::from_task(tasks::build(task, joint_model)?, scenario)
    }

    /// An external world ([`crate::external`]) under `scenario` (action masks and scales only).
    pub fn external(world: crate::external::ExternalWorld, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        Self::from_task(Box::new(world), scenario)
    }

    /// The failure an external world's last reset or step kept ([`Task::take_error`]); always `None`
    /// for the built-in tasks. Callers check it after each reset and step.
    pub fn take_error(&mut self) -> Option<SimError> {
        self.task.take_error()
    }

    /// Wrap an already built task (e.g. on a custom URDF) with a scenario. Perturbations the task has no
    /// counterpart for are refused ([`Task::supported_perturbations`]).
    pub fn from_task(task: Box<dyn Task>, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        let act_dim = task.act_dim();
        let scenario = Scenario::new(scenario, task.name(), act_dim)?;
        scenario.check_supported(task.as_ref())?;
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
        self.task.obs_dim()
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
            self.task.set_effects(&self.effects);
        }
    }

    /// Everything that changes while the world runs (a resume checkpoint's world part).
    pub fn state(&self) -> EnvState {
        EnvState { t: self.t, applied: self.applied.clone(), task: self.task.state() }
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
        self.task.restore_state(&s.task)?;
        self.applied.copy_from_slice(&s.applied);
        Ok(())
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
        self.task.reset(rng)
    }

    /// [`Env::reset`] with the quadruped's overrides (e.g. tip the robot over, or put the goal next to
    /// it). The manipulation tasks take their own options through [`Env::push_cube_mut`] and
    /// [`Env::transport_box_mut`]; handing them quadruped options is a programming error.
    ///
    /// # Panics
    /// If the task is not `quadruped-reach` and `options` are not the defaults.
    pub fn reset_with(&mut self, rng: &mut StreamRng, options: &ResetOptions) -> &[f32] {
        if self.quadruped().is_none() {
            assert_eq!(*options, ResetOptions::default(), "quadruped ResetOptions given to another task");
            return self.task.reset(rng);
        }
        self.quadruped_mut().expect("checked above").reset_with(rng, options)
    }

    /// One control step: the scenario turns the intended action into the applied one (clip, then mask
    /// and scale), the task's drives act for its substeps, and reward and termination follow.
    pub fn step(&mut self, intended_action: &[f32]) -> StepOutcome {
        assert_eq!(intended_action.len(), self.applied.len(), "action length must be act_dim()");
        self.effects.apply_to_action(intended_action, &mut self.applied);
        self.task.step(&self.applied)
    }

    /// One control step holding the current drive targets ([`Task::hold_targets`]): what a world
    /// does while its action is late. Not a transition.
    pub fn hold_targets(&mut self) {
        self.task.hold_targets();
    }

    /// The current observation.
    pub fn obs(&self) -> &[f32] {
        self.task.obs()
    }

    /// The action that reached the robot in the last step (after clip, mask and scale).
    pub fn applied_action(&self) -> &[f32] {
        &self.applied
    }

    /// An action that holds the robot in its rest pose (the quadruped: drive back to standing; the
    /// arms: drive back to the reset keyframe, the Panda's gripper open).
    pub fn hold_action(&self) -> Vec<f32> {
        self.task.hold_action()
    }

    /// Base (root link) position, world, m.
    pub fn base_position(&self) -> [f32; 3] {
        self.task.base_position()
    }

    /// Driven joint positions in qpos order, rad (m for the Panda's fingers). This is the action order,
    /// except on push-cube, whose 9 qpos entries take 8 actions (both fingers follow action 7).
    pub fn joint_positions(&self) -> Vec<f32> {
        self.task.joint_positions()
    }

    /// The task, for task-specific inspection.
    pub fn task(&self) -> &dyn Task {
        self.task.as_ref()
    }

    /// The task as its own type, if it is one (e.g. `env.task_as::<QuadrupedReach>()`).
    pub fn task_as<T: Task>(&self) -> Option<&T> {
        (self.task.as_ref() as &dyn std::any::Any).downcast_ref()
    }

    /// The task as its own type, mutable, if it is one.
    pub fn task_as_mut<T: Task>(&mut self) -> Option<&mut T> {
        (self.task.as_mut() as &mut dyn std::any::Any).downcast_mut()
    }

    /// The quadruped task, if that is the task.
    pub fn quadruped(&self) -> Option<&QuadrupedReach> {
        self.task_as()
    }

    /// The quadruped task, mutable (e.g. for [`QuadrupedReach::set_state`]), if that is the task.
    pub fn quadruped_mut(&mut self) -> Option<&mut QuadrupedReach> {
        self.task_as_mut()
    }

    /// The push-cube task, if that is the task.
    pub fn push_cube(&self) -> Option<&PushCube> {
        self.task_as()
    }

    /// The push-cube task, mutable (e.g. for [`PushCube::reset_with`]), if that is the task.
    pub fn push_cube_mut(&mut self) -> Option<&mut PushCube> {
        self.task_as_mut()
    }

    /// The transport-box task, if that is the task.
    pub fn transport_box(&self) -> Option<&TransportBox> {
        self.task_as()
    }

    /// The transport-box task, mutable (e.g. for [`TransportBox::reset_with`]), if that is the task.
    pub fn transport_box_mut(&mut self) -> Option<&mut TransportBox> {
        self.task_as_mut()
    }
}
