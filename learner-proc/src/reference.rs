//! A plain f64 reference of the stream learner (docs/algorithms/reference.md): the equations of
//! docs/algorithms/stream-ac.md (S1)–(S10), docs/algorithms/obgd.md (O1)–(O10),
//! docs/algorithms/adam.md (A1)–(A6), docs/algorithms/layernorm.md (L1)–(L4) and
//! docs/algorithms/cbp.md (C1)–(C5), one function each (its doc comment names the label), in f64,
//! with plain loops over `Vec<f64>`.
//!
//! Nothing here is fast or clever: every step is applied when it is computed, every gradient is
//! stored whole, tanh is `f64::tanh`. Read it in the order of one update:
//! 1. [`network`]: the layout, the forward and the backward pass (S1), LayerNorm (L1)–(L4);
//! 2. [`policy`]: the policy head (S2), (S13), sampling and log π (S2), (S3), the TD error (S5),
//!    the gradients (S6), (S7), (A2), (A3);
//! 3. [`normalize`]: the optional input and reward scaling (S9), (S10);
//! 4. [`optim`]: traces, bounds and steps (O1)–(O10), Adam's clip and step (A4)–(A6);
//! 5. [`cbp`]: continual backprop (C1)–(C5);
//! 6. this file: each network's update, then [`ReferenceLearner::act`] and
//!    [`ReferenceLearner::update`], which string them together top to bottom.
//!
//! [`StreamLearner`](crate::StreamLearner) is tested against it (`reference/tests.rs`). It starts
//! from the fast learner's weights, so the initialiser (S4) is not part of it, and it draws from the
//! fast learner's random streams (the action noise, CBP's new weights) in the same order.
//! Parameters are kept in the flat layout of (S1) (tensor after tensor, weights row-major
//! `[out, in]`), so weights copy in and compare element for element.

pub mod cbp;
pub mod network;
pub mod normalize;
pub mod optim;
pub mod policy;

use common::config::{LearnerConfig, Method};
use nn::rng::{Role, StreamRng, rng_for, standard_normal};
use nn::{Arch, Net};

use crate::Transition;
use cbp::{CbpLayer, CbpState, cbp_replace, update_feature_average};
use network::{NetIndex, forward, net_index};
use normalize::{ObsNormaliser, RewardScaler, Welford, normalise_observation, scale_reward};
use optim::{
    accumulate_log_std_grad, adam_step, adaptive_obgd_step, clip_gradient, effective_step_size, normalised_trace_norm,
    obgd_step, reset_trace, second_moment_update, trace_norm, trace_update,
};
use policy::{
    Policy, actor_gradient, actor_loss_gradient, critic_gradient, critic_loss_gradient, policy, sample_action, td_error,
};

// The learner (S8): one network's optimizer state and update, then the update of
// docs/algorithms/stream-ac.md, "Update order, as implemented".

/// One network and its optimizer state.
#[derive(Debug, Clone)]
pub struct RefNet {
    /// Layout.
    pub index: NetIndex,
    /// Parameters θ.
    pub theta: Vec<f64>,
    /// ObGD family: the trace `z`.
    pub z: Vec<f64>,
    /// AdaptiveObGD and Adam: the second moment `v`.
    pub v: Vec<f64>,
    /// Adam: the first moment `m`.
    pub m: Vec<f64>,
    /// (O6), (A6) The step counter `t`.
    pub t: u64,
    /// κ of this network's optimizer (κ_policy or κ_value).
    pub kappa: f64,
    /// (A5) The log-std gradient the last Adam step left, after its clip (the log-std actor only).
    pub log_std_grad: Vec<f64>,
    /// CBP (`adaptive-obgd+cbp`).
    pub cbp: Option<CbpState>,
}

/// What one network's step did (compared with [`crate::NetUpdate`]).
#[derive(Debug, Clone, Default)]
pub struct RefNetUpdate {
    /// ObGD family `α_eff`; Adam `lr/(1 − β1^t)`.
    pub step_size: f64,
    /// ObGD `Σ|z|`; AdaptiveObGD `Σ|z|/√(v̂ + ε)`; Adam `‖g‖₂` before the clip.
    pub norm: f64,
    /// CBP's replaced `(layer, unit)`s.
    pub replaced: Vec<(usize, usize)>,
}

