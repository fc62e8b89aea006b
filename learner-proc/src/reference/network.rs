//! The networks of docs/algorithms/stream-ac.md (S1) with the LayerNorm of
//! docs/algorithms/layernorm.md (L1)–(L4), or without its gain and shift (S12), tanh or leaky ReLU
//! (S11), and the actor's log-std (S2) or softplus head (S13): layout, forward pass, backward pass.

// Index loops read like the equations they implement.
#![allow(clippy::needless_range_loop)]

use nn::{Activation, Arch, LEAKY_RELU_SLOPE, LayerNorm, Net, PolicyHead, TensorRole};

/// Where one linear layer's tensors start in a network's flat parameter vector (S1).
#[derive(Debug, Clone)]
pub struct LayerIndex {
    /// Input width.
    pub fan_in: usize,
    /// Output width.
    pub fan_out: usize,
    /// Offset of the `[fan_out, fan_in]` weight; `W[i, j]` is at `weight + i·fan_in + j`.
    pub weight: usize,
    /// Offset of the `[fan_out]` bias.
    pub bias: usize,
    /// Offsets of the LayerNorm gain and shift after this layer (hidden layers of `+ln` networks).
    pub ln: Option<(usize, usize)>,
    /// (S12) A LayerNorm without gain and shift after this layer (hidden layers, `layer_norm = "plain"`).
    pub plain_ln: bool,
}

/// The layout of one network (S1): its linear layers, input side first (the last is the head), and
/// the actor's log-std (S2) or, with the softplus head (S13), the head's `2·act` outputs `[μ ; p]`.
#[derive(Debug, Clone)]
pub struct NetIndex {
    /// Linear layers.
    pub layers: Vec<LayerIndex>,
    /// Offset of the actor's log-std ℓ (none for the critic and the softplus head).
    pub log_std: Option<usize>,
    /// (S2), (S13) The actor's policy head (none for the critic).
    pub policy_head: Option<PolicyHead>,
    /// Action dimensions (actor).
    pub act_dim: usize,
    /// (S1), (S11) The hidden activation f.
    pub activation: Activation,
    /// Width of the head: action dimensions (log-std actor), twice that (softplus actor) or 1 (critic).
    pub out_dim: usize,
    /// Number of parameters.
    pub len: usize,
}

/// (S1) The layout of `net` under `arch`, read off the tensor list of the checkpoint format.
pub fn net_index(arch: &Arch, net: Net) -> NetIndex {
    let tensors = match net {
        Net::Actor => arch.actor_tensors(),
        Net::Critic => arch.critic_tensors(),
    };
    let offset = |role: TensorRole| tensors.iter().find(|t| t.role == role).map(|t| t.offset);
    let layers = (0..=arch.hidden_layers)
        .map(|layer| {
            let (fan_in, fan_out) = arch.linear_dims(net, layer);
            LayerIndex {
                fan_in,
                fan_out,
                weight: offset(TensorRole::Weight { layer }).expect("every layer has a weight"),
                bias: offset(TensorRole::Bias { layer }).expect("every layer has a bias"),
                ln: offset(TensorRole::LnWeight { layer }).zip(offset(TensorRole::LnBias { layer })),
                plain_ln: arch.layer_norm == LayerNorm::Plain && layer < arch.hidden_layers,
            }
        })
        .collect::<Vec<_>>();
    let out_dim = layers.last().expect("a head").fan_out;
    NetIndex {
        layers,
        log_std: offset(TensorRole::LogStd),
        policy_head: (net == Net::Actor).then_some(arch.policy_head),
        act_dim: arch.act_dim,
        activation: arch.activation,
        out_dim,
        len: tensors.iter().map(|t| t.len()).sum(),
    }
}

