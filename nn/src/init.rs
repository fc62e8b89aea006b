//! Fresh network initialisation (docs/algorithms/stream-ac.md (S4), (S1)–(S3)): sparse init of every linear weight,
//! zero biases, LayerNorm gain 1 / shift 0, `actor_logstd` constant. The softplus head's σ layer
//! (S13) is a linear layer like the others: sparse weight, zero bias.

use rand::RngExt;

use super::arch::{Arch, Net, TensorRole};
use crate::rng::StreamRng;

/// Sparse init of one row-major `[fan_out, fan_in]` weight (SDRL `sparse_init.py`): fill everything
/// from `U(−1/√fan_in, 1/√fan_in)` in row-major order, then in every output row zero
/// `ceil(sparsity·fan_in)` distinct input columns chosen uniformly (partial Fisher–Yates).
pub fn sparse_init(w: &mut [f32], fan_out: usize, fan_in: usize, sparsity: f32, rng: &mut StreamRng) {
    assert_eq!(w.len(), fan_out * fan_in);
    let bound = (1.0 / fan_in as f64).sqrt() as f32;
    for v in w.iter_mut() {
        *v = uniform(rng, bound);
    }
    let zeros = ((sparsity as f64 * fan_in as f64).ceil() as usize).min(fan_in);
    let mut perm: Vec<usize> = (0..fan_in).collect();
    for row in w.chunks_exact_mut(fan_in) {
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        for i in 0..zeros {
            let j = rng.random_range(i..fan_in);
            perm.swap(i, j);
            row[perm[i]] = 0.0;
        }
    }
}

/// `U(−bound, bound)` as PyTorch's `uniform_` computes it: `−bound + 2·bound·u`, `u ∈ [0, 1)`.
pub fn uniform(rng: &mut StreamRng, bound: f32) -> f32 {
    let u: f32 = rng.random();
    -bound + 2.0 * bound * u
}

fn init(arch: &Arch, net: Net, sparsity: f32, log_std_init: f32, rng: &mut StreamRng) -> Vec<f32> {
    let tensors = match net {
        Net::Actor => arch.actor_tensors(),
        Net::Critic => arch.critic_tensors(),
    };
    let mut p = vec![0.0f32; tensors.iter().map(|t| t.len()).sum()];
    for t in &tensors {
        let s = &mut p[t.range()];
        match t.role {
            TensorRole::Weight { .. } | TensorRole::StdWeight => sparse_init(s, t.shape[0], t.shape[1], sparsity, rng),
            TensorRole::Bias { .. } | TensorRole::LnBias { .. } | TensorRole::StdBias => s.fill(0.0),
            TensorRole::LnWeight { .. } => s.fill(1.0),
            TensorRole::LogStd => s.fill(log_std_init),
        }
    }
    p
}

/// A fresh actor (MLP mean + `actor_logstd`, or + the σ layer) in [`Arch::actor_tensors`] layout;
/// weights are drawn in tensor order fc1, fc2, …, the mean's head, σ's from `rng` (the order in which
/// streaming-drl's `Actor` initialises its layers).
pub fn init_actor(arch: &Arch, sparsity: f32, log_std_init: f32, rng: &mut StreamRng) -> Vec<f32> {
    init(arch, Net::Actor, sparsity, log_std_init, rng)
}

/// A fresh critic in [`Arch::critic_tensors`] layout.
pub fn init_critic(arch: &Arch, sparsity: f32, rng: &mut StreamRng) -> Vec<f32> {
    init(arch, Net::Critic, sparsity, 0.0, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Role, rng_for};

    #[test]
    fn sparse_rows_and_bounds() {
        let arch = Arch::paper(35, 12, true);
        let mut rng = rng_for(3, Role::Init, 0);
        let p = init_actor(&arch, 0.9, -0.5, &mut rng);
        for t in arch.actor_tensors() {
            let s = &p[t.range()];
            match t.role {
                TensorRole::Weight { .. } | TensorRole::StdWeight => {
                    let fan_in = t.shape[1];
                    let bound = (1.0 / fan_in as f32).sqrt();
                    let zeros = (0.9f64 * fan_in as f64).ceil() as usize;
                    for row in s.chunks_exact(fan_in) {
                        // A drawn value is exactly 0 with probability ~2^-24 per entry: allow one.
                        let z = row.iter().filter(|v| **v == 0.0).count();
                        assert!(z == zeros || z == zeros + 1, "{}: {z} zeros, expected {zeros}", t.name);
                        assert!(row.iter().all(|v| v.abs() <= bound), "{}", t.name);
                    }
                }
                TensorRole::LnWeight { .. } => assert!(s.iter().all(|v| *v == 1.0)),
                TensorRole::LogStd => assert!(s.iter().all(|v| *v == -0.5)),
                _ => assert!(s.iter().all(|v| *v == 0.0), "{}", t.name),
            }
        }
        let again = init_actor(&arch, 0.9, -0.5, &mut rng_for(3, Role::Init, 0));
        assert_eq!(p, again);
    }

    #[test]
    fn the_softplus_heads_std_layer_is_sparse_like_the_mean_layer() {
        use crate::{Activation, LayerNorm, PolicyHead};
        let arch = Arch {
            activation: Activation::LeakyRelu,
            policy_head: PolicyHead::Softplus,
            ..Arch::mlp(18, 6, 128, 2, LayerNorm::Plain)
        };
        let p = init_actor(&arch, 0.9, -0.5, &mut rng_for(3, Role::Init, 0));
        let tensors = arch.actor_tensors();
        let [mean_w, std_w, mean_b, std_b] = &tensors[tensors.len() - 4..] else { unreachable!() };
        assert_eq!(std_w.role, TensorRole::StdWeight);
        for w in [mean_w, std_w] {
            let zeros = (0.9f64 * 128.0).ceil() as usize;
            for row in p[w.range()].chunks_exact(128) {
                let z = row.iter().filter(|v| **v == 0.0).count();
                assert!(z == zeros || z == zeros + 1, "{}: {z} zeros", w.name);
            }
        }
        assert_ne!(p[mean_w.range()], p[std_w.range()]);
        assert!(p[mean_b.range()].iter().chain(&p[std_b.range()]).all(|v| *v == 0.0));
    }
}
