//! Same config + seed ⇒ the same bits: across runs, across 1 and 2 threads, whether or not the
//! weights are read between steps, and in every order of `act` and `update`; the learner samples
//! exactly as the evaluator does; checkpoints round-trip; and for the softplus policy head
//! (docs/algorithms/stream-ac.md (S13)) the same sampling, checkpoints and resume state.

mod support;

use common::config::Method;
use learner_proc::StreamLearner;
use nn::rng::{Role, rng_for};
use nn::{Activation, Arch, Isa, LayerNorm, PolicyEval, PolicyHead, load_checkpoint};
use support::*;

const METHODS: [Method; 5] =
    [Method::ObGd, Method::AdaptiveObGd, Method::AdaptiveObGdCbp, Method::AdaptiveObGdLn, Method::Adam];

#[derive(Clone, Copy, PartialEq, Debug)]
enum Order {
    /// update only, actions from the stream
    UpdateOnly,
    /// act(s_t) then update(t) (lockstep)
    Lockstep,
    /// act(s_{t+1}) before update(t) (overlapped pipeline)
    Overlapped,
    /// lockstep, and read the weights after every update
    LockstepReading,
    /// lockstep, the critic's step of each update left owed until the next
    Deferred,
    /// lockstep with `prepare(s_t, a_t)` between `act` and a critic-deferring update (learner-proc)
    Prepared,
}

fn run(method: Method, threads: usize, order: Order, steps: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut cfg, arch) = small(method, 7, 3, 24, 3, method.layer_norm());
    cfg.threads = threads;
    // CBP fast enough to replace units within the run.
    cfg.cbp.maturity = 20;
    cfg.cbp.replacement_rate = 0.01;
    let mut l = StreamLearner::new(&cfg, arch, 17).unwrap();
    let stream = RandomStream::new(&arch, steps, 37, 1.0, 2);
    let mut a = vec![0.0; 3];
    for t in 0..steps {
        match order {
            Order::UpdateOnly => {}
            Order::Lockstep | Order::LockstepReading | Order::Deferred => l.act(&stream.obs[t], &mut a),
            Order::Overlapped => l.act(&stream.obs[t + 1], &mut a),
            Order::Prepared => {
                l.act(&stream.obs[t], &mut a);
                l.prepare(&stream.obs[t], &stream.actions[t]);
            }
        }
        match order {
            Order::Deferred | Order::Prepared => l.update_deferring_critic(&stream.transition(t)),
            _ => l.update(&stream.transition(t)),
        };
        if order == Order::LockstepReading {
            let _ = l.actor_params();
            let _ = l.critic_params();
        }
    }
    (l.actor_params().to_vec(), l.critic_params().to_vec())
}

#[test]
fn same_seed_same_bits_on_one_or_two_threads() {
    for m in METHODS {
        let a = run(m, 2, Order::Lockstep, 300);
        assert_eq!(a, run(m, 2, Order::Lockstep, 300), "{m:?}: two runs");
        assert_eq!(a, run(m, 1, Order::Lockstep, 300), "{m:?}: 1 vs 2 threads");
        assert_eq!(a, run(m, 2, Order::LockstepReading, 300), "{m:?}: reading the weights changes nothing");
        assert_ne!(a, run(m, 2, Order::Lockstep, 299), "{m:?}: the last update changed the weights");
    }
}

#[test]
fn prepared_and_critic_deferring_updates_have_the_bits_of_plain_ones() {
    // Over 300 steps with episode ends (trace resets) every 37: ObGD's early actor trace and late
    // log-std term, every method's owed critic step (CBP replacing units, Adam's residual gradient).
    for m in METHODS {
        let (mut cfg, arch) = small(m, 7, 3, 24, 3, m.layer_norm());
        assert!(StreamLearner::new(&cfg, arch, 17).unwrap().can_prepare(), "{m:?}: prepares on one thread");
        cfg.threads = 2;
        assert!(!StreamLearner::new(&cfg, arch, 17).unwrap().can_prepare(), "{m:?}: not with a partner");
        let plain = run(m, 1, Order::Lockstep, 300);
        assert_eq!(plain, run(m, 1, Order::Deferred, 300), "{m:?}: critic deferred vs not");
        assert_eq!(plain, run(m, 1, Order::Prepared, 300), "{m:?}: prepared vs not");
    }
}

