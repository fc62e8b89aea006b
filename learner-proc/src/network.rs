//! One network of the actor-critic pair as the learner holds it: flat parameters, optimizer state,
//! the deferred step, and a two-entry cache of forward passes.
//!
//! **Deferred step.** An optimizer step `θ ← θ + c·z` (or Adam's) is not applied when it is computed
//! but recorded as [`Pending`] and folded into the next forward pass, row by row, right before the
//! row is read (pass A). Every reader of the weights — [`Network::flush`], the forward pass —
//! applies it first with the same element-wise arithmetic, so the weights are the same bits whenever
//! they are looked at.
//!
//! **Forward cache.** A forward pass is a pure function of (weights, input); its activations are
//! kept in one of two slots keyed by the input's bits and the weights' version, which changes with
//! every step. `update` reuses `act`'s forward pass only when it is for the same input under the
//! same weights, so it is exact in any call order.

use nn::kernels::{NoApply, activation_backward, layer_norm_backward, layer_norm_plain_backward};
use nn::mlp::forward_k;
use nn::{Activations, Gaussian, Isa, Layout};
use serde::{Deserialize, Serialize};

use crate::cbp::Cbp;
use crate::update_kernels::{
    AdamCoeffs, AdamRows, AdaptiveCoeffs, AdaptiveRows, ObGdRows, apply_adam_vec, apply_adaptive, apply_obgd,
    apply_rows, backprop_rows, trace_rows_adaptive, trace_rows_obgd, trace_vec_adaptive, trace_vec_obgd,
};

/// A step computed but not yet applied to the weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Pending {
    /// Nothing pending.
    None,
    /// ObGD: `θ ← θ + c·z`, then `z ← 0` if `reset` (docs/algorithms/obgd.md (O1)–(O5)).
    ObGd {
        /// `α_eff·δ`.
        c: f32,
        /// Episode ended: clear the trace after the update.
        reset: bool,
    },
    /// AdaptiveObGD: `θ ← θ + c·z/√(v·inv_bias_correction + ε)`, then `z ← 0` if `reset` (docs/algorithms/obgd.md (O6)–(O10)).
    Adaptive {
        /// `α_eff·δ`.
        c: f32,
        /// `1/(1 − β2^t)` of the step.
        inv_bias_correction: f32,
        /// ε.
        eps: f32,
        /// Episode ended.
        reset: bool,
    },
    /// Adam with the gradient held in [`AdamGrad`] (docs/algorithms/adam.md).
    Adam(AdamCoeffs),
}

/// The last Adam gradient in factored form: per weight `Σ_k u_k x_kᵀ`, per vector tensor explicit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamGrad {
    /// Rank-1 terms per weight (1, or 2 for the residual critic).
    pub terms: usize,
    /// Output-side factors, per layer `2 × fan_out` (term-major).
    pub u: Vec<f32>,
    /// Input-side factors, per layer `2 × fan_in`.
    pub x: Vec<f32>,
    /// Gradient of every vector tensor (biases, LayerNorm, log-std) at its place in the flat layout;
    /// weight ranges unused. The log-std part is what accumulates when it is never zeroed (as coded).
    pub vec_grad: Vec<f32>,
}

/// Everything a network carries between steps (serialisable for resume).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetState {
    /// Parameters, layout [`nn::Arch::actor_tensors`] / `critic_tensors` (the pending step not applied).
    pub params: Vec<f32>,
    /// Eligibility trace `z` in ascent form (ObGD family; empty for Adam).
    pub trace: Vec<f32>,
    /// AdaptiveObGD's / Adam's second moment `v` (empty for ObGD).
    pub second_moment: Vec<f32>,
    /// Adam's first moment `m` (empty otherwise).
    pub first_moment: Vec<f32>,
    /// The step not yet folded into `params`.
    pub pending: Pending,
    /// Adam's factored gradient (Adam only).
    pub adam_grad: Option<AdamGrad>,
    /// Continual backprop state (`adaptive-obgd+cbp` only).
    pub cbp: Option<Cbp>,
    /// Changes whenever the (logical) weights change; keys the forward cache.
    pub version: u64,
}

/// Which optimizer state to allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateKind {
    /// Trace only.
    ObGd,
    /// Trace and second moment.
    AdaptiveObGd,
    /// First and second moment, factored gradient.
    Adam,
}

