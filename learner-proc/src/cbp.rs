//! Continual backpropagation on every hidden layer of a network (docs/algorithms/cbp.md).
//!
//! Per hidden layer `l` (incoming weights `W_l`, outgoing `W_{l+1}`):
//! * (C1) every forward pass of the learner's own network folds the post-tanh features into an EMA,
//!   `f ← η·f + (1−η)·h` ([`Cbp::observe`]), from 0 and without bias correction. Evaluation runs on
//!   a frozen copy in eval-proc and does not touch it;
//! * once per update, after the gradient and before the optimizer step ([`Cbp::replace`], output
//!   side first): every age grows by one, and `ρ·|{age > m}|` is added to an accumulator (C3); when
//!   it reaches 1, the `⌊acc⌋` mature units of smallest utility (C2) are re-initialised (C4):
//!   `W_l[i,:] ~ U(±(5/3)·√(3/fan_in))`, `b_l[i] = 0`, `W_{l+1}[:,i] = 0`, age 0. Traces and
//!   second moments are kept.
//!
//! The gradients applied after a replacement are those of the weights before it; the paper's code
//! replaces during backpropagation, so the layers below a replaced one see a one-update-newer
//! gradient there (docs/algorithms/cbp.md, "Order").

use common::config::CbpUtility;
use nn::init::uniform;
use nn::rng::StreamRng;
use nn::{Activations, Layout};
use serde::{Deserialize, Serialize};

/// CBP hyper-parameters (docs/algorithms/cbp.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CbpParams {
    /// Which units count as least useful.
    pub utility: CbpUtility,
    /// ρ: replacements per mature unit per update.
    pub replacement_rate: f32,
    /// m: a unit is mature when its age exceeds this.
    pub maturity: u32,
    /// η: EMA decay of the features.
    pub decay: f32,
}

/// State of one hidden layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CbpLayer {
    /// Updates since each unit was (re)initialised.
    pub ages: Vec<u64>,
    /// EMA of each unit's post-tanh output.
    pub features: Vec<f32>,
    /// Utility computed at the last replacement decision.
    pub util: Vec<f32>,
    /// Fractional replacements carried over (f64; f32 in the paper's code: only the rounding differs).
    pub accumulated: f64,
}

/// One replaced unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Replacement {
    /// Hidden layer (0-based).
    pub layer: usize,
    /// Unit index within the layer.
    pub unit: usize,
    /// The unit's age when it was replaced (always > maturity).
    pub age: u64,
}

/// CBP state of one network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cbp {
    /// Hyper-parameters.
    pub params: CbpParams,
    /// Per hidden layer, input side first.
    pub layers: Vec<CbpLayer>,
    /// Stream for the new units' weights.
    pub rng: StreamRng,
}

/// `calculate_gain('tanh')`.
const TANH_GAIN: f64 = 5.0 / 3.0;

impl Cbp {
    /// Fresh state (ages, features, accumulator zero) for the hidden layers of `layout`.
    pub fn new(params: CbpParams, layout: &Layout, rng: StreamRng) -> Self {
        let width = layout.arch.hidden;
        let layers = (0..layout.hidden_layers())
            .map(|_| CbpLayer {
                ages: vec![0; width],
                features: vec![0.0; width],
                util: vec![0.0; width],
                accumulated: 0.0,
            })
            .collect();
        Self { params, layers, rng }
    }

    /// Fold one forward pass's hidden features into the EMA (`features` start at 0, so the first call
    /// gives `(1−η)·h` exactly as SEED's first-call branch does).
    pub fn observe(&mut self, acts: &Activations) {
        let eta = self.params.decay;
        let one_minus = (1.0 - eta as f64) as f32;
        for (l, layer) in self.layers.iter_mut().enumerate() {
            for (f, &h) in layer.features.iter_mut().zip(acts.h(l)) {
                *f = *f * eta + one_minus * h;
            }
        }
    }

    /// The per-update test-and-replace, output side first; modifies `params` in place and appends the
    /// replaced units to `out`. Returns how many were replaced.
    pub fn replace(&mut self, layout: &Layout, params: &mut [f32], out: &mut Vec<Replacement>) -> u32 {
        let mut count = 0;
        let (rho, maturity) = (self.params.replacement_rate as f64, self.params.maturity as u64);
        for l in (0..self.layers.len()).rev() {
            let layer = &mut self.layers[l];
            for a in layer.ages.iter_mut() {
                *a += 1;
            }
            let eligible: Vec<usize> = (0..layer.ages.len()).filter(|&i| layer.ages[i] > maturity).collect();
            if eligible.is_empty() {
                continue;
            }
            layer.accumulated += rho * eligible.len() as f64;
            if layer.accumulated < 1.0 {
                continue;
            }
            let n = layer.accumulated as usize;
            layer.accumulated -= n as f64;
            let n = n.min(eligible.len());

            let (inl, outl) = (&layout.layers[l], &layout.layers[l + 1]);
            // (C2) u_i = mean_k |W_out[k, i]| [· (1 − f_i²)]   (a mean, not the paper's sum: same ranking)
            let w_out = &params[outl.weight.clone()];
            let mut mag = vec![0.0f32; outl.fan_in];
            for row in w_out.chunks_exact(outl.fan_in) {
                for (m, w) in mag.iter_mut().zip(row) {
                    *m += w.abs();
                }
            }
            for ((u, &f), &m) in layer.util.iter_mut().zip(&layer.features).zip(&mag) {
                *u = m / outl.fan_out as f32;
                if self.params.utility == CbpUtility::ActivityWeighted {
                    *u *= 1.0 - f * f;
                }
            }
            // torch.topk(−util[eligible], n): the n smallest utilities, smallest first (ties by index).
            let mut order = eligible;
            order.sort_by(|&a, &b| layer.util[a].total_cmp(&layer.util[b]).then(a.cmp(&b)));
            let bound = (TANH_GAIN * (3.0 / inl.fan_in as f64).sqrt()) as f32;
            for &unit in &order[..n] {
                let row = inl.weight.start + unit * inl.fan_in;
                for w in &mut params[row..row + inl.fan_in] {
                    *w = uniform(&mut self.rng, bound);
                }
                params[inl.bias.start + unit] = 0.0;
                for k in 0..outl.fan_out {
                    params[outl.weight.start + k * outl.fan_in + unit] = 0.0;
                }
                out.push(Replacement { layer: l, unit, age: layer.ages[unit] });
                layer.ages[unit] = 0;
                count += 1;
            }
        }
        count
    }
}
