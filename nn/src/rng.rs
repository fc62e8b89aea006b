//! Seeded random streams. Every random draw of a run comes from a stream derived from
//! (run seed, [`Role`], index), so the same config and seed give the same numbers whether the roles run
//! in one process or in three, and adding draws to one role never shifts another's.

use rand::SeedableRng;

/// The generator used everywhere (PCG-64 MCG: fast, small, serde-serialisable state).
pub type StreamRng = rand_pcg::Pcg64Mcg;

/// Who draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum Role {
    /// Training world: resets, goals.
    Sim = 1,
    /// Learner: action sampling.
    Learner = 2,
    /// Fresh network initialisation.
    Init = 3,
    /// Evaluation worlds and their action noise; `index` = evaluation number or 0 for "every
    /// evaluation alike" (the paper re-seeds every evaluation identically, docs/experiment.md, "Evaluation").
    Eval = 4,
    /// Continual backprop's re-initialisation of units.
    Cbp = 5,
    /// Batch-PPO worlds and minibatch shuffles.
    Ppo = 6,
}

/// SplitMix64 finaliser: a bijective mix so nearby seeds give unrelated streams.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 64-bit seed for (seed, role, index), e.g. to seed an episode of a world.
pub fn derive_seed(seed: u64, role: Role, index: u64) -> u64 {
    mix64(mix64(seed ^ mix64(role as u64)) ^ index)
}

/// The stream for (seed, role, index).
pub fn rng_for(seed: u64, role: Role, index: u64) -> StreamRng {
    let hi = derive_seed(seed, role, index);
    let lo = mix64(hi ^ 0xD1B5_4A32_D192_ED03);
    // MCG state must be odd; `new` takes care of that.
    StreamRng::new(((hi as u128) << 64) | lo as u128)
}

/// One standard-normal draw by the Box–Muller transform of two uniforms from `rng`, computed in f64
/// with the `libm` crate's `log` and `cos` (never the system's, whose bits depend on the host's CPU:
/// docs/determinism.md); always finite.
pub fn standard_normal(rng: &mut StreamRng) -> f32 {
    use rand::RngExt;
    // u1 ∈ (0, 1] so the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)) as f32
}

/// A stream seeded from a plain u64 (for code that receives a derived seed).
pub fn rng_from_seed(seed: u64) -> StreamRng {
    StreamRng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = rng_for(7, Role::Sim, 0);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = rng_for(7, Role::Sim, 0);
                move |_| r.next_u64()
            })
            .collect();
        assert_eq!(a, b);
        let mut c = rng_for(7, Role::Learner, 0);
        let mut d = rng_for(8, Role::Sim, 0);
        assert_ne!(a[0], c.next_u64());
        assert_ne!(a[0], d.next_u64());
    }
}
