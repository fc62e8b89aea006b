//! The Gaussian policy head (docs/algorithms/stream-ac.md (S1)–(S3)): `π(·|s) = N(μ(s), diag(exp(actor_logstd))²)` with
//! a state-independent, trained log-std; log-probability and entropy summed over action dimensions.
//! With the softplus head (S13) σ is `softplus(p(s))` instead, `p` a second output of the actor's last
//! layer; [`Gaussian`] is the policy of one forward pass under either head.

use super::arch::{Arch, Net, PolicyHead};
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

/// The `actor_logstd` slice of a flat actor parameter vector (actors with the log-std head).
pub fn log_std_of<'a>(arch: &Arch, actor_params: &'a [f32]) -> &'a [f32] {
    assert_eq!(arch.policy_head, PolicyHead::LogStd, "log_std_of: the softplus head has no actor_logstd");
    let n = arch.act_dim;
    assert_eq!(actor_params.len(), arch.actor_param_count(), "actor parameter vector length");
    &actor_params[actor_params.len() - n..]
}

/// `softplus(p) = ln(1 + eᵖ)` in the form that neither overflows nor loses small values,
/// `max(p, 0) + ln(1 + e^(−|p|))` (docs/algorithms/stream-ac.md (S13)).
pub fn softplus(p: f32) -> f32 {
    p.max(0.0) + libm::log1pf(libm::expf(-p.abs()))
}

/// `sigmoid(p) = 1/(1 + e^(−p))`, the derivative of [`softplus`], from `e^(−|p|)` so that it never
/// overflows.
pub fn sigmoid(p: f32) -> f32 {
    let e = libm::expf(-p.abs());
    if p >= 0.0 { 1.0 / (1.0 + e) } else { e / (1.0 + e) }
}

/// What σ is made of in one [`Gaussian`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale<'a> {
    /// `ℓ = ln σ`, the actor's `actor_logstd` (S2).
    LogStd(&'a [f32]),
    /// `p` with `σ = softplus(p)`, the σ half of the softplus actor's head output (S13).
    Softplus(&'a [f32]),
}

/// The Gaussian policy of one forward pass of the actor, under either [`PolicyHead`]: its mean and
/// what its σ is computed from. The learner and the evaluator sample, and the learner differentiates,
/// through this one type, so both heads are handled in one place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian<'a> {
    /// μ(s).
    pub mean: &'a [f32],
    /// σ's parameter.
    pub scale: Scale<'a>,
}

impl<'a> Gaussian<'a> {
    /// The policy of an actor of `layout` with parameters `actor_params` whose forward pass gave `out`
    /// (the log-std is read off the parameters, the softplus head's `p` off the output).
    pub fn of(layout: &Layout, out: &'a [f32], actor_params: &'a [f32]) -> Self {
        assert_eq!(layout.net, Net::Actor, "a policy is the actor's");
        match (&layout.log_std, layout.arch.policy_head) {
            (Some(r), PolicyHead::LogStd) => Self { mean: out, scale: Scale::LogStd(&actor_params[r.clone()]) },
            (None, PolicyHead::Softplus) => {
                assert_eq!(out.len(), 2 * layout.arch.act_dim, "the softplus head's output is [μ ; p]");
                let (mean, p) = out.split_at(layout.arch.act_dim);
                Self { mean, scale: Scale::Softplus(p) }
            }
            _ => unreachable!("an actor layout has a log-std exactly when its head is the log-std head"),
        }
    }

    /// σ of action dimension `i`.
    pub fn std(&self, i: usize) -> f32 {
        match self.scale {
            Scale::LogStd(ls) => libm::expf(ls[i]),
            Scale::Softplus(p) => softplus(p[i]),
        }
    }

    /// `out = μ + σ·ε`, ε drawn in index order: [`sample_gaussian`] for the log-std head (so the paper's
    /// runs draw what they always drew), the same with `σ = softplus(p)` for the softplus head.
    pub fn sample(&self, rng: &mut StreamRng, out: &mut [f32]) {
        match self.scale {
            Scale::LogStd(ls) => sample_gaussian(self.mean, ls, rng, out),
            Scale::Softplus(_) => {
                assert_eq!(out.len(), self.mean.len(), "Gaussian::sample: action length");
                for (i, a) in out.iter_mut().enumerate() {
                    let eps = standard_normal(rng);
                    *a = self.mean[i] + self.std(i) * eps;
                }
            }
        }
    }

