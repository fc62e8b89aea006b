//! Shared pieces of the learner tests: small configurations, an independent f64 reference network,
//! and random transition streams.
#![allow(dead_code)]

use common::config::{LearnerConfig, Method};
use learner_proc::Transition;
use nn::rng::{Role, StreamRng, rng_for};
use nn::{Arch, LayerNorm, Net, TensorRole, TensorSpec};
use rand::RngExt;
use rand_distr::StandardNormal;

/// A config and matching architecture with the given sizes. Sparsity is lowered to 0.5: with the
/// paper's 0.9, a layer of fan-in ≤ 10 would start all zero (⌈0.9·fan_in⌉ = fan_in).
pub fn small(method: Method, obs: usize, act: usize, hidden: usize, layers: usize, ln: bool) -> (LearnerConfig, Arch) {
    let mut cfg = LearnerConfig::new(method);
    cfg.sparsity = 0.5;
    cfg.hidden = hidden;
    cfg.hidden_layers = layers;
    let arch = Arch::mlp(obs, act, hidden, layers, if ln { LayerNorm::Affine } else { LayerNorm::None });
    (cfg, arch)
}

pub fn specs(arch: &Arch, net: Net) -> Vec<TensorSpec> {
    match net {
        Net::Actor => arch.actor_tensors(),
        Net::Critic => arch.critic_tensors(),
    }
}

fn range(specs: &[TensorSpec], role: TensorRole) -> Option<core::ops::Range<usize>> {
    specs.iter().find(|t| t.role == role).map(|t| t.range())
}

/// Straightforward f64 forward pass of the spec's MLP (exact tanh, exact LayerNorm): head output.
pub fn ref_forward(arch: &Arch, net: Net, p: &[f64], x: &[f64]) -> Vec<f64> {
    let s = specs(arch, net);
    let mut h = x.to_vec();
    for layer in 0..=arch.hidden_layers {
        let (fi, fo) = arch.linear_dims(net, layer);
        let w = range(&s, TensorRole::Weight { layer }).unwrap();
        let b = range(&s, TensorRole::Bias { layer }).unwrap();
        let mut a: Vec<f64> =
            (0..fo).map(|i| (0..fi).map(|j| p[w.start + i * fi + j] * h[j]).sum::<f64>() + p[b.start + i]).collect();
        if layer == arch.hidden_layers {
            return a;
        }
        if let (Some(g), Some(bb)) =
            (range(&s, TensorRole::LnWeight { layer }), range(&s, TensorRole::LnBias { layer }))
        {
            let mean = a.iter().sum::<f64>() / fo as f64;
            let var = a.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / fo as f64;
            for i in 0..fo {
                a[i] = (a[i] - mean) / (var + 1e-5).sqrt() * p[g.start + i] + p[bb.start + i];
            }
        }
        h = a.iter().map(|v| v.tanh()).collect();
    }
    unreachable!()
}

/// log π(a|s) in f64 from a flat f64 actor vector.
pub fn ref_log_prob(arch: &Arch, p: &[f64], s: &[f64], a: &[f64]) -> f64 {
    let mu = ref_forward(arch, Net::Actor, p, s);
    let ls = &p[p.len() - arch.act_dim..];
    (0..arch.act_dim)
        .map(|i| -0.5 * (a[i] - mu[i]).powi(2) * (-2.0 * ls[i]).exp() - ls[i] - 0.5 * (2.0 * std::f64::consts::PI).ln())
        .sum()
}

/// Entropy of the policy in f64.
pub fn ref_entropy(arch: &Arch, p: &[f64]) -> f64 {
    p[p.len() - arch.act_dim..].iter().map(|ls| 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + ls).sum()
}

pub fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Central finite difference of `f` along parameter `i`.
pub fn fd(p: &[f64], i: usize, h: f64, f: impl Fn(&[f64]) -> f64) -> f64 {
    let (mut a, mut b) = (p.to_vec(), p.to_vec());
    a[i] += h;
    b[i] -= h;
    (f(&a) - f(&b)) / (2.0 * h)
}

