//! ObGD / AdaptiveObGD / Adam step rules, checked from outside against independent computations.

mod support;

use common::config::Method;
use learner_proc::{Optimizer, StreamLearner, Transition};
use nn::mlp::{Activations, Layout, backward_reference, forward};
use nn::{Isa, Net, log_prob_grad};
use support::*;

/// Over a stream whose TD errors range from tiny to large, the effective step never exceeds
/// 1/(κ·δ̄·‖z‖₁), equals α whenever α·κ·δ̄·‖z‖₁ ≤ 1, the reported ‖z‖₁ is the trace's, and the weights
/// move by exactly α_eff·δ·z.
#[test]
fn obgd_step_is_bounded_and_moves_weights_along_the_trace() {
    let (mut cfg, arch) = small(Method::ObGd, 6, 2, 16, 2, false);
    cfg.threads = 1;
    // α·κ small enough that the bound is loose for small δ and binds for large δ.
    cfg.lr = Some(0.05);
    cfg.kappa_policy = 0.5;
    cfg.kappa_value = 0.5;
    let mut l = StreamLearner::new(&cfg, arch, 11).unwrap();
    let stream = RandomStream::new(&arch, 600, 25, 1.0, 4);
    let (mut bound_hit, mut loose) = (0, 0);
    for t in 0..600 {
        // Rewards sweep 1e-4 … 1e2 so that both regimes occur.
        let mut tr: Transition = stream.transition(t);
        let scaled = tr.reward * 10f32.powf((t % 7) as f32 - 4.0);
        tr.reward = scaled;
        let before_a = l.actor_params().to_vec();
        let before_c = l.critic_params().to_vec();
        let info = l.update(&tr);
        let delta = info.delta;
        for (net, info, kappa, before) in [
            (Net::Actor, info.actor, cfg.kappa_policy, before_a),
            (Net::Critic, info.critic, cfg.kappa_value, before_c),
        ] {
            let delta_bar = delta.abs().max(1.0) as f64;
            let bound = 1.0 / (kappa as f64 * delta_bar * info.norm);
            assert!(
                info.step_size as f64 <= bound * (1.0 + 1e-6) || info.step_size == cfg.lr() && bound >= cfg.lr() as f64
            );
            if cfg.lr() as f64 * kappa as f64 * delta_bar * info.norm <= 1.0 {
                assert_eq!(info.step_size, cfg.lr(), "{net:?} step {t}: the bound is loose, α_eff must be α");
                loose += 1;
            } else {
                assert!((info.step_size as f64 - bound).abs() <= 1e-6 * bound, "{net:?} step {t}: α_eff = bound");
                bound_hit += 1;
            }
            let st = match net {
                Net::Actor => l.actor_state().clone(),
                Net::Critic => l.critic_state().clone(),
            };
            let done = tr.terminated || tr.truncated;
            if done {
                assert!(st.trace.iter().all(|z| *z == 0.0), "{net:?}: trace zero after an episode end");
                continue;
            }
            let l1: f64 = st.trace.iter().map(|z| z.abs() as f64).sum();
            assert!((l1 - info.norm).abs() <= 1e-5 * l1, "{net:?} step {t}: reported ‖z‖₁ {} vs {l1}", info.norm);
            let c = info.step_size as f64 * delta as f64;
            for i in (0..st.params.len()).step_by(7) {
                let moved = st.params[i] as f64 - before[i] as f64;
                let want = c * st.trace[i] as f64;
                assert!((moved - want).abs() <= 1e-6 * (1.0 + before[i].abs() as f64), "{net:?} step {t} θ[{i}]");
            }
        }
    }
    assert!(bound_hit > 50 && loose > 50, "both regimes exercised: bound {bound_hit}, loose {loose}");
}