    /// `log π(a|s)` (f64 inside): [`log_prob`], or (S3) with `ln σ = ln softplus(p)` (S13).
    pub fn log_prob(&self, action: &[f32]) -> f64 {
        match self.scale {
            Scale::LogStd(ls) => log_prob(self.mean, ls, action),
            Scale::Softplus(_) => (0..self.mean.len())
                .map(|i| {
                    let (sigma, d) = (self.std(i) as f64, action[i] as f64 - self.mean[i] as f64);
                    -0.5 * d * d / (sigma * sigma) - libm::log(sigma) - HALF_LN_2PI
                })
                .sum(),
        }
    }

    /// Entropy `Σ_i (0.5 + 0.5·ln 2π + ln σ_i)`.
    pub fn entropy(&self) -> f64 {
        match self.scale {
            Scale::LogStd(ls) => entropy(ls),
            Scale::Softplus(_) => (0..self.mean.len()).map(|i| 0.5 + HALF_LN_2PI + libm::log(self.std(i) as f64)).sum(),
        }
    }

    /// The gradient of [`Self::log_prob`] with respect to μ and to `ln σ` (S3): `∂/∂μ_i = (a_i − μ_i)/σ_i²`,
    /// `∂/∂ln σ_i = (a_i − μ_i)²/σ_i² − 1`; for the log-std head exactly [`log_prob_grad`]. What the
    /// learner adds to the `ln σ` part (the entropy term, whose gradient there is 1) and how it scales
    /// it (Adam's loss) is the same for both heads; [`Self::scale_grad`] then takes it to σ's parameter.
    pub fn log_prob_grad(&self, action: &[f32], g_mean: &mut [f32], g_ln_std: &mut [f32]) {
        match self.scale {
            Scale::LogStd(ls) => log_prob_grad(self.mean, ls, action, g_mean, g_ln_std),
            Scale::Softplus(_) => {
                for i in 0..self.mean.len() {
                    let sigma = self.std(i);
                    let inv_var = 1.0 / (sigma * sigma);
                    let d = action[i] - self.mean[i];
                    g_mean[i] = d * inv_var;
                    g_ln_std[i] = d * d * inv_var - 1.0;
                }
            }
        }
    }

    /// Take a gradient with respect to `ln σ` to one with respect to σ's parameter, in place: the
    /// log-std `ℓ = ln σ` needs nothing; for `σ = softplus(p)`, `∂ln σ/∂p = sigmoid(p)/σ` (S13).
    pub fn scale_grad(&self, g_ln_std: &mut [f32]) {
        if let Scale::Softplus(p) = self.scale {
            for (g, &p) in g_ln_std.iter_mut().zip(p) {
                *g *= sigmoid(p) / softplus(p);
            }
        }
    }
}