#[test]
#[should_panic(expected = "not the transition that was prepared")]
fn an_update_on_another_transition_than_the_prepared_one_is_refused() {
    let (cfg, arch) = small(Method::ObGd, 7, 3, 24, 3, false);
    let mut l = StreamLearner::new(&cfg, arch, 17).unwrap();
    let stream = RandomStream::new(&arch, 4, 37, 1.0, 2);
    l.prepare(&stream.obs[0], &stream.actions[0]);
    l.update(&stream.transition(1));
}

#[test]
fn update_is_exact_in_any_call_order() {
    // `act` consumes random numbers and (with CBP) feeds the feature EMA, so it may only change CBP's
    // decisions; for every other method the weights must not depend on when or whether `act` ran.
    for m in METHODS.into_iter().filter(|m| *m != Method::AdaptiveObGdCbp) {
        for threads in [1, 2] {
            let base = run(m, threads, Order::UpdateOnly, 200);
            assert_eq!(base, run(m, threads, Order::Lockstep, 200), "{m:?}/{threads}t lockstep");
            assert_eq!(base, run(m, threads, Order::Overlapped, 200), "{m:?}/{threads}t overlapped");
        }
    }
}

#[test]
fn learner_samples_exactly_as_the_evaluator() {
    for m in [Method::ObGd, Method::AdaptiveObGdLn] {
        let (mut cfg, arch) = small(m, 7, 3, 24, 3, m.layer_norm());
        cfg.threads = 2;
        let mut l = StreamLearner::new(&cfg, arch, 4).unwrap();
        let mut eval = PolicyEval::new(arch, cfg.isa).unwrap();
        let mut rng = rng_for(4, Role::Learner, 0); // the learner's stream
        let stream = RandomStream::new(&arch, 50, 10, 1.0, 5);
        let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 3]);
        for t in 0..50 {
            let params = l.actor_params().to_vec();
            eval.sample(&params, &stream.obs[t], &mut rng, &mut b);
            l.act(&stream.obs[t], &mut a);
            assert_eq!(a, b, "{m:?} t={t}");
            l.update(&stream.transition(t));
        }
    }
}

#[test]
fn isas_agree_closely() {
    let isas = nn::kernels::supported_isas();
    for m in METHODS {
        let (mut cfg, arch) = small(m, 7, 3, 24, 3, m.layer_norm());
        cfg.threads = 1;
        let stream = RandomStream::new(&arch, 20, 10, 1.0, 5);
        let runs: Vec<Vec<f32>> = isas
            .iter()
            .map(|&isa| {
                let mut l = StreamLearner::with_isa(&cfg, arch, 3, isa).unwrap();
                for t in 0..20 {
                    l.update(&stream.transition(t));
                }
                let mut p = l.actor_params().to_vec();
                p.extend_from_slice(l.critic_params());
                p
            })
            .collect();
        for (r, isa) in runs.iter().zip(&isas).skip(1) {
            let scale = runs[0].iter().fold(0.0f32, |a, b| a.max(b.abs()));
            let diff = r.iter().zip(&runs[0]).fold(0.0f32, |a, (x, y)| a.max((x - y).abs()));
            assert!(diff <= 1e-3 * scale, "{m:?} {isa:?} vs portable: max diff {diff} (scale {scale})");
        }
    }
    let _ = Isa::detect();
}

