//! The Gaussian policy (docs/algorithms/stream-ac.md (S2), (S3)), the TD error (S5), (A1) and the
//! gradients the optimizers step on: the actor's (S6) and the critic's (S7) ascent directions, and
//! Adam TD(0)'s loss gradients (docs/algorithms/adam.md (A2), (A3)).

// Index loops read like the equations they implement.
#![allow(clippy::needless_range_loop)]

use super::network::{NetIndex, Pass, backward};

/// (S2) `a = μ + σ·ε`, `σ = exp(ℓ)`, unclipped.
pub fn sample_action(mean: &[f64], log_std: &[f64], eps: &[f64]) -> Vec<f64> {
    (0..mean.len()).map(|i| mean[i] + log_std[i].exp() * eps[i]).collect()
}

/// (S3) `log π(a|s) = Σ_i [−½·(a_i − μ_i)²·e^(−2ℓ_i) − ℓ_i − ½·ln 2π]`.
pub fn log_prob(mean: &[f64], log_std: &[f64], a: &[f64]) -> f64 {
    let half_ln_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    (0..mean.len())
        .map(|i| -0.5 * (a[i] - mean[i]).powi(2) * (-2.0 * log_std[i]).exp() - log_std[i] - half_ln_2pi)
        .sum()
}

/// (S3) `∂log π/∂μ_i = (a_i − μ_i)/σ_i²` and `∂log π/∂ℓ_i = (a_i − μ_i)²/σ_i² − 1`.
pub fn log_prob_grad(mean: &[f64], log_std: &[f64], a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let inv_var = |i: usize| (-2.0 * log_std[i]).exp();
    let g_mean = (0..mean.len()).map(|i| (a[i] - mean[i]) * inv_var(i)).collect();
    let g_log_std = (0..mean.len()).map(|i| (a[i] - mean[i]).powi(2) * inv_var(i) - 1.0).collect();
    (g_mean, g_log_std)
}

/// (S3) `∂H/∂ℓ_i = 1` (and 0 for every other parameter).
pub const ENTROPY_GRAD_LOG_STD: f64 = 1.0;

/// `torch.sign`: −1, 0 or 1 (S6).
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// (S5), (A1) `δ = r + γ·V(s′)·(1 − done) − V(s)`.
pub fn td_error(r: f64, v: f64, v_next: f64, done: bool, gamma: f64) -> f64 {
    r + gamma * v_next * if done { 0.0 } else { 1.0 } - v
}

/// (S3) `∇_θ log π(a|s)` for every parameter of the actor: (S3) at the head, back through (S1).
pub fn log_prob_gradient(net: &NetIndex, p: &[f64], pass: &Pass, a: &[f64]) -> Vec<f64> {
    let ls = net.log_std.expect("the actor has a log-std");
    let (g_mean, g_log_std) = log_prob_grad(&pass.out, &p[ls..ls + net.out_dim], a);
    let mut g = backward(net, p, pass, &g_mean);
    g[ls..ls + net.out_dim].copy_from_slice(&g_log_std);
    g
}

/// (S6) The actor's ascent direction `∇log π(a|s) + c·sign(δ)·∇H`.
pub fn actor_gradient(net: &NetIndex, p: &[f64], pass: &Pass, a: &[f64], delta: f64, c: f64) -> Vec<f64> {
    let mut g = log_prob_gradient(net, p, pass, a);
    let ls = net.log_std.expect("the actor has a log-std");
    for g in &mut g[ls..ls + net.out_dim] {
        *g += c * sign(delta) * ENTROPY_GRAD_LOG_STD;
    }
    g
}

/// (S7) The critic's semi-gradient `∇V(s)`.
pub fn critic_gradient(net: &NetIndex, p: &[f64], pass: &Pass) -> Vec<f64> {
    backward(net, p, pass, &[1.0])
}

/// (A2) The gradient of the critic loss `½δ²`: `δ·(γ·(1 − done)·∇V(s′) − ∇V(s))` with `residual`
/// (as coded), `−δ·∇V(s)` without.
#[allow(clippy::too_many_arguments)]
pub fn critic_loss_gradient(
    net: &NetIndex,
    p: &[f64],
    pass: &Pass,
    pass_next: &Pass,
    delta: f64,
    gamma: f64,
    done: bool,
    residual: bool,
) -> Vec<f64> {
    let grad_v = critic_gradient(net, p, pass);
    let grad_v_next = critic_gradient(net, p, pass_next);
    let through_next = if residual && !done { gamma } else { 0.0 };
    (0..net.len).map(|k| delta * (through_next * grad_v_next[k] - grad_v[k])).collect()
}

/// (A3) The gradient of the actor loss `−δ·log π(a|s) − c·sign(δ)·H` (δ held constant).
pub fn actor_loss_gradient(net: &NetIndex, p: &[f64], pass: &Pass, a: &[f64], delta: f64, c: f64) -> Vec<f64> {
    let mut g: Vec<f64> = log_prob_gradient(net, p, pass, a).iter().map(|g| -delta * g).collect();
    let ls = net.log_std.expect("the actor has a log-std");
    for g in &mut g[ls..ls + net.out_dim] {
        *g -= c * sign(delta) * ENTROPY_GRAD_LOG_STD;
    }
    g
}
