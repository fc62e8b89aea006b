//! Batch PPO in the style of the paper's code (CleanRL / ManiSkill `ppo.py`; docs/algorithms/ppo.md
//! (P1)–(P8), pretraining and the adaptation baselines): a rollout of `num_steps × num_envs` transitions, GAE(λ), then
//! `update_epochs` epochs of shuffled minibatches with the clipped surrogate, a (optionally clipped) value loss and an
//! entropy bonus, one Adam over all parameters after a global gradient-norm clip, and a target-KL early
//! stop. Same networks and flat layout as the stream learners, so a pretrained policy streams unchanged.
//!
//! Minibatch passes are row-by-row products on our kernels ([`nn::batch`]); the per-row loss code
//! is plain slices.

use common::config::PpoConfig;
use faer::Par;
use nn::batch::{BatchActs, BatchGrads, backward_batch, forward_batch};
use nn::rng::StreamRng;
use nn::{Arch, Isa, Layout, Net, entropy, log_prob, log_std_of};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// One rollout, time-major: row `t·num_envs + n` is step `t` of world `n`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// Worlds.
    pub num_envs: usize,
    /// Steps per world.
    pub num_steps: usize,
    /// Observations `s_t`.
    pub obs: Vec<f32>,
    /// Actions as sampled (unclipped).
    pub actions: Vec<f32>,
    /// log π(a|s) under the behaviour weights.
    pub logprobs: Vec<f32>,
    /// V(s_t) under the behaviour weights.
    pub values: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// The step ended its episode (terminated or truncated): no bootstrap through `values[t+1]`.
    pub dones: Vec<bool>,
    /// γ-less bootstrap for time-limit truncations: V(final observation), else 0.
    pub final_values: Vec<f32>,
    /// Rows filled.
    pub len: usize,
}

impl Rollout {
    /// An empty rollout of `num_steps × num_envs` rows.
    pub fn new(num_envs: usize, num_steps: usize, obs_dim: usize, act_dim: usize) -> Self {
        let rows = num_envs * num_steps;
        Self {
            num_envs,
            num_steps,
            obs: vec![0.0; rows * obs_dim],
            actions: vec![0.0; rows * act_dim],
            logprobs: vec![0.0; rows],
            values: vec![0.0; rows],
            rewards: vec![0.0; rows],
            dones: vec![false; rows],
            final_values: vec![0.0; rows],
            len: 0,
        }
    }

    /// Rows the rollout holds when full.
    pub fn capacity(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// Whether every row is filled.
    pub fn is_full(&self) -> bool {
        self.len == self.capacity()
    }
}

/// GAE(λ) advantages and returns (ManiSkill `ppo.py` with `final_values`): for each world backwards
/// in time, `δ_t = r_t + γ·((1 − done_t)·V(s_{t+1}) + final_t) − V(s_t)` and
/// `A_t = δ_t + γλ·(1 − done_t)·A_{t+1}`; returns `R_t = A_t + V(s_t)`. `next_values` are V of the
/// observations after the last step.
pub fn gae(r: &Rollout, next_values: &[f32], gamma: f32, lambda: f32, adv: &mut Vec<f32>, ret: &mut Vec<f32>) {
    let (n, t_len) = (r.num_envs, r.num_steps);
    adv.resize(n * t_len, 0.0);
    ret.resize(n * t_len, 0.0);
    let mut last = vec![0.0f32; n];
    for t in (0..t_len).rev() {
        for e in 0..n {
            let i = t * n + e;
            let next_v = if t + 1 == t_len { next_values[e] } else { r.values[i + n] };
            let not_done = if r.dones[i] { 0.0 } else { 1.0 };
            let delta = r.rewards[i] + gamma * (not_done * next_v + r.final_values[i]) - r.values[i];
            last[e] = delta + gamma * lambda * not_done * last[e];
            adv[i] = last[e];
            ret[i] = last[e] + r.values[i];
        }
    }
}

/// Adam state over one flat parameter vector (PyTorch's update: bias-corrected, eps outside the sqrt).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

impl AdamState {
    /// Zero moments for `n` parameters.
    pub fn new(n: usize) -> Self {
        Self { m: vec![0.0; n], v: vec![0.0; n] }
    }

