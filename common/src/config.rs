//! The run configuration: one TOML file = one run (serde, `deny_unknown_fields` everywhere).
//!
//! Defaults are the paper's (docs/algorithms/stream-ac.md, "Defaults"; docs/experiment.md). A file is read with
//! [`RunConfig::load`], which parses, fills method-dependent defaults ([`RunConfig::resolve`]) and validates; every
//! error names the file and the field and says what was expected.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::nn::simd::Isa;

/// A configuration problem, with the file it came from.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read config: {error}")]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying error (not a `source`, so it is not printed twice).
        error: std::io::Error,
    },
    /// TOML syntax or schema error (unknown field, wrong type, missing field); the message names the
    /// field and its line.
    #[error("{path}: {message}")]
    Parse {
        /// File that failed.
        path: PathBuf,
        /// What `toml`/serde reported.
        message: String,
    },
    /// A value is well-typed but not acceptable.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// File that failed.
        path: PathBuf,
        /// Dotted field path, e.g. `eval.every`.
        field: String,
        /// What was expected.
        message: String,
    },
}

/// The whole run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Experiment name; results go to `<out>/<experiment>/<seed>/`.
    pub experiment: String,
    /// Master seed; every random draw of the run derives from it (see [`crate::rng`]).
    #[serde(default)]
    pub seed: u64,
    /// Number of stream transitions (learner updates) in the run.
    pub steps: u64,
    /// Which task, and its options.
    pub task: TaskConfig,
    /// What changes in the world, and when.
    #[serde(default)]
    pub scenario: ScenarioConfig,
    /// Learning method and hyperparameters.
    pub learner: LearnerConfig,
    /// Periodic frozen-weight evaluation.
    #[serde(default)]
    pub eval: EvalConfig,
    /// Process-pipeline options.
    #[serde(default)]
    pub pipeline: PipelineConfig,
    /// Resume checkpoints of the run's state.
    #[serde(default)]
    pub checkpoint: CheckpointConfig,
    /// What the supervisor does when a process dies.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
}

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

/// The scenario: a named preset and/or an explicit list of perturbations.
///
/// `preset = "broken-leg"` with `start = 500000` expands (in [`RunConfig::resolve`]) into the paper's
/// perturbation list for the configured task; explicit `[[scenario.perturbations]]` are appended.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// One of [`SCENARIO_PRESETS`], or none for the unchanged task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Stream step at which the preset's perturbations start (default 500,000, the paper's warm start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<u64>,
    /// Perturbations, each with its own start step.
    #[serde(default)]
    pub perturbations: Vec<Perturbation>,
}

impl ScenarioConfig {
    /// Perturbations active for transition `t`.
    pub fn active_at(&self, t: u64) -> impl Iterator<Item = &Perturbation> {
        self.perturbations.iter().filter(move |p| p.active_at(t))
    }

    /// Phase of transition `t`: adaptation once any perturbation is active.
    pub fn phase_at(&self, t: u64) -> crate::wire::Phase {
        if self.active_at(t).next().is_some() { crate::wire::Phase::Adaptation } else { crate::wire::Phase::WarmStart }
    }

    /// The stream step whose world an evaluation of the weights after `k` updates sees: `k − 1`, the
    /// last transition they learned from (0 for the initial weights), so the evaluation at
    /// `k = start` is still unperturbed, as in the paper (docs/experiment.md).
    pub fn world_step_for_eval(k: u64) -> u64 {
        k.saturating_sub(1)
    }
}

/// Names accepted by `scenario.preset`.
pub const SCENARIO_PRESETS: &[&str] = &["none", "broken-leg", "slippery-floor", "goal-shift", "impaired-joints"];

/// The paper's warm-start length (docs/experiment.md, "Phases").
pub const PAPER_WARM_START: u64 = 500_000;

/// One change to the robot or its world, active for stream steps `start <= t < end`.
///
/// Stream step `t` is the 0-based index of a transition: the perturbation acts on transition `t` iff
/// it is active at `t`. An evaluation of the weights after `k` updates sees the world as transition
/// `k − 1` saw it (so the evaluation at `k = start` is still unperturbed, as in the paper, docs/experiment.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "PerturbationTable")]
pub enum Perturbation {
    /// Zero these action indices before they reach the drives (the learner still learns from the
    /// action it intended). Broken leg: `[2, 6, 10]` (docs/tasks/scenarios.md).
    ActionMask {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Action indices to zero.
        indices: Vec<usize>,
    },
    /// Multiply these action indices by `factor` before they reach the drives.
    ActionScale {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Action indices to scale.
        indices: Vec<usize>,
        /// Scale factor.
        factor: f32,
    },
    /// Set the ground material's friction coefficient, as the paper does in PhysX terms (0.3 → −1.8).
    /// Pair friction is the PhysX average of the two materials, clamped at 0 before it reaches the solver.
    GroundFriction {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Ground material friction (static = dynamic).
        friction: f32,
    },
    /// Offset the goal distribution's centre, from the first reset at or after `start`.
    GoalOffset {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// (x, y) offset in metres.
        offset: [f32; 2],
    },
    /// Add a payload of this mass (kg) to the robot's base (or end effector on fixed-base robots).
    PayloadMass {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Added mass in kg.
        mass: f32,
    },
    /// Scale the drives' torque limit and stiffness (all joints, or only `indices`).
    MotorStrength {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Joint (= action) indices; empty means all.
        #[serde(default)]
        indices: Vec<usize>,
        /// Scale factor on stiffness, damping and force limit.
        factor: f32,
    },
}

/// A `[[scenario.perturbations]]` table as written: one flat struct, so that TOML reports a bad value
/// at its key (a tagged enum would be buffered first and every error would point at the table header).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PerturbationTable {
    kind: PerturbationKind,
    start: u64,
    #[serde(default)]
    end: Option<u64>,
    #[serde(default)]
    indices: Option<Vec<usize>>,
    #[serde(default)]
    factor: Option<f32>,
    #[serde(default)]
    friction: Option<f32>,
    #[serde(default)]
    offset: Option<[f32; 2]>,
    #[serde(default)]
    mass: Option<f32>,
}

#[derive(Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum PerturbationKind {
    ActionMask,
    ActionScale,
    GroundFriction,
    GoalOffset,
    PayloadMass,
    MotorStrength,
}

impl TryFrom<PerturbationTable> for Perturbation {
    type Error = String;

