//! The Gaussian policy head (docs/algorithms/stream-ac.md (S1)–(S3)): `π(·|s) = N(μ(s), diag(exp(actor_logstd))²)` with
//! a state-independent, trained log-std; log-probability and entropy summed over action dimensions.

use super::arch::{Arch, Net};
use super::mlp::{Activations, Layout, forward};
use super::simd::{FlushDenormals, Isa, IsaUnsupported};
use crate::rng::{StreamRng, standard_normal};

/// `0.5·ln(2π)`.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// Sample `out = mean + exp(log_std)·ε`, `ε ~ N(0, 1)` drawn in index order ([`standard_normal`]).
/// Learner and evaluator both sample through this function, so the same stream gives the same
/// actions. The action is not clipped (the simulator clips its copy,
/// docs/algorithms/stream-ac.md (S2)).
pub fn sample_gaussian(mean: &[f32], log_std: &[f32], rng: &mut StreamRng, out: &mut [f32]) {
    assert!(mean.len() == log_std.len() && out.len() == mean.len(), "sample_gaussian: lengths");
    for i in 0..mean.len() {
        let eps = standard_normal(rng);
        out[i] = mean[i] + libm::expf(log_std[i]) * eps;
    }
}

/// `Σ_i log N(a_i; μ_i, σ_i²)`, σ = exp(log_std) (f64 inside).
pub fn log_prob(mean: &[f32], log_std: &[f32], action: &[f32]) -> f64 {
    (0..mean.len())
        .map(|i| {
            let (ls, d) = (log_std[i] as f64, action[i] as f64 - mean[i] as f64);
            -0.5 * d * d * libm::exp(-2.0 * ls) - ls - HALF_LN_2PI
        })
        .sum()
}

/// Entropy `Σ_i (0.5 + 0.5·ln 2π + log σ_i)`; its gradient is 1 for every log-std and 0 elsewhere.
pub fn entropy(log_std: &[f32]) -> f64 {
    log_std.iter().map(|&ls| 0.5 + HALF_LN_2PI + ls as f64).sum()
}

/// Gradient of [`log_prob`]: `∂/∂μ_i = (a_i − μ_i)/σ_i²`, `∂/∂log σ_i = (a_i − μ_i)²/σ_i² − 1`.
pub fn log_prob_grad(mean: &[f32], log_std: &[f32], action: &[f32], g_mean: &mut [f32], g_log_std: &mut [f32]) {
    for i in 0..mean.len() {
        let inv_var = libm::expf(-2.0 * log_std[i]);
        let d = action[i] - mean[i];
        g_mean[i] = d * inv_var;
        g_log_std[i] = d * d * inv_var - 1.0;
    }
}

/// The `actor_logstd` slice of a flat actor parameter vector.
pub fn log_std_of<'a>(arch: &Arch, actor_params: &'a [f32]) -> &'a [f32] {
    let n = arch.act_dim;
    assert_eq!(actor_params.len(), arch.actor_param_count(), "actor parameter vector length");
    &actor_params[actor_params.len() - n..]
}

/// Forward-only policy for frozen weights (eval-proc): the action mean, and sampling through
/// [`sample_gaussian`]. Uses the learner's kernels, so it reproduces the learner's means bit for bit.
pub struct PolicyEval {
    arch: Arch,
    layout: Layout,
    isa: Isa,
    acts: Activations,
}

impl PolicyEval {
    /// An evaluator for actors of `arch` running `isa` (the run's `learner.isa`, as the learner does),
    /// an error if this CPU lacks it.
    pub fn new(arch: Arch, isa: Isa) -> Result<Self, IsaUnsupported> {
        Ok(Self::with_isa(arch, isa.checked()?))
    }

    /// An evaluator running the given ISA, which this CPU must support.
    pub fn with_isa(arch: Arch, isa: Isa) -> Self {
        assert!(isa.is_supported(), "{isa:?} is not supported by this CPU");
        let layout = Layout::new(&arch, Net::Actor);
        let acts = Activations::new(&layout);
        Self { arch, layout, isa, acts }
    }

    /// Architecture.
    pub fn arch(&self) -> Arch {
        self.arch
    }

    /// μ(obs) under `actor_params` (layout [`Arch::actor_tensors`]).
    pub fn mean(&mut self, actor_params: &[f32], obs: &[f32]) -> &[f32] {
        assert_eq!(obs.len(), self.arch.obs_dim, "observation length");
        let _ftz = FlushDenormals::new();
        forward(self.isa, &self.layout, actor_params, obs, &mut self.acts)
    }

    /// Sample an action for `obs` (μ, then [`sample_gaussian`] with the actor's log-std).
    pub fn sample(&mut self, actor_params: &[f32], obs: &[f32], rng: &mut StreamRng, out: &mut [f32]) {
        let arch = self.arch;
        let mean = self.mean(actor_params, obs);
        sample_gaussian(mean, log_std_of(&arch, actor_params), rng, out);
    }
}
