//! The learner's side of the lockstep stream: each [`Step`] completes a transition, which is learned
//! from at once (batch size 1), and is answered with the next [`Action`].
//!
//! Shared by the learner-proc binary (over iceoryx2) and the in-process runner, so both make the same
//! updates and random draws in the same order. Two orders exist:
//! * lockstep (default, the paper's semantics): update on `(s, a, r, s')`, then sample `a' ~ π(s')` with
//!   the updated weights and answer;
//! * overlapped (`pipeline.overlap`): sample `a' ~ π(s')` with the *pre-update* weights, answer at once,
//!   then update while the world steps. The behaviour policy then lags the learned one by one update.

use common::config::RunConfig;
use common::nn::Arch;
use common::wire::{
    Action, PROTOCOL_VERSION, Phase, SnapshotHeader, Step, WireError, action_flags, check_seq, flags, snapshot_len,
};

use crate::learner::Learner;
use crate::{LearnerError, Transition};

/// Why the stream could not continue.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// A malformed or out-of-sequence message.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The learner could not be built or saved.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// A step that is not the start of an episode arrived without a state to complete.
    #[error("Step seq {seq}: {message}")]
    Protocol {
        /// Sequence number of the offending step.
        seq: u64,
        /// What was wrong.
        message: &'static str,
    },
    /// A non-finite TD error or action: never propagated into the world.
    #[error("step {step}: non-finite {quantity}; stopping before it reaches the world")]
    Diverged {
        /// Update count at which it happened.
        step: u64,
        /// What was not finite.
        quantity: &'static str,
    },
    /// Transport failure.
    #[error(transparent)]
    Ipc(#[from] common::ipc::IpcError),
}

/// What the learner did with a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Handled {
    /// An update was made (or, in overlapped mode, is pending in [`LearnerStream::finish_step`]).
    pub transition: bool,
    /// The step ended an episode.
    pub episode_end: bool,
    /// The answer carries `STOP`: all steps are done.
    pub stop: bool,
}

/// A transition whose update was deferred until after the answer was sent (overlapped mode).
struct Pending {
    reward: f32,
    terminated: bool,
    truncated: bool,
}

/// Learner plus the stream bookkeeping around it.
pub struct LearnerStream {
    learner: Learner,
    steps_total: u64,
    overlap: bool,
    eval_steps: Vec<u64>,
    next_eval: usize,
    snapshot_index: u64,
    seed: u64,
    /// Sequence number expected next.
    expect_seq: u64,
    /// s and a of the transition in progress (valid when `has_state`).
    obs: Vec<f32>,
    action: Vec<f32>,
    /// s' and a' while an overlapped update is pending.
    next_obs: Vec<f32>,
    next_action: Vec<f32>,
    has_state: bool,
    pending: Option<Pending>,
    phase: Phase,
    /// Snapshot payload buffer (actor parameters [+ normaliser statistics]).
    payload: Vec<f32>,
    /// Episodes finished.
    pub episodes: u64,
    /// Return of the running episode.
    pub ep_return: f64,
    /// Return of the last finished episode.
    pub last_return: f64,
    protocol: u32,
    normalize_obs: bool,
}

impl LearnerStream {
    /// A learner for `cfg` on a task with the given sizes.
    pub fn new(cfg: &RunConfig, obs_dim: usize, act_dim: usize) -> Result<Self, StreamError> {
        let arch = cfg.arch(obs_dim, act_dim);
        let learner = Learner::new(&cfg.learner, arch, cfg.seed)?;
        Ok(Self {
            learner,
            steps_total: cfg.steps,
            overlap: cfg.pipeline.overlap,
            eval_steps: cfg.eval.eval_steps(cfg.steps),
            next_eval: 0,
            snapshot_index: 0,
            seed: cfg.seed,
            expect_seq: 0,
            obs: vec![0.0; obs_dim],
            action: vec![0.0; act_dim],
            next_obs: vec![0.0; obs_dim],
            next_action: vec![0.0; act_dim],
            has_state: false,
            pending: None,
            phase: Phase::WarmStart,
            payload: Vec::new(),
            episodes: 0,
            ep_return: 0.0,
            last_return: 0.0,
            protocol: PROTOCOL_VERSION,
            normalize_obs: cfg.learner.normalize_obs,
        })
    }

    /// Write this protocol version into actions and snapshots (tests of the version check only).
    pub fn set_protocol_version(&mut self, v: u32) {
        self.protocol = v;
    }

    /// The network architecture.
    pub fn arch(&self) -> Arch {
        self.learner.arch()
    }

    /// The learner itself (weights, saving).
    pub fn learner(&mut self) -> &mut Learner {
        &mut self.learner
    }

    /// Updates done.
    pub fn step_count(&self) -> u64 {
        self.learner.step_count()
    }

    /// Phase of the latest step.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Snapshots the schedule asks for in total.
    pub fn snapshots_total(&self) -> usize {
        self.eval_steps.len()
    }

