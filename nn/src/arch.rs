//! The network architecture shared by learner, eval and checkpoints, and the flat parameter layout.
//!
//! docs/algorithms/stream-ac.md (S1)–(S3): actor mean and critic are each
//! `fc1 Linear(obs,H) → [ln1] → f → fc2 Linear(H,H) → [ln2] → f → fc3 Linear(H,H) → [ln3] → f → head`,
//! with head `fc4 Linear(H,act)` (actor) or `value Linear(H,1)` (critic); the actor also owns a
//! state-independent `actor_logstd` of length `act`, or with the softplus policy head (S13) a second
//! linear head `actor_std Linear(H,act)` in its place. The activation `f` is tanh (the paper) or leaky
//! ReLU (S11), and the LayerNorm, if any, has a trained gain and shift or none (S12).
//!
//! All parameters of one network live in one contiguous `Vec<f32>`, laid out tensor after tensor in the
//! order of [`Arch::actor_tensors`] / [`Arch::critic_tensors`]; weights are row-major `[out, in]`, as in
//! PyTorch, so a tensor's bytes are the same in memory, in a snapshot and in a safetensors checkpoint.

use serde::{Deserialize, Serialize};

/// Which network of the actor-critic pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Net {
    /// Gaussian policy: MLP mean plus `actor_logstd`, or plus a σ head ([`PolicyHead`]).
    Actor,
    /// State-value function.
    Critic,
}

/// What a tensor is for, so code can find e.g. every hidden layer's weight without string matching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TensorRole {
    /// Weight `[out, in]` of linear layer `layer` (0-based; the last layer is the head).
    Weight {
        /// Linear layer index.
        layer: usize,
    },
    /// Bias `[out]` of linear layer `layer`.
    Bias {
        /// Linear layer index.
        layer: usize,
    },
    /// LayerNorm gain `[H]` after hidden linear layer `layer`.
    LnWeight {
        /// Hidden layer index.
        layer: usize,
    },
    /// LayerNorm shift `[H]` after hidden linear layer `layer`.
    LnBias {
        /// Hidden layer index.
        layer: usize,
    },
    /// The actor's state-independent log standard deviation `[act]`.
    LogStd,
    /// Weight `[act, H]` of the softplus head's σ layer (S13): the rows after the mean's in the
    /// actor's last linear layer.
    StdWeight,
    /// Bias `[act]` of the softplus head's σ layer, after the mean's bias.
    StdBias,
}

/// One named tensor inside a flat parameter vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// PyTorch-style checkpoint name, e.g. `actor_mean.fc1.weight`, `critic.value.bias`, `actor_logstd`,
    /// `actor_std.weight`.
    pub name: String,
    /// What the tensor is.
    pub role: TensorRole,
    /// Shape as PyTorch stores it (`[out, in]` for weights, `[n]` for vectors, `[1, act]` for log-std).
    pub shape: Vec<usize>,
    /// Offset of the first element in the flat vector.
    pub offset: usize,
}

impl TensorSpec {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// True for an empty tensor (never produced by [`Arch`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Element range in the flat vector.
    pub fn range(&self) -> core::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

/// The hidden layers' activation `f` (docs/algorithms/stream-ac.md (S1), (S11)).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// tanh, the paper's.
    #[default]
    Tanh,
    /// Leaky ReLU with PyTorch's default slope [`LEAKY_RELU_SLOPE`] (the streaming-drl networks, (S11)).
    LeakyRelu,
}

impl Activation {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Tanh => "tanh",
            Activation::LeakyRelu => "leaky-relu",
        }
    }
}

/// Leaky ReLU's slope for negative inputs: PyTorch's `negative_slope` default (S11).
pub const LEAKY_RELU_SLOPE: f32 = 0.01;

/// The LayerNorm before each hidden activation (docs/algorithms/layernorm.md; docs/algorithms/stream-ac.md (S12)).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LayerNorm {
    /// No LayerNorm.
    #[default]
    None,
    /// `nn.LayerNorm(H)`: normalise, then a trained gain and shift (L2) — `adaptive-obgd+ln`'s.
    Affine,
    /// `F.layer_norm(x, x.size())`: normalise only, no parameters (S12) — the streaming-drl networks'.
    Plain,
}

