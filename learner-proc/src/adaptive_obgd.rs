//! AdaptiveObGD (docs/algorithms/obgd.md (O6)–(O10), SDRL `optim.py` `AdaptiveObGD`): ObGD on the trace normalised by
//! an Adam-style second moment of the *update* `δ·z`.
//!
//! Per step: `counter += 1` (never reset); `z ← γλ z + ∇`; `v ← β2·v + (1−β2)·(δ·z)²`;
//! `v̂ = v/(1 − β2^counter)`; norm `Σ|z/√(v̂ + ε)|` (ε inside the square root); the ObGD bound
//! ([`crate::obgd::effective_step`]) on that norm; `θ ← θ + α_eff·δ·z/√(v̂ + ε)`; at an episode end
//! `z ← 0` while `v` and the counter are kept.
//!
//! `v̂` is formed as `v·(1/(1−β2^t))` and `1/√·` by a refined hardware estimate on AVX machines
//! (`nn::simd::Simd::rsqrt`): each within a couple of ulp of the code's `v / bc` and `e / sqrt(·)`.

use serde::{Deserialize, Serialize};

use crate::network::{Pending, TraceRule};
use crate::obgd::{ObGd, effective_step};
use crate::update_kernels::AdaptiveCoeffs;

/// AdaptiveObGD state of one network's optimizer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveObGd {
    /// α, γ, λ, κ.
    pub base: ObGd,
    /// β2.
    pub beta2: f32,
    /// ε.
    pub eps: f32,
    /// Steps taken (the bias-correction exponent).
    pub counter: u64,
}

impl AdaptiveObGd {
    /// Start a step with TD error `delta`: advance the counter and return the coefficients.
    pub fn begin_step(&mut self, delta: f32) -> AdaptiveCoeffs {
        self.counter += 1;
        let b2 = self.beta2 as f64;
        let bias_correction = 1.0 - libm::pow(b2, self.counter as f64);
        AdaptiveCoeffs {
            trace_decay: self.base.trace_decay(),
            delta,
            beta2: self.beta2,
            one_minus_beta2: (1.0 - b2) as f32,
            inv_bias_correction: (1.0 / bias_correction) as f32,
            eps: self.eps,
        }
    }

    /// The trace rule of pass B for this step.
    pub fn rule(c: AdaptiveCoeffs) -> TraceRule {
        TraceRule::Adaptive(c)
    }

    /// `α_eff` from the normalised-trace norm.
    pub fn step_size(&self, delta: f32, norm: f64) -> f32 {
        effective_step(self.base.lr, self.base.kappa, delta, norm)
    }

    /// The deferred update `θ ← θ + α_eff·δ·z/√(v̂+ε)`.
    pub fn pending(&self, c: &AdaptiveCoeffs, step_size: f32, reset: bool) -> Pending {
        Pending::Adaptive { c: step_size * c.delta, inv_bias_correction: c.inv_bias_correction, eps: c.eps, reset }
    }
}
