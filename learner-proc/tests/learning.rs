//! End-to-end learning on a task made for the test: a point mass in the plane moving to a random
//! goal. `obgd`, `adaptive-obgd` and `adaptive-obgd+ln` must reach a return that a random policy never
//! reaches; with the sign of the policy's δ flipped (a test of this test) the same budget must not get
//! there. (Flipping δ for the critic too makes the value diverge, and AdaptiveObGD's normalised steps
//! still extract a usable policy signal from that — not a clean negative control.)

mod support;

use common::config::Method;
use common::rng::{Role, StreamRng, rng_for};
use learner_proc::{StreamLearner, Transition};
use rand::RngExt;
use support::*;

const MAX_STEPS: u32 = 50;

/// Position p ∈ [−1.5, 1.5]², goal g ~ U(−1, 1)²; obs = (p, g − p); a clipped to [−1, 1]² moves
/// p by 0.1·a; reward 10·(progress towards g); terminates within 0.1 of g, truncates after 50 steps.
struct PointMass {
    p: [f32; 2],
    g: [f32; 2],
    t: u32,
    rng: StreamRng,
}

impl PointMass {
    fn new(seed: u64) -> Self {
        Self { p: [0.0; 2], g: [0.0; 2], t: 0, rng: rng_for(seed, Role::Sim, 3) }
    }
    fn obs(&self) -> [f32; 4] {
        [self.p[0], self.p[1], self.g[0] - self.p[0], self.g[1] - self.p[1]]
    }
    fn dist(&self) -> f32 {
        ((self.g[0] - self.p[0]).powi(2) + (self.g[1] - self.p[1]).powi(2)).sqrt()
    }
    fn reset(&mut self) -> [f32; 4] {
        for i in 0..2 {
            self.p[i] = self.rng.random_range(-1.0..1.0);
            self.g[i] = self.rng.random_range(-1.0..1.0);
        }
        self.t = 0;
        self.obs()
    }
    /// (obs, reward, terminated, truncated)
    fn step(&mut self, a: &[f32]) -> ([f32; 4], f32, bool, bool) {
        let before = self.dist();
        for (p, a) in self.p.iter_mut().zip(a) {
            *p = (*p + 0.1 * a.clamp(-1.0, 1.0)).clamp(-1.5, 1.5);
        }
        self.t += 1;
        let after = self.dist();
        (self.obs(), 10.0 * (before - after), after < 0.1, self.t >= MAX_STEPS)
    }
}

/// Mean return of the last `window` episodes after `steps` stream steps.
fn train(method: Method, steps: u64, flip_delta: bool) -> f64 {
    let (mut cfg, arch) = small(method, 4, 2, 64, 3, method.layer_norm());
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

/// The best 200-episode mean return of a uniformly random policy over 10,000 episodes.
fn random_policy_best() -> f64 {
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

const BUDGET: u64 = 150_000;

#[test]
fn stream_methods_learn_what_a_random_policy_never_reaches() {
    let random = random_policy_best();
    let threshold = random + 3.0;
    for m in [Method::ObGd, Method::AdaptiveObGd, Method::AdaptiveObGdLn] {
        let r = train(m, BUDGET, false);
        println!("{}: mean return {r:.2} (random policy best {random:.2}, threshold {threshold:.2})", m.name());
        assert!(r > threshold, "{}: {r:.2} ≤ {threshold:.2}", m.name());
    }
}

#[test]
fn flipped_delta_does_not_learn() {
    let random = random_policy_best();
    let threshold = random + 3.0;
    for m in [Method::ObGd, Method::AdaptiveObGd, Method::AdaptiveObGdLn] {
        let r = train(m, BUDGET, true);
        println!("{} with −δ: mean return {r:.2} (threshold {threshold:.2})", m.name());
        assert!(r < threshold, "{} learned with the sign of δ flipped: {r:.2}", m.name());
    }
}
