//! Continual backprop (docs/algorithms/cbp.md (C1)–(C5)).

// Index loops read like the equations they implement.
#![allow(clippy::needless_range_loop)]

use common::config::CbpUtility;
use nn::rng::StreamRng;
use rand::RngExt;

use super::network::{LayerIndex, NetIndex, Pass};

/// CBP's state of one hidden layer: every unit's age and feature average.
#[derive(Debug, Clone)]
pub struct CbpLayer {
    /// `a_i`.
    pub ages: Vec<u64>,
    /// `f̄_i`.
    pub features: Vec<f64>,
    /// The fractional replacements carried over (C3).
    pub accumulated: f64,
}

/// CBP's state and settings of one network.
#[derive(Debug, Clone)]
pub struct CbpState {
    /// Per hidden layer, input side first.
    pub layers: Vec<CbpLayer>,
    /// Stream of the new units' weights (the fast learner's: `Role::Cbp`, 0 actor, 1 critic).
    pub rng: StreamRng,
    /// ρ.
    pub rho: f64,
    /// m.
    pub maturity: u64,
    /// η.
    pub eta: f64,
    /// (C2)'s choice.
    pub utility: CbpUtility,
}

/// (C1) `f̄_i ← η·f̄_i + (1 − η)·h_i` for every hidden layer of one forward pass.
pub fn update_feature_average(cbp: &mut CbpState, pass: &Pass) {
    for (layer, h) in cbp.layers.iter_mut().zip(&pass.h) {
        for (f, h) in layer.features.iter_mut().zip(h) {
            *f = cbp.eta * *f + (1.0 - cbp.eta) * h;
        }
    }
}

/// (C2) `u_i = mean_k |W_{l+1}[k, i]|`, times `(1 − f̄_i²)` for `activity-weighted`.
pub fn utility(p: &[f64], next: &LayerIndex, unit: usize, feature: f64, kind: CbpUtility) -> f64 {
    let mean =
        (0..next.fan_out).map(|k| p[next.weight + k * next.fan_in + unit].abs()).sum::<f64>() / next.fan_out as f64;
    match kind {
        CbpUtility::OutgoingWeights => mean,
        CbpUtility::ActivityWeighted => mean * (1.0 - feature * feature),
    }
}

/// (C3) Every age grows by one; `ρ·(mature units)` joins the accumulator; returns the mature units
/// and how many of them to replace now (`⌊acc⌋` once it reaches 1, the fraction kept).
pub fn units_to_replace(layer: &mut CbpLayer, rho: f64, maturity: u64) -> (Vec<usize>, usize) {
    layer.ages.iter_mut().for_each(|a| *a += 1);
    let mature: Vec<usize> = (0..layer.ages.len()).filter(|&i| layer.ages[i] > maturity).collect();
    if mature.is_empty() {
        return (mature, 0);
    }
    layer.accumulated += rho * mature.len() as f64;
    if layer.accumulated < 1.0 {
        return (mature, 0);
    }
    let n = layer.accumulated.floor();
    layer.accumulated -= n;
    let n = (n as usize).min(mature.len());
    (mature, n)
}

/// (C4) Re-initialise unit `i`: `W_l[i, :] ~ U(±g·√(3/fan_in))` with `g = 5/3`, `b_l[i] = 0`,
/// `W_{l+1}[:, i] = 0`.
pub fn reinitialise_unit(p: &mut [f64], layer: &LayerIndex, next: &LayerIndex, unit: usize, rng: &mut StreamRng) {
    let bound = 5.0 / 3.0 * (3.0 / layer.fan_in as f64).sqrt();
    for j in 0..layer.fan_in {
        let u: f32 = rng.random(); // U[0, 1), drawn as the fast learner draws it
        p[layer.weight + unit * layer.fan_in + j] = -bound + 2.0 * bound * u as f64;
    }
    p[layer.bias + unit] = 0.0;
    for k in 0..next.fan_out {
        p[next.weight + k * next.fan_in + unit] = 0.0;
    }
}

/// (C3)–(C5) One update's test-and-replace over the hidden layers, output side first; the mature
/// units of smallest utility go, ties to the lower index, and their age restarts at 0. Returns the
/// replaced `(layer, unit)`s.
pub fn cbp_replace(net: &NetIndex, p: &mut [f64], cbp: &mut CbpState) -> Vec<(usize, usize)> {
    let mut replaced = Vec::new();
    for l in (0..cbp.layers.len()).rev() {
        let (mature, n) = units_to_replace(&mut cbp.layers[l], cbp.rho, cbp.maturity);
        if n == 0 {
            continue;
        }
        let (layer, next) = (&net.layers[l], &net.layers[l + 1]);
        let features = &cbp.layers[l].features;
        let u: Vec<f64> = (0..layer.fan_out).map(|i| utility(p, next, i, features[i], cbp.utility)).collect();
        let mut order = mature;
        order.sort_by(|&a, &b| u[a].total_cmp(&u[b]).then(a.cmp(&b)));
        for &unit in &order[..n] {
            reinitialise_unit(p, layer, next, unit, &mut cbp.rng);
            cbp.layers[l].ages[unit] = 0;
            replaced.push((l, unit));
        }
    }
    replaced
}