    /// One step number `t` (from 1) with gradient `g`.
    pub fn step(&mut self, p: &mut [f32], g: &[f32], t: u64, lr: f32, eps: f32) {
        let (b1, b2) = (0.9f32, 0.999f32);
        let bc1 = 1.0 - b1.powi(t as i32);
        let bc2_sqrt = (1.0 - b2.powi(t as i32)).sqrt();
        let step = lr / bc1;
        for (((p, g), m), v) in p.iter_mut().zip(g).zip(&mut self.m).zip(&mut self.v) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() / bc2_sqrt + eps);
        }
    }
}

/// Everything PPO keeps between rollouts (serde, for resumable pretraining).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoState {
    /// Actor flat parameters (MLP mean + log-std).
    pub actor: Vec<f32>,
    /// Critic flat parameters.
    pub critic: Vec<f32>,
    /// Adam over the actor.
    pub adam_actor: AdamState,
    /// Adam over the critic.
    pub adam_critic: AdamState,
    /// Adam steps taken.
    pub adam_t: u64,
    /// Updates (rollouts learned from).
    pub iterations: u64,
}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Mean clipped-surrogate loss of the last minibatch.
    pub pg_loss: f32,
    /// Value loss of the last minibatch.
    pub v_loss: f32,
    /// Mean policy entropy.
    pub entropy: f32,
    /// Approximate KL of the last minibatch.
    pub approx_kl: f32,
    /// Fraction of ratios outside the clip range.
    pub clipfrac: f32,
    /// Epochs run (fewer than configured after a target-KL stop).
    pub epochs: usize,
    /// Minibatch steps taken.
    pub minibatches: usize,
    /// 1 − Var(R − V)/Var(R) over the rollout.
    pub explained_variance: f32,
}

/// The PPO learner: state plus reusable scratch.
pub struct Ppo {
    /// Hyperparameters.
    pub cfg: PpoConfig,
    /// Networks.
    pub arch: Arch,
    /// Weights, optimizer state, counters.
    pub state: PpoState,
    actor_layout: Layout,
    critic_layout: Layout,
    isa: Isa,
    par: Par,
    actor_acts: BatchActs,
    critic_acts: BatchActs,
    scratch: BatchGrads,
    grad_actor: Vec<f32>,
    grad_critic: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
    perm: Vec<usize>,
    mb_obs: Vec<f32>,
    g_mean: Vec<f32>,
    g_value: Vec<f32>,
}

impl Ppo {
    /// PPO on `actor`/`critic` weights (fresh Adam state) with the kernels of `isa` (supported by this
    /// CPU). `threads = 0` uses every rayon thread.
    pub fn new(cfg: PpoConfig, arch: Arch, actor: Vec<f32>, critic: Vec<f32>, threads: usize, isa: Isa) -> Self {
        assert!(isa.is_supported(), "{isa:?} is not supported by this CPU");
        let actor_layout = Layout::new(&arch, Net::Actor);
        let critic_layout = Layout::new(&arch, Net::Critic);
        assert_eq!(actor.len(), actor_layout.len, "actor parameter count");
        assert_eq!(critic.len(), critic_layout.len, "critic parameter count");
        let state = PpoState {
            adam_actor: AdamState::new(actor.len()),
            adam_critic: AdamState::new(critic.len()),
            actor,
            critic,
            adam_t: 0,
            iterations: 0,
        };
        Self {
            cfg,
            arch,
            grad_actor: vec![0.0; actor_layout.len],
            grad_critic: vec![0.0; critic_layout.len],
            state,
            actor_layout,
            critic_layout,
            isa,
            par: if threads == 1 { Par::Seq } else { Par::rayon(threads) },
            actor_acts: BatchActs::default(),
            critic_acts: BatchActs::default(),
            scratch: BatchGrads::default(),
            adv: Vec::new(),
            ret: Vec::new(),
            perm: Vec::new(),
            mb_obs: Vec::new(),
            g_mean: Vec::new(),
            g_value: Vec::new(),
        }
    }

