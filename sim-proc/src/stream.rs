//! The training world's side of the lockstep stream: turns each [`Action`] into the next [`Step`].
//!
//! Shared by the sim-proc binary (over iceoryx2) and the in-process runner (direct calls), so both
//! produce the same sequence of steps for the same config and seed. Protocol (docs/protocol.md):
//! `Step{seq=0, FIRST}` carries the first observation; each `Action{seq=n}` answers `Step{seq=n}`; an
//! acknowledgement (`act_len = 0`) after a terminated/truncated step asks for a reset, answered by a
//! `FIRST` step; the `STOP` flag ends the stream.

use std::time::Instant;

use common::config::{RunConfig, ScenarioConfig};
use common::records::{EpisodeRecord, EpisodesCsv, Latency};
use common::wire::{Action, MAX_OBS, PROTOCOL_VERSION, Step, WireError, action_flags, check_seq, flags};
use nn::rng::{Role, StreamRng, rng_for};

use crate::{Env, SimError};

/// Why the stream could not continue.
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// A malformed or out-of-sequence message.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The world could not be built.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// An action arrived for a finished episode, or an acknowledgement for a running one.
    #[error("Action seq {seq}: {message}")]
    Protocol {
        /// Sequence number of the offending action.
        seq: u64,
        /// What was wrong.
        message: &'static str,
    },
    /// Writing `episodes.csv` failed.
    #[error(transparent)]
    Record(#[from] common::records::RecordError),
    /// Transport failure.
    #[error(transparent)]
    Ipc(#[from] common::ipc::IpcError),
    /// A checkpoint could not be written or read.
    #[error(transparent)]
    State(#[from] common::resume::StateError),
}

/// What the world does after an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Advance {
    /// A new step was written; send it.
    Continue,
    /// The learner is done; stop the stream.
    Stop,
    /// Clean shutdown: the learner saved its checkpoint at this step; save ours ([`TrainingWorld::save_checkpoint`],
    /// the state is untouched by this action) and stop.
    Checkpoint,
}

/// The training world's part of a resume checkpoint (`common::resume::Part::Sim`): its state after
/// publishing the step that completed the checkpoint's transition, awaiting the learner's answer.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct SimCheckpoint {
    /// Config seed, checked on restore.
    pub seed: u64,
    /// The world.
    pub env: crate::EnvState,
    /// Reset draws.
    pub rng: StreamRng,
    /// Sequence number of the last step written.
    pub seq: u64,
    /// Transitions completed.
    pub step: u64,
    /// Current episode index.
    pub episode: u64,
    /// Return of the running episode.
    pub ep_return: f64,
    /// Length of the running episode.
    pub ep_len: u32,
    /// The next action must be an acknowledgement.
    pub awaiting_reset: bool,
}

/// The training world, its RNG, the scenario schedule and the episode bookkeeping.
pub struct TrainingWorld {
    env: Env,
    scenario: ScenarioConfig,
    rng: StreamRng,
    /// Sequence number of the last step written.
    seq: u64,
    /// Transitions completed.
    step: u64,
    /// Current episode index.
    episode: u64,
    ep_return: f64,
    ep_len: u32,
    /// The last step ended the episode; the next action must be an acknowledgement.
    awaiting_reset: bool,
    /// Protocol version written into steps (only changed to emulate an old peer in tests).
    protocol: u32,
    episodes: Option<EpisodesCsv>,
    /// Flush `episodes.csv` whenever this many transitions are done (the eval cadence), so a killed run
    /// loses at most the rows since the last evaluation.
    flush_every: u64,
    /// Checkpoint cadence (0: none) and how many to keep.
    checkpoint_every: u64,
    checkpoint_keep: usize,
    steps_total: u64,
    seed: u64,
    /// The last step written completed a transition at which a checkpoint is due.
    checkpoint_due: bool,
    /// Physics time per control step.
    pub latency: Latency,
}