impl LayerNorm {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            LayerNorm::None => "none",
            LayerNorm::Affine => "affine",
            LayerNorm::Plain => "plain",
        }
    }

    /// Whether the hidden layers are normalised at all.
    pub fn is_on(self) -> bool {
        self != LayerNorm::None
    }
}

/// How the actor's Gaussian gets its standard deviation σ (docs/algorithms/stream-ac.md (S2), (S13)).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyHead {
    /// `σ = exp(actor_logstd)`, a trained vector that does not depend on the state (the paper's).
    #[default]
    LogStd,
    /// `σ = softplus(p)`, `p` the output of a second linear head on the trunk (the streaming-drl
    /// networks', (S13)): the actor's last linear layer has `2·act` outputs `[μ ; p]`.
    Softplus,
}

impl PolicyHead {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            PolicyHead::LogStd => "log-std",
            PolicyHead::Softplus => "softplus",
        }
    }
}

/// Network sizes and shape options (docs/algorithms/stream-ac.md (S1), (S11), (S12), (S13)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Arch {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Hidden width H (256 in the paper).
    pub hidden: usize,
    /// Number of hidden layers (3 in the paper).
    pub hidden_layers: usize,
    /// LayerNorm (eps 1e-5) before each hidden activation, with or without gain and shift.
    pub layer_norm: LayerNorm,
    /// The hidden activation.
    pub activation: Activation,
    /// Where the actor's σ comes from.
    #[serde(default)]
    pub policy_head: PolicyHead,
}

/// LayerNorm epsilon, PyTorch's default (docs/algorithms/layernorm.md).
pub const LN_EPS: f32 = 1e-5;

impl Arch {
    /// The paper's network (3 × 256, tanh, LayerNorm with gain and shift if `layer_norm`) for the
    /// given task sizes.
    pub fn paper(obs_dim: usize, act_dim: usize, layer_norm: bool) -> Self {
        Self::mlp(obs_dim, act_dim, 256, 3, if layer_norm { LayerNorm::Affine } else { LayerNorm::None })
    }

    /// A tanh network of the given sizes.
    pub fn mlp(obs_dim: usize, act_dim: usize, hidden: usize, hidden_layers: usize, layer_norm: LayerNorm) -> Self {
        let (activation, policy_head) = (Activation::Tanh, PolicyHead::LogStd);
        Self { obs_dim, act_dim, hidden, hidden_layers, layer_norm, activation, policy_head }
    }

    /// Whether every shape option is the paper's (tanh, LayerNorm if any with gain and shift, and the
    /// log-std head): the networks that batch PPO and continual backprop are defined for.
    pub fn is_paper_shape(&self) -> bool {
        self.activation == Activation::Tanh
            && self.layer_norm != LayerNorm::Plain
            && self.policy_head == PolicyHead::LogStd
    }

    /// A stable 64-bit identifier of the architecture, carried in every weight snapshot so that a peer
    /// built for another network refuses it. Layout: version(8) | ln(1) | layers(7) | hidden(16) |
    /// obs(16) | act(16); the version byte is 1 with the shape options in its upper bits (bit 57:
    /// LayerNorm without gain and shift, bit 58: leaky ReLU, bit 59: softplus policy head), so that
    /// the paper's networks keep the ids they had before those options existed.
    pub fn id(&self) -> u64 {
        const LAYOUT_VERSION: u64 = 1;
        let plain = (self.layer_norm == LayerNorm::Plain) as u64;
        let leaky = (self.activation == Activation::LeakyRelu) as u64;
        let softplus = (self.policy_head == PolicyHead::Softplus) as u64;
        let version = LAYOUT_VERSION | plain << 1 | leaky << 2 | softplus << 3;
        (version << 56)
            | ((self.layer_norm.is_on() as u64) << 55)
            | ((self.hidden_layers as u64 & 0x7f) << 48)
            | ((self.hidden as u64 & 0xffff) << 32)
            | ((self.obs_dim as u64 & 0xffff) << 16)
            | (self.act_dim as u64 & 0xffff)
    }

