//! learner-proc library: the Stream-AC learner of docs/algorithms/stream-ac.md — one actor-critic
//! update per transition with ObGD, AdaptiveObGD (+CBP, +LayerNorm) or Adam TD(0).
//!
//! * [`stream_ac`]: [`StreamLearner`], the per-transition update.
//! * [`obgd`], [`adaptive_obgd`], [`adam_td0`]: the optimizers' rules.
//! * [`cbp`]: continual backpropagation.
//! * [`normalize`]: optional observation normalisation and reward scaling.
//! * [`network`]: one network's state, deferred step and forward cache; [`update_kernels`]: the fused trace and update loops.
//! * [`partner`]: the second thread.
//! * [`reference`]: a plain f64 learner, one function per equation of `docs/`, that the tests hold
//!   [`StreamLearner`] to.
//! * [`stream`]: the lockstep stream bookkeeping around the learner (shared by the binary and the
//!   in-process runner).

#![warn(missing_docs)]

pub mod adam_td0;
pub mod adaptive_obgd;
pub mod cbp;
pub mod learner;
pub mod network;
pub mod normalize;
pub mod obgd;
pub mod partner;
pub mod ppo;
pub mod ppo_stream;
pub mod reference;
pub mod responder;
pub mod stream_ac;
pub mod update_kernels;

pub use cbp::Replacement;
pub use network::NetState;
pub use stream_ac::{Optimizer, StreamLearner};

/// One transition of the stream, as sim-proc reports it.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// Observation `s` the action was taken in.
    pub obs: &'a [f32],
    /// The policy's intended action: unclipped and unmasked (docs/algorithms/stream-ac.md (S2), (S5)–(S8);
    /// docs/tasks/scenarios.md).
    pub action: &'a [f32],
    /// Reward.
    pub reward: f32,
    /// Next observation `s'` (the final observation of an episode that ended).
    pub next_obs: &'a [f32],
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode hit its time limit (treated as terminal: no bootstrap, trace reset; docs/algorithms/stream-ac.md
    /// (S5)–(S8)).
    pub truncated: bool,
}

/// What one network's step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NetUpdate {
    /// ObGD family: the effective step size `α_eff`; Adam: `lr/(1 − β1^t)`.
    pub step_size: f32,
    /// ObGD: `‖z‖₁`; AdaptiveObGD: `Σ|z/√(v̂+ε)|`; Adam: the gradient's L2 norm before clipping.
    pub norm: f64,
    /// Units replaced by CBP.
    pub replacements: u32,
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateInfo {
    /// TD error `δ = r + γ·V(s')·(1 − done) − V(s)`.
    pub delta: f32,
    /// `V(s)` before the update.
    pub value: f32,
    /// `V(s')` before the update.
    pub next_value: f32,
    /// The reward used (after reward scaling, if on).
    pub reward: f32,
    /// The policy's step.
    pub actor: NetUpdate,
    /// The value function's step.
    pub critic: NetUpdate,
}

/// Why a learner could not be built or saved.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// Loading or saving a checkpoint failed.
    #[error(transparent)]
    Checkpoint(#[from] nn::NnError),
    /// The architecture and the config disagree.
    #[error("learner architecture: {0}")]
    Arch(String),
    /// The second thread could not be started.
    #[error("cannot start the learner's second thread: {0}")]
    Thread(std::io::Error),
    /// The config's kernel ISA is not supported by this CPU.
    #[error(transparent)]
    Isa(#[from] nn::simd::IsaUnsupported),
}