/// The trace rule of a pass B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TraceRule {
    /// ObGD: `z ← γλ z + g`, norm `Σ|z|`.
    ObGd {
        /// γλ.
        trace_decay: f32,
    },
    /// AdaptiveObGD, norm `Σ|z/√(v̂+ε)|`.
    Adaptive(AdaptiveCoeffs),
}

#[derive(Debug, Clone)]
struct Slot {
    acts: Activations,
    version: u64,
    valid: bool,
    used: u64,
}

/// A network with its optimizer state and scratch buffers.
#[derive(Debug, Clone)]
pub struct Network {
    /// Serialisable state.
    pub state: NetState,
    layout: Layout,
    vectors: Vec<core::ops::Range<usize>>,
    isa: Isa,
    slots: [Slot; 2],
    clock: u64,
    ga: [Vec<f32>; 2],
    gh: [Vec<f32>; 2],
    gy: Vec<f32>,
    tmp: Vec<f32>,
}

pub(crate) fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl Network {
    /// Wrap `params` (layout `layout`) with zeroed optimizer state of `kind`.
    pub fn new(layout: Layout, isa: Isa, params: Vec<f32>, kind: StateKind, cbp: Option<Cbp>) -> Self {
        assert_eq!(params.len(), layout.len, "parameter vector length");
        let n = params.len();
        let zeros = |on: bool| if on { vec![0.0f32; n] } else { Vec::new() };
        let adam = kind == StateKind::Adam;
        let adam_grad = adam.then(|| {
            let fo: usize = layout.layers.iter().map(|l| l.fan_out).sum();
            let fi: usize = layout.layers.iter().map(|l| l.fan_in).sum();
            AdamGrad { terms: 1, u: vec![0.0; 2 * fo], x: vec![0.0; 2 * fi], vec_grad: vec![0.0; n] }
        });
        let state = NetState {
            params,
            trace: zeros(!adam),
            second_moment: zeros(kind != StateKind::ObGd),
            first_moment: zeros(adam),
            pending: Pending::None,
            adam_grad,
            cbp,
            version: 0,
        };
        let width = layout.arch.hidden.max(layout.arch.obs_dim).max(layout.out_dim());
        let slot = Slot { acts: Activations::new(&layout), version: 0, valid: false, used: 0 };
        Self {
            state,
            vectors: layout.vector_ranges(),
            layout,
            isa,
            slots: [slot.clone(), slot],
            clock: 0,
            ga: [vec![0.0; width], vec![0.0; width]],
            gh: [vec![0.0; width], vec![0.0; width]],
            gy: vec![0.0; width],
            tmp: vec![0.0; width],
        }
    }

    /// Continue from a saved state (a resume checkpoint of a network of this layout and optimizer
    /// kind); the forward cache is dropped. `Err` says which vector does not fit.
    pub fn set_state(&mut self, state: NetState) -> Result<(), String> {
        let lens = |s: &NetState| {
            let g = s.adam_grad.as_ref().map(|g| (g.u.len(), g.x.len(), g.vec_grad.len()));
            (s.params.len(), s.trace.len(), s.second_moment.len(), s.first_moment.len(), g, s.cbp.is_some())
        };
        let (got, expected) = (lens(&state), lens(&self.state));
        if got != expected {
            return Err(format!(
                "saved (params, trace, second moment, first moment, adam gradient factors, cbp) sizes {got:?}, this network has {expected:?}"
            ));
        }
        self.state = state;
        for slot in &mut self.slots {
            slot.valid = false;
        }
        Ok(())
    }

    /// The parameter layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Activations of a forward slot.
    pub fn acts(&self, slot: usize) -> &Activations {
        &self.slots[slot].acts
    }

    pub(crate) fn find(&self, input: &[f32]) -> Option<usize> {
        (0..2).find(|&s| {
            let slot = &self.slots[s];
            slot.valid && slot.version == self.state.version && same_bits(&slot.acts.input, input)
        })
    }

    /// Forward passes for `inputs` under the current weights, reusing cached ones; returns their slots.
    /// Missing inputs are computed together in one sweep over the weights (which applies the pending
    /// step first).
    pub fn forward<const K: usize>(&mut self, inputs: [&[f32]; K]) -> [usize; K] {
        const { assert!(K == 1 || K == 2) };
        let mut slots = [usize::MAX; K];
        for k in 0..K {
            if let Some(s) = self.find(inputs[k]) {
                slots[k] = s;
            }
        }
        let missing: Vec<usize> = (0..K).filter(|&k| slots[k] == usize::MAX).collect();
        let two_distinct = missing.len() == 2 && !same_bits(inputs[0], inputs[1]);
        if two_distinct {
            self.run_forward::<2>([inputs[0], inputs[1]], [0, 1]);
            slots = core::array::from_fn(|k| k);
        } else if let Some(&k) = missing.first() {
            // Keep the slot another requested input lives in; otherwise take the least recently used.
            let taken: Vec<usize> = slots.iter().copied().filter(|&s| s != usize::MAX).collect();
            let s = (0..2)
                .filter(|s| !taken.contains(s))
                .min_by_key(|&s| {
                    (self.slots[s].valid && self.slots[s].version == self.state.version, self.slots[s].used)
                })
                .expect("a free slot");
            self.run_forward::<1>([inputs[k]], [s]);
            for m in &missing {
                slots[*m] = s;
            }
        }
        for &s in &slots {
            self.clock += 1;
            self.slots[s].used = self.clock;
        }
        slots
    }

    fn run_forward<const K: usize>(&mut self, inputs: [&[f32]; K], targets: [usize; K]) {
        self.apply_pending_vectors();
        let Self { state, layout, isa, slots, .. } = self;
        let acts: [&mut Activations; K] = slots.get_disjoint_mut(targets).expect("distinct slots").map(|s| &mut s.acts);
        let NetState { params, trace, second_moment, first_moment, pending, adam_grad, .. } = state;
        match *pending {
            Pending::None => forward_k(*isa, layout, params, inputs, acts, core::iter::repeat_with(|| NoApply)),
            Pending::ObGd { c, reset } => {
                let fan_in: Vec<usize> = layout.layers.iter().map(|l| l.fan_in).collect();
                let rows =
                    layout.weight_slices_mut(trace).into_iter().zip(fan_in).map(|(z, n)| ObGdRows { z, n, c, reset });
                forward_k(*isa, layout, params, inputs, acts, rows);
            }
            Pending::Adaptive { c, inv_bias_correction, eps, reset } => {
                let fan_in: Vec<usize> = layout.layers.iter().map(|l| l.fan_in).collect();
                let vs = weight_slices(layout, second_moment);
                let rows = layout
                    .weight_slices_mut(trace)
                    .into_iter()
                    .zip(vs)
                    .zip(fan_in)
                    .map(|((z, v), n)| AdaptiveRows { z, v, n, c, inv_bias_correction, eps, reset });
                forward_k(*isa, layout, params, inputs, acts, rows);
            }
            Pending::Adam(p) => {
                let grad = adam_grad.as_ref().expect("Adam state");
                let rows = adam_rows(layout, first_moment, second_moment, grad, p);
                forward_k(*isa, layout, params, inputs, acts, rows);
            }
        }
        state.pending = Pending::None;
        for &s in &targets {
            self.slots[s].version = self.state.version;
            self.slots[s].valid = true;
        }
    }

    /// Apply the pending step to the vector tensors (biases, LayerNorm, log-std); the weights follow
    /// in the forward pass or [`Self::flush`].
    fn apply_pending_vectors(&mut self) {
        let isa = self.isa;
        let NetState { params, trace, second_moment, first_moment, pending, adam_grad, .. } = &mut self.state;
        for r in &self.vectors {
            let r = r.clone();
            match *pending {
                Pending::None => return,
                Pending::ObGd { c, reset } => apply_obgd(isa, &mut params[r.clone()], &mut trace[r], c, reset),
                Pending::Adaptive { c, inv_bias_correction, eps, reset } => apply_adaptive(
                    isa,
                    &mut params[r.clone()],
                    &mut trace[r.clone()],
                    &second_moment[r],
                    c,
                    inv_bias_correction,
                    eps,
                    reset,
                ),
                Pending::Adam(p) => {
                    let g = &adam_grad.as_ref().expect("Adam state").vec_grad[r.clone()];
                    apply_adam_vec(
                        isa,
                        &mut params[r.clone()],
                        &mut first_moment[r.clone()],
                        &mut second_moment[r],
                        g,
                        p,
                    )
                }
            }
        }
    }

    /// Apply the pending step to all parameters now (bit-identical to applying it in a forward pass).
    pub fn flush(&mut self) {
        if self.state.pending == Pending::None {
            return;
        }
        self.apply_pending_vectors();
        let Self { state, layout, isa, .. } = self;
        let NetState { params, trace, second_moment, first_moment, pending, adam_grad, .. } = state;
        let ws = layout.weight_slices_mut(params);
        let rows: Vec<usize> = layout.layers.iter().map(|l| l.fan_out).collect();
        match *pending {
            Pending::None => {}
            Pending::ObGd { c, reset } => {
                for ((w, z), r) in ws.into_iter().zip(layout.weight_slices_mut(trace)).zip(rows) {
                    let n = w.len() / r;
                    apply_rows(*isa, w, r, &mut ObGdRows { z, n, c, reset });
                }
            }
            Pending::Adaptive { c, inv_bias_correction, eps, reset } => {
                let vs = weight_slices(layout, second_moment);
                for (((w, z), v), r) in ws.into_iter().zip(layout.weight_slices_mut(trace)).zip(vs).zip(rows) {
                    let n = w.len() / r;
                    apply_rows(*isa, w, r, &mut AdaptiveRows { z, v, n, c, inv_bias_correction, eps, reset });
                }
            }
            Pending::Adam(p) => {
                let grad = adam_grad.as_ref().expect("Adam state");
                for ((w, mut a), r) in
                    ws.into_iter().zip(adam_rows(layout, first_moment, second_moment, grad, p)).zip(rows)
                {
                    apply_rows(*isa, w, r, &mut a);
                }
            }
        }
        state.pending = Pending::None;
    }

    /// Record a step to apply before the weights are next read; the weights' version changes.
    pub fn defer(&mut self, step: Pending) {
        debug_assert_eq!(self.state.pending, Pending::None, "a pass B must follow a forward pass");
        self.state.pending = step;
        self.state.version += 1;
    }

    /// Mark the weights as changed (e.g. by CBP), so no cached forward pass is reused.
    pub fn invalidate(&mut self) {
        self.state.version += 1;
    }

    /// Pass B for the ObGD family: back-propagate `g_out` (∂/∂ head output, ascent direction) through
    /// the forward pass in `slot`, fold every gradient row into the trace (and second moment), and
    /// return the step-size norm. `g_log_std` is the log-std's gradient (actor only).
    pub fn trace_step(&mut self, slot: usize, g_out: &[f32], g_log_std: Option<&[f32]>, rule: TraceRule) -> f64 {
        assert_eq!(self.state.pending, Pending::None, "pass B needs the forward pass of this step first");
        let Self { state, layout, isa, slots, ga, gh, gy, tmp, .. } = self;
        let isa = *isa;
        let acts = &slots[slot].acts;
        let NetState { params, trace, second_moment, .. } = state;
        let (ga, gh) = (&mut ga[0], &mut gh[0]);
        let last = layout.hidden_layers();
        ga[..g_out.len()].copy_from_slice(g_out);
        let mut norm = 0.0f64;
        for l in (0..=last).rev() {
            let layer = &layout.layers[l];
            let x = acts.layer_input(l);
            let g = &ga[..layer.fan_out];
            let gx: &mut [f32] = if l > 0 { &mut gh[..layer.fan_in] } else { &mut [] };
            let w = &params[layer.weight.clone()];
            norm += match rule {
                TraceRule::ObGd { trace_decay } => {
                    trace_rows_obgd(isa, w, &mut trace[layer.weight.clone()], g, x, trace_decay, gx)
                }
                TraceRule::Adaptive(p) => {
                    let (z, v) = (&mut trace[layer.weight.clone()], &mut second_moment[layer.weight.clone()]);
                    trace_rows_adaptive(isa, w, z, v, g, x, p, gx)
                }
            };
            norm += vec_trace(isa, rule, trace, second_moment, layer.bias.clone(), g);
            if l == 0 {
                break;
            }
            // Back through the activation (and LayerNorm) of hidden layer l − 1.
            let below = &layout.layers[l - 1];
            let h = below.fan_out;
            activation_backward(below.activation, &gh[..h], acts.h(l - 1), &mut gy[..h]);
            if let Some((gr, br)) = &below.ln {
                let n = acts.n(l - 1);
                for i in 0..h {
                    tmp[i] = gy[i] * n[i];
                }
                norm += vec_trace(isa, rule, trace, second_moment, gr.clone(), &tmp[..h]);
                norm += vec_trace(isa, rule, trace, second_moment, br.clone(), &gy[..h]);
                layer_norm_backward(&gy[..h], n, &params[gr.clone()], acts.rstd[l - 1], &mut ga[..h]);
            } else if below.plain_ln {
                layer_norm_plain_backward(&gy[..h], acts.n(l - 1), acts.rstd[l - 1], &mut ga[..h]);
            } else {
                ga[..h].copy_from_slice(&gy[..h]);
            }
        }
        if let (Some(g), Some(r)) = (g_log_std, layout.log_std.clone()) {
            norm += vec_trace(isa, rule, trace, second_moment, r, g);
        }
        norm
    }

    /// The log-std's part of a pass B (actor only): what [`Self::trace_step`] does last with
    /// `g_log_std`, for a step whose other tensors were traced earlier ([`Self::trace_step`] with
    /// `None`). Returns its contribution to the norm.
    pub fn log_std_trace(&mut self, g_log_std: &[f32], rule: TraceRule) -> f64 {
        let r = self.layout.log_std.clone().expect("the actor has a log-std");
        let NetState { trace, second_moment, .. } = &mut self.state;
        vec_trace(self.isa, rule, trace, second_moment, r, g_log_std)
    }

    /// Adam's backward pass: the loss gradient of the MLP for `terms` = [(slot, ∂loss/∂head output)]
    /// (one or two samples), stored factored in [`AdamGrad`]. Returns the squared L2 norm of the MLP
    /// gradient (log-std excluded), computed from the factors in f64.
    pub fn adam_backward(&mut self, terms: &[(usize, &[f32])]) -> f64 {
        assert!(terms.len() == 1 || terms.len() == 2);
        assert_eq!(self.state.pending, Pending::None, "backward needs the forward pass of this step first");
        let k = terms.len();
        let Self { state, layout, isa, slots, ga, gh, gy, tmp, .. } = self;
        let isa = *isa;
        let params = &state.params;
        let grad = state.adam_grad.as_mut().expect("Adam state");
        grad.terms = k;
        for (t, (_, g)) in terms.iter().enumerate() {
            ga[t][..g.len()].copy_from_slice(g);
        }
        let last = layout.hidden_layers();
        let (mut off_u, mut off_x) = (grad.u.len(), grad.x.len());
        let mut norm2 = 0.0f64;
        for l in (0..=last).rev() {
            let layer = &layout.layers[l];
            let (fo, fi) = (layer.fan_out, layer.fan_in);
            off_u -= 2 * fo;
            off_x -= 2 * fi;
            for t in 0..k {
                let acts = &slots[terms[t].0].acts;
                grad.u[off_u + t * fo..off_u + (t + 1) * fo].copy_from_slice(&ga[t][..fo]);
                grad.x[off_x + t * fi..off_x + (t + 1) * fi].copy_from_slice(acts.layer_input(l));
            }
            let u = |t: usize| &grad.u[off_u + t * fo..off_u + (t + 1) * fo];
            let x = |t: usize| &grad.x[off_x + t * fi..off_x + (t + 1) * fi];
            // ‖Σ_t u_t x_tᵀ‖² = Σ_{t,s} (u_t·u_s)(x_t·x_s)
            for t in 0..k {
                for s in 0..k {
                    norm2 += dot64(u(t), u(s)) * dot64(x(t), x(s));
                }
            }
            #[allow(clippy::needless_range_loop)]
            for i in 0..fo {
                let b: f32 = (0..k).map(|t| ga[t][i]).sum();
                grad.vec_grad[layer.bias.start + i] = b;
                norm2 += (b as f64) * (b as f64);
            }
            if l == 0 {
                break;
            }
            let w = &params[layer.weight.clone()];
            match k {
                1 => backprop_rows(isa, w, [&ga[0][..fo]], [&mut gh[0][..fi]]),
                _ => {
                    let [g0, g1] = gh;
                    backprop_rows(isa, w, [&ga[0][..fo], &ga[1][..fo]], [&mut g0[..fi], &mut g1[..fi]])
                }
            }
            let below = &layout.layers[l - 1];
            let h = below.fan_out;
            if let Some((gr, br)) = &below.ln {
                grad.vec_grad[gr.clone()].fill(0.0);
                grad.vec_grad[br.clone()].fill(0.0);
            }
            for t in 0..k {
                let acts = &slots[terms[t].0].acts;
                activation_backward(below.activation, &gh[t][..h], acts.h(l - 1), &mut gy[..h]);
                if let Some((gr, br)) = &below.ln {
                    let n = acts.n(l - 1);
                    for i in 0..h {
                        tmp[i] = gy[i] * n[i];
                        grad.vec_grad[gr.start + i] += tmp[i];
                        grad.vec_grad[br.start + i] += gy[i];
                    }
                    layer_norm_backward(&gy[..h], n, &params[gr.clone()], acts.rstd[l - 1], &mut ga[t][..h]);
                } else if below.plain_ln {
                    layer_norm_plain_backward(&gy[..h], acts.n(l - 1), acts.rstd[l - 1], &mut ga[t][..h]);
                } else {
                    ga[t][..h].copy_from_slice(&gy[..h]);
                }
            }
            if let Some((gr, br)) = &below.ln {
                norm2 += grad.vec_grad[gr.clone()]
                    .iter()
                    .chain(&grad.vec_grad[br.clone()])
                    .map(|&v| v as f64 * v as f64)
                    .sum::<f64>();
            }
        }
        norm2
    }

    /// The policy of the actor's forward pass in `slot` (its mean, and its log-std or its softplus
    /// head's `p`, docs/algorithms/stream-ac.md (S2), (S13)).
    pub fn head(&self, slot: usize) -> Gaussian<'_> {
        Gaussian::of(&self.layout, &self.slots[slot].acts.out, &self.state.params)
    }

    /// CBP's forward hook for the pass in `slot` (no-op without CBP).
    pub fn observe_cbp(&mut self, slot: usize) {
        if let Some(cbp) = &mut self.state.cbp {
            cbp.observe(&self.slots[slot].acts);
        }
    }

    /// CBP's per-update test-and-replace (no-op without CBP); must run after pass B and before
    /// [`Self::defer`]. Returns the number of replaced units (listed in `out`).
    pub fn cbp_replace(&mut self, out: &mut Vec<crate::cbp::Replacement>) -> u32 {
        let Some(cbp) = &mut self.state.cbp else { return 0 };
        let n = cbp.replace(&self.layout, &mut self.state.params, out);
        if n > 0 {
            self.invalidate();
        }
        n
    }

    /// The stored Adam gradient of the log-std (actor only).
    pub fn adam_log_std_grad_mut(&mut self) -> &mut [f32] {
        let r = self.layout.log_std.clone().expect("the actor has a log-std");
        &mut self.state.adam_grad.as_mut().expect("Adam state").vec_grad[r]
    }

    /// Scale the stored Adam gradient (gradient clipping), log-std included.
    pub fn adam_scale(&mut self, coef: f32) {
        let grad = self.state.adam_grad.as_mut().expect("Adam state");
        // Only the output-side factor of each term is scaled; g = Σ_t (c·u_t) x_tᵀ.
        for u in grad.u.iter_mut() {
            *u *= coef;
        }
        for r in &self.vectors {
            for g in &mut grad.vec_grad[r.clone()] {
                *g *= coef;
            }
        }
    }
}