impl TrainingWorld {
    /// Build the training world of `cfg`; its RNG is `(seed, Sim, 0)`.
    pub fn new(cfg: &RunConfig, episodes: Option<EpisodesCsv>) -> Result<Self, StreamError> {
        Self::with_env(cfg, Env::new(&cfg.task, &cfg.scenario)?, episodes)
    }

    /// [`Self::new`] on a world built elsewhere (an external world, [`Env::external`]).
    pub fn with_env(cfg: &RunConfig, env: Env, episodes: Option<EpisodesCsv>) -> Result<Self, StreamError> {
        Ok(Self {
            env,
            scenario: cfg.scenario.clone(),
            rng: rng_for(cfg.seed, Role::Sim, 0),
            seq: 0,
            step: 0,
            episode: 0,
            ep_return: 0.0,
            ep_len: 0,
            awaiting_reset: false,
            protocol: PROTOCOL_VERSION,
            episodes,
            flush_every: cfg.eval.every,
            checkpoint_every: cfg.checkpoint.every,
            checkpoint_keep: cfg.checkpoint.keep,
            steps_total: cfg.steps,
            seed: cfg.seed,
            checkpoint_due: false,
            latency: Latency::new(),
        })
    }

    /// The state of a resume checkpoint.
    pub fn checkpoint(&self) -> SimCheckpoint {
        SimCheckpoint {
            seed: self.seed,
            env: self.env.state(),
            rng: self.rng.clone(),
            seq: self.seq,
            step: self.step,
            episode: self.episode,
            ep_return: self.ep_return,
            ep_len: self.ep_len,
            awaiting_reset: self.awaiting_reset,
        }
    }

    /// Continue from a checkpoint of a world of the same config: the next message is the learner's
    /// answer to `Step{seq}` (no `begin`).
    pub fn restore(&mut self, c: &SimCheckpoint) -> Result<(), StreamError> {
        if c.seed != self.seed {
            return Err(
                SimError::State(format!("checkpoint of seed {}, this run has seed {}", c.seed, self.seed)).into()
            );
        }
        self.env.restore_state(&c.env)?;
        self.rng = c.rng.clone();
        self.seq = c.seq;
        self.step = c.step;
        self.episode = c.episode;
        self.ep_return = c.ep_return;
        self.ep_len = c.ep_len;
        self.awaiting_reset = c.awaiting_reset;
        Ok(())
    }

    /// Whether the step just written completed a transition at which the run checkpoints (every
    /// `checkpoint.every` transitions, short of the last). The learner checkpoints the same step.
    pub fn checkpoint_due(&self) -> bool {
        self.checkpoint_due
    }

    /// Flush `episodes.csv` and write this world's part of the checkpoint at the current step into
    /// `run_dir` (atomically; older ones beyond `checkpoint.keep` deleted).
    pub fn save_checkpoint(&mut self, run_dir: &std::path::Path) -> Result<std::path::PathBuf, StreamError> {
        self.flush()?;
        let c = self.checkpoint();
        Ok(common::resume::write_part(run_dir, self.step, common::resume::Part::Sim, &c, self.checkpoint_keep)?)
    }

    /// Write this protocol version into steps (tests of the version check only).
    pub fn set_protocol_version(&mut self, v: u32) {
        self.protocol = v;
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.env.act_dim()
    }