/// Forward-only policy for frozen weights (eval-proc): the action mean, and sampling through
/// [`Gaussian::sample`]. Uses the learner's kernels, so it reproduces the learner's means bit for bit.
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

    /// The policy π(·|obs) under `actor_params` (layout [`Arch::actor_tensors`]).
    pub fn policy<'a>(&'a mut self, actor_params: &'a [f32], obs: &[f32]) -> Gaussian<'a> {
        assert_eq!(obs.len(), self.arch.obs_dim, "observation length");
        let _ftz = FlushDenormals::new();
        let out = forward(self.isa, &self.layout, actor_params, obs, &mut self.acts);
        Gaussian::of(&self.layout, out, actor_params)
    }

    /// μ(obs) under `actor_params` (layout [`Arch::actor_tensors`]): the head's first `act` outputs
    /// under either head (S13).
    pub fn mean(&mut self, actor_params: &[f32], obs: &[f32]) -> &[f32] {
        assert_eq!(obs.len(), self.arch.obs_dim, "observation length");
        let _ftz = FlushDenormals::new();
        &forward(self.isa, &self.layout, actor_params, obs, &mut self.acts)[..self.arch.act_dim]
    }

    /// Sample an action for `obs` ([`Gaussian::sample`] of [`Self::policy`]).
    pub fn sample(&mut self, actor_params: &[f32], obs: &[f32], rng: &mut StreamRng, out: &mut [f32]) {
        self.policy(actor_params, obs).sample(rng, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softplus_and_sigmoid_are_stable() {
        assert_eq!(softplus(0.0), core::f32::consts::LN_2);
        assert_eq!(sigmoid(0.0), 0.5);
        // Large p: softplus(p) = p to f32 precision, no overflow of eᵖ.
        assert_eq!(softplus(100.0), 100.0);
        assert_eq!(softplus(1e30), 1e30);
        assert_eq!(sigmoid(1e30), 1.0);
        // Very negative p: softplus(p) ≈ eᵖ, small but not 0; sigmoid likewise.
        let (sp, sg) = (softplus(-40.0), sigmoid(-40.0));
        let e = (-40.0f64).exp();
        assert!((sp as f64 / e - 1.0).abs() < 1e-6 && (sg as f64 / e - 1.0).abs() < 1e-6, "{sp} {sg}");
        for p in [-8.0f32, -1.5, -0.1, 0.3, 2.0, 9.0] {
            let exact = (1.0 + (p as f64).exp()).ln();
            assert!((softplus(p) as f64 / exact - 1.0).abs() < 3e-7, "softplus({p})");
            let exact = 1.0 / (1.0 + (-p as f64).exp());
            assert!((sigmoid(p) as f64 / exact - 1.0).abs() < 3e-7, "sigmoid({p})");
        }
    }

    /// The softplus head's gradients at `[μ ; p]` (S13) against central differences of its f64
    /// log-probability and entropy.
    #[test]
    fn softplus_head_gradients_match_finite_differences() {
        fn policy(out: &[f32]) -> Gaussian<'_> {
            Gaussian { mean: &out[..3], scale: Scale::Softplus(&out[3..]) }
        }
        let out = [0.3f32, -0.7, 1.1, -2.0, 0.4, 3.0]; // μ = out[..3], p = out[3..]
        let action = [0.9f32, -1.6, 0.2];
        let g = policy(&out);
        let (mut g_mean, mut g_p) = ([0.0f32; 3], [0.0f32; 3]);
        g.log_prob_grad(&action, &mut g_mean, &mut g_p);
        g.scale_grad(&mut g_p);
        let mut g_entropy = [1.0f32; 3]; // ∂H/∂ln σ = 1
        g.scale_grad(&mut g_entropy);
        let analytic: Vec<f32> = g_mean.iter().chain(&g_p).copied().collect();
        let h = 1e-3f32;
        for k in 0..6 {
            let (mut up, mut down) = (out, out);
            up[k] += h;
            down[k] -= h;
            let span = (up[k] - down[k]) as f64;
            let fd = (policy(&up).log_prob(&action) - policy(&down).log_prob(&action)) / span;
            assert!(
                (analytic[k] as f64 - fd).abs() < 1e-3 * fd.abs().max(1.0),
                "∂log π/∂out[{k}]: {} vs {fd}",
                analytic[k]
            );
            let fd = (policy(&up).entropy() - policy(&down).entropy()) / span;
            let want = if k < 3 { 0.0 } else { g_entropy[k - 3] as f64 };
            assert!((want - fd).abs() < 1e-3, "∂H/∂out[{k}]: {want} vs {fd}");
        }
    }

    #[test]
    fn the_log_std_head_samples_and_scores_as_before() {
        let (mean, ls, a) = ([0.2f32, -0.4], [-0.5f32, 0.1], [0.7f32, -0.3]);
        let g = Gaussian { mean: &mean, scale: Scale::LogStd(&ls) };
        assert_eq!(g.log_prob(&a).to_bits(), log_prob(&mean, &ls, &a).to_bits());
        assert_eq!(g.entropy().to_bits(), entropy(&ls).to_bits());
        let (mut x, mut y) = ([0.0f32; 2], [0.0f32; 2]);
        g.sample(&mut crate::rng::rng_for(1, crate::rng::Role::Learner, 0), &mut x);
        sample_gaussian(&mean, &ls, &mut crate::rng::rng_for(1, crate::rng::Role::Learner, 0), &mut y);
        assert_eq!(x.map(f32::to_bits), y.map(f32::to_bits));
        let mut g_ls = [0.3f32, -0.2];
        g.scale_grad(&mut g_ls);
        assert_eq!(g_ls, [0.3, -0.2]);
    }
}
