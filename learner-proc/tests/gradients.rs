//! Finite-difference checks of ∇log π(a|s), ∇H and ∇V(s) through every layer (LayerNorm included):
//! against an independent f64 network, for both the reference backward pass in `nn` and the
//! learner's fused backward (its eligibility trace after one step from zero *is* the gradient); and
//! the same for the softplus policy head (docs/algorithms/stream-ac.md (S13)), whose σ depends on the
//! state, so that ∇H reaches every weight.

mod support;

use std::collections::BTreeMap;

use common::config::Method;
use learner_proc::{StreamLearner, Transition};
use nn::mlp::{Activations, Layout, backward_reference, forward};
use nn::rng::{Role, rng_for};
use nn::{Arch, Isa, Net, PolicyHead, log_prob_grad, save_checkpoint};
use rand::RngExt;
use rand_distr::StandardNormal;
use support::*;

fn close(g: f64, fd: f64) -> bool {
    (g - fd).abs() <= 1e-4 + 2e-3 * fd.abs()
}

/// Random dense weights (no sparsity, LN gains away from 1) so that every path carries gradient.
fn random_params(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = rng_for(seed, Role::Init, 9);
    (0..n).map(|_| 0.35 * rng.sample::<f32, _>(StandardNormal)).collect()
}

fn check(ln: bool, isa: Isa) {
    let (mut cfg, arch) = small(Method::ObGd, 5, 3, 20, 3, ln);
    cfg.threads = 1;
    let mut actor = random_params(arch.actor_param_count(), 1);
    let n = actor.len();
    for (i, v) in actor[n - 3..].iter_mut().enumerate() {
        *v = -0.4 + 0.2 * i as f32; // log-std
    }
    let critic = random_params(arch.critic_param_count(), 2);
    let dir = std::env::temp_dir().join(format!("streamrl-grad-{}-{ln}-{isa:?}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("init.safetensors");
    save_checkpoint(&path, &arch, &actor, Some(&critic), &BTreeMap::new()).unwrap();
    cfg.pretrained = Some(path);

    let s = [0.3f32, -1.2, 0.8, 0.05, -0.6];
    let s_next = [0.1f32, 0.2, -0.3, 0.4, 0.5];
    let a = [0.4f32, -0.9, 0.2];
    let t = Transition { obs: &s, action: &a, reward: 0.7, next_obs: &s_next, terminated: false, truncated: false };

    // Learner: trace after one update from zero = gradient (entropy off), then with entropy on.
    cfg.entropy_coeff = Some(0.0);
    let mut l0 = StreamLearner::with_isa(&cfg, arch, 3, isa).unwrap();
    assert_eq!(l0.actor_params(), actor.as_slice(), "checkpoint loaded");
    let info = l0.update(&t);
    let z_pi = l0.actor_state().trace.clone();
    let z_v = l0.critic_state().trace.clone();
    cfg.entropy_coeff = Some(0.25);
    let mut l1 = StreamLearner::with_isa(&cfg, arch, 3, isa).unwrap();
    l1.update(&t);
    let z_pi_ent = l1.actor_state().trace.clone();

    // Reference backward pass of nn.
    let (al, cl) = (Layout::new(&arch, Net::Actor), Layout::new(&arch, Net::Critic));
    let mut acts = Activations::new(&al);
    let mean = forward(Isa::Portable, &al, &actor, &s, &mut acts).to_vec();
    let (mut g_mean, mut g_ls) = (vec![0.0; 3], vec![0.0; 3]);
    log_prob_grad(&mean, &actor[n - 3..], &a, &mut g_mean, &mut g_ls);
    let mut ref_pi = vec![0.0f32; n];
    backward_reference(&al, &actor, &acts, &g_mean, &mut ref_pi);
    ref_pi[n - 3..].copy_from_slice(&g_ls);
    let mut cacts = Activations::new(&cl);
    let v = forward(Isa::Portable, &cl, &critic, &s, &mut cacts)[0];
    let mut ref_v = vec![0.0f32; critic.len()];
    backward_reference(&cl, &critic, &cacts, &[1.0], &mut ref_v);

    let (p64, c64, s64, a64) = (to64(&actor), to64(&critic), to64(&s), to64(&a));
    assert!((info.value as f64 - ref_forward(&arch, Net::Critic, &c64, &s64)[0]).abs() < 1e-4);
    assert!((v as f64 - info.value as f64).abs() < 1e-5);
    let sign = info.delta.signum() as f64;
    let mut rng = rng_for(5, Role::Sim, 1);
    let mut checked = 0;
    for (name, i) in sample_indices(&specs(&arch, Net::Actor), 6, &mut rng) {
        let f = fd(&p64, i, 1e-5, |p| ref_log_prob(&arch, p, &s64, &a64));
        let fh = fd(&p64, i, 1e-5, |p| ref_entropy(&arch, p));
        assert!(close(z_pi[i] as f64, f), "ln={ln} {isa:?} ∇log π: {name}[{i}] learner {} vs fd {f}", z_pi[i]);
        assert!(close(ref_pi[i] as f64, f), "ln={ln} ∇log π: {name}[{i}] reference {} vs fd {f}", ref_pi[i]);
        // trace with entropy = ∇log π + c·sign(δ)·∇H
        let with_h = f + 0.25 * sign * fh;
        assert!(close(z_pi_ent[i] as f64, with_h), "ln={ln} {isa:?} ∇H: {name}[{i}] {} vs {with_h}", z_pi_ent[i]);
        checked += 1;
    }
    for (name, i) in sample_indices(&specs(&arch, Net::Critic), 6, &mut rng) {
        let f = fd(&c64, i, 1e-5, |p| ref_forward(&arch, Net::Critic, p, &s64)[0]);
        assert!(close(z_v[i] as f64, f), "ln={ln} {isa:?} ∇V: {name}[{i}] learner {} vs fd {f}", z_v[i]);
        assert!(close(ref_v[i] as f64, f), "ln={ln} ∇V: {name}[{i}] reference {} vs fd {f}", ref_v[i]);
        checked += 1;
    }
    assert!(checked > 100);
    // And the whole fused gradient against the reference backward pass, every parameter.
    for i in 0..n {
        assert!(close(z_pi[i] as f64, ref_pi[i] as f64), "actor[{i}]: fused {} vs reference {}", z_pi[i], ref_pi[i]);
    }
    for i in 0..critic.len() {
        assert!(close(z_v[i] as f64, ref_v[i] as f64), "critic[{i}]: fused {} vs reference {}", z_v[i], ref_v[i]);
    }
}

#[test]
fn gradients_match_finite_differences_without_layer_norm() {
    for isa in nn::kernels::supported_isas() {
        check(false, isa);
    }
}

#[test]
fn gradients_match_finite_differences_with_layer_norm() {
    for isa in nn::kernels::supported_isas() {
        check(true, isa);
    }
}

/// log π(a|s) and H of the softplus head in f64 (S13): μ and p are the head's `2·act` outputs,
/// σ = ln(1 + eᵖ).
fn ref_softplus_policy(arch: &Arch, p: &[f64], s: &[f64], a: &[f64]) -> (f64, f64) {
    let out = ref_forward(arch, Net::Actor, p, s);
    let (n, half_ln_2pi) = (arch.act_dim, 0.5 * (2.0 * std::f64::consts::PI).ln());
    let sigma = |i: usize| (1.0 + out[n + i].exp()).ln();
    let log_prob = (0..n).map(|i| -0.5 * ((a[i] - out[i]) / sigma(i)).powi(2) - sigma(i).ln() - half_ln_2pi).sum();
    let entropy = (0..n).map(|i| 0.5 + half_ln_2pi + sigma(i).ln()).sum();
    (log_prob, entropy)
}

#[test]
fn softplus_head_gradients_match_finite_differences() {
    for isa in nn::kernels::supported_isas() {
        let (mut cfg, arch) = small(Method::ObGd, 5, 3, 20, 2, false);
        let arch = Arch { policy_head: PolicyHead::Softplus, ..arch };
        cfg.policy_head = PolicyHead::Softplus;
        cfg.threads = 1;
        let actor = random_params(arch.actor_param_count(), 3);
        let critic = random_params(arch.critic_param_count(), 4);
        let dir = std::env::temp_dir().join(format!("streamrl-grad-softplus-{}-{isa:?}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("init.safetensors");
        save_checkpoint(&path, &arch, &actor, Some(&critic), &BTreeMap::new()).unwrap();
        cfg.pretrained = Some(path);

        let s = [0.3f32, -1.2, 0.8, 0.05, -0.6];
        let a = [0.4f32, -0.9, 0.2];
        let t = Transition { obs: &s, action: &a, reward: 0.7, next_obs: &s, terminated: false, truncated: false };
        // The trace after one update from zero, without and with the entropy term.
        let mut traces = Vec::new();
        let mut sign = 0.0;
        for c in [0.0, 0.25] {
            cfg.entropy_coeff = Some(c);
            let mut l = StreamLearner::with_isa(&cfg, arch, 3, isa).unwrap();
            sign = l.update(&t).delta.signum() as f64;
            traces.push(l.actor_state().trace.clone());
        }
        let (p64, s64, a64) = (to64(&actor), to64(&s), to64(&a));
        let mut rng = rng_for(5, Role::Sim, 2);
        let indices = sample_indices(&specs(&arch, Net::Actor), 6, &mut rng);
        for (name, i) in &indices {
            let f = fd(&p64, *i, 1e-5, |p| ref_softplus_policy(&arch, p, &s64, &a64).0);
            let fh = fd(&p64, *i, 1e-5, |p| ref_softplus_policy(&arch, p, &s64, &a64).1);
            let (z, z_ent) = (traces[0][*i] as f64, traces[1][*i] as f64);
            assert!(close(z, f), "{isa:?} ∇log π: {name}[{i}] learner {z} vs fd {f}");
            let with_h = f + 0.25 * sign * fh;
            assert!(close(z_ent, with_h), "{isa:?} ∇H: {name}[{i}] learner {z_ent} vs {with_h}");
        }
        assert!(indices.iter().any(|(n, _)| n == "actor_std.weight") && indices.len() > 50);
    }
}