/// What one forward pass leaves for the backward pass.
#[derive(Debug, Clone)]
pub struct Pass {
    /// Input of every linear layer: `x[0]` is the observation, `x[l]` the output `h` of hidden layer `l − 1`.
    pub x: Vec<Vec<f64>>,
    /// LayerNorm's normalised values `n` per hidden layer (LayerNorm networks only).
    pub n: Vec<Vec<f64>>,
    /// LayerNorm's `r = 1/√(σ² + ε)` per hidden layer (LayerNorm networks only).
    pub r: Vec<f64>,
    /// The activation's input `y` in every hidden layer.
    pub y: Vec<Vec<f64>>,
    /// Output `h = f(y)` of every hidden layer.
    pub h: Vec<Vec<f64>>,
    /// The head's output: the action mean μ(s), `[μ(s) ; p(s)]` (S13), or the value V(s).
    pub out: Vec<f64>,
}

/// (S1) One linear layer: `a_i = Σ_j W[i, j]·x_j + b_i`.
pub fn linear(layer: &LayerIndex, p: &[f64], x: &[f64]) -> Vec<f64> {
    (0..layer.fan_out)
        .map(|i| {
            let row = &p[layer.weight + i * layer.fan_in..layer.weight + (i + 1) * layer.fan_in];
            row.iter().zip(x).map(|(w, x)| w * x).sum::<f64>() + p[layer.bias + i]
        })
        .collect()
}

/// (L1) LayerNorm's moments: `μ = mean(a)`, `σ² = mean((a − μ)²)` (biased), `r = 1/√(σ² + ε)`, ε = 10⁻⁵.
pub fn layer_norm_moments(a: &[f64]) -> (f64, f64) {
    let h = a.len() as f64;
    let mean = a.iter().sum::<f64>() / h;
    let var = a.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / h;
    (mean, 1.0 / (var + nn::LN_EPS as f64).sqrt())
}

/// (L2) `n = (a − μ)·r`, `y = n ⊙ γ + β`; returns `(n, y)`.
pub fn layer_norm_affine(a: &[f64], mean: f64, r: f64, gain: &[f64], shift: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n: Vec<f64> = a.iter().map(|v| (v - mean) * r).collect();
    let y = n.iter().zip(gain).zip(shift).map(|((n, g), b)| n * g + b).collect();
    (n, y)
}

/// (S1), (S11) The activation: `tanh(y)`, or leaky ReLU `y` for `y > 0` and `0.01·y` otherwise.
pub fn activate(f: Activation, y: f64) -> f64 {
    match f {
        Activation::Tanh => y.tanh(),
        Activation::LeakyRelu => {
            if y > 0.0 {
                y
            } else {
                LEAKY_RELU_SLOPE as f64 * y
            }
        }
    }
}

/// (S1), (S11) The activation's derivative at its input `y`: `1 − tanh²(y)`, or leaky ReLU's 1 for
/// `y > 0` and 0.01 otherwise (PyTorch's choice at 0).
pub fn activation_derivative(f: Activation, y: f64) -> f64 {
    match f {
        Activation::Tanh => 1.0 - y.tanh() * y.tanh(),
        Activation::LeakyRelu => {
            if y > 0.0 {
                1.0
            } else {
                LEAKY_RELU_SLOPE as f64
            }
        }
    }
}

/// (S1) The forward pass: `Linear → [LayerNorm (L1), (L2) or (S12)] → f` per hidden layer, then the
/// linear head.
pub fn forward(net: &NetIndex, p: &[f64], obs: &[f64]) -> Pass {
    let mut pass = Pass { x: Vec::new(), n: Vec::new(), r: Vec::new(), y: Vec::new(), h: Vec::new(), out: Vec::new() };
    let mut x = obs.to_vec();
    let last = net.layers.len() - 1;
    for (l, layer) in net.layers.iter().enumerate() {
        let a = linear(layer, p, &x);
        pass.x.push(x);
        if l == last {
            pass.out = a;
            break;
        }
        let y = match layer.ln {
            Some((gain, shift)) => {
                let (mean, r) = layer_norm_moments(&a);
                let h = layer.fan_out;
                let (n, y) = layer_norm_affine(&a, mean, r, &p[gain..gain + h], &p[shift..shift + h]);
                pass.n.push(n);
                pass.r.push(r);
                y
            }
            None if layer.plain_ln => {
                // (S12): (L1) and the `n` of (L2), no gain or shift.
                let (mean, r) = layer_norm_moments(&a);
                let n: Vec<f64> = a.iter().map(|v| (v - mean) * r).collect();
                pass.n.push(n.clone());
                pass.r.push(r);
                n
            }
            None => a,
        };
        let h: Vec<f64> = y.iter().map(|&v| activate(net.activation, v)).collect();
        pass.y.push(y);
        pass.h.push(h.clone());
        x = h;
    }
    pass
}

