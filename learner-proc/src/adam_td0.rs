//! The paper's "Adam" row: streaming TD(0) advantage actor-critic with two `torch.optim.Adam`
//! (docs/algorithms/adam.md, SEED `stream_ac_training_adapt_quad_adam.py`).
//!
//! Per transition, with `δ = r + γ·V(s')·mask − V(s)`:
//! * critic loss `½δ²`. **As coded**, `V(s')` is not detached, so the gradient is
//!   `δ·(γ·mask·∇V(s') − ∇V(s))` (residual gradient); `residual_critic = false` gives the textbook
//!   semi-gradient `−δ·∇V(s)`;
//! * actor loss `−δ·log π(a|s) − c·sign(δ)·H` (δ detached);
//! * `clip_grad_norm_(…, grad_clip)` per network (coefficient `min(1, clip/(‖g‖ + 1e-6))`);
//! * **as coded**, `actor_logstd.grad` is never zeroed (only `actor_mean` and `critic` are), so the
//!   log-std gradient is the running sum of its (clipped) gradients; `accumulate_logstd_grad = false`
//!   zeroes it every step;
//! * Adam (PyTorch single-tensor form): `m ← m + (1−β1)(g − m)`, `v ← β2 v + (1−β2) g²`,
//!   `θ ← θ − lr/(1−β1^t) · m/(√v/√(1−β2^t) + ε)`.

use serde::{Deserialize, Serialize};

use crate::update_kernels::AdamCoeffs;

/// One network's Adam optimizer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamTd0 {
    /// Learning rate.
    pub lr: f32,
    /// β1.
    pub beta1: f32,
    /// β2.
    pub beta2: f32,
    /// ε.
    pub eps: f32,
    /// Max global gradient norm of the network.
    pub grad_clip: f32,
    /// Steps taken.
    pub t: u64,
}

impl AdamTd0 {
    /// `clip_grad_norm_`'s factor for a gradient of squared norm `norm2`.
    pub fn clip_coef(&self, norm2: f64) -> f32 {
        (self.grad_clip as f64 / (norm2.sqrt() + 1e-6)).min(1.0) as f32
    }

    /// Advance the step count and return this step's coefficients.
    pub fn begin_step(&mut self) -> AdamCoeffs {
        self.t += 1;
        let (b1, b2) = (self.beta1 as f64, self.beta2 as f64);
        let bc1 = 1.0 - libm::pow(b1, self.t as f64);
        let bc2 = 1.0 - libm::pow(b2, self.t as f64);
        AdamCoeffs {
            one_minus_beta1: (1.0 - b1) as f32,
            beta2: self.beta2,
            one_minus_beta2: (1.0 - b2) as f32,
            step_size: (self.lr as f64 / bc1) as f32,
            inv_sqrt_bc2: (1.0 / bc2.sqrt()) as f32,
            eps: self.eps,
        }
    }
}
