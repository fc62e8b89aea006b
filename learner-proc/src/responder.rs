//! The learner's side of the lockstep stream: each [`Step`] completes a transition, which is learned
//! from at once (batch size 1), and is answered with the next [`Action`].
//!
//! Shared by the learner-proc binary (over iceoryx2) and the in-process runner, so both make the same
//! updates and random draws in the same order. Two orders exist:
//! * lockstep (default, the paper's semantics): update on `(s, a, r, s')`, then sample `a' ~ π(s')` with
//!   the updated weights and answer;
//! * overlapped (`pipeline.overlap`): sample `a' ~ π(s')` with the *pre-update* weights, answer at once,
//!   then update while the world steps. The behaviour policy then lags the learned one by one update.
//!
//! In lockstep, learner-proc also uses the time the world steps ([`Responder::set_use_world_time`]):
//! it answers once δ and the actor's step are done and runs the critic's step, and what of the next
//! update needs no new data, before the next step arrives. That changes when work is done, not what.

use common::config::RunConfig;
use common::wire::{
    Action, PROTOCOL_VERSION, Phase, SnapshotHeader, Step, WireError, action_flags, check_seq, flags, snapshot_len,
};
use nn::Arch;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use common::resume::{self, Part, StateError};
use serde::{Deserialize, Serialize};

use crate::learner::{Learner, LearnerState};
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
    /// A checkpoint could not be written or read.
    #[error(transparent)]
    State(#[from] StateError),
    /// A resume checkpoint that is not of this run's config.
    #[error("resume checkpoint does not fit this run: {0}")]
    Mismatch(&'static str),
}

/// An answer as sent (or withheld at a clean shutdown), resent first when a run resumes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedAction {
    /// Its sequence number.
    pub seq: u64,
    /// Its flags.
    pub flags: u32,
    /// The action; empty for an acknowledgement.
    pub act: Vec<f32>,
}

/// A snapshot published to eval-proc whose evaluation was not yet reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedSnapshot {
    /// Phase at publication.
    pub phase: u32,
    /// Update count of the weights.
    pub step: u64,
    /// Snapshot number.
    pub index: u64,
    /// Actor parameters [+ normaliser statistics].
    pub payload: Vec<f32>,
}

/// The learner's part of a resume checkpoint (`common::resume::Part::Learner`): its state right after
/// it handled the step that completed the checkpoint's transition, with the eval progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerCheckpoint {
    /// Config seed, checked on restore.
    pub seed: u64,
    /// Weights, traces, optimizer moments and counters, CBP, normaliser, RNG.
    pub learner: LearnerState,
    /// Position in the evaluation schedule.
    pub next_eval: usize,
    /// Snapshots published so far.
    pub snapshot_index: u64,
    /// Sequence number expected next.
    pub expect_seq: u64,
    /// s of the transition in progress.
    pub obs: Vec<f32>,
    /// a of the transition in progress.
    pub action: Vec<f32>,
    /// `obs`/`action` are valid.
    pub has_state: bool,
    /// Phase of the latest step.
    pub phase: u32,
    /// Episodes finished.
    pub episodes: u64,
    /// Return of the running episode.
    pub ep_return: f64,
    /// Return of the last finished episode.
    pub last_return: f64,
    /// The answer to the last step.
    pub answer: SavedAction,
    /// Snapshots not yet reported evaluated, oldest first: republished on resume (eval progress).
    pub unevaluated: Vec<SavedSnapshot>,
}

/// What the learner did with a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Handled {
    /// An update was made (or, in overlapped mode, is pending in [`Responder::finish_step`]).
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

/// The learner-proc end of the stream: it answers each [`Step`] with an [`Action`], learning from the
/// transition the step completes, and keeps the stream's bookkeeping (sequence, episodes, snapshots,
/// checkpoints) around the [`Learner`].
pub struct Responder {
    learner: Learner,
    steps_total: u64,
    overlap: bool,
    use_world_time: bool,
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
    /// The answer to the last step.
    answer: SavedAction,
    /// Published snapshots awaiting their report (three-process runs only).
    unevaluated: VecDeque<SavedSnapshot>,
    checkpoint_every: u64,
    checkpoint_keep: usize,
    /// The update just made completes a transition at which a checkpoint is due.
    checkpoint_due: bool,
}