    /// Input and output width of linear layer `layer` (0-based, the head is `hidden_layers`). The
    /// softplus actor's head has `2·act` outputs, `[μ ; p]` (S13).
    pub fn linear_dims(&self, net: Net, layer: usize) -> (usize, usize) {
        let fan_in = if layer == 0 { self.obs_dim } else { self.hidden };
        let fan_out = if layer < self.hidden_layers {
            self.hidden
        } else {
            match (net, self.policy_head) {
                (Net::Actor, PolicyHead::LogStd) => self.act_dim,
                (Net::Actor, PolicyHead::Softplus) => 2 * self.act_dim,
                (Net::Critic, _) => 1,
            }
        };
        (fan_in, fan_out)
    }

    /// Element ranges of linear layer `layer`'s whole `[fan_out, fan_in]` weight and `[fan_out]` bias
    /// in the flat vector. Each is one tensor, but for the softplus actor's head, whose mean and σ
    /// halves are two tensors each, stored one after the other (so the layer's rows are contiguous).
    pub fn linear_ranges(&self, net: Net, layer: usize) -> (core::ops::Range<usize>, core::ops::Range<usize>) {
        let tensors = self.tensors(net);
        let start = |role| tensors.iter().find(|t| t.role == role).expect("every linear layer has its tensors").offset;
        let (fan_in, fan_out) = self.linear_dims(net, layer);
        let (w, b) = (start(TensorRole::Weight { layer }), start(TensorRole::Bias { layer }));
        (w..w + fan_out * fan_in, b..b + fan_out)
    }

    fn tensors(&self, net: Net) -> Vec<TensorSpec> {
        let prefix = match net {
            Net::Actor => "actor_mean",
            Net::Critic => "critic",
        };
        let mut out = Vec::new();
        let mut offset = 0;
        let mut push = |name: String, role, shape: Vec<usize>| {
            let t = TensorSpec { name, role, shape, offset };
            offset += t.len();
            out.push(t);
        };
        let softplus_actor = net == Net::Actor && self.policy_head == PolicyHead::Softplus;
        for layer in 0..=self.hidden_layers {
            let (fan_in, fan_out) = self.linear_dims(net, layer);
            let lname = if layer < self.hidden_layers {
                format!("fc{}", layer + 1)
            } else {
                match net {
                    Net::Actor => format!("fc{}", layer + 1),
                    Net::Critic => "value".to_string(),
                }
            };
            let (weight, bias) = (format!("{prefix}.{lname}.weight"), format!("{prefix}.{lname}.bias"));
            if softplus_actor && layer == self.hidden_layers {
                // (S13) The head layer `[μ ; p]` as two PyTorch layers, the mean's and σ's, with the
                // mean's rows first so that the layer's weight and bias are each contiguous.
                let (act, rows) = (self.act_dim, vec![self.act_dim, fan_in]);
                push(weight, TensorRole::Weight { layer }, rows.clone());
                push("actor_std.weight".to_string(), TensorRole::StdWeight, rows);
                push(bias, TensorRole::Bias { layer }, vec![act]);
                push("actor_std.bias".to_string(), TensorRole::StdBias, vec![act]);
                continue;
            }
            push(weight, TensorRole::Weight { layer }, vec![fan_out, fan_in]);
            push(bias, TensorRole::Bias { layer }, vec![fan_out]);
            if self.layer_norm == LayerNorm::Affine && layer < self.hidden_layers {
                let ln = format!("{prefix}.ln{}", layer + 1);
                push(format!("{ln}.weight"), TensorRole::LnWeight { layer }, vec![fan_out]);
                push(format!("{ln}.bias"), TensorRole::LnBias { layer }, vec![fan_out]);
            }
        }
        if net == Net::Actor && !softplus_actor {
            push("actor_logstd".to_string(), TensorRole::LogStd, vec![1, self.act_dim]);
        }
        out
    }

    /// The actor's tensors in flat-vector order (ends with `actor_logstd`, or with the softplus head's
    /// `actor_std.bias`).
    pub fn actor_tensors(&self) -> Vec<TensorSpec> {
        self.tensors(Net::Actor)
    }

    /// The critic's tensors in flat-vector order.
    pub fn critic_tensors(&self) -> Vec<TensorSpec> {
        self.tensors(Net::Critic)
    }

    /// Total actor parameters (MLP mean + log-std, or MLP with both heads).
    pub fn actor_param_count(&self) -> usize {
        self.actor_tensors().iter().map(TensorSpec::len).sum()
    }

