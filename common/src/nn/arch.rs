//! The network architecture shared by learner, eval and checkpoints, and the flat parameter layout.
//!
//! docs/algorithms/stream-ac.md (S1)–(S3): actor mean and critic are each
//! `fc1 Linear(obs,H) → [ln1] → tanh → fc2 Linear(H,H) → [ln2] → tanh → fc3 Linear(H,H) → [ln3] → tanh → head`,
//! with head `fc4 Linear(H,act)` (actor) or `value Linear(H,1)` (critic); the actor also owns a
//! state-independent `actor_logstd` of length `act`.
//!
//! All parameters of one network live in one contiguous `Vec<f32>`, laid out tensor after tensor in the
//! order of [`Arch::actor_tensors`] / [`Arch::critic_tensors`]; weights are row-major `[out, in]`, as in
//! PyTorch, so a tensor's bytes are the same in memory, in a snapshot and in a safetensors checkpoint.

use serde::{Deserialize, Serialize};

/// Which network of the actor-critic pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Net {
    /// Gaussian policy: MLP mean plus `actor_logstd`.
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
}

/// One named tensor inside a flat parameter vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// PyTorch-style checkpoint name, e.g. `actor_mean.fc1.weight`, `critic.value.bias`, `actor_logstd`.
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

/// Network sizes; everything else about the architecture is fixed (docs/algorithms/stream-ac.md (S1)).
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
    /// LayerNorm (with affine, eps 1e-5) before each hidden tanh.
    pub layer_norm: bool,
}

/// LayerNorm epsilon, PyTorch's default (docs/algorithms/layernorm.md).
pub const LN_EPS: f32 = 1e-5;

impl Arch {
    /// The paper's network (3 × 256, tanh) for the given task sizes.
    pub fn paper(obs_dim: usize, act_dim: usize, layer_norm: bool) -> Self {
        Self { obs_dim, act_dim, hidden: 256, hidden_layers: 3, layer_norm }
    }

    /// A stable 64-bit identifier of the architecture, carried in every weight snapshot so that a peer
    /// built for another network refuses it. Layout: version(8) | ln(1) | layers(7) | hidden(16) |
    /// obs(16) | act(16).
    pub fn id(&self) -> u64 {
        const LAYOUT_VERSION: u64 = 1;
        (LAYOUT_VERSION << 56)
            | ((self.layer_norm as u64) << 55)
            | ((self.hidden_layers as u64 & 0x7f) << 48)
            | ((self.hidden as u64 & 0xffff) << 32)
            | ((self.obs_dim as u64 & 0xffff) << 16)
            | (self.act_dim as u64 & 0xffff)
    }

    /// Input and output width of linear layer `layer` (0-based, the head is `hidden_layers`).
    pub fn linear_dims(&self, net: Net, layer: usize) -> (usize, usize) {
        let fan_in = if layer == 0 { self.obs_dim } else { self.hidden };
        let fan_out = if layer < self.hidden_layers {
            self.hidden
        } else {
            match net {
                Net::Actor => self.act_dim,
                Net::Critic => 1,
            }
        };
        (fan_in, fan_out)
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
            push(format!("{prefix}.{lname}.weight"), TensorRole::Weight { layer }, vec![fan_out, fan_in]);
            push(format!("{prefix}.{lname}.bias"), TensorRole::Bias { layer }, vec![fan_out]);
            if self.layer_norm && layer < self.hidden_layers {
                let ln = format!("{prefix}.ln{}", layer + 1);
                push(format!("{ln}.weight"), TensorRole::LnWeight { layer }, vec![fan_out]);
                push(format!("{ln}.bias"), TensorRole::LnBias { layer }, vec![fan_out]);
            }
        }
        if net == Net::Actor {
            push("actor_logstd".to_string(), TensorRole::LogStd, vec![1, self.act_dim]);
        }
        out
    }

    /// The actor's tensors in flat-vector order (ends with `actor_logstd`).
    pub fn actor_tensors(&self) -> Vec<TensorSpec> {
        self.tensors(Net::Actor)
    }

    /// The critic's tensors in flat-vector order.
    pub fn critic_tensors(&self) -> Vec<TensorSpec> {
        self.tensors(Net::Critic)
    }

    /// Total actor parameters (MLP mean + log-std).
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
}
