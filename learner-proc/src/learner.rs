//! The learner a stream runs: a Stream-AC learner (one update per transition) or a batch-PPO baseline
//! (rollouts of transitions). A plain enum, so the per-transition path stays a direct call.

use std::path::Path;

use common::config::LearnerConfig;
use nn::Arch;

use crate::ppo_stream::{PpoStream, PpoStreamState};
use crate::stream_ac::StreamLearnerState;
use crate::{LearnerError, StreamLearner, Transition};

/// A learner's complete state (its part of a resume checkpoint).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum LearnerState {
    /// Stream-AC.
    Stream(Box<StreamLearnerState>),
    /// Batch PPO.
    Ppo(Box<PpoStreamState>),
}

/// Either kind of learner.
pub enum Learner {
    /// Stream-AC with ObGD, AdaptiveObGD (±CBP, ±LN) or Adam TD(0).
    Stream(Box<StreamLearner>),
    /// Batch PPO fed one transition at a time.
    Ppo(Box<PpoStream>),
}

impl Learner {
    /// The learner `cfg.method` names.
    pub fn new(cfg: &LearnerConfig, arch: Arch, seed: u64) -> Result<Self, LearnerError> {
        Ok(if cfg.method.is_ppo() {
            Learner::Ppo(Box::new(PpoStream::new(cfg, arch, seed)?))
        } else {
            Learner::Stream(Box::new(StreamLearner::new(cfg, arch, seed)?))
        })
    }

    /// Sample an action for `obs`.
    pub fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        match self {
            Learner::Stream(l) => l.act(obs, out),
            Learner::Ppo(l) => l.act(obs, out),
        }
    }

    /// While the world steps: the rest of the last update and the start of the next, on
    /// `(obs, action)` (Stream-AC: [`StreamLearner::prepare`]; PPO: nothing).
    pub fn prepare(&mut self, obs: &[f32], action: &[f32]) {
        if let Learner::Stream(l) = self {
            l.prepare(obs, action);
        }
    }

    /// Finish any work [`Self::learn`] left owed (Stream-AC: [`StreamLearner::settle`]).
    pub fn settle(&mut self) {
        if let Learner::Stream(l) = self {
            l.settle();
        }
    }

    /// Learn from one transition; `Err` names a non-finite quantity (never passed on to the world).
    /// With `defer`, a Stream-AC learner leaves its critic's step owed
    /// ([`StreamLearner::update_deferring_critic`]).
    pub fn learn(&mut self, t: &Transition, defer: bool) -> Result<(), &'static str> {
        match self {
            Learner::Stream(l) => {
                let info = if defer { l.update_deferring_critic(t) } else { l.update(t) };
                if info.delta.is_finite() { Ok(()) } else { Err("TD error") }
            }
            Learner::Ppo(l) => {
                let v = l.update(t);
                if v.is_finite() { Ok(()) } else { Err("value") }
            }
        }
    }

    /// The actor's current flat parameters.
    pub fn actor_params(&mut self) -> &[f32] {
        match self {
            Learner::Stream(l) => l.actor_params(),
            Learner::Ppo(l) => l.actor_params(),
        }
    }

    /// Observation-normaliser statistics `(mean, 1/std)`, if the learner normalises.
    pub fn obs_normalization(&self) -> Option<(Vec<f32>, Vec<f32>)> {
        match self {
            Learner::Stream(l) => l.obs_normalization(),
            Learner::Ppo(_) => None,
        }
    }

    /// Transitions learned from.
    pub fn step_count(&self) -> u64 {
        match self {
            Learner::Stream(l) => l.step_count(),
            Learner::Ppo(l) => l.step_count(),
        }
    }

    /// Architecture.
    pub fn arch(&self) -> Arch {
        match self {
            Learner::Stream(l) => l.arch(),
            Learner::Ppo(l) => l.arch(),
        }
    }

    /// The complete state.
    pub fn state(&self) -> LearnerState {
        match self {
            Learner::Stream(l) => LearnerState::Stream(Box::new(l.state())),
            Learner::Ppo(l) => LearnerState::Ppo(Box::new(l.state())),
        }
    }

    /// Continue from [`Self::state`] of a learner of the same config.
    pub fn restore(&mut self, s: LearnerState) -> Result<(), LearnerError> {
        match (self, s) {
            (Learner::Stream(l), LearnerState::Stream(s)) => l.restore(*s),
            (Learner::Ppo(l), LearnerState::Ppo(s)) => l.restore(*s),
            _ => Err(LearnerError::Arch("resume state of the other kind of learner (stream vs PPO)".into())),
        }
    }

    /// `Err` names the first network with a non-finite weight.
    pub fn weights_finite(&mut self) -> Result<(), &'static str> {
        match self {
            Learner::Stream(l) => l.weights_finite(),
            Learner::Ppo(l) => {
                if !l.actor_params().iter().all(|w| w.is_finite()) {
                    Err("actor weight")
                } else if !l.critic_params().iter().all(|w| w.is_finite()) {
                    Err("critic weight")
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Test hook of the divergence guard (stream learners): make a critic weight NaN.
    #[doc(hidden)]
    pub fn poison_for_testing(&mut self) {
        if let Learner::Stream(l) = self {
            l.poison_for_testing();
        }
    }

    /// Save actor and critic as safetensors.
    pub fn save(&mut self, path: &Path) -> Result<(), LearnerError> {
        match self {
            Learner::Stream(l) => l.save(path),
            Learner::Ppo(l) => l.save(path),
        }
    }
}