/// (L3) LayerNorm's parameter gradients: `∂/∂γ = gy ⊙ n`, `∂/∂β = gy`.
pub fn layer_norm_param_grads(gy: &[f64], n: &[f64]) -> (Vec<f64>, Vec<f64>) {
    (gy.iter().zip(n).map(|(g, n)| g * n).collect(), gy.to_vec())
}

/// (L4) LayerNorm's input gradient: with `gn = gy ⊙ γ`, `∂/∂a = r·(gn − mean(gn) − n ⊙ mean(gn ⊙ n))`.
pub fn layer_norm_input_grad(gy: &[f64], n: &[f64], gain: &[f64], r: f64) -> Vec<f64> {
    let h = gy.len() as f64;
    let gn: Vec<f64> = gy.iter().zip(gain).map(|(g, w)| g * w).collect();
    let mean_gn = gn.iter().sum::<f64>() / h;
    let mean_gn_n = gn.iter().zip(n).map(|(g, n)| g * n).sum::<f64>() / h;
    gn.iter().zip(n).map(|(g, n)| r * (g - mean_gn - n * mean_gn_n)).collect()
}

/// (S1) The backward pass: `∂(g_out · out)/∂θ` for every parameter of the network (the chain rule
/// through (S1), LayerNorm by (L3), (L4)); the log-std's entries are left 0.
pub fn backward(net: &NetIndex, p: &[f64], pass: &Pass, g_out: &[f64]) -> Vec<f64> {
    let mut grad = vec![0.0; net.len];
    let mut ga = g_out.to_vec(); // gradient at the linear output of layer l
    for l in (0..net.layers.len()).rev() {
        let layer = &net.layers[l];
        for i in 0..layer.fan_out {
            for j in 0..layer.fan_in {
                grad[layer.weight + i * layer.fan_in + j] = ga[i] * pass.x[l][j];
            }
            grad[layer.bias + i] = ga[i];
        }
        if l == 0 {
            break;
        }
        // Back to the output h of hidden layer l − 1: Wᵀ·ga, then through the activation: ·f′(y).
        let below = &net.layers[l - 1];
        let y = &pass.y[l - 1];
        let gy: Vec<f64> = (0..layer.fan_in)
            .map(|j| {
                let gh: f64 = (0..layer.fan_out).map(|i| p[layer.weight + i * layer.fan_in + j] * ga[i]).sum();
                gh * activation_derivative(net.activation, y[j])
            })
            .collect();
        ga = match below.ln {
            Some((gain, shift)) => {
                let n = &pass.n[l - 1];
                let (g_gain, g_shift) = layer_norm_param_grads(&gy, n);
                grad[gain..gain + below.fan_out].copy_from_slice(&g_gain);
                grad[shift..shift + below.fan_out].copy_from_slice(&g_shift);
                layer_norm_input_grad(&gy, n, &p[gain..gain + below.fan_out], pass.r[l - 1])
            }
            // (S12): (L4) with γ = 1.
            None if below.plain_ln => {
                layer_norm_input_grad(&gy, &pass.n[l - 1], &vec![1.0; below.fan_out], pass.r[l - 1])
            }
            None => gy,
        };
    }
    grad
}