/// What one update did (compared with [`crate::UpdateInfo`]).
#[derive(Debug, Clone)]
pub struct RefUpdate {
    /// δ.
    pub delta: f64,
    /// V(s).
    pub value: f64,
    /// V(s′).
    pub next_value: f64,
    /// The reward used (S10).
    pub reward: f64,
    /// The actor's step.
    pub actor: RefNetUpdate,
    /// The critic's step.
    pub critic: RefNetUpdate,
}

/// The hyper-parameters the update reads, in f64.
#[derive(Debug, Clone)]
pub struct RefConfig {
    /// Which optimizer (CBP and LN are [`RefNet`] / network properties).
    pub method: Method,
    /// α (Adam's lr).
    pub lr: f64,
    /// γ.
    pub gamma: f64,
    /// λ.
    pub lambda: f64,
    /// c.
    pub entropy_coeff: f64,
    /// AdaptiveObGD β2.
    pub beta2: f64,
    /// AdaptiveObGD ε.
    pub eps: f64,
    /// Adam β1, β2, ε, clip.
    pub adam: (f64, f64, f64, f64),
    /// (A2) `residual_critic`.
    pub residual_critic: bool,
    /// (A5) `accumulate_logstd_grad`.
    pub accumulate_log_std_grad: bool,
}

/// The reference learner.
#[derive(Debug, Clone)]
pub struct ReferenceLearner {
    /// Hyper-parameters.
    pub cfg: RefConfig,
    /// The actor (μ and ℓ, or μ and p).
    pub actor: RefNet,
    /// The critic V.
    pub critic: RefNet,
    /// (S2) The action noise (the fast learner's stream, `Role::Learner` 0).
    pub rng: StreamRng,
    /// (S9), on with `learner.normalize_obs`.
    pub obs_norm: Option<ObsNormaliser>,
    /// (S10), on with `learner.scale_reward`.
    pub reward_scale: Option<RewardScaler>,
}

/// The ObGD update of one network on its gradient `g` (O1)–(O5), CBP between the trace and the step (C5).
pub fn obgd_update(net: &mut RefNet, g: &[f64], delta: f64, done: bool, cfg: &RefConfig) -> RefNetUpdate {
    trace_update(&mut net.z, g, cfg.gamma * cfg.lambda); // (O1)
    let norm = trace_norm(&net.z); // (O3)
    let step_size = effective_step_size(cfg.lr, net.kappa, delta, norm); // (O2), (O4)
    let replaced = match &mut net.cbp {
        Some(cbp) => cbp_replace(&net.index, &mut net.theta, cbp), // (C5)
        None => Vec::new(),
    };
    obgd_step(&mut net.theta, &net.z, step_size, delta); // (O5)
    reset_trace(&mut net.z, done);
    RefNetUpdate { step_size, norm, replaced }
}

/// The AdaptiveObGD update of one network on its gradient `g` (O6)–(O10), CBP between the trace
/// and the step (C5).
pub fn adaptive_obgd_update(net: &mut RefNet, g: &[f64], delta: f64, done: bool, cfg: &RefConfig) -> RefNetUpdate {
    net.t += 1; // (O6)
    trace_update(&mut net.z, g, cfg.gamma * cfg.lambda); // (O7)
    second_moment_update(&mut net.v, &net.z, delta, cfg.beta2); // (O7)
    let norm = normalised_trace_norm(&net.z, &net.v, cfg.beta2, cfg.eps, net.t); // (O8)
    let step_size = effective_step_size(cfg.lr, net.kappa, delta, norm); // (O9)
    let replaced = match &mut net.cbp {
        Some(cbp) => cbp_replace(&net.index, &mut net.theta, cbp), // (C5)
        None => Vec::new(),
    };
    adaptive_obgd_step(&mut net.theta, &net.z, &net.v, cfg.beta2, cfg.eps, net.t, step_size, delta); // (O10)
    reset_trace(&mut net.z, done);
    RefNetUpdate { step_size, norm, replaced }
}