/// Trace update of one vector tensor with an explicit gradient.
fn vec_trace(
    isa: Isa,
    rule: TraceRule,
    trace: &mut [f32],
    second_moment: &mut [f32],
    range: core::ops::Range<usize>,
    g: &[f32],
) -> f64 {
    match rule {
        TraceRule::ObGd { trace_decay } => trace_vec_obgd(isa, &mut trace[range], g, trace_decay),
        TraceRule::Adaptive(p) => trace_vec_adaptive(isa, &mut trace[range.clone()], &mut second_moment[range], g, p),
    }
}

fn dot64(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
}

/// Immutable per-layer weight slices of a vector laid out like the parameters.
fn weight_slices<'a>(layout: &Layout, v: &'a [f32]) -> Vec<&'a [f32]> {
    layout.layers.iter().map(|l| &v[l.weight.clone()]).collect()
}

fn adam_rows<'a>(
    layout: &Layout,
    m: &'a mut [f32],
    v: &'a mut [f32],
    grad: &'a AdamGrad,
    p: AdamCoeffs,
) -> Vec<AdamRows<'a>> {
    let ms = layout.weight_slices_mut(m);
    let vs = layout.weight_slices_mut(v);
    let (mut ou, mut ox) = (0, 0);
    let mut out = Vec::with_capacity(layout.layers.len());
    for ((layer, m), v) in layout.layers.iter().zip(ms).zip(vs) {
        let (fo, fi) = (layer.fan_out, layer.fan_in);
        let u = [&grad.u[ou..ou + fo], &grad.u[ou + fo..ou + 2 * fo]];
        let x = [&grad.x[ox..ox + fi], &grad.x[ox + fi..ox + 2 * fi]];
        out.push(AdamRows { m, v, u, x, terms: grad.terms, p });
        ou += 2 * fo;
        ox += 2 * fi;
    }
    out
}
