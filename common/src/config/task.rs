//! `[task]`: which task, and an external world's command and sizes.

use serde::{Deserialize, Serialize};

/// Task names (docs/tasks/).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskName {
    /// ManiSkill3 AnymalC-Reach-v1 on our ANYmal-C-like URDF (obs 35, act 12).
    QuadrupedReach,
    /// ManiSkill3 PushCube-v1 on a Panda-like arm (obs 35, act 8).
    PushCube,
    /// ManiSkill3 UnitreeG1TransportBox-v1 on a G1-like upper body (obs 77, act 25).
    TransportBox,
    /// A world in another process that speaks the external-world link (docs/protocol.md, "External
    /// worlds"), e.g. a gymnasium environment served by `python/streamrl_world`; started by the
    /// supervisor from `task.command`, its sizes come from its handshake.
    External,
}

impl TaskName {
    /// (observation, action) sizes (docs/tasks/quadruped-reach.md; docs/tasks/push-cube.md;
    /// docs/tasks/transport-box.md), known without building a world so the learner never depends on the simulator.
    /// An external world has none of its own ((0, 0)): its sizes are [`TaskConfig::dims`].
    pub fn dims(self) -> (usize, usize) {
        match self {
            TaskName::QuadrupedReach => (35, 12),
            TaskName::PushCube => (35, 8),
            TaskName::TransportBox => (77, 25),
            TaskName::External => (0, 0),
        }
    }

    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            TaskName::QuadrupedReach => "quadruped-reach",
            TaskName::PushCube => "push-cube",
            TaskName::TransportBox => "transport-box",
            TaskName::External => "external",
        }
    }

    /// Episode length the task is registered with (docs/tasks/quadruped-reach.md; docs/tasks/push-cube.md;
    /// docs/tasks/transport-box.md).
    pub fn default_max_episode_steps(self) -> u32 {
        match self {
            TaskName::QuadrupedReach => 200,
            TaskName::PushCube => 50,
            TaskName::TransportBox => 100,
            // The world's own time limit (e.g. gymnasium's registered one) ends its episodes.
            TaskName::External => 0,
        }
    }
}

/// Task selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Which task.
    pub name: TaskName,
    /// Truncation length; defaults to the task's registered length (an external world: its own, 0).
    #[serde(default)]
    pub max_episode_steps: Option<u32>,
    /// `external`: the program (and its arguments) that serves the world, started once for training
    /// and once for evaluation (`STREAMRL_WORLD=train|eval` in its environment).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub command: Vec<String>,
    /// `external`: the observation size the learner's network takes. Unset, the world's handshake
    /// decides (written into the run's resolved config); set, the world must agree.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_dim: Option<usize>,
    /// `external`: the action size, as `obs_dim`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub act_dim: Option<usize>,
}

impl TaskConfig {
    /// A task of `name` with its defaults.
    pub fn named(name: TaskName) -> Self {
        Self { name, max_episode_steps: None, command: Vec::new(), obs_dim: None, act_dim: None }
    }

    /// Effective truncation length (0: an external world's own).
    pub fn max_episode_steps(&self) -> u32 {
        self.max_episode_steps.unwrap_or_else(|| self.name.default_max_episode_steps())
    }

    /// (observation, action) sizes: the task's own, or an external world's as configured or found by
    /// its handshake ((0, 0) before it).
    pub fn dims(&self) -> (usize, usize) {
        match self.name {
            TaskName::External => (self.obs_dim.unwrap_or(0), self.act_dim.unwrap_or(0)),
            name => name.dims(),
        }
    }
}
