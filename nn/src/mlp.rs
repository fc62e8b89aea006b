//! The flat-parameter MLP of docs/algorithms/stream-ac.md (S1)–(S3): per-layer views into one `[f32]`, activations of
//! one sample, the forward pass, and a plain (unfused) faer backward pass that the learner's fused
//! kernels are checked against.
//!
//! Layer `l < hidden_layers`: `a = W_l x + b_l → [LayerNorm] → h_l = f(·)`, `f` tanh or leaky ReLU
//! (docs/algorithms/stream-ac.md (S11)), the LayerNorm with or without gain and shift ((S12)); the head
//! is linear.

use core::ops::Range;

use faer::linalg::matmul::matmul;
use faer::{Accum, ColMut, ColRef, MatMut, MatRef, Par};

use super::arch::{Activation, Arch, LN_EPS, LayerNorm, Net, TensorRole};
use super::kernels::{
    RowApply, activation_backward, activation_inplace, layer_norm_backward, layer_norm_forward,
    layer_norm_plain_backward, layer_norm_plain_forward, matvec, matvec_apply,
};
use super::simd::Isa;

/// Where one linear layer (and its LayerNorm) sits in the flat parameter vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayerLayout {
    /// Input width.
    pub fan_in: usize,
    /// Output width.
    pub fan_out: usize,
    /// Row-major `[fan_out, fan_in]` weight.
    pub weight: Range<usize>,
    /// `[fan_out]` bias.
    pub bias: Range<usize>,
    /// LayerNorm gain and shift after this layer (hidden layers of `layer_norm = "affine"` networks only).
    pub ln: Option<(Range<usize>, Range<usize>)>,
    /// LayerNorm without gain and shift after this layer (hidden layers of `layer_norm = "plain"`
    /// networks only, docs/algorithms/stream-ac.md (S12)).
    pub plain_ln: bool,
    /// The activation after this layer (hidden layers; the head is linear).
    pub activation: Activation,
}

/// The layout of one network's flat parameter vector ([`Arch::actor_tensors`] order).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// Architecture.
    pub arch: Arch,
    /// Which network.
    pub net: Net,
    /// Linear layers, input first; the last is the head.
    pub layers: Vec<LayerLayout>,
    /// The actor's `actor_logstd` (none for the critic).
    pub log_std: Option<Range<usize>>,
    /// Total parameters.
    pub len: usize,
}

impl Layout {
    /// Layout of `net` under `arch`.
    pub fn new(arch: &Arch, net: Net) -> Self {
        let tensors = match net {
            Net::Actor => arch.actor_tensors(),
            Net::Critic => arch.critic_tensors(),
        };
        let find = |role: TensorRole| tensors.iter().find(|t| t.role == role).map(|t| t.range());
        let layers = (0..=arch.hidden_layers)
            .map(|layer| {
                let (fan_in, fan_out) = arch.linear_dims(net, layer);
                let ln = match (find(TensorRole::LnWeight { layer }), find(TensorRole::LnBias { layer })) {
                    (Some(w), Some(b)) => Some((w, b)),
                    _ => None,
                };
                let (weight, bias) = arch.linear_ranges(net, layer);
                LayerLayout {
                    fan_in,
                    fan_out,
                    weight,
                    bias,
                    ln,
                    plain_ln: arch.layer_norm == LayerNorm::Plain && layer < arch.hidden_layers,
                    activation: arch.activation,
                }
            })
            .collect();
        let len = tensors.iter().map(|t| t.len()).sum();
        Self { arch: *arch, net, layers, log_std: find(TensorRole::LogStd), len }
    }

    /// Ranges of every tensor that is not a linear weight (biases, LayerNorm, log-std), in order.
    pub fn vector_ranges(&self) -> Vec<Range<usize>> {
        let mut v: Vec<Range<usize>> = Vec::new();
        for l in &self.layers {
            v.push(l.bias.clone());
            if let Some((g, b)) = &l.ln {
                v.push(g.clone());
                v.push(b.clone());
            }
        }
        v.extend(self.log_std.clone());
        v
    }

