//! A world in another process (docs/protocol.md, "External worlds"): e.g. a gymnasium environment
//! served by the Python package `python/streamrl_world`. sim-proc (training) and eval-proc
//! (evaluation) each drive their own instance through three services of the run's namespace: they
//! publish [`WorldRequest`]s (hello, reset, step, close), the world answers each with a [`Step`] of
//! the same `seq` (a hello with a [`WorldInfo`]).
//!
//! While it waits for an answer the caller counts no progress (`liveness`), so a world that hangs
//! shows as its caller standing still "waiting for its external world", and the supervisor names it.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use common::ipc::{self, Inbox, IpcError, IpcNode, Namespace, Outbox, STREAM_BUFFER, Waiter, names};
use common::liveness::{self, Activity};
use common::wire::{MAX_ACT, Step, WorldInfo, check_seq, flags, world_flags, world_request};
use nn::rng::StreamRng;

use crate::SimError;
use crate::scenario::Effects;
use crate::tasks::{StepOutcome, Task, TaskState};
use common::config::TaskName;

/// The link to one external world.
pub struct ExternalWorld {
    role: String,
    requests: Outbox<WorldRequest>,
    replies: Inbox<Step>,
    infos: Inbox<WorldInfo>,
    waiter: Waiter,
    stop: Arc<AtomicBool>,
    seq: u64,
    info: WorldInfo,
    obs: Vec<f32>,
    /// What the caller was doing before it waited (restored after each answer).
    after: Activity,
    error: Option<SimError>,
    /// The running episode as far as a checkpoint needs it to bring a fresh world to the same state.
    episode: Option<EpisodeLog>,
    /// Tell the world to exit when this link goes (the driving link's; not the supervisor's handshake).
    close_on_drop: bool,
    // Dropped last: the ports above belong to it.
    _node: IpcNode,
}

use common::wire::WorldRequest;

// SAFETY: iceoryx2's `ipc::Service` ports share their node's state through `Rc`s, which is why they
// are not `Send`. Every such `Rc` of this link lives inside this struct (its own node and the ports
// made from it, none handed out), so moving the whole link to another thread moves every clone at
// once and no count is ever touched from two threads; it is never shared (`Sync`).
unsafe impl Send for ExternalWorld {}

/// The most action values a checkpoint keeps to replay the running episode (16 MiB of f32; 1000-step
/// episodes of 32 actions take 32,000).
pub const MAX_REPLAY_VALUES: usize = 1 << 22;

/// The running episode of an external world: its reset seed and every action since, in order. A
/// fresh instance of a deterministic world that is reset with the seed and given the actions is in
/// the same state (docs/protocol.md, "Resuming an external world").
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
struct EpisodeLog {
    seed: u64,
    actions: Vec<f32>,
    /// Steps taken (the actions stop being kept past [`MAX_REPLAY_VALUES`]).
    steps: u64,
    /// Whether `actions` holds every step's action.
    replayable: bool,
}

/// What a checkpoint keeps of an external world.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct ExternalState {
    /// The episode under way at the checkpoint; none between episodes.
    episode: Option<EpisodeLog>,
    /// The observation at the checkpoint, which the replay must arrive at.
    obs: Vec<f32>,
}

impl ExternalWorld {
    /// Open the link to the world of `role` (`train` or `eval`) and shake hands: wait up to `timeout`
    /// for it to subscribe, ask for its [`WorldInfo`] and check its protocol version and sizes.
    /// `after` is what the caller does between answers (for its liveness report).
    pub fn connect(
        ns: &Namespace,
        role: &str,
        waiter: Waiter,
        stop: Arc<AtomicBool>,
        timeout: Duration,
        after: Activity,
    ) -> Result<Self, SimError> {
        let mut w = Self::open(ns, role, waiter, stop, after)?;
        w.requests
            .wait_for_subscribers(1, timeout, &format!("the {role} world to subscribe"), &w.stop)
            .map_err(|e| w.fail(e))?;
        w.hello(timeout)?;
        w.close_on_drop = true;
        Ok(w)
    }

