//! The Gaussian policy (docs/algorithms/stream-ac.md (S2), (S3)) under the log-std or the softplus head
//! (S13), the TD error (S5), (A1) and the gradients the optimizers step on: the actor's (S6) and the
//! critic's (S7) ascent directions, and Adam TD(0)'s loss gradients (docs/algorithms/adam.md (A2), (A3)).

// Index loops read like the equations they implement.
#![allow(clippy::needless_range_loop)]

use nn::PolicyHead;

use super::network::{NetIndex, Pass, backward};

/// The policy of one pass of the actor: μ and ln σ per action dimension.
#[derive(Debug, Clone)]
pub struct Policy {
    /// μ(s).
    pub mean: Vec<f64>,
    /// ln σ: the log-std ℓ (S2), or ln softplus(p(s)) (S13).
    pub log_std: Vec<f64>,
}

/// (S13) `softplus(p) = ln(1 + eᵖ)`, as `max(p, 0) + ln(1 + e^(−|p|))`.
pub fn softplus(p: f64) -> f64 {
    p.max(0.0) + (-p.abs()).exp().ln_1p()
}

/// (S13) `sigmoid(p) = 1/(1 + e^(−p))`, softplus's derivative.
pub fn sigmoid(p: f64) -> f64 {
    1.0 / (1.0 + (-p).exp())
}

/// (S2), (S13) The policy of the actor's pass: μ is the head's output and ℓ the log-std, or μ the
/// first `act` outputs and `σ = softplus(p)` of the others.
pub fn policy(net: &NetIndex, p: &[f64], pass: &Pass) -> Policy {
    let n = net.act_dim;
    match net.policy_head.expect("the actor's") {
        PolicyHead::LogStd => {
            let ls = net.log_std.expect("the log-std head has a log-std");
            Policy { mean: pass.out.clone(), log_std: p[ls..ls + n].to_vec() }
        }
        PolicyHead::Softplus => {
            Policy { mean: pass.out[..n].to_vec(), log_std: pass.out[n..].iter().map(|&p| softplus(p).ln()).collect() }
        }
    }
}

/// (S2) `a = μ + σ·ε`, `σ = exp(ℓ)` (ℓ = ln σ under either head), unclipped.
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

/// (S3) `∂H/∂ℓ_i = 1` (and 0 for every other parameter); ∂H/∂ln σ_i under either head.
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

/// (S1), (S13) A gradient with respect to μ and ln σ at the head, taken to every parameter of the
/// actor: μ's back through the network and ln σ's onto the log-std ℓ = ln σ; or, for the softplus
/// head, `[∂/∂μ ; ∂/∂ln σ · sigmoid(p)/softplus(p)]` back through the network.
pub fn head_gradient(net: &NetIndex, p: &[f64], pass: &Pass, g_mean: &[f64], g_log_std: &[f64]) -> Vec<f64> {
    let n = net.act_dim;
    match net.policy_head.expect("the actor's") {
        PolicyHead::LogStd => {
            let ls = net.log_std.expect("the log-std head has a log-std");
            let mut g = backward(net, p, pass, g_mean);
            g[ls..ls + n].copy_from_slice(g_log_std);
            g
        }
        PolicyHead::Softplus => {
            let pre = &pass.out[n..];
            let g_p = (0..n).map(|i| g_log_std[i] * sigmoid(pre[i]) / softplus(pre[i]));
            let g_out: Vec<f64> = g_mean.iter().copied().chain(g_p).collect();
            backward(net, p, pass, &g_out)
        }
    }
}

/// (S6) The actor's ascent direction `∇log π(a|s) + c·sign(δ)·∇H`: (S3) at the head, whose entropy
/// gradient is 1 for every ln σ, then [`head_gradient`].
pub fn actor_gradient(net: &NetIndex, p: &[f64], pass: &Pass, a: &[f64], delta: f64, c: f64) -> Vec<f64> {
    let pi = policy(net, p, pass);
    let (g_mean, mut g_log_std) = log_prob_grad(&pi.mean, &pi.log_std, a);
    for g in &mut g_log_std {
        *g += c * sign(delta) * ENTROPY_GRAD_LOG_STD;
    }
    head_gradient(net, p, pass, &g_mean, &g_log_std)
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

/// (A3) The gradient of the actor loss `−δ·log π(a|s) − c·sign(δ)·H` (δ held constant): at the head,
/// then [`head_gradient`].
pub fn actor_loss_gradient(net: &NetIndex, p: &[f64], pass: &Pass, a: &[f64], delta: f64, c: f64) -> Vec<f64> {
    let pi = policy(net, p, pass);
    let (g_mean, g_log_std) = log_prob_grad(&pi.mean, &pi.log_std, a);
    let g_mean: Vec<f64> = g_mean.iter().map(|g| -delta * g).collect();
    let g_log_std: Vec<f64> = g_log_std.iter().map(|g| -delta * g - c * sign(delta) * ENTROPY_GRAD_LOG_STD).collect();
    head_gradient(net, p, pass, &g_mean, &g_log_std)
}