impl Responder {
    /// A learner for `cfg` on a task with the given sizes.
    pub fn new(cfg: &RunConfig, obs_dim: usize, act_dim: usize) -> Result<Self, StreamError> {
        let arch = cfg.arch(obs_dim, act_dim);
        let learner = Learner::new(&cfg.learner, arch, cfg.seed)?;
        Ok(Self {
            learner,
            steps_total: cfg.steps,
            overlap: cfg.pipeline.overlap,
            use_world_time: false,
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
            answer: SavedAction { seq: 0, flags: 0, act: Vec::new() },
            unevaluated: VecDeque::new(),
            checkpoint_every: cfg.checkpoint.every,
            checkpoint_keep: cfg.checkpoint.keep,
            checkpoint_due: false,
        })
    }

    /// The state of a resume checkpoint. Refuses (naming the step and the quantity) if a weight is not
    /// finite, so a diverged learner never overwrites the last good checkpoint.
    pub fn checkpoint(&mut self) -> Result<LearnerCheckpoint, StreamError> {
        if self.pending.is_some() {
            return Err(StreamError::Protocol { seq: self.expect_seq, message: "checkpoint with an update pending" });
        }
        self.learner.settle();
        self.check_weights()?;
        Ok(LearnerCheckpoint {
            seed: self.seed,
            learner: self.learner.state(),
            next_eval: self.next_eval,
            snapshot_index: self.snapshot_index,
            expect_seq: self.expect_seq,
            obs: self.obs.clone(),
            action: self.action.clone(),
            has_state: self.has_state,
            phase: self.phase as u32,
            episodes: self.episodes,
            ep_return: self.ep_return,
            last_return: self.last_return,
            answer: self.answer.clone(),
            unevaluated: self.unevaluated.iter().cloned().collect(),
        })
    }

    /// Write the checkpoint of the current step into `run_dir` (atomically; older ones beyond
    /// `checkpoint.keep` deleted).
    pub fn save_checkpoint(&mut self, run_dir: &Path) -> Result<PathBuf, StreamError> {
        let c = self.checkpoint()?;
        self.checkpoint_due = false;
        Ok(resume::write_part(run_dir, self.step_count(), Part::Learner, &c, self.checkpoint_keep)?)
    }

    /// Continue from a checkpoint of a run of the same config. The caller then republishes
    /// [`Self::unevaluated`] and sends [`Self::write_answer`] before receiving the next step.
    pub fn restore(&mut self, c: LearnerCheckpoint) -> Result<(), StreamError> {
        if c.seed != self.seed {
            return Err(StreamError::Mismatch("it was written by a run of another seed"));
        }
        if c.obs.len() != self.obs.len() || c.action.len() != self.action.len() || c.next_eval > self.eval_steps.len() {
            return Err(StreamError::Mismatch("it was written for another task or evaluation schedule"));
        }
        self.learner.restore(c.learner)?;
        self.next_eval = c.next_eval;
        self.snapshot_index = c.snapshot_index;
        self.expect_seq = c.expect_seq;
        self.obs = c.obs;
        self.action = c.action;
        self.has_state = c.has_state;
        self.phase = Phase::from_u32(c.phase);
        self.episodes = c.episodes;
        self.ep_return = c.ep_return;
        self.last_return = c.last_return;
        self.answer = c.answer;
        self.unevaluated = c.unevaluated.into();
        Ok(())
    }

    /// `Err(Diverged)` naming the first network with a non-finite weight.
    pub fn check_weights(&mut self) -> Result<(), StreamError> {
        let step = self.learner.step_count();
        self.learner.weights_finite().map_err(|quantity| StreamError::Diverged { step, quantity })
    }

    /// Whether the update just made completes a transition at which the run checkpoints (every
    /// `checkpoint.every` updates, short of the last); the world checkpoints the same step.
    pub fn checkpoint_due(&self) -> bool {
        self.checkpoint_due && self.pending.is_none()
    }

    /// Write the answer to the last step again (the first message of a resumed run).
    pub fn write_answer(&self, out: &mut Action) {
        let a = &self.answer;
        let act = (!a.act.is_empty()).then_some(&a.act[..]);
        self.write_action(out, a.seq, act, a.flags & action_flags::STOP != 0);
    }