    /// Shake hands (again): ask for the world's [`WorldInfo`], wait up to `timeout` for it and check it.
    /// Asked again after stepping, its [`world_flags`] can say more than at the start: a world may only
    /// learn that it reports success from its first step (docs/protocol.md, "External worlds").
    pub fn hello(&mut self, timeout: Duration) -> Result<&WorldInfo, SimError> {
        self.send_hello()?;
        let info = loop {
            let sample = self.infos.receive_wait(&self.waiter, &self.stop, Some(timeout)).map_err(|e| self.fail(e))?;
            if sample.payload().seq == self.seq {
                break *sample.payload();
            }
        };
        self.accept(info)?;
        Ok(&self.info)
    }

    /// Open the link without the handshake (the supervisor's, which polls [`Self::try_info`] while it
    /// watches the world process).
    pub fn open(
        ns: &Namespace,
        role: &str,
        waiter: Waiter,
        stop: Arc<AtomicBool>,
        after: Activity,
    ) -> Result<Self, SimError> {
        let err = |e: IpcError| SimError::External { world: role.to_string(), message: e.to_string() };
        let [request, reply, info] = names::world(role);
        let node = ns.node(&format!("{role}-world-link")).map_err(err)?;
        let notify = !matches!(waiter.mode, common::config::WaitMode::Spin);
        Ok(Self {
            requests: ipc::outbox(&node, &request, STREAM_BUFFER, notify).map_err(err)?,
            replies: ipc::inbox(&node, &reply, STREAM_BUFFER).map_err(err)?,
            infos: ipc::inbox(&node, &info, STREAM_BUFFER).map_err(err)?,
            role: role.to_string(),
            waiter,
            stop,
            seq: 0,
            info: WorldInfo { protocol: 0, obs_dim: 0, act_dim: 0, flags: 0, seq: 0, name: [0; 64] },
            obs: Vec::new(),
            after,
            error: None,
            episode: None,
            close_on_drop: false,
            _node: node,
        })
    }

    /// Whether the world has subscribed to its requests.
    pub fn subscribed(&self) -> bool {
        self.requests.subscribers() >= 1
    }

    /// Ask for the world's [`WorldInfo`].
    pub fn send_hello(&mut self) -> Result<(), SimError> {
        let seq = self.seq;
        self.requests
            .send_with(WorldRequest::empty(), |r| {
                r.kind = world_request::HELLO;
                r.seq = seq;
            })
            .map_err(|e| self.fail(e))
    }

    /// The answer to the last hello, if it is there (checked as [`Self::connect`] checks it).
    pub fn try_info(&mut self) -> Result<Option<WorldInfo>, SimError> {
        while let Some(sample) = self.infos.try_receive().map_err(|e| self.fail(e))? {
            if sample.payload().seq == self.seq {
                let info = *sample.payload();
                drop(sample);
                self.accept(info)?;
                return Ok(Some(info));
            }
        }
        Ok(None)
    }

    fn accept(&mut self, info: WorldInfo) -> Result<(), SimError> {
        info.validate().map_err(|e| self.error_of(format!("handshake: {e}")))?;
        self.info = info;
        self.obs = vec![0.0; info.obs_dim as usize];
        self.seq += 1;
        Ok(())
    }

    fn error_of(&self, message: String) -> SimError {
        let name = self.info.name();
        let world = if name.is_empty() { self.role.clone() } else { format!("{} ({name})", self.role) };
        SimError::External { world, message }
    }

    fn fail(&self, e: IpcError) -> SimError {
        match e {
            IpcError::Interrupted => SimError::Interrupted,
            e => self.error_of(e.to_string()),
        }
    }

    /// The handshake's answer.
    pub fn info(&self) -> &WorldInfo {
        &self.info
    }

    /// Whether the world reports success, as of the last handshake ([`Self::hello`]).
    pub fn has_success(&self) -> bool {
        self.info.flags & world_flags::HAS_SUCCESS != 0
    }

    /// Keep `action` for a checkpoint's replay; an episode that ended needs none.
    fn record(&mut self, action: &[f32], ended: bool) {
        if ended {
            self.episode = None;
            return;
        }
        if let Some(log) = &mut self.episode {
            log.steps += 1;
            if log.replayable && log.actions.len() + action.len() <= MAX_REPLAY_VALUES {
                log.actions.extend_from_slice(action);
            } else {
                log.replayable = false;
                log.actions = Vec::new();
            }
        }
    }