#[test]
fn adaptive_obgd_matches_a_hand_computation() {
    // One hidden layer of 4, obs 3, act 2; ε large enough that "inside the sqrt" matters.
    let (mut cfg, arch) = small(Method::AdaptiveObGd, 3, 2, 4, 1, false);
    cfg.threads = 1;
    cfg.eps = 1e-3;
    cfg.entropy_coeff = Some(0.1);
    let (al, cl) = (Layout::new(&arch, Net::Actor), Layout::new(&arch, Net::Critic));
    for isa in nn::kernels::supported_isas() {
        let mut l = StreamLearner::with_isa(&cfg, arch, 5, isa).unwrap();
        let stream = RandomStream::new(&arch, 6, 4, 1.0, 8);
        let mut theta = [to64(l.actor_params()), to64(l.critic_params())];
        let mut e = [vec![0.0f64; al.len], vec![0.0f64; cl.len]];
        let mut v = e.clone();
        let (g_l, b2, eps) = (cfg.gamma as f64 * cfg.lambda as f64, cfg.beta2 as f64, cfg.eps as f64);
        for t in 0..6 {
            let tr = stream.transition(t);
            let done = tr.terminated || tr.truncated;
            // Gradients at the current weights (reference backward pass, f32 weights as the learner has them).
            let (a32, c32) = (l.actor_params().to_vec(), l.critic_params().to_vec());
            let mut acts = Activations::new(&al);
            let mean = forward(Isa::Portable, &al, &a32, tr.obs, &mut acts).to_vec();
            let n = a32.len();
            let (mut gm, mut gls) = (vec![0.0; 2], vec![0.0; 2]);
            log_prob_grad(&mean, &a32[n - 2..], tr.action, &mut gm, &mut gls);
            let mut g_pi = vec![0.0f32; n];
            backward_reference(&al, &a32, &acts, &gm, &mut g_pi);
            let mut cacts = Activations::new(&cl);
            let v_s = forward(Isa::Portable, &cl, &c32, tr.obs, &mut cacts)[0] as f64;
            let mut g_v = vec![0.0f32; c32.len()];
            backward_reference(&cl, &c32, &cacts, &[1.0], &mut g_v);
            let mut nacts = Activations::new(&cl);
            let v_next = forward(Isa::Portable, &cl, &c32, tr.next_obs, &mut nacts)[0] as f64;
            let mask = if done { 0.0 } else { 1.0 };
            let delta = tr.reward as f64 + cfg.gamma as f64 * v_next * mask - v_s;
            let info = l.update(&tr);
            assert!((info.delta as f64 - delta).abs() < 1e-5, "δ {} vs {delta}", info.delta);
            let mut grads = [to64(&g_pi), to64(&g_v)];
            for g in &mut grads[0][n - 2..].iter_mut().zip(&gls) {
                *g.0 = *g.1 as f64 + 0.1 * delta.signum(); // ∇log π + c·sign(δ)·∇H on the log-std
            }
            let counter = (t + 1) as f64;
            for k in 0..2 {
                let kappa = if k == 0 { cfg.kappa_policy } else { cfg.kappa_value } as f64;
                let mut norm = 0.0;
                for i in 0..e[k].len() {
                    e[k][i] = g_l * e[k][i] + grads[k][i];
                    v[k][i] = b2 * v[k][i] + (1.0 - b2) * (delta * e[k][i]).powi(2);
                    let v_hat = v[k][i] / (1.0 - b2.powf(counter));
                    norm += (e[k][i] / (v_hat + eps).sqrt()).abs();
                }
                let dot = delta.abs().max(1.0) * norm * cfg.lr() as f64 * kappa;
                let step = if dot > 1.0 { cfg.lr() as f64 / dot } else { cfg.lr() as f64 };
                let reported = if k == 0 { info.actor } else { info.critic };
                assert!(
                    (reported.norm - norm).abs() < 1e-4 * norm,
                    "{isa:?} t={t} net {k}: norm {} vs {norm}",
                    reported.norm
                );
                assert!((reported.step_size as f64 - step).abs() < 1e-4 * step, "{isa:?} t={t} net {k}: step");
                for i in 0..e[k].len() {
                    let v_hat = v[k][i] / (1.0 - b2.powf(counter));
                    theta[k][i] += step * delta * e[k][i] / (v_hat + eps).sqrt();
                }
                let st = if k == 0 { l.actor_state().clone() } else { l.critic_state().clone() };
                for i in 0..e[k].len() {
                    let tol = 2e-4 * (1.0 + theta[k][i].abs());
                    assert!((st.params[i] as f64 - theta[k][i]).abs() < tol, "{isa:?} t={t} net {k} θ[{i}]");
                    assert!((st.second_moment[i] as f64 - v[k][i]).abs() <= 1e-4 * v[k][i] + 1e-12, "v[{i}]");
                    if done {
                        assert_eq!(st.trace[i], 0.0, "trace reset after the episode end");
                    }
                }
                if done {
                    e[k].fill(0.0);
                    assert!(st.second_moment.iter().any(|v| *v > 0.0), "second moments survive the reset");
                }
                // Track the learner's own f32 weights so rounding does not accumulate in the comparison.
                theta[k] = to64(&st.params);
            }
            match l.optimizers() {
                (Optimizer::AdaptiveObGd(p), Optimizer::AdaptiveObGd(c)) => {
                    assert_eq!((p.counter, c.counter), (t as u64 + 1, t as u64 + 1), "counter never resets")
                }
                other => panic!("{other:?}"),
            }
        }
    }
}

