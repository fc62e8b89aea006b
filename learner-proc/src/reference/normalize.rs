//! Observation normalisation (docs/algorithms/stream-ac.md (S9)) and reward scaling (S10), both off
//! by default.

// Index loops read like the equations they implement.
#![allow(clippy::needless_range_loop)]

/// (S9), (S10) Welford statistics: mean 0 and variance 1 until two samples, the sample variance after.
#[derive(Debug, Clone)]
pub struct Welford {
    /// Running mean.
    pub mean: Vec<f64>,
    /// Variance.
    pub var: Vec<f64>,
    /// Sum of squared deviations.
    pub p: Vec<f64>,
    /// Samples seen.
    pub count: u64,
}

/// (S9), (S10) Fold one sample into the statistics.
pub fn welford_update(s: &mut Welford, x: &[f64]) {
    if s.count == 0 {
        s.mean.copy_from_slice(x);
        s.p.fill(0.0);
    }
    let n = s.count + 1;
    for i in 0..x.len() {
        let old = s.mean[i];
        s.mean[i] = old + (x[i] - old) / n as f64;
        s.p[i] += (x[i] - old) * (x[i] - s.mean[i]);
        s.var[i] = if n < 2 { 1.0 } else { s.p[i] / (n - 1) as f64 };
    }
    s.count = n;
}

/// (S9) The observation normaliser: statistics, and the last two observations folded in with what
/// they were normalised to.
#[derive(Debug, Clone)]
pub struct ObsNormaliser {
    /// Statistics.
    pub stats: Welford,
    /// The last two raw observations folded in and their normalised values, oldest first.
    pub recent: Vec<(Vec<f32>, Vec<f64>)>,
}

/// (S9) `(x − mean)/√(var + 10⁻⁸)`, unclipped, with `obs` folded into the statistics first — unless
/// it has the bits of one of the last two observations folded in (the learner sees an observation up
/// to three times), which keeps the value it got then.
pub fn normalise_observation(norm: &mut ObsNormaliser, obs: &[f32]) -> Vec<f64> {
    let same = |a: &[f32]| a.len() == obs.len() && a.iter().zip(obs).all(|(x, y)| x.to_bits() == y.to_bits());
    if let Some((_, n)) = norm.recent.iter().find(|(raw, _)| same(raw)) {
        return n.clone();
    }
    let x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
    welford_update(&mut norm.stats, &x);
    let s = &norm.stats;
    let out: Vec<f64> = (0..x.len()).map(|i| (x[i] - s.mean[i]) / (s.var[i] + 1e-8).sqrt()).collect();
    if norm.recent.len() == 2 {
        norm.recent.remove(0);
    }
    norm.recent.push((obs.to_vec(), out.clone()));
    out
}

/// (S10) The reward scaler: statistics of the discounted return `u`, and `u`.
#[derive(Debug, Clone)]
pub struct RewardScaler {
    /// Statistics of `u`.
    pub stats: Welford,
    /// `u`.
    pub u: f64,
}

/// (S10) `u ← u·γ·(1 − done) + r`, its statistics updated, and `r/√(var(u) + 10⁻⁸)`.
pub fn scale_reward(s: &mut RewardScaler, r: f64, done: bool, gamma: f64) -> f64 {
    s.u = s.u * gamma * if done { 0.0 } else { 1.0 } + r;
    welford_update(&mut s.stats, &[s.u]);
    r / (s.stats.var[0] + 1e-8).sqrt()
}