    fn try_from(t: PerturbationTable) -> Result<Self, String> {
        use PerturbationKind as K;
        let (kind, needs, allows): (&str, &[&str], &[&str]) = match t.kind {
            K::ActionMask => ("action-mask", &["indices"], &["indices"]),
            K::ActionScale => ("action-scale", &["indices", "factor"], &["indices", "factor"]),
            K::GroundFriction => ("ground-friction", &["friction"], &["friction"]),
            K::GoalOffset => ("goal-offset", &["offset"], &["offset"]),
            K::PayloadMass => ("payload-mass", &["mass"], &["mass"]),
            K::MotorStrength => ("motor-strength", &["factor"], &["indices", "factor"]),
        };
        let given = [
            ("indices", t.indices.is_some()),
            ("factor", t.factor.is_some()),
            ("friction", t.friction.is_some()),
            ("offset", t.offset.is_some()),
            ("mass", t.mass.is_some()),
        ];
        for (key, set) in given {
            if set && !allows.contains(&key) {
                return Err(format!(
                    "`{key}` does not apply to kind \"{kind}\" (its keys: start, end, {})",
                    allows.join(", ")
                ));
            }
            if !set && needs.contains(&key) {
                return Err(format!("missing `{key}` for kind \"{kind}\""));
            }
        }
        let (start, end) = (t.start, t.end);
        Ok(match t.kind {
            K::ActionMask => Perturbation::ActionMask { start, end, indices: t.indices.unwrap_or_default() },
            K::ActionScale => Perturbation::ActionScale {
                start,
                end,
                indices: t.indices.unwrap_or_default(),
                factor: t.factor.unwrap_or_default(),
            },
            K::GroundFriction => Perturbation::GroundFriction { start, end, friction: t.friction.unwrap_or_default() },
            K::GoalOffset => Perturbation::GoalOffset { start, end, offset: t.offset.unwrap_or_default() },
            K::PayloadMass => Perturbation::PayloadMass { start, end, mass: t.mass.unwrap_or_default() },
            K::MotorStrength => Perturbation::MotorStrength {
                start,
                end,
                indices: t.indices.unwrap_or_default(),
                factor: t.factor.unwrap_or_default(),
            },
        })
    }
}

impl Perturbation {
    /// First active stream step.
    pub fn start(&self) -> u64 {
        match self {
            Perturbation::ActionMask { start, .. }
            | Perturbation::ActionScale { start, .. }
            | Perturbation::GroundFriction { start, .. }
            | Perturbation::GoalOffset { start, .. }
            | Perturbation::PayloadMass { start, .. }
            | Perturbation::MotorStrength { start, .. } => *start,
        }
    }
    /// First inactive stream step, if any.
    pub fn end(&self) -> Option<u64> {
        match self {
            Perturbation::ActionMask { end, .. }
            | Perturbation::ActionScale { end, .. }
            | Perturbation::GroundFriction { end, .. }
            | Perturbation::GoalOffset { end, .. }
            | Perturbation::PayloadMass { end, .. }
            | Perturbation::MotorStrength { end, .. } => *end,
        }
    }
    /// Whether the perturbation acts on transition `t`.
    pub fn active_at(&self, t: u64) -> bool {
        t >= self.start() && self.end().is_none_or(|e| t < e)
    }
}

/// Expand a scenario preset into the paper's perturbations for `task` (docs/tasks/scenarios.md).
pub fn preset_perturbations(task: TaskName, preset: &str, start: u64) -> Result<Vec<Perturbation>, String> {
    use Perturbation::*;
    let p = match (preset, task) {
        ("none", _) => vec![],
        ("broken-leg", TaskName::QuadrupedReach) => vec![ActionMask { start, end: None, indices: vec![2, 6, 10] }],
        ("slippery-floor", TaskName::QuadrupedReach) => vec![GroundFriction { start, end: None, friction: -1.8 }],
        ("goal-shift", TaskName::QuadrupedReach) => vec![GoalOffset { start, end: None, offset: [0.0, 3.0] }],
        ("goal-shift", TaskName::PushCube) => vec![GoalOffset { start, end: None, offset: [0.0, -0.15] }],
        ("impaired-joints", TaskName::TransportBox) => vec![
            ActionScale { start, end: None, indices: vec![2, 4, 6, 8, 10], factor: 0.93 },
            ActionScale { start, end: None, indices: vec![14, 15, 16, 20, 21, 22, 24], factor: 0.53 },
            ActionMask { start, end: None, indices: vec![1, 11, 19, 21] },
        ],
        ("broken-leg" | "slippery-floor" | "goal-shift" | "impaired-joints", _) => {
            return Err(format!("preset \"{preset}\" is not defined for task {task:?}"));
        }
        _ => return Err(format!("unknown preset \"{preset}\"; expected one of {SCENARIO_PRESETS:?}")),
    };
    Ok(p)
}

/// Learning methods, with the paper's names (docs/algorithms/stream-ac.md; docs/algorithms/adam.md;
/// docs/algorithms/cbp.md; docs/algorithms/ppo.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    /// Adam TD(0) advantage actor-critic (docs/algorithms/adam.md).
    #[serde(rename = "adam")]
    Adam,
    /// Stream-AC(λ) with ObGD (docs/algorithms/obgd.md (O1)–(O5)).
    #[serde(rename = "obgd")]
    ObGd,
    /// Stream-AC(λ) with AdaptiveObGD (docs/algorithms/obgd.md (O6)–(O10)).
    #[serde(rename = "adaptive-obgd")]
    AdaptiveObGd,
    /// AdaptiveObGD with continual backpropagation (docs/algorithms/cbp.md).
    #[serde(rename = "adaptive-obgd+cbp")]
    AdaptiveObGdCbp,
    /// AdaptiveObGD on LayerNorm networks (docs/algorithms/layernorm.md).
    #[serde(rename = "adaptive-obgd+ln")]
    AdaptiveObGdLn,
    /// Batch PPO adaptation after a warm start, single world, 2048-step rollouts (docs/algorithms/ppo.md).
    #[serde(rename = "ppo")]
    Ppo,
    /// Batch PPO adaptation from step 0, no warm start (docs/algorithms/ppo.md).
    #[serde(rename = "ppo-no-warm-start")]
    PpoNoWarmStart,
}

impl Method {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Adam => "adam",
            Method::ObGd => "obgd",
            Method::AdaptiveObGd => "adaptive-obgd",
            Method::AdaptiveObGdCbp => "adaptive-obgd+cbp",
            Method::AdaptiveObGdLn => "adaptive-obgd+ln",
            Method::Ppo => "ppo",
            Method::PpoNoWarmStart => "ppo-no-warm-start",
        }
    }
    /// Whether the method's networks carry LayerNorm.
    pub fn layer_norm(self) -> bool {
        matches!(self, Method::AdaptiveObGdLn)
    }

    /// Whether the method is batch PPO (rollouts and minibatch epochs) rather than a stream learner.
    pub fn is_ppo(self) -> bool {
        matches!(self, Method::Ppo | Method::PpoNoWarmStart)
    }
}