    /// PPO continuing from a saved `state` (weights, Adam moments, counters).
    pub fn from_state(cfg: PpoConfig, arch: Arch, state: PpoState, threads: usize, isa: Isa) -> Self {
        let mut p = Self::new(cfg, arch, state.actor.clone(), state.critic.clone(), threads, isa);
        assert_eq!(state.adam_actor.m.len(), p.state.actor.len(), "Adam state length");
        assert_eq!(state.adam_critic.m.len(), p.state.critic.len(), "Adam state length");
        p.state = state;
        p
    }

    /// The actor's log-std.
    pub fn log_std(&self) -> &[f32] {
        log_std_of(&self.arch, &self.state.actor)
    }

    /// Action means of a batch of observations (`rows × obs` → `rows × act`).
    pub fn means(&mut self, obs: &[f32]) -> &[f32] {
        forward_batch(self.isa, &self.actor_layout, &self.state.actor, obs, &mut self.actor_acts, self.par)
    }

    /// Values of a batch of observations (`rows × obs` → `rows`).
    pub fn values(&mut self, obs: &[f32]) -> &[f32] {
        forward_batch(self.isa, &self.critic_layout, &self.state.critic, obs, &mut self.critic_acts, self.par)
    }

    /// Learn from a full rollout; `next_values` = V of each world's observation after the last step.
    pub fn update(&mut self, r: &Rollout, next_values: &[f32], rng: &mut StreamRng) -> UpdateStats {
        assert!(r.is_full(), "PPO update on a partial rollout");
        let cfg = self.cfg.clone();
        let (obs_dim, act_dim) = (self.arch.obs_dim, self.arch.act_dim);
        let mut adv = std::mem::take(&mut self.adv);
        let mut ret = std::mem::take(&mut self.ret);
        gae(r, next_values, cfg.gamma, cfg.gae_lambda, &mut adv, &mut ret);
        let batch = r.capacity();
        let mb = (batch / cfg.num_minibatches).max(1);
        let mut stats = UpdateStats { explained_variance: explained_variance(&r.values, &ret), ..Default::default() };
        self.perm.clear();
        self.perm.extend(0..batch);
        'epochs: for _ in 0..cfg.update_epochs {
            shuffle(&mut self.perm, rng);
            stats.epochs += 1;
            for start in (0..batch - mb + 1).step_by(mb) {
                common::liveness::beat();
                let idx: Vec<usize> = self.perm[start..start + mb].to_vec();
                self.mb_obs.clear();
                for &i in &idx {
                    self.mb_obs.extend_from_slice(&r.obs[i * obs_dim..(i + 1) * obs_dim]);
                }
                let mb_obs = std::mem::take(&mut self.mb_obs);
                let means = forward_batch(
                    self.isa,
                    &self.actor_layout,
                    &self.state.actor,
                    &mb_obs,
                    &mut self.actor_acts,
                    self.par,
                )
                .to_vec();
                let new_v = forward_batch(
                    self.isa,
                    &self.critic_layout,
                    &self.state.critic,
                    &mb_obs,
                    &mut self.critic_acts,
                    self.par,
                )
                .to_vec();
                self.mb_obs = mb_obs;
                let log_std = log_std_of(&self.arch, &self.state.actor).to_vec();

                // Ratios and the approximate KL of the behaviour → current policy (before any step).
                let mut logratio = vec![0.0f32; mb];
                let (mut kl, mut clipped) = (0.0f64, 0usize);
                for (k, &i) in idx.iter().enumerate() {
                    let a = &r.actions[i * act_dim..(i + 1) * act_dim];
                    let lp = log_prob(&means[k * act_dim..(k + 1) * act_dim], &log_std, a) as f32;
                    logratio[k] = lp - r.logprobs[i];
                    let ratio = libm::expf(logratio[k]);
                    kl += ((ratio - 1.0) - logratio[k]) as f64;
                    clipped += ((ratio - 1.0).abs() > cfg.clip_coef) as usize;
                }
                stats.approx_kl = (kl / mb as f64) as f32;
                stats.clipfrac = clipped as f32 / mb as f32;
                if cfg.target_kl.is_some_and(|t| stats.approx_kl > t) {
                    break 'epochs;
                }

                // Minibatch advantages, normalised (torch: unbiased std, + 1e-8).
                let mut a_mb: Vec<f32> = idx.iter().map(|&i| adv[i]).collect();
                if cfg.norm_adv {
                    let m = a_mb.iter().map(|&x| x as f64).sum::<f64>() / mb as f64;
                    let var = a_mb.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / (mb.max(2) - 1) as f64;
                    let sd = var.sqrt() + 1e-8;
                    for x in &mut a_mb {
                        *x = ((*x as f64 - m) / sd) as f32;
                    }
                }

                // Policy loss max(−A·ρ, −A·clip(ρ)) and its gradient through log π.
                self.g_mean.clear();
                self.g_mean.resize(mb * act_dim, 0.0);
                let mut g_log_std = vec![0.0f32; act_dim];
                let inv_var: Vec<f32> = log_std.iter().map(|&l| libm::expf(-2.0 * l)).collect();
                let (lo, hi) = (1.0 - cfg.clip_coef, 1.0 + cfg.clip_coef);
                let mut pg = 0.0f64;
                for (k, &i) in idx.iter().enumerate() {
                    let ratio = libm::expf(logratio[k]);
                    let (s1, s2) = (-a_mb[k] * ratio, -a_mb[k] * ratio.clamp(lo, hi));
                    pg += s1.max(s2) as f64;
                    let d_ratio = if s1 >= s2 || (lo..=hi).contains(&ratio) { -a_mb[k] } else { 0.0 };
                    let d_logp = d_ratio * ratio / mb as f32;
                    let a = &r.actions[i * act_dim..(i + 1) * act_dim];
                    for j in 0..act_dim {
                        let z = a[j] - means[k * act_dim + j];
                        // ∂log π/∂μ = (a − μ)/σ², ∂log π/∂log σ = (a − μ)²/σ² − 1.
                        self.g_mean[k * act_dim + j] = d_logp * z * inv_var[j];
                        g_log_std[j] += d_logp * (z * z * inv_var[j] - 1.0);
                    }
                }
                stats.pg_loss = (pg / mb as f64) as f32;
                // Entropy bonus −c·mean H: ∂H/∂log σ_j = 1 for every row.
                for g in &mut g_log_std {
                    *g -= cfg.ent_coef;
                }
                stats.entropy = entropy(&log_std) as f32;

                // Value loss ½·mean((V − R)²), or the clipped form around the rollout's values.
                self.g_value.clear();
                self.g_value.resize(mb, 0.0);
                let mut vl = 0.0f64;
                for (k, &i) in idx.iter().enumerate() {
                    let (v, target, old) = (new_v[k], ret[i], r.values[i]);
                    let e1 = v - target;
                    let g = if cfg.clip_vloss {
                        let vc = old + (v - old).clamp(-cfg.clip_coef, cfg.clip_coef);
                        let e2 = vc - target;
                        if e1 * e1 >= e2 * e2 {
                            vl += (e1 * e1) as f64;
                            e1
                        } else {
                            vl += (e2 * e2) as f64;
                            if (v - old).abs() < cfg.clip_coef { e2 } else { 0.0 }
                        }
                    } else {
                        vl += (e1 * e1) as f64;
                        e1
                    };
                    self.g_value[k] = cfg.vf_coef * g / mb as f32;
                }
                stats.v_loss = (0.5 * vl / mb as f64) as f32;

                // Backward both networks, global norm clip, one Adam step.
                backward_batch(
                    self.isa,
                    &self.actor_layout,
                    &self.state.actor,
                    &self.actor_acts,
                    &self.g_mean,
                    &mut self.grad_actor,
                    &mut self.scratch,
                    self.par,
                );
                let ls = self.actor_layout.log_std.clone().expect("actor has a log-std");
                self.grad_actor[ls].copy_from_slice(&g_log_std);
                backward_batch(
                    self.isa,
                    &self.critic_layout,
                    &self.state.critic,
                    &self.critic_acts,
                    &self.g_value,
                    &mut self.grad_critic,
                    &mut self.scratch,
                    self.par,
                );
                let norm = self
                    .grad_actor
                    .iter()
                    .chain(&self.grad_critic)
                    .map(|&g| (g as f64) * (g as f64))
                    .sum::<f64>()
                    .sqrt();
                let clip = (cfg.max_grad_norm as f64 / (norm + 1e-6)).min(1.0) as f32;
                if clip < 1.0 {
                    self.grad_actor.iter_mut().chain(self.grad_critic.iter_mut()).for_each(|g| *g *= clip);
                }
                self.state.adam_t += 1;
                let t = self.state.adam_t;
                self.state.adam_actor.step(&mut self.state.actor, &self.grad_actor, t, cfg.lr, cfg.adam_eps);
                self.state.adam_critic.step(&mut self.state.critic, &self.grad_critic, t, cfg.lr, cfg.adam_eps);
                stats.minibatches += 1;
            }
        }
        self.state.iterations += 1;
        self.adv = adv;
        self.ret = ret;
        stats
    }
}

