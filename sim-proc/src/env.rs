//! [`Env`]: one world, its task and the scenario schedule, as sim-proc (training world) and eval-proc
//! (evaluation worlds) drive it.

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use common::rng::StreamRng;
use common::wire::Phase;

use crate::error::SimError;
use crate::robot::JointModel;
use crate::scenario::{Effects, Scenario};
use crate::tasks::Task;
use crate::tasks::quadruped_reach::{self, QuadrupedReach, ResetOptions};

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

impl Env {
    /// Build the task's world with the scenario's schedule, at stream step 0.
    pub fn new(task: &TaskConfig, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        Self::with_joint_model(task, scenario, JointModel::Impulse)
    }

    /// [`Env::new`] with another joint model (the quadruped defaults to impulse joints; multibody is
    /// kept for comparison and for fixed-base arms).
    pub fn with_joint_model(
        task: &TaskConfig,
        scenario: &ScenarioConfig,
        joint_model: JointModel,
    ) -> Result<Env, SimError> {
        let t = match task.name {
            TaskName::QuadrupedReach => Task::QuadrupedReach(Box::new(QuadrupedReach::with_robot(
                quadruped_reach::URDF,
                std::path::Path::new(quadruped_reach::URDF_PATH),
                joint_model,
                task.max_episode_steps(),
            )?)),
            other => return Err(SimError::UnsupportedTask { task: other }),
        };
        Self::from_task(t, task.name, scenario)
    }

    /// Wrap an already built task (e.g. on a custom URDF) with a scenario.
    pub fn from_task(task: Task, name: TaskName, scenario: &ScenarioConfig) -> Result<Env, SimError> {
        let act_dim = match &task {
            Task::QuadrupedReach(_) => quadruped_reach::ACT_DIM,
        };
        let scenario = Scenario::new(scenario, name, act_dim)?;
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
            }
        }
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

    /// New episode, in place (no rebuild); random draws (the goal) come from `rng`.
    pub fn reset(&mut self, rng: &mut StreamRng) -> &[f32] {
        self.reset_with(rng, &ResetOptions::default())
    }

    /// [`Env::reset`] with overrides (e.g. tip the robot over, or put the goal next to it).
    pub fn reset_with(&mut self, rng: &mut StreamRng, options: &ResetOptions) -> &[f32] {
        match &mut self.task {
            Task::QuadrupedReach(q) => q.reset_with(rng, options),
        }
    }

    /// One control step: the scenario turns the intended action into the applied one (clip, then mask
    /// and scale), the task's drives act for its substeps, and reward and termination follow.
    pub fn step(&mut self, intended_action: &[f32]) -> StepOutcome {
        assert_eq!(intended_action.len(), self.applied.len(), "action length must be act_dim()");
        self.effects.apply_to_action(intended_action, &mut self.applied);
        let r = match &mut self.task {
            Task::QuadrupedReach(q) => q.step(&self.applied),
        };
        StepOutcome {
            reward: r.reward,
            terminated: r.terminated,
            truncated: r.truncated,
            success: r.success,
            fail: r.fail,
        }
    }

    /// The current observation.
    pub fn obs(&self) -> &[f32] {
        match &self.task {
            Task::QuadrupedReach(q) => q.obs(),
        }
    }

    /// The action that reached the robot in the last step (after clip, mask and scale).
    pub fn applied_action(&self) -> &[f32] {
        &self.applied
    }

    /// An action that holds the robot in its rest pose (the quadruped: drive back to standing).
    pub fn hold_action(&self) -> Vec<f32> {
        match &self.task {
            Task::QuadrupedReach(q) => q.hold_action().to_vec(),
        }
    }

    /// Base (root link) position, world, m.
    pub fn base_position(&self) -> [f32; 3] {
        match &self.task {
            Task::QuadrupedReach(q) => q.base_position(),
        }
    }

    /// Actuated joint positions in action order, rad.
    pub fn joint_positions(&self) -> Vec<f32> {
        match &self.task {
            Task::QuadrupedReach(q) => q.joint_positions().to_vec(),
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
        }
    }
}