    /// If the schedule wants a snapshot of the current weights, its header (the caller then publishes
    /// [`Self::snapshot_payload`]). Call after every handled step and once before the first.
    pub fn snapshot_due(&mut self) -> Option<SnapshotHeader> {
        let k = self.learner.step_count();
        if self.pending.is_some() || self.eval_steps.get(self.next_eval) != Some(&k) {
            return None;
        }
        self.next_eval += 1;
        let arch = self.learner.arch();
        let h = SnapshotHeader {
            protocol: self.protocol,
            phase: self.phase as u32,
            step: k,
            seed: self.seed,
            arch_id: arch.id(),
            param_count: snapshot_len(arch.actor_param_count(), arch.obs_dim, self.normalize_obs) as u64,
            index: self.snapshot_index,
        };
        self.snapshot_index += 1;
        Some(h)
    }

    /// The snapshot payload: the actor's current flat parameters, then (with observation
    /// normalisation) the normaliser's means and inverse standard deviations ([`snapshot_len`]).
    pub fn snapshot_payload(&mut self) -> &[f32] {
        self.payload.clear();
        self.payload.extend_from_slice(self.learner.actor_params());
        if let Some((mean, inv_std)) = self.learner.obs_normalization() {
            self.payload.extend_from_slice(&mean);
            self.payload.extend_from_slice(&inv_std);
        }
        &self.payload
    }

    fn check_action(&self) -> Result<(), StreamError> {
        if self.action.iter().all(|a| a.is_finite()) {
            Ok(())
        } else {
            Err(StreamError::Diverged { step: self.learner.step_count(), quantity: "action" })
        }
    }

    fn write_action(&self, out: &mut Action, seq: u64, act: Option<&[f32]>, stop: bool) {
        out.protocol = self.protocol;
        out.seq = seq;
        out.flags = if stop { action_flags::STOP } else { 0 };
        match act {
            Some(a) => {
                out.act_len = a.len() as u32;
                out.act[..a.len()].copy_from_slice(a);
                out.act[a.len()..].fill(0.0);
            }
            None => {
                out.act_len = 0;
                out.act.fill(0.0);
            }
        }
    }

    /// Learn from `(obs, action, reward, next_obs)`.
    fn learn(&mut self, reward: f32, terminated: bool, truncated: bool) -> Result<(), StreamError> {
        let t = Transition {
            obs: &self.obs,
            action: &self.action,
            reward,
            next_obs: &self.next_obs,
            terminated,
            truncated,
        };
        self.learner.learn(&t).map_err(|quantity| StreamError::Diverged { step: self.learner.step_count(), quantity })
    }

    /// Handle one step and write the answer into `out` (left untouched on error).
    pub fn on_step(&mut self, step: &Step, out: &mut Action) -> Result<Handled, StreamError> {
        check_seq("Step", step.seq, self.expect_seq)?;
        step.validate(self.obs.len())?;
        if self.pending.is_some() {
            return Err(StreamError::Protocol { seq: step.seq, message: "previous update still pending" });
        }
        self.expect_seq += 1;
        self.phase = Phase::from_u32(step.phase);
        if step.has(flags::FIRST) {
            self.obs.copy_from_slice(step.obs());
            self.learner.act(&self.obs, &mut self.action);
            self.check_action()?;
            self.has_state = true;
            self.ep_return = 0.0;
            self.write_action(out, step.seq, Some(&self.action), false);
            return Ok(Handled { transition: false, episode_end: false, stop: false });
        }
        if !self.has_state {
            return Err(StreamError::Protocol { seq: step.seq, message: "transition without a first observation" });
        }
        let terminated = step.has(flags::TERMINATED);
        let truncated = step.has(flags::TRUNCATED);
        let episode_end = terminated || truncated;
        self.ep_return += step.reward as f64;
        if episode_end {
            self.episodes += 1;
            self.last_return = self.ep_return;
        }
        self.next_obs.copy_from_slice(step.obs());
        let stop = self.learner.step_count() + 1 >= self.steps_total;
        if self.overlap && !stop {
            // Answer first with the pre-update weights; learn in `finish_step`.
            if episode_end {
                self.write_action(out, step.seq, None, false);
            } else {
                self.learner.act(&self.next_obs, &mut self.next_action);
                if !self.next_action.iter().all(|a| a.is_finite()) {
                    return Err(StreamError::Diverged { step: self.learner.step_count(), quantity: "action" });
                }
                self.write_action(out, step.seq, Some(&self.next_action), false);
            }
            self.pending = Some(Pending { reward: step.reward, terminated, truncated });
            return Ok(Handled { transition: true, episode_end, stop: false });
        }
        self.learn(step.reward, terminated, truncated)?;
        if stop {
            self.has_state = false;
            self.write_action(out, step.seq, None, true);
        } else if episode_end {
            self.has_state = false;
            self.write_action(out, step.seq, None, false);
        } else {
            std::mem::swap(&mut self.obs, &mut self.next_obs);
            self.learner.act(&self.obs, &mut self.action);
            self.check_action()?;
            self.write_action(out, step.seq, Some(&self.action), false);
        }
        Ok(Handled { transition: true, episode_end, stop })
    }

    /// Overlapped mode: run the update deferred by [`Self::on_step`] (a no-op otherwise).
    pub fn finish_step(&mut self) -> Result<(), StreamError> {
        let Some(p) = self.pending.take() else { return Ok(()) };
        self.learn(p.reward, p.terminated, p.truncated)?;
        if p.terminated || p.truncated {
            self.has_state = false;
        } else {
            std::mem::swap(&mut self.obs, &mut self.next_obs);
            std::mem::swap(&mut self.action, &mut self.next_action);
        }
        Ok(())
    }
}
