//! `[learner]`: the method's hyperparameters, with the CBP and Adam sub-tables (`[learner.ppo]` is
//! [`super::PpoSettings`]).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{Method, PpoConfig, PpoSettings};
use nn::simd::Isa;
use nn::{Activation, LayerNorm, PolicyHead};

/// Method and hyperparameters. Options left unset take the method's paper default in
/// [`super::RunConfig::resolve`]; the resolved file saved in the run directory has every value filled in.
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
    /// Hidden activation: `tanh` (the paper's, the default) or `leaky-relu` (slope 0.01, the
    /// streaming-drl networks; docs/algorithms/stream-ac.md (S11)). Left out of the saved config at
    /// its default, so that configs from before the option read and save as they did.
    #[serde(default, skip_serializing_if = "is_tanh")]
    pub activation: Activation,
    /// LayerNorm before each hidden activation: `none`, `affine` (trained gain and shift, what
    /// `adaptive-obgd+ln` has) or `plain` (none, the streaming-drl networks; docs/algorithms/stream-ac.md
    /// (S12)). Unset, it follows the method ([`Self::layer_norm`]) and stays out of the saved config.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layer_norm: Option<LayerNorm>,
    /// Where the actor's σ comes from: `log-std` (a trained vector, the paper's, the default) or
    /// `softplus` (a second linear head on the trunk, the streaming-drl networks;
    /// docs/algorithms/stream-ac.md (S13)). Left out of the saved config at its default, so that
    /// configs from before the option read and save as they did.
    #[serde(default, skip_serializing_if = "is_log_std")]
    pub policy_head: PolicyHead,
    /// Step size α (ObGD family 1.0, Adam 3e-8: [`Method::defaults`]).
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
    /// Entropy coefficient (ObGD family 0.01, Adam 0.0: [`Method::defaults`]).
    #[serde(default)]
    pub entropy_coeff: Option<f32>,
    /// AdaptiveObGD β2.
    #[serde(default = "d_beta2")]
    pub beta2: f32,
    /// AdaptiveObGD eps (inside the sqrt).
    #[serde(default = "d_eps")]
    pub eps: f32,
    /// Initial log-std of a fresh actor (the log-std head; the softplus head's σ starts from its
    /// sparse-initialised layer).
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

fn is_tanh(a: &Activation) -> bool {
    *a == Activation::Tanh
}

fn is_log_std(h: &PolicyHead) -> bool {
    *h == PolicyHead::LogStd
}

// Defaults of the method-independent fields; the network's are shared with `streamrl pretrain`.
fn d_threads() -> usize {
    1
}
pub(super) fn d_hidden() -> usize {
    256
}
pub(super) fn d_hidden_layers() -> usize {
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
pub(super) fn d_log_std_init() -> f32 {
    -0.5
}
pub(super) fn d_sparsity() -> f32 {
    0.9
}

impl LearnerConfig {
    /// A config with every default for `method`.
    pub fn new(method: Method) -> Self {
        let mut c: LearnerConfig = toml::from_str(&format!("method = \"{}\"", method.name())).expect("defaults parse");
        c.fill_defaults();
        c
    }

    /// Fill method-dependent defaults ([`Method::defaults`]).
    pub fn fill_defaults(&mut self) {
        let d = self.method.defaults();
        self.lr.get_or_insert(d.lr);
        self.entropy_coeff.get_or_insert(d.entropy_coeff);
        if let Some(preset) = &d.ppo {
            self.ppo.fill(preset);
        }
    }

    /// Step size (after [`Self::fill_defaults`]).
    pub fn lr(&self) -> f32 {
        self.lr.unwrap_or_else(|| self.method.defaults().lr)
    }

    /// The networks' LayerNorm: `learner.layer_norm` if given, else the method's (`affine` for
    /// `adaptive-obgd+ln`, none otherwise).
    pub fn layer_norm(&self) -> LayerNorm {
        self.layer_norm.unwrap_or(if self.method.layer_norm() { LayerNorm::Affine } else { LayerNorm::None })
    }

    /// Entropy coefficient (after [`Self::fill_defaults`]).
    pub fn entropy_coeff(&self) -> f32 {
        self.entropy_coeff.unwrap_or_else(|| self.method.defaults().entropy_coeff)
    }

    /// The PPO hyperparameters of a `ppo` / `ppo-no-warm-start` learner (another method's
    /// `[learner.ppo]` reads as `ppo`'s).
    pub fn ppo_config(&self) -> PpoConfig {
        let preset = self.method.defaults().ppo.unwrap_or_else(PpoConfig::adapt_warm_start);
        self.ppo.resolve(&preset)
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

/// Continual backpropagation (docs/algorithms/cbp.md; quadruped defaults). A field left out takes
/// its value from [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CbpConfig {
    /// Which units count as least useful (docs/algorithms/cbp.md).
    pub utility: CbpUtility,
    /// ρ, replacements per mature unit per step (quadruped 5e-4, manipulation 1e-5).
    pub replacement_rate: f32,
    /// m, minimum age before a unit may be replaced.
    pub maturity: u32,
    /// η, EMA decay of the hidden features.
    pub decay: f32,
}

impl Default for CbpConfig {
    fn default() -> Self {
        Self { utility: CbpUtility::default(), replacement_rate: 5e-4, maturity: 1000, decay: 0.99 }
    }
}

/// Adam TD(0) A2C (docs/algorithms/adam.md). The two `as coded` switches reproduce the paper's code; set them to false
/// for the textbook update. A field left out takes its value from [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    /// Adam β1.
    pub beta1: f32,
    /// Adam β2.
    pub beta2: f32,
    /// Adam eps (paper: 1e-4).
    pub eps: f32,
    /// Global gradient-norm clip per network.
    pub grad_clip: f32,
    /// As coded: the critic loss ½δ² is differentiated through V(s') too (residual gradient).
    pub residual_critic: bool,
    /// As coded: `actor_logstd.grad` is never zeroed, so it accumulates across steps.
    pub accumulate_logstd_grad: bool,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-4,
            grad_clip: 1.0,
            residual_critic: true,
            accumulate_logstd_grad: true,
        }
    }
}