/// The Adam update of one network on its loss gradient `g` (A4), (A6).
pub fn adam_update(net: &mut RefNet, mut g: Vec<f64>, cfg: &RefConfig) -> RefNetUpdate {
    let (b1, b2, eps, clip) = cfg.adam;
    let norm = clip_gradient(&mut g, clip); // (A4)
    if let Some(ls) = net.index.log_std {
        let n = net.index.act_dim;
        net.log_std_grad.copy_from_slice(&g[ls..ls + n]); // (A5): what this step leaves
    }
    net.t += 1;
    adam_step(&mut net.theta, &mut net.m, &mut net.v, &g, net.t, cfg.lr, b1, b2, eps); // (A6)
    RefNetUpdate { step_size: cfg.lr / (1.0 - b1.powf(net.t as f64)), norm, replaced: Vec::new() }
}

fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

impl ReferenceLearner {
    /// A reference for `cfg` on networks of `arch`, starting from the given weights (the fast
    /// learner's, layout (S1)) with fresh optimizer state, and the fast learner's random streams
    /// for `seed`.
    pub fn new(cfg: &LearnerConfig, arch: Arch, seed: u64, actor: &[f32], critic: &[f32]) -> Self {
        let method = cfg.method;
        let cbp = |index: u64| {
            (method == Method::AdaptiveObGdCbp).then(|| CbpState {
                layers: (0..arch.hidden_layers)
                    .map(|_| CbpLayer {
                        ages: vec![0; arch.hidden],
                        features: vec![0.0; arch.hidden],
                        accumulated: 0.0,
                    })
                    .collect(),
                rng: rng_for(seed, Role::Cbp, index),
                rho: cfg.cbp.replacement_rate as f64,
                maturity: cfg.cbp.maturity as u64,
                eta: cfg.cbp.decay as f64,
                utility: cfg.cbp.utility,
            })
        };
        let net = |net: Net, theta: &[f32], kappa: f32, cbp: Option<CbpState>| {
            let index = net_index(&arch, net);
            assert_eq!(theta.len(), index.len, "{net:?}: parameter count");
            let zeros = vec![0.0; index.len];
            RefNet {
                theta: to64(theta),
                z: zeros.clone(),
                v: zeros.clone(),
                m: zeros,
                t: 0,
                kappa: kappa as f64,
                log_std_grad: vec![0.0; if net == Net::Actor { arch.act_dim } else { 0 }],
                cbp,
                index,
            }
        };
        let welford = |dim: usize| Welford { mean: vec![0.0; dim], var: vec![1.0; dim], p: vec![1.0; dim], count: 0 };
        Self {
            cfg: RefConfig {
                method,
                lr: cfg.lr() as f64,
                gamma: cfg.gamma as f64,
                lambda: cfg.lambda as f64,
                entropy_coeff: cfg.entropy_coeff() as f64,
                beta2: cfg.beta2 as f64,
                eps: cfg.eps as f64,
                adam: (cfg.adam.beta1 as f64, cfg.adam.beta2 as f64, cfg.adam.eps as f64, cfg.adam.grad_clip as f64),
                residual_critic: cfg.adam.residual_critic,
                accumulate_log_std_grad: cfg.adam.accumulate_logstd_grad,
            },
            actor: net(Net::Actor, actor, cfg.kappa_policy, cbp(0)),
            critic: net(Net::Critic, critic, cfg.kappa_value, cbp(1)),
            rng: rng_for(seed, Role::Learner, 0),
            obs_norm: cfg.normalize_obs.then(|| ObsNormaliser { stats: welford(arch.obs_dim), recent: Vec::new() }),
            reward_scale: cfg.scale_reward.then(|| RewardScaler { stats: welford(1), u: 0.0 }),
        }
    }

    /// (S9) The network input for a raw observation.
    fn input(&mut self, obs: &[f32]) -> Vec<f64> {
        match &mut self.obs_norm {
            Some(n) => normalise_observation(n, obs),
            None => to64(obs),
        }
    }