/// Method and hyperparameters. Options left unset take the method's paper default in
/// [`RunConfig::resolve`]; the resolved file saved in the run directory has every value filled in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
    /// Learning method.
    pub method: Method,
    /// Pretrained checkpoint (safetensors); none starts from a sparse-initialised network.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pretrained: Option<PathBuf>,
    /// Hidden width (docs/algorithms/stream-ac.md (S1)–(S3): 256).
    #[serde(default = "d_hidden")]
    pub hidden: usize,
    /// Hidden layers (docs/algorithms/stream-ac.md (S1)–(S3): 3).
    #[serde(default = "d_hidden_layers")]
    pub hidden_layers: usize,
    /// Step size α (ObGD family 1.0, Adam 3e-8).
    #[serde(default)]
    pub lr: Option<f32>,
    /// Discount γ.
    #[serde(default = "d_gamma")]
    pub gamma: f32,
    /// Trace decay λ (ObGD family).
    #[serde(default = "d_lambda")]
    pub lambda: f32,
    /// ObGD κ of the policy optimizer (quadruped 3.0).
    #[serde(default = "d_kappa_policy")]
    pub kappa_policy: f32,
    /// ObGD κ of the value optimizer (quadruped 2.0).
    #[serde(default = "d_kappa_value")]
    pub kappa_value: f32,
    /// Entropy coefficient (ObGD family 0.01, Adam 0.0).
    #[serde(default)]
    pub entropy_coeff: Option<f32>,
    /// AdaptiveObGD β2.
    #[serde(default = "d_beta2")]
    pub beta2: f32,
    /// AdaptiveObGD eps (inside the sqrt).
    #[serde(default = "d_eps")]
    pub eps: f32,
    /// Initial log-std of a fresh actor.
    #[serde(default = "d_log_std_init")]
    pub log_std_init: f32,
    /// Sparse-init sparsity of a fresh network.
    #[serde(default = "d_sparsity")]
    pub sparsity: f32,
    /// Welford observation normalisation (docs/algorithms/stream-ac.md (S9), (S10); off in the paper).
    #[serde(default)]
    pub normalize_obs: bool,
    /// Reward scaling by the std of the discounted return (docs/algorithms/stream-ac.md (S9), (S10); off in the paper).
    #[serde(default)]
    pub scale_reward: bool,
    /// Continual-backprop options (used by `adaptive-obgd+cbp`).
    #[serde(default)]
    pub cbp: CbpConfig,
    /// Adam TD(0) options (used by `adam`).
    #[serde(default)]
    pub adam: AdamConfig,
    /// Batch-PPO options (used by `ppo` and `ppo-no-warm-start`); unset fields take the method's
    /// paper values (docs/algorithms/ppo.md).
    #[serde(default)]
    pub ppo: PpoSettings,
    /// Threads of the learner: 2 runs the critic's half of every step on a second core (each
    /// network's working set then fits one core's L2), which halves the update when a core is free
    /// (`cargo bench -p learner-proc`); 1 runs everything on the caller's thread. The default is 1
    /// because on a 2-core machine the pipeline's other core belongs to sim-proc and eval-proc: measured
    /// with `streamrl bench pipeline`, 2 threads made the three-process stream slower, not faster.
    /// Results are bit-identical either way.
    #[serde(default = "d_threads")]
    pub threads: usize,
    /// Instruction set of the learner's and the evaluator's kernels (`portable`, `avx2`, `avx512`).
    /// The versions differ in the last bits (FMA, refined `1/sqrt`), so a run names its own instead of
    /// taking the host's best: the same config and seed give the same numbers on every host that has
    /// it, and a host that lacks it refuses the run. Default `avx2`, which every host of ours has.
    #[serde(default = "Isa::default_for_runs")]
    pub isa: Isa,
}

fn d_threads() -> usize {
    1
}

fn d_hidden() -> usize {
    256
}
fn d_hidden_layers() -> usize {
    3
}
fn d_gamma() -> f32 {
    0.99
}
fn d_lambda() -> f32 {
    0.8
}
fn d_kappa_policy() -> f32 {
    3.0
}
fn d_kappa_value() -> f32 {
    2.0
}
fn d_beta2() -> f32 {
    0.999
}
fn d_eps() -> f32 {
    1e-8
}
fn d_log_std_init() -> f32 {
    -0.5
}
fn d_sparsity() -> f32 {
    0.9
}

impl LearnerConfig {
    /// A config with every default for `method`.
    pub fn new(method: Method) -> Self {
        let mut c: LearnerConfig = toml::from_str(&format!("method = \"{}\"", method.name())).expect("defaults parse");
        c.fill_defaults();
        c
    }

    /// Fill method-dependent defaults (docs/algorithms/stream-ac.md, "Defaults"; docs/algorithms/adam.md).
    pub fn fill_defaults(&mut self) {
        let adam = self.method == Method::Adam;
        self.lr.get_or_insert(if adam { 3e-8 } else { 1.0 });
        self.entropy_coeff.get_or_insert(if adam { 0.0 } else { 0.01 });
        match self.method {
            Method::Ppo => self.ppo.fill(&PpoConfig::adapt_warm_start()),
            Method::PpoNoWarmStart => self.ppo.fill(&PpoConfig::adapt_no_warm_start()),
            _ => {}
        }
    }

    /// Step size (after [`Self::fill_defaults`]).
    pub fn lr(&self) -> f32 {
        self.lr.unwrap_or(if self.method == Method::Adam { 3e-8 } else { 1.0 })
    }

    /// Entropy coefficient (after [`Self::fill_defaults`]).
    pub fn entropy_coeff(&self) -> f32 {
        self.entropy_coeff.unwrap_or(if self.method == Method::Adam { 0.0 } else { 0.01 })
    }
}

/// How continual backprop ranks the mature units of a layer (docs/algorithms/cbp.md, (C2)).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CbpUtility {
    /// `mean_k |W_out[k,i]|`: what the paper's experiments computed (its per-unit tanh factor reduces
    /// to one constant per layer on unbatched features).
    #[default]
    OutgoingWeights,
    /// `mean_k |W_out[k,i]| · (1 − f̄_i²)`: the paper's formula as written; removes saturated units first.
    ActivityWeighted,
}

impl CbpUtility {
    /// The config name, e.g. `outgoing-weights`.
    pub fn name(self) -> &'static str {
        match self {
            CbpUtility::OutgoingWeights => "outgoing-weights",
            CbpUtility::ActivityWeighted => "activity-weighted",
        }
    }
}

/// Continual backpropagation (docs/algorithms/cbp.md; quadruped defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CbpConfig {
    /// Which units count as least useful (docs/algorithms/cbp.md).
    #[serde(default)]
    pub utility: CbpUtility,
    /// ρ, replacements per mature unit per step (quadruped 5e-4, manipulation 1e-5).
    #[serde(default = "d_rho")]
    pub replacement_rate: f32,
    /// m, minimum age before a unit may be replaced.
    #[serde(default = "d_maturity")]
    pub maturity: u32,
    /// η, EMA decay of the hidden features.
    #[serde(default = "d_decay")]
    pub decay: f32,
}
fn d_rho() -> f32 {
    5e-4
}
fn d_maturity() -> u32 {
    1000
}
fn d_decay() -> f32 {
    0.99
}
impl Default for CbpConfig {
    fn default() -> Self {
        Self { utility: CbpUtility::default(), replacement_rate: d_rho(), maturity: d_maturity(), decay: d_decay() }
    }
}

/// Adam TD(0) A2C (docs/algorithms/adam.md). The two `as coded` switches reproduce the paper's code; set them to false
/// for the textbook update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamConfig {
    /// Adam β1.
    #[serde(default = "d_beta1")]
    pub beta1: f32,
    /// Adam β2.
    #[serde(default = "d_beta2")]
    pub beta2: f32,
    /// Adam eps (paper: 1e-4).
    #[serde(default = "d_adam_eps")]
    pub eps: f32,
    /// Global gradient-norm clip per network.
    #[serde(default = "d_clip")]
    pub grad_clip: f32,
    /// As coded: the critic loss ½δ² is differentiated through V(s') too (residual gradient).
    #[serde(default = "d_true")]
    pub residual_critic: bool,
    /// As coded: `actor_logstd.grad` is never zeroed, so it accumulates across steps.
    #[serde(default = "d_true")]
    pub accumulate_logstd_grad: bool,
}
fn d_beta1() -> f32 {
    0.9
}
fn d_adam_eps() -> f32 {
    1e-4
}
fn d_clip() -> f32 {
    1.0
}
fn d_true() -> bool {
    true
}
impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            beta1: d_beta1(),
            beta2: d_beta2(),
            eps: d_adam_eps(),
            grad_clip: d_clip(),
            residual_critic: true,
            accumulate_logstd_grad: true,
        }
    }
}

