//! End-to-end learning on a task made for the test: a point mass in the plane moving to a random
//! goal. `obgd`, `adaptive-obgd` and `adaptive-obgd+ln`, and `obgd` on the streaming-drl network with
//! its softplus policy head (docs/algorithms/stream-ac.md (S11)–(S13)), must reach a return that a
//! random policy never reaches; with the sign of the policy's δ flipped (a test of this test) the same
//! budget must not get there. (Flipping δ for the critic too makes the value diverge, and AdaptiveObGD's normalised steps
//! still extract a usable policy signal from that — not a clean negative control.)

mod support;

use common::config::Method;
use learner_proc::{StreamLearner, Transition};
use nn::{Activation, Arch, LayerNorm, PolicyHead};
use support::*;

/// What is trained: a method on the paper's network, or `obgd` on the streaming-drl one.
#[derive(Clone, Copy, Debug)]
enum Learner {
    Paper(Method),
    /// Leaky ReLU, LayerNorm without gain and shift, σ from a softplus head.
    StreamingDrl,
}

const LEARNERS: [Learner; 4] = [
    Learner::Paper(Method::ObGd),
    Learner::Paper(Method::AdaptiveObGd),
    Learner::Paper(Method::AdaptiveObGdLn),
    Learner::StreamingDrl,
];

/// Mean return of the last `window` episodes after `steps` stream steps.
fn train(learner: Learner, steps: u64, flip_delta: bool) -> f64 {
    let method = match learner {
        Learner::Paper(m) => m,
        Learner::StreamingDrl => Method::ObGd,
    };
    let (mut cfg, mut arch) = small(method, 4, 2, 64, 3, method.layer_norm());
    if let Learner::StreamingDrl = learner {
        (cfg.activation, cfg.layer_norm, cfg.policy_head) =
            (Activation::LeakyRelu, Some(LayerNorm::Plain), PolicyHead::Softplus);
        arch = Arch { activation: cfg.activation, layer_norm: LayerNorm::Plain, policy_head: cfg.policy_head, ..arch };
    }
    cfg.threads = 1;
    let mut l = StreamLearner::new(&cfg, arch, 1).unwrap();
    if flip_delta {
        l.negate_delta_for_testing();
    }
    let mut env = PointMass::new(2);
    let mut s = env.reset();
    let mut a = [0.0f32; 2];
    let (mut ep_return, mut returns) = (0.0f64, Vec::new());
    for _ in 0..steps {
        l.act(&s, &mut a);
        let (s2, r, terminated, truncated) = env.step(&a);
        let info = l.update(&Transition { obs: &s, action: &a, reward: r, next_obs: &s2, terminated, truncated });
        assert!(info.delta.is_finite());
        ep_return += r as f64;
        s = s2;
        if terminated || truncated {
            returns.push(ep_return);
            ep_return = 0.0;
            s = env.reset();
        }
    }
    let window = 200.min(returns.len());
    returns[returns.len() - window..].iter().sum::<f64>() / window as f64
}

const BUDGET: u64 = 150_000;

#[test]
fn stream_methods_learn_what_a_random_policy_never_reaches() {
    let random = random_policy_best();
    let threshold = random + 3.0;
    for l in LEARNERS {
        let r = train(l, BUDGET, false);
        println!("{l:?}: mean return {r:.2} (random policy best {random:.2}, threshold {threshold:.2})");
        assert!(r > threshold, "{l:?}: {r:.2} ≤ {threshold:.2}");
    }
}

#[test]
fn flipped_delta_does_not_learn() {
    let random = random_policy_best();
    let threshold = random + 3.0;
    for l in LEARNERS {
        let r = train(l, BUDGET, true);
        println!("{l:?} with −δ: mean return {r:.2} (threshold {threshold:.2})");
        assert!(r < threshold, "{l:?} learned with the sign of δ flipped: {r:.2}");
    }
}