    /// (S1), (S2) `a ~ π(·|obs)`: the actor's pass (CBP's feature average sees it, (C1)), its policy
    /// (S2), (S13) and a sample with ε drawn per dimension in index order. Returns `(a, π(·|obs))`.
    pub fn act(&mut self, obs: &[f32]) -> (Vec<f64>, Policy) {
        let x = self.input(obs);
        let pass = forward(&self.actor.index, &self.actor.theta, &x);
        if let Some(cbp) = &mut self.actor.cbp {
            update_feature_average(cbp, &pass);
        }
        let pi = policy(&self.actor.index, &self.actor.theta, &pass);
        let eps: Vec<f64> = (0..pi.mean.len()).map(|_| standard_normal(&mut self.rng) as f64).collect();
        (sample_action(&pi.mean, &pi.log_std, &eps), pi)
    }

    /// One update on `t` (S5)–(S10), in the order of docs/algorithms/stream-ac.md, "Update order, as
    /// implemented": the inputs, the forward passes under the weights before the update, δ, the
    /// critic's step, the actor's step.
    pub fn update(&mut self, t: &Transition) -> RefUpdate {
        let done = t.terminated || t.truncated;
        let cfg = self.cfg.clone();
        // (S10), (S9)
        let reward = match &mut self.reward_scale {
            Some(s) => scale_reward(s, t.reward as f64, done, cfg.gamma),
            None => t.reward as f64,
        };
        let s = self.input(t.obs);
        let s_next = self.input(t.next_obs);
        let a = to64(t.action);

        // (S1) π(·|s), V(s), V(s′) under the weights before the update.
        let pi = forward(&self.actor.index, &self.actor.theta, &s);
        let vs = forward(&self.critic.index, &self.critic.theta, &s);
        let vs_next = forward(&self.critic.index, &self.critic.theta, &s_next);
        let (value, next_value) = (vs.out[0], vs_next.out[0]);

        // (S5), (A1)
        let delta = td_error(reward, value, next_value, done, cfg.gamma);

        // The critic: (C1) sees the passes of s and s′; (S7) + ObGD / AdaptiveObGD, or (A2) + Adam.
        let critic = &mut self.critic;
        if let Some(cbp) = &mut critic.cbp {
            update_feature_average(cbp, &vs);
            update_feature_average(cbp, &vs_next);
        }
        let critic_update = match cfg.method {
            Method::ObGd => {
                let g = critic_gradient(&critic.index, &critic.theta, &vs);
                obgd_update(critic, &g, delta, done, &cfg)
            }
            Method::Adam => {
                let g = critic_loss_gradient(
                    &critic.index,
                    &critic.theta,
                    &vs,
                    &vs_next,
                    delta,
                    cfg.gamma,
                    done,
                    cfg.residual_critic,
                );
                adam_update(critic, g, &cfg)
            }
            _ => {
                let g = critic_gradient(&critic.index, &critic.theta, &vs);
                adaptive_obgd_update(critic, &g, delta, done, &cfg)
            }
        };

        // The actor: (C1) sees the update's pass of s again; (S6) + ObGD / AdaptiveObGD, or (A3), (A5) + Adam.
        let actor = &mut self.actor;
        if let Some(cbp) = &mut actor.cbp {
            update_feature_average(cbp, &pi);
        }
        let c = cfg.entropy_coeff;
        let actor_update = match cfg.method {
            Method::ObGd => {
                let g = actor_gradient(&actor.index, &actor.theta, &pi, &a, delta, c);
                obgd_update(actor, &g, delta, done, &cfg)
            }
            Method::Adam => {
                let mut g = actor_loss_gradient(&actor.index, &actor.theta, &pi, &a, delta, c);
                // (A5) is the log-std's; the softplus head has none (S13).
                if let Some(ls) = actor.index.log_std {
                    accumulate_log_std_grad(&mut g, &actor.log_std_grad, ls, cfg.accumulate_log_std_grad);
                }
                adam_update(actor, g, &cfg)
            }
            _ => {
                let g = actor_gradient(&actor.index, &actor.theta, &pi, &a, delta, c);
                adaptive_obgd_update(actor, &g, delta, done, &cfg)
            }
        };
        RefUpdate { delta, value, next_value, reward, actor: actor_update, critic: critic_update }
    }
}

#[cfg(test)]
mod tests;
