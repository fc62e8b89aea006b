//! `learner.method`: the learning methods, and the defaults that depend on the method.

use serde::{Deserialize, Serialize};

use super::PpoConfig;

/// Learning methods, with the paper's names (docs/algorithms/stream-ac.md; docs/algorithms/adam.md;
/// docs/algorithms/cbp.md; docs/algorithms/ppo.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    /// Adam TD(0) advantage actor-critic (docs/algorithms/adam.md).
    #[serde(rename = "adam")]
    Adam,
    /// Stream-AC(λ) with ObGD (docs/algorithms/obgd.md (O1)–(O5)).
    #[serde(rename = "obgd")]
    ObGd,
    /// Stream-AC(λ) with AdaptiveObGD (docs/algorithms/obgd.md (O6)–(O10)).
    #[serde(rename = "adaptive-obgd")]
    AdaptiveObGd,
    /// AdaptiveObGD with continual backpropagation (docs/algorithms/cbp.md).
    #[serde(rename = "adaptive-obgd+cbp")]
    AdaptiveObGdCbp,
    /// AdaptiveObGD on LayerNorm networks (docs/algorithms/layernorm.md).
    #[serde(rename = "adaptive-obgd+ln")]
    AdaptiveObGdLn,
    /// Batch PPO adaptation after a warm start, single world, 2048-step rollouts (docs/algorithms/ppo.md).
    #[serde(rename = "ppo")]
    Ppo,
    /// Batch PPO adaptation from step 0, no warm start (docs/algorithms/ppo.md).
    #[serde(rename = "ppo-no-warm-start")]
    PpoNoWarmStart,
}

impl Method {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Adam => "adam",
            Method::ObGd => "obgd",
            Method::AdaptiveObGd => "adaptive-obgd",
            Method::AdaptiveObGdCbp => "adaptive-obgd+cbp",
            Method::AdaptiveObGdLn => "adaptive-obgd+ln",
            Method::Ppo => "ppo",
            Method::PpoNoWarmStart => "ppo-no-warm-start",
        }
    }
    /// Whether the method's networks carry LayerNorm.
    pub fn layer_norm(self) -> bool {
        matches!(self, Method::AdaptiveObGdLn)
    }

    /// Whether the method is batch PPO (rollouts and minibatch epochs) rather than a stream learner.
    pub fn is_ppo(self) -> bool {
        matches!(self, Method::Ppo | Method::PpoNoWarmStart)
    }
}

/// The defaults that depend on the method, written here only: [`super::LearnerConfig::fill_defaults`]
/// writes them into a config, and the accessors of an unfilled one fall back on them.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodDefaults {
    /// Step size α: the ObGD family's 1.0 (docs/algorithms/stream-ac.md, "Defaults"), Adam's 3e-8
    /// (docs/algorithms/adam.md).
    pub lr: f32,
    /// Entropy coefficient: the ObGD family's 0.01, Adam's 0.0.
    pub entropy_coeff: f32,
    /// The batch-PPO preset that `[learner.ppo]` is filled from (docs/algorithms/ppo.md); none for a
    /// stream method.
    pub ppo: Option<PpoConfig>,
}

impl Method {
    /// This method's defaults.
    pub fn defaults(self) -> MethodDefaults {
        let stream = |lr, entropy_coeff| MethodDefaults { lr, entropy_coeff, ppo: None };
        // PPO steps with its preset's own lr and entropy bonus; `learner.lr` and
        // `learner.entropy_coeff` still take the stream defaults, as the saved configs of PPO runs have them.
        let ppo = |preset| MethodDefaults { ppo: Some(preset), ..stream(1.0, 0.01) };
        match self {
            Method::Adam => stream(3e-8, 0.0),
            Method::ObGd | Method::AdaptiveObGd | Method::AdaptiveObGdCbp | Method::AdaptiveObGdLn => stream(1.0, 0.01),
            Method::Ppo => ppo(PpoConfig::adapt_warm_start()),
            Method::PpoNoWarmStart => ppo(PpoConfig::adapt_no_warm_start()),
        }
    }
}