/// PPO hyperparameters, resolved (docs/algorithms/ppo.md for pretraining, docs/algorithms/ppo.md for the adaptation
/// baselines). CleanRL/ManiSkill-style PPO: GAE, clipped surrogate, value loss, one Adam over all
/// parameters, global gradient-norm clip, target-KL early stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoConfig {
    /// Adam learning rate (no annealing).
    pub lr: f32,
    /// Adam eps.
    pub adam_eps: f32,
    /// Rollout length per world.
    pub num_steps: usize,
    /// Discount γ.
    pub gamma: f32,
    /// GAE λ.
    pub gae_lambda: f32,
    /// Minibatches per epoch.
    pub num_minibatches: usize,
    /// Epochs per rollout.
    pub update_epochs: usize,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Surrogate clip ε.
    pub clip_coef: f32,
    /// Clip the value loss around the rollout's values.
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f32,
    /// Value loss coefficient.
    pub vf_coef: f32,
    /// Global gradient-norm clip over all parameters.
    pub max_grad_norm: f32,
    /// Stop the epochs once the approximate KL exceeds this (none = never).
    pub target_kl: Option<f32>,
    /// Bootstrap time-limit truncations with V(final observation); otherwise they count as terminal.
    pub bootstrap_truncated: bool,
    /// Bootstrap terminations (success, fail) with V(final observation) too, as ManiSkill-style PPO
    /// does: its vector env marks every finished episode in `_final_info` (= terminated | truncated),
    /// and the PPO script adds V(final_observation) for all of them. Without it, a success that ends
    /// the episode is worth 0 while staying just outside the goal keeps earning reward.
    pub bootstrap_terminated: bool,
}

impl PpoConfig {
    /// SEED `batch_ppo_pretrain.py` (docs/algorithms/ppo.md): lr 3e-4, 16-step rollouts, 32 minibatches,
    /// 8 epochs, clip 0.2, no value clipping, ent 0, vf 0.5, grad-norm 0.5, target KL 0.1; every
    /// episode end bootstrapped with V(final observation) (see [`PpoConfig::bootstrap_terminated`]).
    pub fn pretrain() -> Self {
        Self {
            lr: 3e-4,
            adam_eps: 1e-5,
            num_steps: 16,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 8,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: false,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: Some(0.1),
            bootstrap_truncated: true,
            bootstrap_terminated: true,
        }
    }

    /// Batch PPO with warm start (`ppo`, docs/algorithms/ppo.md, older SEED file, unconfirmed): lr 3e-8, 2048-step
    /// rollouts, 128 minibatches, 10 epochs, ent 0.001, no target KL, unclipped value loss, no
    /// truncation bootstrap.
    pub fn adapt_warm_start() -> Self {
        Self {
            lr: 3e-8,
            num_steps: 2048,
            num_minibatches: 128,
            update_epochs: 10,
            ent_coef: 0.001,
            target_kl: None,
            clip_vloss: false,
            bootstrap_truncated: false,
            bootstrap_terminated: false,
            ..Self::pretrain()
        }
    }

    /// Batch PPO without warm start (`ppo-no-warm-start`, docs/algorithms/ppo.md): lr 3e-6, 2048-step rollouts,
    /// 8 minibatches, 4 epochs, clipped value loss, ent 0, target KL 0.015, truncations bootstrapped.
    pub fn adapt_no_warm_start() -> Self {
        Self {
            lr: 3e-6,
            num_steps: 2048,
            num_minibatches: 8,
            update_epochs: 4,
            ent_coef: 0.0,
            target_kl: Some(0.015),
            clip_vloss: true,
            bootstrap_truncated: true,
            bootstrap_terminated: false,
            ..Self::pretrain()
        }
    }

    /// Check ranges; `prefix` is the dotted path of this table (e.g. `learner.ppo`).
    pub fn check(&self) -> Result<(), (String, String)> {
        let err = |f: &str, m: String| Err((f.to_string(), m));
        for (f, v, hi) in [("lr", self.lr, 10.0), ("adam_eps", self.adam_eps, 1.0)] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return err(f, format!("expected a number in (0, {hi}], got {v}"));
            }
        }
        if self.num_steps > 1_000_000 || self.update_epochs > 10_000 {
            return err("num_steps", "expected num_steps <= 1000000 and update_epochs <= 10000".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return err("lr", format!("expected a positive learning rate, got {}", self.lr));
        }
        if !(self.adam_eps.is_finite() && self.adam_eps > 0.0) {
            return err("adam_eps", format!("expected a positive eps, got {}", self.adam_eps));
        }
        if self.num_steps == 0 || self.num_minibatches == 0 || self.update_epochs == 0 {
            return err("num_steps", "num_steps, num_minibatches and update_epochs must be positive".into());
        }
        for (f, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return err(f, format!("expected a number in [0, 1], got {v}"));
            }
        }
        for (f, v) in [
            ("clip_coef", self.clip_coef),
            ("ent_coef", self.ent_coef),
            ("vf_coef", self.vf_coef),
            ("max_grad_norm", self.max_grad_norm),
        ] {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return err(f, format!("expected a number in [0, 1000000], got {v}"));
            }
        }
        if let Some(k) = self.target_kl
            && !(k.is_finite() && k > 0.0)
        {
            return err("target_kl", format!("expected a positive KL, got {k}"));
        }
        Ok(())
    }
}

/// A written `target_kl`: 0 turns the early stop off, a positive KL sets it; anything else is an error
/// (a negative value used to mean "off" silently).
fn check_target_kl(k: f32) -> Result<(), String> {
    if k.is_finite() && (0.0..=100.0).contains(&k) {
        Ok(())
    } else {
        Err(format!("expected 0 (no early stop) or a KL in (0, 100], got {k}"))
    }
}

/// PPO settings as written in a config: every field optional, filled from a preset.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoSettings {
    /// See [`PpoConfig::lr`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr: Option<f32>,
    /// See [`PpoConfig::adam_eps`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adam_eps: Option<f32>,
    /// See [`PpoConfig::num_steps`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_steps: Option<usize>,
    /// See [`PpoConfig::gamma`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f32>,
    /// See [`PpoConfig::gae_lambda`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gae_lambda: Option<f32>,
    /// See [`PpoConfig::num_minibatches`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_minibatches: Option<usize>,
    /// See [`PpoConfig::update_epochs`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update_epochs: Option<usize>,
    /// See [`PpoConfig::norm_adv`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub norm_adv: Option<bool>,
    /// See [`PpoConfig::clip_coef`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip_coef: Option<f32>,
    /// See [`PpoConfig::clip_vloss`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip_vloss: Option<bool>,
    /// See [`PpoConfig::ent_coef`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ent_coef: Option<f32>,
    /// See [`PpoConfig::vf_coef`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vf_coef: Option<f32>,
    /// See [`PpoConfig::max_grad_norm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_grad_norm: Option<f32>,
    /// See [`PpoConfig::target_kl`]; `0` disables the early stop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_kl: Option<f32>,
    /// See [`PpoConfig::bootstrap_truncated`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bootstrap_truncated: Option<bool>,
    /// See [`PpoConfig::bootstrap_terminated`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bootstrap_terminated: Option<bool>,
}