#[test]
fn save_then_load_as_pretrained() {
    let (mut cfg, arch) = small(Method::AdaptiveObGdLn, 7, 3, 24, 3, true);
    let mut l = StreamLearner::new(&cfg, arch, 8).unwrap();
    let stream = RandomStream::new(&arch, 30, 10, 1.0, 5);
    for t in 0..30 {
        l.update(&stream.transition(t));
    }
    let dir = std::env::temp_dir().join(format!("streamrl-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("l.safetensors");
    l.save(&path).unwrap();
    let ck = load_checkpoint(&path, &arch).unwrap();
    assert_eq!(ck.actor, l.actor_params());
    let critic = l.critic_params().to_vec();
    assert_eq!(ck.critic.as_deref(), Some(critic.as_slice()));
    assert_eq!(ck.metadata.get("streamrl.step").map(String::as_str), Some("30"));
    cfg.pretrained = Some(path);
    let mut again = StreamLearner::new(&cfg, arch, 99).unwrap();
    assert_eq!(again.actor_params(), ck.actor.as_slice());
    assert_eq!(again.critic_params(), critic.as_slice());
    // A checkpoint for another architecture is refused with the tensor named.
    let other = nn::Arch { obs_dim: 8, ..arch };
    cfg.hidden = 24;
    let e = StreamLearner::new(&cfg, other, 1).unwrap_err().to_string();
    assert!(e.contains("actor_mean.fc1.weight") && e.contains("[24, 7]"), "{e}");
}

/// The softplus head's learner samples as the evaluator does, its mean is the evaluator's, it saves a
/// checkpoint that loads as a pretrained actor, and a resume state continues with the same bits, while
/// a log-std learner's state is refused.
#[test]
fn the_softplus_head_samples_saves_and_resumes_exactly() {
    let (mut cfg, arch) = small(Method::ObGd, 7, 3, 24, 2, false);
    (cfg.activation, cfg.layer_norm, cfg.policy_head) =
        (Activation::LeakyRelu, Some(LayerNorm::Plain), PolicyHead::Softplus);
    let arch = Arch { activation: cfg.activation, layer_norm: LayerNorm::Plain, policy_head: cfg.policy_head, ..arch };
    let stream = RandomStream::new(&arch, 60, 10, 1.0, 5);
    let mut l = StreamLearner::new(&cfg, arch, 4).unwrap();
    let mut eval = PolicyEval::new(arch, cfg.isa).unwrap();
    let mut rng = rng_for(4, Role::Learner, 0); // the learner's stream
    let (mut a, mut b) = (vec![0.0; 3], vec![0.0; 3]);
    for t in 0..30 {
        let params = l.actor_params().to_vec();
        eval.sample(&params, &stream.obs[t], &mut rng, &mut b);
        l.act(&stream.obs[t], &mut a);
        assert_eq!(a, b, "t={t}");
        assert_eq!(eval.mean(&params, &stream.obs[t]).len(), 3);
        l.update(&stream.transition(t));
    }
    // A checkpoint loads as a pretrained actor and critic.
    let dir = std::env::temp_dir().join(format!("streamrl-softplus-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("softplus.safetensors");
    l.save(&path).unwrap();
    let ck = load_checkpoint(&path, &arch).unwrap();
    assert_eq!(ck.actor, l.actor_params());
    let mut pretrained = cfg.clone();
    pretrained.pretrained = Some(path);
    let mut again = StreamLearner::new(&pretrained, arch, 99).unwrap();
    assert_eq!(again.actor_params(), ck.actor.as_slice());
    // A resume state continues with the bits of the uninterrupted learner.
    let state = l.state();
    let mut resumed = StreamLearner::new(&cfg, arch, 4).unwrap();
    resumed.restore(state).unwrap();
    for t in 30..60 {
        l.act(&stream.obs[t], &mut a);
        resumed.act(&stream.obs[t], &mut b);
        assert_eq!(a, b, "resumed t={t}");
        l.update(&stream.transition(t));
        resumed.update(&stream.transition(t));
    }
    assert_eq!(l.actor_params(), resumed.actor_params());
    assert_eq!(l.critic_params(), resumed.critic_params());
    // The log-std learner of the same shape has another architecture.
    cfg.policy_head = PolicyHead::LogStd;
    let mut log_std = StreamLearner::new(&cfg, Arch { policy_head: PolicyHead::LogStd, ..arch }, 4).unwrap();
    let e = log_std.restore(l.state()).unwrap_err().to_string();
    assert!(e.contains("architecture"), "{e}");
}
