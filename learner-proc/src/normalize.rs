//! Observation normalisation and reward scaling (docs/algorithms/stream-ac.md (S9), (S10), SDRL
//! `normalization_wrappers.py`). Both are off by default, as in the paper's runs.
//!
//! The SDRL versions are environment wrappers that see each observation once, when the env emits
//! it. Here the learner sees the stream through `act(s)` and `update(s, a, r, s')`, where an
//! observation usually appears twice (as `s'` of one transition and `s` of the next, and in `act`);
//! [`ObsNormalizer`] therefore folds an observation into the statistics only when it differs (in
//! bits) from the last two it saw, which reproduces the wrapper for a normal stream. (A state that
//! repeats bit for bit on consecutive steps is counted once instead of twice.)

use serde::{Deserialize, Serialize};

/// Welford running mean and sample variance, per dimension, in f64 (SDRL `SampleMeanStd`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleMeanStd {
    /// Running mean.
    pub mean: Vec<f64>,
    /// Sample variance (1 until two samples have been seen).
    pub var: Vec<f64>,
    /// Sum of squared deviations.
    pub p: Vec<f64>,
    /// Samples seen.
    pub count: u64,
}

impl SampleMeanStd {
    /// Initial state: mean 0, var 1, p 1, count 0.
    pub fn new(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], p: vec![1.0; dim], count: 0 }
    }

    /// Fold in one sample: the first sets `mean = x, p = 0`; then
    /// `n ← n+1; mean' = mean + (x−mean)/n; p += (x−mean)(x−mean'); var = p/(n−1)` (1 while n < 2).
    pub fn update(&mut self, x: &[f64]) {
        if self.count == 0 {
            self.mean.copy_from_slice(x);
            self.p.fill(0.0);
        }
        let n = self.count + 1;
        #[allow(clippy::needless_range_loop)]
        for i in 0..x.len() {
            let m = self.mean[i];
            let m2 = m + (x[i] - m) / n as f64;
            self.p[i] += (x[i] - m) * (x[i] - m2);
            self.mean[i] = m2;
            self.var[i] = if n < 2 { 1.0 } else { self.p[i] / (n - 1) as f64 };
        }
        self.count = n;
    }
}

/// `NormalizeObservation(eps = 1e-8)`: update the statistics with the new observation, then return
/// `(obs − mean)/sqrt(var + eps)`, no clipping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// Running statistics.
    pub stats: SampleMeanStd,
    /// ε.
    pub eps: f64,
    recent: Vec<(Vec<f32>, Vec<f32>)>,
    next: usize,
}

impl ObsNormalizer {
    /// A normaliser for `dim`-dimensional observations.
    pub fn new(dim: usize) -> Self {
        Self { stats: SampleMeanStd::new(dim), eps: 1e-8, recent: Vec::new(), next: 0 }
    }

    /// The normalised observation (statistics updated if `obs` is new, see the module docs).
    pub fn normalize(&mut self, obs: &[f32], out: &mut [f32]) {
        let bits = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        if let Some((_, n)) = self.recent.iter().find(|(raw, _)| raw.len() == obs.len() && bits(raw, obs)) {
            out.copy_from_slice(n);
            return;
        }
        let x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
        self.stats.update(&x);
        for i in 0..obs.len() {
            out[i] = ((x[i] - self.stats.mean[i]) / (self.stats.var[i] + self.eps).sqrt()) as f32;
        }
        let entry = (obs.to_vec(), out.to_vec());
        if self.recent.len() < 2 {
            self.recent.push(entry);
        } else {
            self.recent[self.next] = entry;
        }
        self.next = (self.next + 1) % 2;
    }
}

/// `ScaleReward(γ, eps = 1e-8)`: `trace ← trace·γ·(1 − done) + r`, statistics of the trace, and
/// `r / sqrt(var(trace) + eps)` (no mean subtracted). `done` is the current step's
/// terminated-or-truncated, so at an episode end the old trace is dropped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardScaler {
    /// Statistics of the discounted-return trace.
    pub stats: SampleMeanStd,
    /// The trace.
    pub trace: f64,
    /// γ.
    pub gamma: f64,
    /// ε.
    pub eps: f64,
}

impl RewardScaler {
    /// A scaler with discount `gamma`.
    pub fn new(gamma: f32) -> Self {
        Self { stats: SampleMeanStd::new(1), trace: 0.0, gamma: gamma as f64, eps: 1e-8 }
    }

    /// Scale one reward.
    pub fn scale(&mut self, reward: f32, done: bool) -> f32 {
        let term = if done { 1.0 } else { 0.0 };
        self.trace = self.trace * self.gamma * (1.0 - term) + reward as f64;
        self.stats.update(&[self.trace]);
        (reward as f64 / (self.stats.var[0] + self.eps).sqrt()) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_matches_two_pass() {
        let xs = [3.0, -1.0, 4.0, 1.5, 9.0, 2.6, -5.3];
        let mut s = SampleMeanStd::new(1);
        s.update(&[xs[0]]);
        assert_eq!((s.mean[0], s.var[0], s.count), (3.0, 1.0, 1));
        for &x in &xs[1..] {
            s.update(&[x]);
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        assert!((s.mean[0] - mean).abs() < 1e-12 && (s.var[0] - var).abs() < 1e-12);
    }

    #[test]
    fn repeated_observation_counted_once() {
        let mut n = ObsNormalizer::new(2);
        let mut out = [0.0; 2];
        n.normalize(&[1.0, 2.0], &mut out);
        n.normalize(&[1.0, 2.0], &mut out);
        assert_eq!(n.stats.count, 1);
        n.normalize(&[3.0, 2.0], &mut out);
        // mean [2, 2], sample var [2, 0]
        assert!((out[0] as f64 - 1.0 / (2.0f64 + 1e-8).sqrt()).abs() < 1e-6 && out[1] == 0.0, "{out:?}");
        n.normalize(&[1.0, 2.0], &mut out); // still among the last two: the value it got then
        assert_eq!(n.stats.count, 2);
        assert_eq!(out, [0.0, 0.0]);
    }

    #[test]
    fn reward_trace_resets_at_episode_end() {
        let mut r = RewardScaler::new(0.5);
        r.scale(1.0, false);
        r.scale(1.0, false);
        assert_eq!(r.trace, 1.5);
        r.scale(2.0, true);
        assert_eq!(r.trace, 2.0);
    }
}