#[test]
fn episode_end_resets_traces_not_moments_and_does_not_bootstrap() {
    for method in [Method::ObGd, Method::AdaptiveObGd] {
        let (mut cfg, arch) = small(method, 4, 2, 8, 2, false);
        cfg.threads = 2;
        let mut l = StreamLearner::new(&cfg, arch, 2).unwrap();
        let stream = RandomStream::new(&arch, 10, 1000, 1.0, 3);
        for t in 0..5 {
            l.update(&stream.transition(t));
        }
        assert!(l.actor_state().trace.iter().any(|z| *z != 0.0));
        for (terminated, truncated) in [(true, false), (false, true)] {
            let v_before = [l.actor_state().second_moment.clone(), l.critic_state().second_moment.clone()];
            let mut tr = stream.transition(5);
            tr.terminated = terminated;
            tr.truncated = truncated;
            let info = l.update(&tr);
            assert_eq!(info.delta, tr.reward - info.value, "no bootstrap at an episode end");
            for (st, vb) in [l.actor_state().clone(), l.critic_state().clone()].iter().zip(&v_before) {
                assert!(st.trace.iter().all(|z| *z == 0.0), "{method:?}: trace zero after the episode end");
                if method == Method::AdaptiveObGd {
                    // v only decays by β2 or grows: every moment that was positive still is.
                    let pos = vb.iter().filter(|v| **v > 0.0).count();
                    assert!(pos > 10, "{pos} of {} positive; {:?}", vb.len(), &vb[..20]);
                    for (a, b) in st.second_moment.iter().zip(vb) {
                        assert!(*b == 0.0 || *a >= b * 0.998, "second moment reset: {b} -> {a}");
                    }
                }
            }
            l.update(&stream.transition(6));
        }
    }
}