    /// Split a vector laid out like the parameters into its linear-weight slices, input layer first.
    pub fn weight_slices_mut<'a>(&self, v: &'a mut [f32]) -> Vec<&'a mut [f32]> {
        assert_eq!(v.len(), self.len);
        let mut out = Vec::with_capacity(self.layers.len());
        let mut rest = v;
        let mut at = 0;
        for l in &self.layers {
            let (_, r) = rest.split_at_mut(l.weight.start - at);
            let (w, r) = r.split_at_mut(l.weight.len());
            out.push(w);
            rest = r;
            at = l.weight.end;
        }
        out
    }

    /// Number of hidden layers.
    pub fn hidden_layers(&self) -> usize {
        self.layers.len() - 1
    }

    /// Output width of the head (act_dim, 2·act_dim for the softplus actor, or 1).
    pub fn out_dim(&self) -> usize {
        self.layers.last().map_or(0, |l| l.fan_out)
    }
}

/// Everything the backward pass needs from one forward pass of one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Activations {
    /// The network input (observation).
    pub input: Vec<f32>,
    /// Post-activation outputs of the hidden layers, `hidden_layers × H`.
    pub hidden: Vec<f32>,
    /// LayerNorm-normalised pre-activations `(a − mean)·rstd`, `hidden_layers × H` (empty without LN).
    pub normed: Vec<f32>,
    /// LayerNorm `1/sqrt(var + eps)` per hidden layer (empty without LN).
    pub rstd: Vec<f32>,
    /// Head output (action mean, `[μ ; p]` of the softplus actor (S13), or value).
    pub out: Vec<f32>,
    width: usize,
}

impl Activations {
    /// Zeroed buffers for `layout`.
    pub fn new(layout: &Layout) -> Self {
        let a = &layout.arch;
        let ln = a.layer_norm.is_on();
        Self {
            input: vec![0.0; a.obs_dim],
            hidden: vec![0.0; a.hidden_layers * a.hidden],
            normed: if ln { vec![0.0; a.hidden_layers * a.hidden] } else { Vec::new() },
            rstd: if ln { vec![0.0; a.hidden_layers] } else { Vec::new() },
            out: vec![0.0; layout.out_dim()],
            width: a.hidden,
        }
    }

    /// Post-tanh output of hidden layer `l`.
    pub fn h(&self, l: usize) -> &[f32] {
        &self.hidden[l * self.width..(l + 1) * self.width]
    }

    /// Mutable post-tanh output of hidden layer `l`.
    pub fn h_mut(&mut self, l: usize) -> &mut [f32] {
        &mut self.hidden[l * self.width..(l + 1) * self.width]
    }

    /// Input of linear layer `l` (the observation for `l = 0`).
    pub fn layer_input(&self, l: usize) -> &[f32] {
        if l == 0 { &self.input } else { self.h(l - 1) }
    }

    /// LayerNorm-normalised values of hidden layer `l`.
    pub fn n(&self, l: usize) -> &[f32] {
        &self.normed[l * self.width..(l + 1) * self.width]
    }
}

/// After the linear output of hidden layer `l` has been written to `acts.h_mut(l)`: LayerNorm (if
/// any) and the activation in place. Shared by every forward pass so that they agree bit for bit.
pub fn finish_hidden(isa: Isa, layer: &LayerLayout, params: &[f32], acts: &mut Activations, l: usize) {
    let w = acts.width;
    let (hidden, normed) = (&mut acts.hidden[l * w..(l + 1) * w], &mut acts.normed[..]);
    if let Some((g, b)) = &layer.ln {
        let normed = &mut normed[l * w..(l + 1) * w];
        acts.rstd[l] = layer_norm_forward(hidden, &params[g.clone()], &params[b.clone()], normed, LN_EPS);
    } else if layer.plain_ln {
        acts.rstd[l] = layer_norm_plain_forward(hidden, &mut normed[l * w..(l + 1) * w], LN_EPS);
    }
    activation_inplace(isa, layer.activation, hidden);
}

impl Activations {
    /// (input of linear layer `l`, buffer for its output) — the head writes `out`.
    fn split_layer(&mut self, l: usize, head: bool) -> (&[f32], &mut [f32]) {
        let w = self.width;
        match (l, head) {
            (0, false) => (&self.input, &mut self.hidden[..w]),
            (0, true) => (&self.input, &mut self.out),
            (_, false) => {
                let (lo, hi) = self.hidden.split_at_mut(l * w);
                (&lo[(l - 1) * w..], &mut hi[..w])
            }
            (_, true) => (&self.hidden[(l - 1) * w..l * w], &mut self.out),
        }
    }
}

