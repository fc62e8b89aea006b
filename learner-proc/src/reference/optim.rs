//! The optimizers' element-wise rules: ObGD (docs/algorithms/obgd.md (O1)–(O5)), AdaptiveObGD
//! (O6)–(O10) and Adam TD(0)'s clip and step (docs/algorithms/adam.md (A4)–(A6)).

// Index loops read like the equations they implement.
#![allow(clippy::needless_range_loop)]

/// (O1), (O7) The eligibility trace `z ← γλ·z + g`.
pub fn trace_update(z: &mut [f64], g: &[f64], gamma_lambda: f64) {
    for (z, g) in z.iter_mut().zip(g) {
        *z = gamma_lambda * *z + g;
    }
}

/// (O2) The clipped TD error `δ̄ = max(|δ|, 1)`.
pub fn clipped_td_error(delta: f64) -> f64 {
    delta.abs().max(1.0)
}

/// (O3) `N = Σ|z|` over all parameters of the network.
pub fn trace_norm(z: &[f64]) -> f64 {
    z.iter().map(|z| z.abs()).sum()
}

/// (O4), (O9) The step-size bound: `d = δ̄·N·α·κ`, `α_eff = α/d` if `d > 1`, else `α`.
pub fn effective_step_size(alpha: f64, kappa: f64, delta: f64, norm: f64) -> f64 {
    let d = clipped_td_error(delta) * norm * alpha * kappa;
    if d > 1.0 { alpha / d } else { alpha }
}

/// (O5) The ObGD step `θ ← θ + α_eff·δ·z`.
pub fn obgd_step(theta: &mut [f64], z: &[f64], step_size: f64, delta: f64) {
    for (w, z) in theta.iter_mut().zip(z) {
        *w += step_size * delta * z;
    }
}

/// (O5), (O10) At an episode end (terminated or truncated) the trace is reset, after the step.
pub fn reset_trace(z: &mut [f64], done: bool) {
    if done {
        z.fill(0.0);
    }
}

/// (O7) The second moment of the update `δ·z` (with the new `z`): `v ← β2·v + (1 − β2)·(δ·z)²`.
pub fn second_moment_update(v: &mut [f64], z: &[f64], delta: f64, beta2: f64) {
    for (v, z) in v.iter_mut().zip(z) {
        *v = beta2 * *v + (1.0 - beta2) * (delta * z).powi(2);
    }
}

/// (O8) The bias-corrected second moment `v̂ = v/(1 − β2^t)`.
pub fn bias_corrected(v: f64, beta2: f64, t: u64) -> f64 {
    v / (1.0 - beta2.powf(t as f64))
}

/// (O8) The norm of the normalised trace `N = Σ |z|/√(v̂ + ε)`.
pub fn normalised_trace_norm(z: &[f64], v: &[f64], beta2: f64, eps: f64, t: u64) -> f64 {
    z.iter().zip(v).map(|(z, v)| z.abs() / (bias_corrected(*v, beta2, t) + eps).sqrt()).sum()
}

/// (O10) The AdaptiveObGD step `θ ← θ + α_eff·δ·z/√(v̂ + ε)`.
#[allow(clippy::too_many_arguments)]
pub fn adaptive_obgd_step(
    theta: &mut [f64],
    z: &[f64],
    v: &[f64],
    beta2: f64,
    eps: f64,
    t: u64,
    step: f64,
    delta: f64,
) {
    for k in 0..theta.len() {
        theta[k] += step * delta * z[k] / (bias_corrected(v[k], beta2, t) + eps).sqrt();
    }
}

/// (A5) The log-std's gradient as coded: `G ← G + g_ℓ`, with `G` what the previous step left after
/// its clip (`accumulate`), or `G = g_ℓ`.
pub fn accumulate_log_std_grad(g: &mut [f64], stored: &[f64], log_std: usize, accumulate: bool) {
    for (i, s) in stored.iter().enumerate() {
        if accumulate {
            g[log_std + i] += s;
        }
    }
}

/// (A4) `clip_grad_norm_`: `g ← k·g`, `k = min(1, clip/(‖g‖₂ + 10⁻⁶))`. Returns `‖g‖₂` before the clip.
pub fn clip_gradient(g: &mut [f64], clip: f64) -> f64 {
    let norm = g.iter().map(|g| g * g).sum::<f64>().sqrt();
    let k = (clip / (norm + 1e-6)).min(1.0);
    g.iter_mut().for_each(|g| *g *= k);
    norm
}

/// (A6) One Adam step (PyTorch's single-tensor form) at step count `t` (already advanced):
/// `m ← m + (1 − β1)·(g − m)`, `v ← β2·v + (1 − β2)·g²`, `θ ← θ − (lr/(1 − β1^t))·m/(√v/√(1 − β2^t) + ε)`.
#[allow(clippy::too_many_arguments)]
pub fn adam_step(
    theta: &mut [f64],
    m: &mut [f64],
    v: &mut [f64],
    g: &[f64],
    t: u64,
    lr: f64,
    b1: f64,
    b2: f64,
    eps: f64,
) {
    let (bc1, bc2) = (1.0 - b1.powf(t as f64), 1.0 - b2.powf(t as f64));
    for k in 0..theta.len() {
        m[k] += (1.0 - b1) * (g[k] - m[k]);
        v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
        theta[k] -= lr / bc1 * m[k] / (v[k].sqrt() / bc2.sqrt() + eps);
    }
}