/// A few indices of every tensor (first, last, and some in between).
pub fn sample_indices(specs: &[TensorSpec], per_tensor: usize, rng: &mut StreamRng) -> Vec<(String, usize)> {
    let mut out = Vec::new();
    for t in specs {
        let r = t.range();
        out.push((t.name.clone(), r.start));
        out.push((t.name.clone(), r.end - 1));
        for _ in 0..per_tensor {
            out.push((t.name.clone(), rng.random_range(r.clone())));
        }
    }
    out
}

/// A random stream of transitions: Gaussian observations, given actions, episode ends every `len`.
pub struct RandomStream {
    pub obs: Vec<Vec<f32>>,
    pub actions: Vec<Vec<f32>>,
    pub rewards: Vec<f32>,
    pub len: usize,
}

impl RandomStream {
    pub fn new(arch: &Arch, steps: usize, len: usize, reward_scale: f32, seed: u64) -> Self {
        let mut rng = rng_for(seed, Role::Sim, 0);
        let mut g =
            |n: usize, s: f32| -> Vec<f32> { (0..n).map(|_| s * rng.sample::<f32, _>(StandardNormal)).collect() };
        let obs = (0..=steps).map(|_| g(arch.obs_dim, 1.0)).collect();
        let actions = (0..steps).map(|_| g(arch.act_dim, 0.7)).collect();
        let rewards = g(steps, reward_scale);
        Self { obs, actions, rewards, len }
    }

    pub fn transition(&self, t: usize) -> Transition<'_> {
        let end = (t + 1).is_multiple_of(self.len);
        Transition {
            obs: &self.obs[t],
            action: &self.actions[t],
            reward: self.rewards[t],
            next_obs: &self.obs[t + 1],
            terminated: end && (t / self.len).is_multiple_of(2),
            truncated: end && (t / self.len) % 2 == 1,
        }
    }
}

pub const MAX_STEPS: u32 = 50;

/// Position p ∈ [−1.5, 1.5]², goal g ~ U(−1, 1)²; obs = (p, g − p); a clipped to [−1, 1]² moves
/// p by 0.1·a; reward 10·(progress towards g); terminates within 0.1 of g, truncates after 50 steps.
pub struct PointMass {
    p: [f32; 2],
    g: [f32; 2],
    t: u32,
    rng: StreamRng,
}

impl PointMass {
    pub fn new(seed: u64) -> Self {
        Self { p: [0.0; 2], g: [0.0; 2], t: 0, rng: rng_for(seed, Role::Sim, 3) }
    }
    pub fn obs(&self) -> [f32; 4] {
        [self.p[0], self.p[1], self.g[0] - self.p[0], self.g[1] - self.p[1]]
    }
    pub fn dist(&self) -> f32 {
        ((self.g[0] - self.p[0]).powi(2) + (self.g[1] - self.p[1]).powi(2)).sqrt()
    }
    pub fn reset(&mut self) -> [f32; 4] {
        for i in 0..2 {
            self.p[i] = self.rng.random_range(-1.0..1.0);
            self.g[i] = self.rng.random_range(-1.0..1.0);
        }
        self.t = 0;
        self.obs()
    }
    /// (obs, reward, terminated, truncated)
    pub fn step(&mut self, a: &[f32]) -> ([f32; 4], f32, bool, bool) {
        let before = self.dist();
        for (p, a) in self.p.iter_mut().zip(a) {
            *p = (*p + 0.1 * a.clamp(-1.0, 1.0)).clamp(-1.5, 1.5);
        }
        self.t += 1;
        let after = self.dist();
        (self.obs(), 10.0 * (before - after), after < 0.1, self.t >= MAX_STEPS)
    }
}

/// The best 200-episode mean return of a uniformly random policy over 10,000 episodes.
pub fn random_policy_best() -> f64 {
    let mut env = PointMass::new(77);
    let mut rng = rng_for(5, Role::Eval, 0);
    let mut returns = Vec::new();
    for _ in 0..10_000 {
        env.reset();
        let mut ret = 0.0f64;
        loop {
            let a = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let (_, r, te, tr) = env.step(&a);
            ret += r as f64;
            if te || tr {
                break;
            }
        }
        returns.push(ret);
    }
    returns.chunks(200).map(|c| c.iter().sum::<f64>() / c.len() as f64).fold(f64::MIN, f64::max)
}