/// Forward pass of one sample: fills `acts` (input copied in) and returns the head output.
pub fn forward<'a>(isa: Isa, layout: &Layout, params: &[f32], input: &[f32], acts: &'a mut Activations) -> &'a [f32] {
    assert_eq!(params.len(), layout.len, "parameter vector length");
    acts.input.copy_from_slice(input);
    let last = layout.hidden_layers();
    for (l, layer) in layout.layers.iter().enumerate() {
        let (x, y) = acts.split_layer(l, l == last);
        matvec(isa, &params[layer.weight.clone()], [x], &params[layer.bias.clone()], [y]);
        if l < last {
            finish_hidden(isa, layer, params, acts, l);
        }
    }
    &acts.out
}

/// Forward pass of `K` samples in one sweep over the weights, each weight row first updated in place
/// by the [`RowApply`] that `rows` yields for its layer (one per linear layer, input layer first) — the
/// learner folds its pending optimizer step in here. Biases, LayerNorm and log-std are *not* touched (the caller updates those small vectors
/// first). Each sample's activations equal those of [`forward`] on the resulting weights bit for bit.
pub fn forward_k<const K: usize, I, A>(
    isa: Isa,
    layout: &Layout,
    params: &mut [f32],
    inputs: [&[f32]; K],
    mut acts: [&mut Activations; K],
    rows: I,
) where
    I: IntoIterator<Item = A>,
    A: RowApply,
{
    let mut rows = rows.into_iter();
    assert_eq!(params.len(), layout.len, "parameter vector length");
    for k in 0..K {
        acts[k].input.copy_from_slice(inputs[k]);
    }
    let last = layout.hidden_layers();
    for (l, layer) in layout.layers.iter().enumerate() {
        let mut apply = rows.next().expect("one RowApply per linear layer");
        {
            let (head, tail) = params.split_at_mut(layer.bias.start);
            let w = &mut head[layer.weight.clone()];
            let b = &tail[..layer.fan_out];
            let split = acts.each_mut().map(|a| a.split_layer(l, l == last));
            let xs: [&[f32]; K] = core::array::from_fn(|k| split[k].0);
            let ys: [&mut [f32]; K] = split.map(|(_, y)| y);
            matvec_apply(isa, w, &mut apply, xs, b, ys);
        }
        if l < last {
            for a in acts.iter_mut() {
                finish_hidden(isa, layer, params, a, l);
            }
        }
    }
}

/// Reference backward pass (faer, unfused): `grad` (same layout as the parameters) receives
/// `∂(g_out·out)/∂θ` for every MLP parameter; `actor_logstd` entries are left untouched.
pub fn backward_reference(layout: &Layout, params: &[f32], acts: &Activations, g_out: &[f32], grad: &mut [f32]) {
    assert_eq!(grad.len(), layout.len);
    let mut ga: Vec<f32> = g_out.to_vec();
    for l in (0..layout.layers.len()).rev() {
        let layer = &layout.layers[l];
        let x = acts.layer_input(l);
        // grad W = ga xᵀ, grad b = ga
        let gw = MatMut::from_row_major_slice_mut(&mut grad[layer.weight.clone()], layer.fan_out, layer.fan_in);
        matmul(
            gw,
            Accum::Replace,
            ColRef::from_slice(&ga).as_mat(),
            ColRef::from_slice(x).as_mat().transpose(),
            1.0f32,
            Par::Seq,
        );
        grad[layer.bias.clone()].copy_from_slice(&ga);
        if l == 0 {
            break;
        }
        // gx = Wᵀ ga, then back through the activation (and LayerNorm) of hidden layer l − 1.
        let w = MatRef::from_row_major_slice(&params[layer.weight.clone()], layer.fan_out, layer.fan_in);
        let mut gh = vec![0.0f32; layer.fan_in];
        matmul(
            ColMut::from_slice_mut(&mut gh),
            Accum::Replace,
            w.transpose(),
            ColRef::from_slice(&ga),
            1.0f32,
            Par::Seq,
        );
        let below = &layout.layers[l - 1];
        let mut gy = vec![0.0f32; layer.fan_in];
        activation_backward(below.activation, &gh, acts.h(l - 1), &mut gy);
        ga = vec![0.0f32; layer.fan_in];
        if let Some((gr, br)) = &below.ln {
            let n = acts.n(l - 1);
            for i in 0..gy.len() {
                grad[gr.start + i] = gy[i] * n[i];
                grad[br.start + i] = gy[i];
            }
            layer_norm_backward(&gy, n, &params[gr.clone()], acts.rstd[l - 1], &mut ga);
        } else if below.plain_ln {
            layer_norm_plain_backward(&gy, acts.n(l - 1), acts.rstd[l - 1], &mut ga);
        } else {
            ga.copy_from_slice(&gy);
        }
    }
}
