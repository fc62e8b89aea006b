//! Helpers shared by the task tests: random action streams, bit-level trajectory records and the
//! reproducibility check built on them, a training world driven to a stream step,
//! and a small dense solver for damped-least-squares inverse kinematics, enough for the scripted
//! policies (not part of the library: no task needs IK).

// Each test binary uses its own subset.
#![allow(dead_code)]

use nn::rng::{Role, StreamRng, rng_for};
use rand::RngExt;
use sim_proc::Env;

/// `n` actions uniform in [−1, 1] per entry.
pub fn random_actions<const N: usize>(rng: &mut StreamRng, n: usize) -> Vec<[f32; N]> {
    (0..n).map(|_| std::array::from_fn(|_| rng.random::<f32>() * 2.0 - 1.0)).collect()
}

/// Reset `env` from `rng`, play `actions` (resetting at episode ends) and record every observation and
/// reward bit by bit.
pub fn run<const N: usize>(env: &mut Env, rng: &mut StreamRng, actions: &[[f32; N]]) -> Vec<u32> {
    let mut bits = Vec::new();
    env.reset(rng);
    for a in actions {
        let o = env.step(a);
        bits.extend(env.obs().iter().map(|x| x.to_bits()));
        bits.push(o.reward.to_bits());
        if o.terminated || o.truncated {
            env.reset(rng);
            bits.extend(env.obs().iter().map(|x| x.to_bits()));
        }
    }
    bits
}

/// Same seed, same `steps` random actions: bit-identical trajectories from two fresh worlds, and again
/// from a world with a past (every reset restores the same physics state); another seed differs.
pub fn assert_reproducible<const N: usize>(make: impl Fn() -> Env, steps: usize) {
    let actions = random_actions::<N>(&mut rng_for(9, Role::Learner, 0), steps);
    let (mut a, mut b) = (make(), make());
    let run_a = run(&mut a, &mut rng_for(7, Role::Sim, 0), &actions);
    assert!(run_a == run(&mut b, &mut rng_for(7, Role::Sim, 0), &actions), "two fresh worlds diverged");
    assert!(run(&mut a, &mut rng_for(7, Role::Sim, 0), &actions) == run_a, "a reset world depends on its history");
    assert!(run(&mut b, &mut rng_for(8, Role::Sim, 0), &actions) != run_a, "another seed must draw other starts");
}

/// `env` as a training world at stream step `t`: steps 0..t driven by the hold policy with resets at
/// episode ends, each step's stream step set before it (as sim-proc drives transition `t`), then
/// `set_stream_step(t)`.
pub fn training_world(mut env: Env, t: u64) -> Env {
    let mut rng = rng_for(0, Role::Sim, 0);
    for s in 0..t {
        env.set_stream_step(s);
        if s == 0 {
            env.reset(&mut rng);
        }
        let a = env.hold_action();
        let o = env.step(&a);
        if o.terminated || o.truncated {
            env.reset(&mut rng);
        }
    }
    env.set_stream_step(t);
    env
}

/// Play `steps` wild actions (uniform in ±5, with NaN and ±∞ entries every ~90 steps) from
/// reset streams (11, Sim) / (12, Learner), resetting at episode ends, and assert that every reward and
/// observation stays finite, the world never blows up, and episodes that are not terminated last
/// exactly `episode_len` steps. Returns the number of episodes.
pub fn play_wild_actions<const N: usize>(env: &mut Env, steps: usize, episode_len: u32) -> usize {
    let mut rng = nn::rng::rng_for(11, nn::rng::Role::Sim, 0);
    let mut act = nn::rng::rng_for(12, nn::rng::Role::Learner, 0);
    env.reset(&mut rng);
    let (mut episodes, mut len) = (0, 0);
    for i in 0..steps {
        let mut a: [f32; N] = std::array::from_fn(|_| (act.random::<f32>() * 2.0 - 1.0) * 5.0);
        if i % 97 == 0 {
            a[i % N] = f32::NAN;
        }
        if i % 89 == 0 {
            a[(i + 3) % N] = if i % 2 == 0 { f32::INFINITY } else { f32::NEG_INFINITY };
        }
        let o = env.step(&a);
        len += 1;
        assert!(o.reward.is_finite() && env.obs().iter().all(|x| x.is_finite()), "step {i}: {o:?}");
        assert!(!o.fail, "step {i}: the world blew up");
        if o.terminated || o.truncated {
            assert!(o.terminated || len == episode_len, "truncated after {len} steps");
            episodes += 1;
            len = 0;
            env.reset(&mut rng);
        }
    }
    episodes
}

/// Solve `a · x = b` (n × n, row major) by Gaussian elimination with partial pivoting.
pub fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).expect("non-empty");
        a.swap(c, p);
        b.swap(c, p);
        let (upper, lower) = a.split_at_mut(c + 1);
        let pivot = &upper[c];
        for (r, row) in lower.iter_mut().enumerate() {
            let f = row[c] / pivot[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
            b[c + 1 + r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        x[r] = (b[r] - (r + 1..n).map(|k| a[r][k] * x[k]).sum::<f64>()) / a[r][r];
    }
    x
}

/// The damped-least-squares step Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e for a task error `e` (m rows) and the
/// Jacobian given by columns (one per joint, each of length m).
pub fn dls_step(columns: &[Vec<f64>], e: &[f64], lambda2: f64) -> Vec<f64> {
    let m = e.len();
    let a: Vec<Vec<f64>> = (0..m)
        .map(|r| {
            (0..m)
                .map(|c| columns.iter().map(|col| col[r] * col[c]).sum::<f64>() + if r == c { lambda2 } else { 0.0 })
                .collect()
        })
        .collect();
    let y = solve(a, e.to_vec());
    columns.iter().map(|col| col.iter().zip(&y).map(|(j, y)| j * y).sum()).collect()
}