    /// Total critic parameters.
    pub fn critic_param_count(&self) -> usize {
        self.critic_tensors().iter().map(TensorSpec::len).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadruped_sizes_and_layout() {
        let a = Arch::paper(35, 12, false);
        // 35*256+256 + 2*(256*256+256) + 256*12+12 + 12
        assert_eq!(a.actor_param_count(), 35 * 256 + 256 + 2 * (256 * 256 + 256) + 256 * 12 + 12 + 12);
        assert_eq!(a.critic_param_count(), 35 * 256 + 256 + 2 * (256 * 256 + 256) + 256 + 1);
        let t = a.actor_tensors();
        assert_eq!(t[0].name, "actor_mean.fc1.weight");
        assert_eq!(t.last().unwrap().name, "actor_logstd");
        for w in t.windows(2) {
            assert_eq!(w[0].offset + w[0].len(), w[1].offset);
        }
        let ln = Arch::paper(35, 12, true);
        assert_eq!(ln.actor_param_count(), a.actor_param_count() + 3 * 2 * 256);
        assert!(ln.critic_tensors().iter().any(|t| t.name == "critic.ln3.bias"));
        assert_ne!(a.id(), ln.id());
    }

    #[test]
    fn shape_options_change_the_id_but_not_the_paper_ids() {
        // The paper's ids, as peers built before the shape options computed them.
        assert_eq!(Arch::paper(35, 12, false).id(), 0x0103_0100_0023_000c);
        assert_eq!(Arch::paper(35, 12, true).id(), 0x0183_0100_0023_000c);
        let plain = Arch { layer_norm: LayerNorm::Plain, ..Arch::paper(35, 12, false) };
        let leaky = Arch { activation: Activation::LeakyRelu, ..Arch::paper(35, 12, false) };
        let both = Arch { activation: Activation::LeakyRelu, ..plain };
        let softplus = Arch { policy_head: PolicyHead::Softplus, ..both };
        let ids = [
            Arch::paper(35, 12, false).id(),
            Arch::paper(35, 12, true).id(),
            plain.id(),
            leaky.id(),
            both.id(),
            softplus.id(),
            Arch { policy_head: PolicyHead::Softplus, ..Arch::paper(35, 12, false) }.id(),
        ];
        for i in 0..ids.len() {
            for j in 0..i {
                assert_ne!(ids[i], ids[j], "{i} vs {j}");
            }
        }
        // LayerNorm without gain and shift has no parameters: the tensors are those of no LayerNorm.
        assert_eq!(plain.actor_tensors(), Arch::paper(35, 12, false).actor_tensors());
    }

    #[test]
    fn the_softplus_head_is_the_mean_layer_then_the_std_layer() {
        let a = Arch { policy_head: PolicyHead::Softplus, ..Arch::mlp(18, 6, 128, 2, LayerNorm::Plain) };
        let names: Vec<String> = a.actor_tensors().iter().map(|t| t.name.clone()).collect();
        let tail = ["actor_mean.fc3.weight", "actor_std.weight", "actor_mean.fc3.bias", "actor_std.bias"];
        assert_eq!(names[names.len() - 4..], tail);
        assert!(a.actor_tensors().iter().all(|t| t.role != TensorRole::LogStd));
        for w in a.actor_tensors().windows(2) {
            assert_eq!(w[0].offset + w[0].len(), w[1].offset);
        }
        // No log-std; the σ layer is as large as the mean's.
        let log_std = Arch { policy_head: PolicyHead::LogStd, ..a };
        assert_eq!(a.actor_param_count(), log_std.actor_param_count() - 6 + 128 * 6 + 6);
        assert_eq!(a.linear_dims(Net::Actor, 2), (128, 12));
        let (w, b) = a.linear_ranges(Net::Actor, 2);
        let t = a.actor_tensors();
        assert_eq!((w.start, w.end), (t[t.len() - 4].offset, t[t.len() - 3].range().end));
        assert_eq!((b.start, b.end), (t[t.len() - 2].offset, a.actor_param_count()));
        // The critic does not change.
        assert_eq!(a.critic_tensors(), log_std.critic_tensors());
    }
}