impl PpoSettings {
    /// Fill every unset field from `preset` (`target_kl` none is written as 0).
    pub fn fill(&mut self, preset: &PpoConfig) {
        let p = preset;
        self.lr.get_or_insert(p.lr);
        self.adam_eps.get_or_insert(p.adam_eps);
        self.num_steps.get_or_insert(p.num_steps);
        self.gamma.get_or_insert(p.gamma);
        self.gae_lambda.get_or_insert(p.gae_lambda);
        self.num_minibatches.get_or_insert(p.num_minibatches);
        self.update_epochs.get_or_insert(p.update_epochs);
        self.norm_adv.get_or_insert(p.norm_adv);
        self.clip_coef.get_or_insert(p.clip_coef);
        self.clip_vloss.get_or_insert(p.clip_vloss);
        self.ent_coef.get_or_insert(p.ent_coef);
        self.vf_coef.get_or_insert(p.vf_coef);
        self.max_grad_norm.get_or_insert(p.max_grad_norm);
        self.target_kl.get_or_insert(p.target_kl.unwrap_or(0.0));
        self.bootstrap_truncated.get_or_insert(p.bootstrap_truncated);
        self.bootstrap_terminated.get_or_insert(p.bootstrap_terminated);
    }

    /// The settings over `preset`.
    pub fn resolve(&self, preset: &PpoConfig) -> PpoConfig {
        let mut s = self.clone();
        s.fill(preset);
        PpoConfig {
            lr: s.lr.unwrap_or(preset.lr),
            adam_eps: s.adam_eps.unwrap_or(preset.adam_eps),
            num_steps: s.num_steps.unwrap_or(preset.num_steps),
            gamma: s.gamma.unwrap_or(preset.gamma),
            gae_lambda: s.gae_lambda.unwrap_or(preset.gae_lambda),
            num_minibatches: s.num_minibatches.unwrap_or(preset.num_minibatches),
            update_epochs: s.update_epochs.unwrap_or(preset.update_epochs),
            norm_adv: s.norm_adv.unwrap_or(preset.norm_adv),
            clip_coef: s.clip_coef.unwrap_or(preset.clip_coef),
            clip_vloss: s.clip_vloss.unwrap_or(preset.clip_vloss),
            ent_coef: s.ent_coef.unwrap_or(preset.ent_coef),
            vf_coef: s.vf_coef.unwrap_or(preset.vf_coef),
            max_grad_norm: s.max_grad_norm.unwrap_or(preset.max_grad_norm),
            target_kl: s.target_kl.filter(|k| *k > 0.0),
            bootstrap_truncated: s.bootstrap_truncated.unwrap_or(preset.bootstrap_truncated),
            bootstrap_terminated: s.bootstrap_terminated.unwrap_or(preset.bootstrap_terminated),
        }
    }
}

impl LearnerConfig {
    /// The PPO hyperparameters of a `ppo` / `ppo-no-warm-start` learner.
    pub fn ppo_config(&self) -> PpoConfig {
        let preset = match self.method {
            Method::PpoNoWarmStart => PpoConfig::adapt_no_warm_start(),
            _ => PpoConfig::adapt_warm_start(),
        };
        self.ppo.resolve(&preset)
    }
}

/// `streamrl pretrain`: batch-PPO pretraining on the unchanged task (docs/algorithms/ppo.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainConfig {
    /// Name of the run (its state directory is `<state_dir>/<experiment>[-ln]/`).
    pub experiment: String,
    /// Master seed.
    #[serde(default)]
    pub seed: u64,
    /// Task (unchanged world; no scenario).
    pub task: TaskConfig,
    /// Environment steps in total (all worlds).
    pub total_steps: u64,
    /// Worlds stepped in parallel (spec: 1024).
    #[serde(default = "d_num_envs")]
    pub num_envs: usize,
    /// LayerNorm networks (`--ln` sets it).
    #[serde(default)]
    pub layer_norm: bool,
    /// Hidden width.
    #[serde(default = "d_hidden")]
    pub hidden: usize,
    /// Hidden layers.
    #[serde(default = "d_hidden_layers")]
    pub hidden_layers: usize,
    /// Initial log-std.
    #[serde(default = "d_log_std_init")]
    pub log_std_init: f32,
    /// Sparse-init sparsity (SEED's models apply it at construction).
    #[serde(default = "d_sparsity")]
    pub sparsity: f32,
    /// PPO hyperparameters over [`PpoConfig::pretrain`].
    #[serde(default)]
    pub ppo: PpoSettings,
    /// Save a resumable state every this many PPO iterations.
    #[serde(default = "d_checkpoint_every")]
    pub checkpoint_every: u64,
    /// Where the final policy goes (`--ln` inserts `-ln` before the extension).
    pub output: PathBuf,
    /// Directory of resumable pretraining states.
    #[serde(default = "d_state_dir")]
    pub state_dir: PathBuf,
    /// Episodes of the final stochastic evaluation on the unchanged task.
    #[serde(default = "d_pretrain_eval")]
    pub eval_episodes: u32,
    /// Worker threads (0 = one per core).
    #[serde(default)]
    pub threads: usize,
}
fn d_num_envs() -> usize {
    1024
}
fn d_checkpoint_every() -> u64 {
    25
}
fn d_state_dir() -> PathBuf {
    PathBuf::from("runs/pretrain")
}
fn d_pretrain_eval() -> u32 {
    200
}

