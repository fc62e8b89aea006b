//! Overshooting-bounded gradient descent (docs/algorithms/obgd.md (O1)–(O5), SDRL `optim.py` `ObGD`).
//!
//! Per step, with the trace `z ← γλ z + ∇` over **all** parameters of the network:
//! `δ̄ = max(|δ|, 1)`, `dot = δ̄·‖z‖₁·α·κ`, `α_eff = α/dot` if `dot > 1` else `α`,
//! `θ ← θ + α_eff·δ·z` (ascent form of the code's `p −= α_eff·δ·e` with `e = −z`), then `z ← 0` at an
//! episode end. No bias correction, no momentum.

use serde::{Deserialize, Serialize};

use crate::network::{Pending, TraceRule};

/// `max(|δ|, 1)`.
pub fn delta_bar(delta: f32) -> f32 {
    delta.abs().max(1.0)
}

/// ObGD hyper-parameters of one network's optimizer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObGd {
    /// α.
    pub lr: f32,
    /// γ.
    pub gamma: f32,
    /// λ.
    pub lambda: f32,
    /// κ.
    pub kappa: f32,
}

impl ObGd {
    /// The trace decay γλ (formed in f64 like the Python product, then rounded once).
    pub fn trace_decay(&self) -> f32 {
        (self.gamma as f64 * self.lambda as f64) as f32
    }

    /// The trace rule of pass B.
    pub fn rule(&self) -> TraceRule {
        TraceRule::ObGd { trace_decay: self.trace_decay() }
    }

    /// `α_eff = min(α, 1/(κ·δ̄·‖z‖₁))`, written as the code computes it (docs/algorithms/obgd.md (O1)–(O5)).
    pub fn step_size(&self, delta: f32, z_norm: f64) -> f32 {
        effective_step(self.lr, self.kappa, delta, z_norm)
    }

    /// The deferred update `θ ← θ + α_eff·δ·z`, trace reset after it if the episode ended.
    pub fn pending(&self, step_size: f32, delta: f32, reset: bool) -> Pending {
        Pending::ObGd { c: step_size * delta, reset }
    }
}

/// The shared step-size bound of ObGD and AdaptiveObGD.
pub fn effective_step(lr: f32, kappa: f32, delta: f32, norm: f64) -> f32 {
    let dot = delta_bar(delta) as f64 * norm * lr as f64 * kappa as f64;
    if dot > 1.0 { (lr as f64 / dot) as f32 } else { lr }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_and_loose_case() {
        let o = ObGd { lr: 1.0, gamma: 0.99, lambda: 0.8, kappa: 2.0 };
        assert_eq!(o.step_size(0.3, 0.1), 1.0, "α·κ·δ̄·‖z‖ = 0.2 ≤ 1: plain α");
        let s = o.step_size(-4.0, 10.0);
        assert!((s - 1.0 / (2.0 * 4.0 * 10.0)).abs() < 1e-9);
        assert_eq!(delta_bar(0.5), 1.0);
        assert!((o.trace_decay() - 0.792).abs() < 1e-7);
    }
}