/// Fisher–Yates with the learner's stream (deterministic for a seed).
fn shuffle(v: &mut [usize], rng: &mut StreamRng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// `1 − Var(R − V)/Var(R)`.
fn explained_variance(values: &[f32], returns: &[f32]) -> f32 {
    let n = values.len().max(1) as f64;
    let mean = |x: &mut dyn Iterator<Item = f64>| x.sum::<f64>() / n;
    let mr = mean(&mut returns.iter().map(|&r| r as f64));
    let vr = mean(&mut returns.iter().map(|&r| (r as f64 - mr).powi(2)));
    let md = mean(&mut returns.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    let vd = mean(&mut returns.iter().zip(values).map(|(&r, &v)| ((r - v) as f64 - md).powi(2)));
    if vr == 0.0 { f32::NAN } else { (1.0 - vd / vr) as f32 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_by_hand() {
        // One world, three steps: a truncation at t = 1 bootstrapped with V(final) = 2.
        let mut r = Rollout::new(1, 3, 1, 1);
        r.len = 3;
        r.rewards = vec![1.0, 1.0, 1.0];
        r.values = vec![0.5, 0.25, 0.75];
        r.dones = vec![false, true, false];
        r.final_values = vec![0.0, 2.0, 0.0];
        let (g, l) = (0.9f32, 0.5f32);
        let (mut adv, mut ret) = (Vec::new(), Vec::new());
        gae(&r, &[4.0], g, l, &mut adv, &mut ret);
        let d2 = 1.0 + g * 4.0 - 0.75;
        let d1 = 1.0 + g * 2.0 - 0.25; // done: no bootstrap through values[2], final value instead
        let d0 = 1.0 + g * 0.25 - 0.5;
        let a2 = d2;
        let a1 = d1;
        let a0 = d0 + g * l * a1;
        for (x, y) in adv.iter().zip([a0, a1, a2]) {
            assert!((x - y).abs() < 1e-6, "{adv:?} vs {:?}", [a0, a1, a2]);
        }
        assert!((ret[0] - (a0 + 0.5)).abs() < 1e-6);
    }

    #[test]
    fn adam_matches_hand_computation() {
        let mut s = AdamState::new(1);
        let mut p = [1.0f32];
        s.step(&mut p, &[0.5], 1, 0.1, 1e-8);
        // t = 1: m̂ = g, v̂ = g², step = lr·g/|g| = 0.1.
        assert!((p[0] - 0.9).abs() < 1e-6, "{}", p[0]);
        s.step(&mut p, &[-0.5], 2, 0.1, 1e-8);
        let m = 0.9 * 0.05 + 0.1 * -0.5;
        let v = 0.999 * 0.000_25 + 0.001 * 0.25;
        let expect = 0.9 - 0.1 * (m / (1.0 - 0.81)) / ((v / (1.0f64 - 0.998_001)).sqrt() + 1e-8);
        assert!((p[0] as f64 - expect).abs() < 1e-5, "{} vs {expect}", p[0]);
    }
}