    /// Clean shutdown: replace the answer just written into `out` (kept as [`Self::write_answer`]'s)
    /// by `STOP | CHECKPOINT`, which makes the world save its state unchanged and stop.
    pub fn withhold_answer(&mut self, out: &mut Action) {
        self.write_action(out, self.answer.seq, None, true);
        out.flags |= action_flags::CHECKPOINT;
    }

    /// Remember a snapshot just published (with [`Self::snapshot_payload`]) until eval-proc reports it.
    pub fn published(&mut self, h: &SnapshotHeader) {
        self.unevaluated.push_back(SavedSnapshot {
            phase: h.phase,
            step: h.step,
            index: h.index,
            payload: self.payload.clone(),
        });
    }

    /// eval-proc reported the evaluation of snapshot `index`.
    pub fn evaluated(&mut self, index: u64) -> Result<(), StreamError> {
        match self.unevaluated.front() {
            Some(s) if s.index == index => {
                self.unevaluated.pop_front();
                Ok(())
            }
            _ => Err(StreamError::Protocol { seq: index, message: "report of a snapshot not awaiting evaluation" }),
        }
    }

    /// Published snapshots whose evaluation was not reported yet, oldest first.
    pub fn unevaluated(&self) -> impl ExactSizeIterator<Item = (SnapshotHeader, &[f32])> {
        let arch = self.learner.arch();
        let (protocol, seed) = (self.protocol, self.seed);
        let param_count = snapshot_len(arch.actor_param_count(), arch.obs_dim, self.normalize_obs) as u64;
        self.unevaluated.iter().map(move |s| {
            let h = SnapshotHeader {
                protocol,
                phase: s.phase,
                step: s.step,
                seed,
                arch_id: arch.id(),
                param_count,
                index: s.index,
            };
            (h, &s.payload[..])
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
    /// Refuses a non-finite actor (naming the step), so eval-proc never scores diverged weights.
    pub fn snapshot_payload(&mut self) -> Result<&[f32], StreamError> {
        self.payload.clear();
        self.payload.extend_from_slice(self.learner.actor_params());
        if let Some((mean, inv_std)) = self.learner.obs_normalization() {
            self.payload.extend_from_slice(&mean);
            self.payload.extend_from_slice(&inv_std);
        }
        if !self.payload.iter().all(|w| w.is_finite()) {
            return Err(StreamError::Diverged { step: self.learner.step_count(), quantity: "actor weight" });
        }
        Ok(&self.payload)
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
        self.learner
            .learn(&t, self.use_world_time)
            .map_err(|quantity| StreamError::Diverged { step: self.learner.step_count(), quantity })?;
        let k = self.learner.step_count();
        self.checkpoint_due =
            self.checkpoint_every > 0 && k.is_multiple_of(self.checkpoint_every) && k < self.steps_total;
        Ok(())
    }

    /// Handle one step and write the answer into `out` (left untouched on error).
    pub fn on_step(&mut self, step: &Step, out: &mut Action) -> Result<Handled, StreamError> {
        self.checkpoint_due = false;
        let handled = self.handle(step, out)?;
        self.answer.seq = out.seq;
        self.answer.flags = out.flags;
        self.answer.act.clear();
        self.answer.act.extend_from_slice(out.act());
        Ok(handled)
    }

    fn handle(&mut self, step: &Step, out: &mut Action) -> Result<Handled, StreamError> {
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

    /// Answer the world as soon as the actor has stepped, and finish each update (the critic's
    /// step) and start the next one in [`Self::prepare_next`], while the world steps. Same bits;
    /// off by default (an in-process loop has no world time to use). Lockstep mode only: ignored
    /// when overlapped.
    pub fn set_use_world_time(&mut self, on: bool) {
        self.use_world_time = on && !self.overlap;
    }

    /// While the world steps on the answer just sent (with [`Self::set_use_world_time`]): the rest of
    /// the last update and the part of the coming one that needs neither its reward nor its next
    /// observation ([`Learner::prepare`]). Call it after the answer is sent and after any
    /// checkpoint of this step.
    pub fn prepare_next(&mut self) {
        if !self.use_world_time {
            return;
        }
        if self.has_state && self.pending.is_none() {
            self.learner.prepare(&self.obs, &self.action);
        } else {
            self.learner.settle();
        }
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