impl PretrainConfig {
    /// Read and validate a pretraining config.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|error| ConfigError::Io { path: path.to_path_buf(), error })?;
        Self::from_toml(&text, path)
    }

    /// Parse and validate TOML text; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut c: PretrainConfig = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        c.ppo.fill(&PpoConfig::pretrain());
        if c.task.max_episode_steps.is_none() {
            c.task.max_episode_steps = Some(c.task.name.default_max_episode_steps());
        }
        let bad = |field: &str, message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        if c.total_steps == 0 {
            return Err(bad("total_steps", "expected a positive number of steps".into()));
        }
        if c.num_envs == 0 || c.num_envs > 65_536 {
            return Err(bad("num_envs", format!("expected 1..=65536 worlds, got {}", c.num_envs)));
        }
        if c.checkpoint_every == 0 {
            return Err(bad("checkpoint_every", "expected at least 1 iteration".into()));
        }
        if c.hidden == 0 || c.hidden_layers == 0 {
            return Err(bad("hidden", "expected a positive width and layer count".into()));
        }
        if let Some(k) = c.ppo.target_kl {
            check_target_kl(k).map_err(|m| bad("ppo.target_kl", m))?;
        }
        if !(c.log_std_init.is_finite() && (-20.0..=5.0).contains(&c.log_std_init)) {
            return Err(bad("log_std_init", format!("expected a number in [-20, 5], got {}", c.log_std_init)));
        }
        if !(c.sparsity.is_finite() && (0.0..=1.0).contains(&c.sparsity)) {
            return Err(bad("sparsity", format!("expected a number in [0, 1], got {}", c.sparsity)));
        }
        let ppo = c.ppo_config();
        ppo.check().map_err(|(f, m)| bad(&format!("ppo.{f}"), m))?;
        let batch = c.num_envs * ppo.num_steps;
        if !batch.is_multiple_of(ppo.num_minibatches) {
            return Err(bad(
                "ppo.num_minibatches",
                format!("{} does not divide the batch num_envs × num_steps = {batch}", ppo.num_minibatches),
            ));
        }
        Ok(c)
    }

    /// Resolved PPO hyperparameters.
    pub fn ppo_config(&self) -> PpoConfig {
        self.ppo.resolve(&PpoConfig::pretrain())
    }

    /// Switch to LayerNorm networks: `layer_norm = true`, `-ln` appended to the output's file stem and
    /// to the experiment name.
    pub fn with_layer_norm(mut self) -> Self {
        if !self.layer_norm {
            self.layer_norm = true;
            self.experiment.push_str("-ln");
            let stem = self.output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let ext = self.output.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
            self.output.set_file_name(format!("{stem}-ln{ext}"));
        }
        self
    }

    /// The network architecture.
    pub fn arch(&self) -> crate::nn::Arch {
        let (obs_dim, act_dim) = self.task.dims();
        crate::nn::Arch {
            obs_dim,
            act_dim,
            hidden: self.hidden,
            hidden_layers: self.hidden_layers,
            layer_norm: self.layer_norm,
        }
    }

    /// Serialise.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }
}

/// How evaluation episodes pick actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EvalActions {
    /// Sample from the Gaussian policy, as the paper does.
    Stochastic,
    /// Use the mean action.
    Mean,
}

/// Frozen-weight evaluation (docs/experiment.md, "Evaluation").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Evaluate after every this many updates.
    #[serde(default = "d_every")]
    pub every: u64,
    /// Episodes per evaluation.
    #[serde(default = "d_episodes")]
    pub episodes: u32,
    /// Stochastic (paper) or mean actions.
    #[serde(default = "d_actions")]
    pub actions: EvalActions,
    /// Also evaluate the initial weights (step 0).
    #[serde(default = "d_true")]
    pub at_start: bool,
    /// Snapshots that may wait for eval-proc before the learner blocks.
    #[serde(default = "d_queue")]
    pub queue: usize,
}
fn d_every() -> u64 {
    10_000
}
fn d_episodes() -> u32 {
    50
}
fn d_actions() -> EvalActions {
    EvalActions::Stochastic
}
fn d_queue() -> usize {
    4
}
impl Default for EvalConfig {
    fn default() -> Self {
        Self { every: d_every(), episodes: d_episodes(), actions: d_actions(), at_start: true, queue: d_queue() }
    }
}

impl EvalConfig {
    /// The update counts at which snapshots are evaluated in a run of `steps` updates.
    pub fn eval_steps(&self, steps: u64) -> Vec<u64> {
        let mut v = Vec::new();
        if self.at_start {
            v.push(0);
        }
        if let Some(n) = steps.checked_div(self.every) {
            v.extend((1..=n).map(|i| i * self.every));
        }
        v
    }
}

/// How a process waits for its peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Block on iceoryx2 events only.
    Block,
    /// Spin for `spin_us`, then block (default).
    SpinThenBlock,
    /// Busy-poll (latency runs; needs a free core per spinning process).
    Spin,
}

/// Pipeline options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    /// Send the next action (sampled with the pre-update weights) before updating, so simulation and
    /// learning overlap. This adds a one-step policy lag; off reproduces the paper.
    #[serde(default)]
    pub overlap: bool,
    /// Waiting strategy.
    #[serde(default = "d_wait")]
    pub wait: WaitMode,
    /// Spin budget before blocking, in µs. It should cover the peer's turn (a sim step or an update,
    /// ≈ 200–300 µs here): a wait that ends in a block costs a vCPU wake-up (≈ 30–75 µs on these VMs),
    /// which made the three-process stream 0.64× in-process with 50 µs and 1.02× with 1000 µs
    /// (`streamrl bench pipeline`). An idle pipeline still sleeps after this budget.
    #[serde(default = "d_spin_us")]
    pub spin_us: u32,
    /// For a world that cannot wait (a real robot): when the learner's action has not arrived this
    /// many ms after a step was published, sim-proc holds the drive targets for one control step (the
    /// safe action), says so, and keeps waiting. 0 (default) waits without end: in simulation lockstep
    /// is the point, and holding would change the numbers.
    #[serde(default)]
    pub action_deadline_ms: u32,
}
fn d_wait() -> WaitMode {
    WaitMode::SpinThenBlock
}
fn d_spin_us() -> u32 {
    1000
}
impl Default for PipelineConfig {
    fn default() -> Self {
        Self { overlap: false, wait: d_wait(), spin_us: d_spin_us(), action_deadline_ms: 0 }
    }
}

/// Resume checkpoints: every process's complete state, written atomically into
/// `<run-dir>/checkpoints/` (see [`crate::resume`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Write one after every this many updates (0: never; a clean shutdown still writes one).
    #[serde(default = "d_resume_every")]
    pub every: u64,
    /// Complete checkpoints kept, the newest (each process keeps one more of its own part, as one
    /// may be a checkpoint ahead of the other); older ones are deleted.
    #[serde(default = "d_resume_keep")]
    pub keep: usize,
}
fn d_resume_every() -> u64 {
    100_000
}
fn d_resume_keep() -> usize {
    2
}
impl Default for CheckpointConfig {
    fn default() -> Self {
        Self { every: d_resume_every(), keep: d_resume_keep() }
    }
}

/// What the supervisor does when a child process dies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Stop the others and fail, naming the process (default).
    Never,
    /// Stop the others and resume the whole pipeline from the newest checkpoint.
    OnFailure,
}

/// Supervisor options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    /// Restart policy.
    #[serde(default = "d_restart")]
    pub restart: RestartPolicy,
    /// Restarts allowed in one run before it fails.
    #[serde(default = "d_max_restarts")]
    pub max_restarts: u32,
    /// Wait before the first restart, ms; doubled for each further one.
    #[serde(default = "d_backoff_ms")]
    pub backoff_ms: u64,
    /// Seconds a process's progress count may stand still before the supervisor declares it stalled
    /// (stopped, hung or deadlocked), stops the run and, with `restart = "on-failure"`, resumes it
    /// from the newest checkpoint; 0 never. Waits for a peer, PPO updates, evaluations and checkpoints
    /// all count progress as they go, so only a process that does nothing at all stands still.
    #[serde(default = "d_stall_timeout")]
    pub stall_timeout: f64,
}
fn d_stall_timeout() -> f64 {
    10.0
}
fn d_restart() -> RestartPolicy {
    RestartPolicy::Never
}
fn d_max_restarts() -> u32 {
    3
}
fn d_backoff_ms() -> u64 {
    500
}
impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            restart: d_restart(),
            max_restarts: d_max_restarts(),
            backoff_ms: d_backoff_ms(),
            stall_timeout: d_stall_timeout(),
        }
    }
}