/// Adam TD(0) as coded (residual critic gradient, accumulating log-std gradient, clipping) against an
/// f64 computation of two steps.
#[test]
fn adam_td0_matches_a_hand_computation() {
    for (residual, accumulate) in [(true, true), (false, false)] {
        let (mut cfg, arch) = small(Method::Adam, 3, 2, 6, 1, false);
        cfg.threads = 1;
        cfg.lr = Some(1e-2);
        cfg.entropy_coeff = Some(0.05);
        cfg.adam.grad_clip = 0.05; // small enough to bind
        cfg.adam.residual_critic = residual;
        cfg.adam.accumulate_logstd_grad = accumulate;
        let (al, cl) = (Layout::new(&arch, Net::Actor), Layout::new(&arch, Net::Critic));
        let mut l = StreamLearner::new(&cfg, arch, 9).unwrap();
        let stream = RandomStream::new(&arch, 3, 100, 1.0, 6);
        let n = al.len;
        let mut m = [vec![0.0f64; n], vec![0.0f64; cl.len]];
        let mut v2 = m.clone();
        let mut ls_grad = [0.0f64; 2];
        for t in 0..3 {
            let tr = stream.transition(t);
            let (a32, c32) = (l.actor_params().to_vec(), l.critic_params().to_vec());
            let mut acts = Activations::new(&al);
            let mean = forward(Isa::Portable, &al, &a32, tr.obs, &mut acts).to_vec();
            let (mut gm, mut gls) = (vec![0.0; 2], vec![0.0; 2]);
            log_prob_grad(&mean, &a32[n - 2..], tr.action, &mut gm, &mut gls);
            let mut g_pi = vec![0.0f32; n];
            backward_reference(&al, &a32, &acts, &gm, &mut g_pi);
            let (mut ca, mut cb) = (Activations::new(&cl), Activations::new(&cl));
            let v_s = forward(Isa::Portable, &cl, &c32, tr.obs, &mut ca)[0] as f64;
            let v_n = forward(Isa::Portable, &cl, &c32, tr.next_obs, &mut cb)[0] as f64;
            let (mut gv_s, mut gv_n) = (vec![0.0f32; c32.len()], vec![0.0f32; c32.len()]);
            backward_reference(&cl, &c32, &ca, &[1.0], &mut gv_s);
            backward_reference(&cl, &c32, &cb, &[1.0], &mut gv_n);
            let delta = tr.reward as f64 + cfg.gamma as f64 * v_n - v_s;
            let info = l.update(&tr);
            assert!((info.delta as f64 - delta).abs() < 1e-5);
            // Loss gradients.
            let mut g_a: Vec<f64> = g_pi.iter().map(|&g| -delta * g as f64).collect();
            for k in 0..2 {
                let raw = -delta * gls[k] as f64 - 0.05 * delta.signum();
                ls_grad[k] = if accumulate { ls_grad[k] + raw } else { raw };
                g_a[n - 2 + k] = ls_grad[k];
            }
            let g_c: Vec<f64> = (0..c32.len())
                .map(|i| {
                    let semi = -delta * gv_s[i] as f64;
                    if residual { semi + delta * cfg.gamma as f64 * gv_n[i] as f64 } else { semi }
                })
                .collect();
            let mut grads = [g_a, g_c];
            for (k, g) in grads.iter_mut().enumerate() {
                let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
                let reported = if k == 0 { info.actor.norm } else { info.critic.norm };
                assert!((reported - norm).abs() < 1e-4 * norm, "t={t} net {k}: grad norm {reported} vs {norm}");
                let coef = (cfg.adam.grad_clip as f64 / (norm + 1e-6)).min(1.0);
                g.iter_mut().for_each(|x| *x *= coef);
                if k == 0 {
                    ls_grad.copy_from_slice(&g[n - 2..]); // the clipped gradient is what stays in .grad
                }
            }
            let step = (t + 1) as f64;
            let (b1, b2) = (cfg.adam.beta1 as f64, cfg.adam.beta2 as f64);
            for k in 0..2 {
                let before = if k == 0 { to64(&a32) } else { to64(&c32) };
                let st = if k == 0 { l.actor_state().clone() } else { l.critic_state().clone() };
                for i in 0..before.len() {
                    let g = grads[k][i];
                    m[k][i] = b1 * m[k][i] + (1.0 - b1) * g;
                    v2[k][i] = b2 * v2[k][i] + (1.0 - b2) * g * g;
                    let den = v2[k][i].sqrt() / (1.0 - b2.powf(step)).sqrt() + cfg.adam.eps as f64;
                    let want = before[i] - cfg.lr() as f64 / (1.0 - b1.powf(step)) * m[k][i] / den;
                    let got = st.params[i] as f64;
                    assert!(
                        (got - want).abs() <= 1e-5 * (1.0 + want.abs()),
                        "residual={residual} t={t} net {k} θ[{i}]: {got} vs {want}"
                    );
                }
            }
        }
    }
}
