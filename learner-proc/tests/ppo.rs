//! Batch PPO learns the point-mass task of the learner tests to a return a random policy never reaches,
//! both vectorised (the pretraining path: many worlds, batched passes) and fed one transition at a time
//! (the `ppo` adaptation baseline's path); with gradient ascent on its loss (a test of the test) it does
//! not. Also: a checkpoint written here loads back with identical outputs.

mod support;

use common::config::{LearnerConfig, Method, PpoConfig};
use learner_proc::Transition;
use learner_proc::ppo::{Ppo, Rollout};
use learner_proc::ppo_stream::PpoStream;
use nn::rng::{Role, rng_for};
use nn::simd::Isa;
use nn::{Arch, PolicyEval, load_checkpoint, log_prob, sample_gaussian};
use support::*;

const ENVS: usize = 16;

fn arch() -> Arch {
    Arch::mlp(4, 2, 64, 2, nn::LayerNorm::None)
}

/// Vectorised PPO on `ENVS` point masses for `iterations` rollouts; mean return of the last 200 episodes.
fn train_vectorised(cfg: PpoConfig, iterations: usize) -> f64 {
    let arch = arch();
    let actor = nn::init_actor(&arch, 0.5, -0.5, &mut rng_for(1, Role::Init, 0));
    let critic = nn::init_critic(&arch, 0.5, &mut rng_for(1, Role::Init, 1));
    let mut ppo = Ppo::new(cfg.clone(), arch, actor, critic, 1, Isa::detect());
    let mut envs: Vec<PointMass> = (0..ENVS).map(|i| PointMass::new(100 + i as u64)).collect();
    let mut obs: Vec<f32> = envs.iter_mut().flat_map(|e| e.reset()).collect();
    let mut rng = rng_for(1, Role::Learner, 0);
    let mut shuffle = rng_for(1, Role::Ppo, 0);
    let mut rollout = Rollout::new(ENVS, cfg.num_steps, 4, 2);
    let (mut ep_ret, mut returns) = (vec![0.0f64; ENVS], Vec::new());
    let mut action = [0.0f32; 2];
    for _ in 0..iterations {
        rollout.len = 0;
        for t in 0..cfg.num_steps {
            let means = ppo.means(&obs).to_vec();
            let values = ppo.values(&obs).to_vec();
            let log_std = ppo.log_std().to_vec();
            for e in 0..ENVS {
                let i = t * ENVS + e;
                let m = &means[e * 2..e * 2 + 2];
                sample_gaussian(m, &log_std, &mut rng, &mut action);
                rollout.obs[i * 4..i * 4 + 4].copy_from_slice(&obs[e * 4..e * 4 + 4]);
                rollout.actions[i * 2..i * 2 + 2].copy_from_slice(&action);
                rollout.logprobs[i] = log_prob(m, &log_std, &action) as f32;
                rollout.values[i] = values[e];
                let (s2, r, te, tr) = envs[e].step(&action);
                rollout.rewards[i] = r;
                rollout.dones[i] = te || tr;
                rollout.final_values[i] = if tr && !te { ppo.values(&s2)[0] } else { 0.0 };
                ep_ret[e] += r as f64;
                let next = if te || tr {
                    returns.push(ep_ret[e]);
                    ep_ret[e] = 0.0;
                    envs[e].reset()
                } else {
                    s2
                };
                obs[e * 4..e * 4 + 4].copy_from_slice(&next);
                rollout.len += 1;
            }
        }
        let next_values = ppo.values(&obs).to_vec();
        let stats = ppo.update(&rollout, &next_values, &mut shuffle);
        assert!(stats.minibatches > 0 && stats.v_loss.is_finite() && stats.pg_loss.is_finite());
    }
    let w = 200.min(returns.len());
    returns[returns.len() - w..].iter().sum::<f64>() / w as f64
}

fn fast_cfg() -> PpoConfig {
    PpoConfig { num_steps: 64, num_minibatches: 4, update_epochs: 4, ..PpoConfig::pretrain() }
}

#[test]
fn vectorised_ppo_learns_what_a_random_policy_never_reaches() {
    let threshold = random_policy_best() + 3.0;
    let r = train_vectorised(fast_cfg(), 120);
    println!("vectorised PPO: mean return {r:.2} (threshold {threshold:.2})");
    assert!(r > threshold, "PPO reached {r:.2} ≤ {threshold:.2}");
}

#[test]
fn ppo_ascending_its_loss_does_not_learn() {
    // A test of the test: the same budget with the update's sign flipped must stay below the threshold.
    let threshold = random_policy_best() + 3.0;
    let cfg = PpoConfig { lr: -fast_cfg().lr, ..fast_cfg() };
    let r = train_vectorised(cfg, 120);
    println!("PPO with the sign flipped: mean return {r:.2} (threshold {threshold:.2})");
    assert!(r < threshold, "PPO learned with its update reversed: {r:.2}");
}

#[test]
fn ppo_fed_one_transition_at_a_time_learns() {
    let threshold = random_policy_best() + 3.0;
    let arch = arch();
    let mut cfg = LearnerConfig::new(Method::PpoNoWarmStart);
    cfg.sparsity = 0.5;
    cfg.hidden = arch.hidden;
    cfg.hidden_layers = arch.hidden_layers;
    // The baseline's lr 3e-6 adapts a pretrained policy; from scratch in a test budget it needs more.
    cfg.ppo.lr = Some(3e-4);
    cfg.ppo.num_steps = Some(512);
    cfg.ppo.target_kl = Some(0.0);
    let mut l = PpoStream::new(&cfg, arch, 1).unwrap();
    let mut env = PointMass::new(9);
    let mut s = env.reset();
    let mut a = [0.0f32; 2];
    let (mut ep, mut returns) = (0.0f64, Vec::new());
    for _ in 0..120_000 {
        l.act(&s, &mut a);
        let (s2, r, te, tr) = env.step(&a);
        assert!(
            l.update(&Transition { obs: &s, action: &a, reward: r, next_obs: &s2, terminated: te, truncated: tr })
                .is_finite()
        );
        ep += r as f64;
        s = s2;
        if te || tr {
            returns.push(ep);
            ep = 0.0;
            s = env.reset();
        }
    }
    let w = 200.min(returns.len());
    let r = returns[returns.len() - w..].iter().sum::<f64>() / w as f64;
    println!("stream-fed PPO: mean return {r:.2} (threshold {threshold:.2})");
    assert!(r > threshold, "stream-fed PPO reached {r:.2} ≤ {threshold:.2}");

    // Its checkpoint loads back with identical outputs.
    let dir = std::env::temp_dir().join(format!("streamrl-ppo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ppo.safetensors");
    l.save(&path).unwrap();
    let ck = load_checkpoint(&path, &arch).unwrap();
    assert_eq!(ck.actor, l.actor_params());
    assert_eq!(ck.critic.as_deref(), Some(l.critic_params()));
    let mut eval = PolicyEval::with_isa(arch, Isa::detect());
    let obs = [0.3f32, -0.2, 0.1, 0.4];
    let m_loaded = eval.mean(&ck.actor, &obs).to_vec();
    let m_live = eval.mean(l.actor_params(), &obs).to_vec();
    assert_eq!(m_loaded, m_live);
    // Loaded for another architecture, it is refused with the tensor named.
    let wider = Arch { hidden: arch.hidden + 1, ..arch };
    let e = load_checkpoint(&path, &wider).unwrap_err().to_string();
    assert!(e.contains("fc1.weight") && e.contains("ppo.safetensors"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