impl RunConfig {
    /// Read, resolve and validate a config file. Relative `learner.pretrained` paths are taken relative
    /// to the current directory (the project root when run as README shows).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|error| ConfigError::Io { path: path.to_path_buf(), error })?;
        Self::from_toml(&text, path)
    }

    /// Parse, resolve and validate TOML text; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: RunConfig = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        cfg.resolve(path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Serialise (the resolved form round-trips through [`Self::from_toml`]).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }

    /// Expand the scenario preset and fill method defaults, so the saved config is explicit.
    pub fn resolve(&mut self, path: &Path) -> Result<(), ConfigError> {
        self.learner.fill_defaults();
        if let Some(preset) = self.scenario.preset.take() {
            let start = self.scenario.start.take().unwrap_or(PAPER_WARM_START);
            let mut p = preset_perturbations(self.task.name, &preset, start).map_err(|message| {
                ConfigError::Invalid { path: path.to_path_buf(), field: "scenario.preset".into(), message }
            })?;
            p.append(&mut self.scenario.perturbations);
            self.scenario.perturbations = p;
        } else if self.scenario.start.is_some() {
            return Err(ConfigError::Invalid {
                path: path.to_path_buf(),
                field: "scenario.start".into(),
                message: "only meaningful with scenario.preset; give each perturbation its own `start`".into(),
            });
        }
        if self.task.max_episode_steps.is_none() && self.task.name != TaskName::External {
            self.task.max_episode_steps = Some(self.task.name.default_max_episode_steps());
        }
        Ok(())
    }

    /// The task's own fields: an external world needs its command and takes only the perturbations
    /// that act on actions; a built-in task takes none of an external world's fields.
    fn validate_task(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |field: &str, message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        let t = &self.task;
        if t.name != TaskName::External {
            for (field, set) in [
                ("task.command", !t.command.is_empty()),
                ("task.obs_dim", t.obs_dim.is_some()),
                ("task.act_dim", t.act_dim.is_some()),
            ] {
                if set {
                    return Err(bad(field, format!("only for name = \"external\"; {} has its own", t.name.name())));
                }
            }
            return Ok(());
        }
        if t.command.is_empty() || t.command[0].is_empty() {
            return Err(bad(
                "task.command",
                "expected the world's program and arguments, e.g. [\"python\", \"-m\", \"streamrl_world\", \"Pendulum-v1\"]"
                    .into(),
            ));
        }
        for (field, v, max) in
            [("task.obs_dim", t.obs_dim, crate::wire::MAX_OBS), ("task.act_dim", t.act_dim, crate::wire::MAX_ACT)]
        {
            if let Some(v) = v
                && !(1..=max).contains(&v)
            {
                return Err(bad(field, format!("expected 1 to {max} (the wire's limit), got {v}")));
            }
        }
        for (i, p) in self.scenario.perturbations.iter().enumerate() {
            if !matches!(p, Perturbation::ActionMask { .. } | Perturbation::ActionScale { .. }) {
                return Err(bad(
                    &format!("scenario.perturbations[{i}].kind"),
                    "an external world takes only action-mask and action-scale (the others change its physics)".into(),
                ));
            }
        }
        Ok(())
    }

    /// Check value ranges; errors name the field.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |field: &str, message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        if self.experiment.is_empty() || self.experiment.contains(['/', '\\']) || self.experiment.starts_with('.') {
            return Err(bad("experiment", format!("expected a plain directory name, got {:?}", self.experiment)));
        }
        if self.steps == 0 {
            return Err(bad("steps", "expected a positive number of stream steps".into()));
        }
        if self.task.max_episode_steps() == 0 && self.task.name != TaskName::External {
            return Err(bad("task.max_episode_steps", "expected a positive episode length".into()));
        }
        self.validate_task(path)?;
        let l = &self.learner;
        let unit = |field: &str, v: f32| -> Result<(), ConfigError> {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, format!("expected a number in [0, 1], got {v}")))
            }
        };
        let positive = |field: &str, v: f32| -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, format!("expected a positive number, got {v}")))
            }
        };
        unit("learner.gamma", l.gamma)?;
        unit("learner.lambda", l.lambda)?;
        unit("learner.beta2", l.beta2)?;
        unit("learner.sparsity", l.sparsity)?;
        unit("learner.cbp.replacement_rate", l.cbp.replacement_rate)?;
        unit("learner.cbp.decay", l.cbp.decay)?;
        unit("learner.adam.beta1", l.adam.beta1)?;
        unit("learner.adam.beta2", l.adam.beta2)?;
        positive("learner.lr", l.lr())?;
        positive("learner.kappa_policy", l.kappa_policy)?;
        positive("learner.kappa_value", l.kappa_value)?;
        positive("learner.eps", l.eps)?;
        positive("learner.adam.eps", l.adam.eps)?;
        positive("learner.adam.grad_clip", l.adam.grad_clip)?;
        // Sane ranges (docs/config.md): values no experiment means, which would only break later as
        // overflows or NaNs deep inside a process.
        let within = |field: &str, v: f32, lo: f32, hi: f32| -> Result<(), ConfigError> {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, format!("expected a number in [{lo}, {hi}], got {v}")))
            }
        };
        within("learner.lr", l.lr(), 0.0, 10.0)?;
        within("learner.kappa_policy", l.kappa_policy, 0.0, 1000.0)?;
        within("learner.kappa_value", l.kappa_value, 0.0, 1000.0)?;
        within("learner.eps", l.eps, 0.0, 1.0)?;
        within("learner.adam.eps", l.adam.eps, 0.0, 1.0)?;
        within("learner.adam.grad_clip", l.adam.grad_clip, 0.0, 1e6)?;
        within("learner.entropy_coeff", l.entropy_coeff(), 0.0, 100.0)?;
        within("learner.log_std_init", l.log_std_init, -20.0, 5.0)?;
        if l.hidden == 0 || l.hidden > 4096 {
            return Err(bad("learner.hidden", format!("expected a width in 1..=4096, got {}", l.hidden)));
        }
        if !(1..=2).contains(&l.threads) {
            return Err(bad("learner.threads", format!("expected 1 or 2, got {}", l.threads)));
        }
        if let Some(k) = l.ppo.target_kl {
            check_target_kl(k).map_err(|m| bad("learner.ppo.target_kl", m))?;
        }
        if l.method.is_ppo() {
            let ppo = l.ppo_config();
            ppo.check().map_err(|(f, m)| bad(&format!("learner.ppo.{f}"), m))?;
            // One stream: a rollout is `num_steps` transitions.
            if ppo.num_minibatches > ppo.num_steps {
                return Err(bad(
                    "learner.ppo.num_minibatches",
                    format!(
                        "expected at most the rollout's {} transitions (learner.ppo.num_steps), got {}",
                        ppo.num_steps, ppo.num_minibatches
                    ),
                ));
            }
        }
        if l.hidden_layers == 0 || l.hidden_layers > 16 {
            return Err(bad("learner.hidden_layers", format!("expected 1..=16 layers, got {}", l.hidden_layers)));
        }
        if self.eval.episodes == 0 && (self.eval.every > 0 || self.eval.at_start) {
            return Err(bad(
                "eval.episodes",
                "expected at least 1 episode (or set eval.every = 0 and eval.at_start = false)".into(),
            ));
        }
        if self.eval.queue == 0 {
            return Err(bad("eval.queue", "expected a queue of at least 1 snapshot".into()));
        }
        if self.checkpoint.keep == 0 {
            return Err(bad("checkpoint.keep", "expected at least 1 checkpoint kept".into()));
        }
        let at_most = |field: &str, v: u64, hi: u64, unit: &str| -> Result<(), ConfigError> {
            if v <= hi { Ok(()) } else { Err(bad(field, format!("expected at most {hi} {unit}, got {v}"))) }
        };
        at_most("pipeline.spin_us", self.pipeline.spin_us.into(), 1_000_000, "µs (1 s) of spinning")?;
        at_most("pipeline.action_deadline_ms", self.pipeline.action_deadline_ms.into(), 60_000, "ms (0: no deadline)")?;
        at_most("eval.episodes", self.eval.episodes.into(), 100_000, "episodes")?;
        at_most("eval.queue", self.eval.queue as u64, 1024, "snapshots")?;
        at_most("checkpoint.keep", self.checkpoint.keep as u64, 1000, "checkpoints")?;
        at_most("supervisor.max_restarts", self.supervisor.max_restarts.into(), 1000, "restarts")?;
        at_most("supervisor.backoff_ms", self.supervisor.backoff_ms, 600_000, "ms")?;
        at_most("learner.cbp.maturity", self.learner.cbp.maturity.into(), 100_000_000, "steps")?;
        let stall = self.supervisor.stall_timeout;
        if !(stall == 0.0 || (1.0..=86_400.0).contains(&stall)) {
            return Err(bad(
                "supervisor.stall_timeout",
                format!("expected 0 (never) or 1 to 86400 seconds, got {stall}"),
            ));
        }
        let act_dim = self.task.dims().1;
        for (i, p) in self.scenario.perturbations.iter().enumerate() {
            let field = |f: &str| format!("scenario.perturbations[{i}].{f}");
            if let Some(end) = p.end()
                && end <= p.start()
            {
                return Err(bad(&field("end"), format!("expected end > start ({}), got {end}", p.start())));
            }
            if p.start() > 1_000_000_000_000 {
                return Err(bad(&field("start"), format!("expected a stream step of at most 1e12, got {}", p.start())));
            }
            match p {
                Perturbation::ActionMask { indices, .. } | Perturbation::ActionScale { indices, .. }
                    if indices.is_empty() =>
                {
                    return Err(bad(&field("indices"), "expected at least one action index".into()));
                }
                _ => {}
            }
            if let Perturbation::ActionMask { indices, .. }
            | Perturbation::ActionScale { indices, .. }
            | Perturbation::MotorStrength { indices, .. } = p
                && act_dim > 0
                && let Some(&k) = indices.iter().find(|&&k| k >= act_dim)
            {
                return Err(bad(
                    &field("indices"),
                    format!(
                        "index {k} is out of range: {} has {act_dim} actions (0..={})",
                        self.task.name.name(),
                        act_dim - 1
                    ),
                ));
            }
            match p {
                Perturbation::ActionScale { factor, .. } | Perturbation::MotorStrength { factor, .. } => {
                    within(&field("factor"), *factor, 0.0, 100.0)?
                }
                Perturbation::GroundFriction { friction, .. } => within(&field("friction"), *friction, -10.0, 10.0)?,
                Perturbation::GoalOffset { offset, .. } => {
                    for v in offset {
                        within(&field("offset"), *v, -100.0, 100.0)?;
                    }
                }
                Perturbation::PayloadMass { mass, .. } => within(&field("mass"), *mass, 0.0, 1000.0)?,
                Perturbation::ActionMask { .. } => {}
            }
        }
        Ok(())
    }

    /// The network architecture this run uses for a task with the given sizes.
    pub fn arch(&self, obs_dim: usize, act_dim: usize) -> crate::nn::Arch {
        crate::nn::Arch {
            obs_dim,
            act_dim,
            hidden: self.learner.hidden,
            hidden_layers: self.learner.hidden_layers,
            layer_norm: self.learner.method.layer_norm(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"
experiment = "t"
steps = 1000
[task]
name = "quadruped-reach"
[learner]
method = "adaptive-obgd"
"#;

    #[test]
    fn defaults_and_round_trip() {
        let c = RunConfig::from_toml(MIN, Path::new("min.toml")).unwrap();
        assert_eq!(c.learner.lr(), 1.0);
        assert_eq!(c.learner.entropy_coeff(), 0.01);
        assert_eq!(c.eval.every, 10_000);
        assert_eq!(c.task.max_episode_steps(), 200);
        let again = RunConfig::from_toml(&c.to_toml(), Path::new("resolved.toml")).unwrap();
        assert_eq!(c, again);
    }

    #[test]
    fn preset_expands() {
        let text = format!("{MIN}\n[scenario]\npreset = \"broken-leg\"\n");
        let c = RunConfig::from_toml(&text, Path::new("x.toml")).unwrap();
        assert_eq!(
            c.scenario.perturbations,
            vec![Perturbation::ActionMask { start: 500_000, end: None, indices: vec![2, 6, 10] }]
        );
        let again = RunConfig::from_toml(&c.to_toml(), Path::new("resolved.toml")).unwrap();
        assert_eq!(c, again);
    }

    #[test]
    fn errors_name_file_and_field() {
        let e = RunConfig::from_toml(&MIN.replace("steps = 1000", "steps = 1000\nstesp = 3"), Path::new("a.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.toml") && e.contains("stesp"), "{e}");
        let e =
            RunConfig::from_toml(&MIN.replace("adaptive-obgd", "sgd"), Path::new("b.toml")).unwrap_err().to_string();
        assert!(e.contains("b.toml") && e.contains("sgd") && e.contains("obgd"), "{e}");
        let e = RunConfig::from_toml(&format!("{MIN}gamma = 1.5\n"), Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("learner.gamma") && e.contains("[0, 1]"), "{e}");
        let text = format!("{MIN}\n[scenario]\npreset = \"impaired-joints\"\n");
        let e = RunConfig::from_toml(&text, Path::new("d.toml")).unwrap_err().to_string();
        assert!(e.contains("scenario.preset") && e.contains("QuadrupedReach"), "{e}");
        let text = format!(
            "{MIN}\n[[scenario.perturbations]]\nkind = \"action-mask\"\nstart = 5\nindices = [1]\ncolour = 3\n"
        );
        let e = RunConfig::from_toml(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.contains("colour"), "{e}");
    }

    #[test]
    fn eval_schedule() {
        let e = EvalConfig { every: 10, ..Default::default() };
        assert_eq!(e.eval_steps(35), vec![0, 10, 20, 30]);
        let e = EvalConfig { every: 10, at_start: false, ..Default::default() };
        assert_eq!(e.eval_steps(30), vec![10, 20, 30]);
    }

    #[test]
    fn activity_window() {
        let p = Perturbation::GroundFriction { start: 10, end: Some(20), friction: -1.8 };
        assert!(!p.active_at(9) && p.active_at(10) && p.active_at(19) && !p.active_at(20));
    }
}