    /// Reset with `log.seed` and step through `log.actions`; the number of steps replayed.
    fn replay(&mut self, log: &EpisodeLog) -> Result<usize, SimError> {
        let act_dim = self.act_dim();
        if act_dim == 0 || !log.actions.len().is_multiple_of(act_dim) {
            return Err(SimError::State(format!(
                "{} saved action values are not whole actions of {act_dim}",
                log.actions.len()
            )));
        }
        self.exchange(world_request::RESET, log.seed, &[])?;
        let steps = log.actions.len() / act_dim;
        for (i, a) in log.actions.chunks(act_dim).enumerate() {
            let o = self.exchange(world_request::STEP, 0, a)?;
            if o.terminated || o.truncated {
                return Err(self.error_of(format!(
                    "replaying the episode under way at the checkpoint (reset(seed={}), then {steps} saved \
                     actions) ended it at step {} of {steps}: the world is not deterministic given its seed \
                     and actions, so it cannot be resumed mid-episode",
                    log.seed,
                    i + 1
                )));
            }
        }
        Ok(steps)
    }

    fn exchange(&mut self, kind: u32, seed: u64, action: &[f32]) -> Result<StepOutcome, SimError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        debug_assert!(action.len() <= MAX_ACT);
        let seq = self.seq;
        self.requests
            .send_with(WorldRequest::empty(), |r| {
                r.kind = kind;
                r.seq = seq;
                r.seed = seed;
                r.flags = if kind == world_request::RESET { world_request::SEEDED } else { 0 };
                r.act_len = action.len() as u32;
                r.act[..action.len()].copy_from_slice(action);
            })
            .map_err(|e| self.fail(e))?;
        liveness::doing(Activity::WaitingForWorld, seq);
        let sample = self.replies.receive_wait_quiet(&self.waiter, &self.stop, None).map_err(|e| self.fail(e))?;
        liveness::doing(self.after, seq);
        let s = sample.payload();
        check_seq("Step", s.seq, seq).map_err(|e| self.error_of(e.to_string()))?;
        s.validate(self.obs.len()).map_err(|e| self.error_of(e.to_string()))?;
        let first = s.has(flags::FIRST);
        if first != (kind == world_request::RESET) {
            let what = if first { "a first step answering a step" } else { "a step without FIRST answering a reset" };
            return Err(self.error_of(format!("seq {seq}: {what}")));
        }
        self.obs.copy_from_slice(s.obs());
        let o = StepOutcome {
            reward: s.reward,
            terminated: s.has(flags::TERMINATED),
            truncated: s.has(flags::TRUNCATED),
            success: s.has(flags::SUCCESS),
            fail: false,
        };
        drop(sample);
        self.seq += 1;
        Ok(o)
    }
}

/// The world's own process holds its physics, so what acts on the world (ground friction, payloads,
/// motor strength, goal offsets) has no counterpart here; masks and scales act on the action before
/// [`Task::step`].
impl Task for ExternalWorld {
    fn name(&self) -> TaskName {
        TaskName::External
    }

    fn obs_dim(&self) -> usize {
        self.info.obs_dim as usize
    }

    fn act_dim(&self) -> usize {
        self.info.act_dim as usize
    }