    /// Transitions completed.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    fn header(&self, out: &mut Step, step_flags: u32, reward: f32) {
        out.protocol = self.protocol;
        out.seq = self.seq;
        out.step = self.step;
        out.episode = self.episode;
        out.reward = reward;
        out.flags = step_flags;
        out.phase = self.scenario.phase_at(self.step) as u32;
        let obs = self.env.obs();
        debug_assert!(obs.len() <= MAX_OBS);
        out.obs_len = obs.len() as u32;
        out.obs[..obs.len()].copy_from_slice(obs);
        out.obs[obs.len()..].fill(0.0);
    }

    fn reset(&mut self, out: &mut Step) {
        // Goal offsets latch at reset, so the schedule must be current first.
        self.env.set_stream_step(self.step);
        self.env.reset(&mut self.rng);
        self.ep_return = 0.0;
        self.ep_len = 0;
        self.awaiting_reset = false;
        self.header(out, flags::FIRST, 0.0);
    }

    /// Start the stream: reset and write `Step{seq=0, FIRST}`. An external world's failure to reset
    /// is kept for [`Self::take_env_error`].
    pub fn begin(&mut self, out: &mut Step) {
        self.seq = 0;
        self.reset(out);
    }

    /// The failure of an external world's last reset or step, if any ([`Env::take_error`]).
    pub fn take_env_error(&mut self) -> Option<StreamError> {
        self.env.take_error().map(StreamError::Sim)
    }

    /// Apply the learner's answer to the last step and write the next step into `out` (left untouched on
    /// error, so a caller writing straight into shared memory can drop it unsent).
    pub fn advance(&mut self, action: &Action, out: &mut Step) -> Result<Advance, StreamError> {
        check_seq("Action", action.seq, self.seq)?;
        action.validate(self.env.act_dim(), true)?;
        self.checkpoint_due = false;
        if action.flags & action_flags::CHECKPOINT != 0 {
            return Ok(Advance::Checkpoint);
        }
        if action.flags & action_flags::STOP != 0 {
            self.flush()?;
            return Ok(Advance::Stop);
        }
        let ack = action.act_len == 0;
        if ack != self.awaiting_reset {
            let message = if ack {
                "acknowledgement for a running episode (expected an action)"
            } else {
                "action for a finished episode (expected an acknowledgement)"
            };
            return Err(StreamError::Protocol { seq: action.seq, message });
        }
        self.seq += 1;
        if ack {
            self.episode += 1;
            self.reset(out);
            if let Some(e) = self.take_env_error() {
                return Err(e);
            }
            return Ok(Advance::Continue);
        }
        self.env.set_stream_step(self.step);
        let t0 = Instant::now();
        let o = self.env.step(action.act());
        self.latency.record("sim_step", t0.elapsed());
        if let Some(e) = self.take_env_error() {
            return Err(e);
        }
        let phase = self.scenario.phase_at(self.step);
        self.step += 1;
        self.ep_return += o.reward as f64;
        self.ep_len += 1;
        let mut f = 0;
        if o.terminated {
            f |= flags::TERMINATED;
        }
        if o.truncated {
            f |= flags::TRUNCATED;
        }
        if o.success {
            f |= flags::SUCCESS;
        }
        self.header(out, f, o.reward);
        self.checkpoint_due = self.checkpoint_every > 0
            && self.step.is_multiple_of(self.checkpoint_every)
            && self.step < self.steps_total;
        if self.flush_every > 0 && self.step.is_multiple_of(self.flush_every) {
            self.flush()?;
        }
        if o.terminated || o.truncated {
            self.awaiting_reset = true;
            if let Some(csv) = &mut self.episodes {
                csv.append(&EpisodeRecord {
                    episode: self.episode,
                    end_step: self.step,
                    ret: self.ep_return,
                    length: self.ep_len,
                    success: o.success,
                    terminated: o.terminated,
                    truncated: o.truncated,
                    phase,
                })?;
            }
        }
        Ok(Advance::Continue)
    }

    /// The learner's action is late: hold the drive targets for one control step (docs/protocol.md,
    /// "late actions"). The stream is unchanged: the action, when it comes, answers the last step
    /// published and acts on the world as it is then. Returns the control steps held in this session.
    pub fn hold(&mut self) -> u64 {
        let t0 = Instant::now();
        self.env.hold_targets();
        self.latency.record("held_step", t0.elapsed());
        self.latency.count("held_step")
    }

    /// Flush `episodes.csv`.
    pub fn flush(&mut self) -> Result<(), StreamError> {
        if let Some(csv) = &mut self.episodes {
            csv.flush()?;
        }
        Ok(())
    }
}