    fn supported_perturbations(&self) -> &'static [&'static str] {
        &["action-mask", "action-scale"]
    }

    fn set_effects(&mut self, _: &Effects) {}

    /// Start an episode with `reset(seed=…)`, the seed drawn from `rng`.
    fn reset(&mut self, rng: &mut StreamRng) -> &[f32] {
        use rand::Rng;
        let seed = rng.next_u64() >> 1; // gymnasium seeds are non-negative Python ints
        match self.exchange(world_request::RESET, seed, &[]) {
            Ok(_) => self.episode = Some(EpisodeLog { seed, replayable: true, ..EpisodeLog::default() }),
            Err(e) => {
                self.error.get_or_insert(e);
                self.obs.fill(0.0);
            }
        }
        &self.obs
    }

    /// Apply `action` (in [-1, 1]; the world rescales it to its bounds). A failed exchange ends the
    /// episode and keeps its error for [`Task::take_error`].
    fn step(&mut self, action: &[f32]) -> StepOutcome {
        match self.exchange(world_request::STEP, 0, action) {
            Ok(o) => {
                self.record(action, o.terminated || o.truncated);
                o
            }
            Err(e) => {
                self.error.get_or_insert(e);
                StepOutcome { terminated: true, ..StepOutcome::default() }
            }
        }
    }

    /// A world in another process runs its own control loop; nothing to hold from here.
    fn hold_targets(&mut self) {}

    /// The latest observation.
    fn obs(&self) -> &[f32] {
        &self.obs
    }

    fn hold_action(&self) -> Vec<f32> {
        vec![0.0; self.act_dim()]
    }

    fn base_position(&self) -> [f32; 3] {
        [0.0; 3]
    }

    fn joint_positions(&self) -> Vec<f32> {
        Vec::new()
    }

    /// The running episode's reset seed and actions, and the latest observation: the world's own state
    /// lives in its process, so a resumed run replays the episode into a fresh one.
    fn state(&self) -> TaskState {
        TaskState::encode(TaskName::External, &ExternalState { episode: self.episode.clone(), obs: self.obs.clone() })
    }

    /// Bring this (fresh) world to the saved state: reset it with the saved seed and replay the saved
    /// actions (docs/protocol.md, "Resuming an external world"). A world that ends the episode early
    /// during the replay is not deterministic and cannot be resumed; one that arrives at another
    /// observation is resumed from where it is, with a warning.
    fn restore_state(&mut self, saved: &TaskState) -> Result<(), SimError> {
        let s: ExternalState = saved.decode(TaskName::External)?;
        if s.obs.len() != self.obs.len() {
            return Err(SimError::State(format!(
                "the saved world has {} observation values, this one {}",
                s.obs.len(),
                self.obs.len()
            )));
        }
        let Some(log) = s.episode else {
            // Saved between episodes: the next request is a reset.
            self.obs.copy_from_slice(&s.obs);
            self.episode = None;
            return Ok(());
        };
        if !log.replayable {
            return Err(self.error_of(format!(
                "the episode under way at the checkpoint had taken {} steps, more than a checkpoint keeps \
                 to replay ({MAX_REPLAY_VALUES} action values); it cannot be resumed mid-episode",
                log.steps
            )));
        }
        let steps = self.replay(&log)?;
        let differ = s.obs.iter().zip(&self.obs).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
        if differ > 0 {
            let max = s.obs.iter().zip(&self.obs).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            tracing::warn!(
                "{}: replaying the episode's {steps} steps from reset(seed={}) arrived at another observation \
                 ({differ} of {} values differ, by up to {max:e}): the world is not deterministic, so the \
                 resumed run continues from where it is and will not repeat an uninterrupted one bit for bit",
                self.role,
                log.seed,
                self.obs.len()
            );
        }
        tracing::info!("{}: replayed the episode under way ({steps} steps) from reset(seed={})", self.role, log.seed);
        self.episode = Some(log);
        Ok(())
    }

    /// The first failure since the last call (a reset or step that failed returns a terminated
    /// outcome and keeps its error here).
    fn take_error(&mut self) -> Option<SimError> {
        self.error.take()
    }
}

impl Drop for ExternalWorld {
    /// The run is over for this world: tell it to exit (best effort; a dead world needs no telling).
    fn drop(&mut self) {
        if !self.close_on_drop {
            return;
        }
        let seq = self.seq;
        let _ = self.requests.send_with(WorldRequest::empty(), |r| {
            r.kind = world_request::CLOSE;
            r.seq = seq;
        });
    }
}

/// Check a world's handshake against the sizes the run's networks take (`task.obs_dim`/`act_dim` of
/// the resolved config); the error names both.
pub fn check_dims(task: &common::config::TaskConfig, role: &str, info: &WorldInfo) -> Result<(), SimError> {
    let (obs, act) = task.dims();
    if (obs, act) == (info.obs_dim as usize, info.act_dim as usize) {
        return Ok(());
    }
    Err(SimError::External {
        world: format!("{role} ({})", info.name()),
        message: format!(
            "the world has obs {}, act {}, but the learner's network takes obs {obs}, act {act} \
             (task.obs_dim, task.act_dim of the run's config)",
            info.obs_dim, info.act_dim
        ),
    })
}

/// How long a world gets to start (import its simulator, build its environment) and answer the
/// handshake.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);
