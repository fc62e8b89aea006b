//! Wire contracts between the processes: `#[repr(C)]`, `ZeroCopySend`, fixed size, explicit type names.
//!
//! Every message carries [`PROTOCOL_VERSION`]; a receiver checks it (and lengths, finiteness and
//! dimensions) with the `validate` methods before using anything, and refuses with an error naming both
//! values. The stream is lockstep (docs/protocol.md): sim-proc sends `Step{seq}`, learner-proc answers
//! `Action{seq}` with the same `seq`.

use iceoryx2::prelude::*;

/// Version of every message layout and of the stream protocol. Bump on any change.
pub const PROTOCOL_VERSION: u32 = 3;
/// Largest observation a [`Step`] can carry (gymnasium's Humanoid-v5 has 348).
pub const MAX_OBS: usize = 384;
/// Largest action an [`Action`] can carry.
pub const MAX_ACT: usize = 32;

/// A message that failed validation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// The peer speaks another protocol.
    #[error("{message}: protocol version mismatch: peer sent v{got}, this process speaks v{expected}")]
    Protocol {
        /// Message kind.
        message: &'static str,
        /// Version in the message.
        got: u32,
        /// Our version.
        expected: u32,
    },
    /// A length field is out of range or disagrees with the configured dimension.
    #[error("{message}: {field} is {got}, expected {expected}")]
    Dimension {
        /// Message kind.
        message: &'static str,
        /// Field name.
        field: &'static str,
        /// Value in the message.
        got: u64,
        /// What this process expects.
        expected: u64,
    },
    /// The weights in a snapshot are for another network.
    #[error("{message}: architecture id mismatch: peer sent {got:#018x}, this process expects {expected:#018x}")]
    Architecture {
        /// Message kind.
        message: &'static str,
        /// Id in the message.
        got: u64,
        /// Our id.
        expected: u64,
    },
    /// A NaN or infinity where a number was expected.
    #[error("{message}: non-finite value in {field}[{index}]")]
    NonFinite {
        /// Message kind.
        message: &'static str,
        /// Field name.
        field: &'static str,
        /// First bad index.
        index: usize,
    },
    /// Sequence numbers out of lockstep.
    #[error("{message}: sequence {got}, expected {expected} ({kind})")]
    Sequence {
        /// Message kind.
        message: &'static str,
        /// Sequence in the message.
        got: u64,
        /// Sequence we wait for.
        expected: u64,
        /// "gap", "repeat" or "reorder".
        kind: &'static str,
    },
    /// Unknown flag bits.
    #[error("{message}: unknown flag bits {bits:#x}")]
    Flags {
        /// Message kind.
        message: &'static str,
        /// Offending bits.
        bits: u32,
    },
    /// A value outside its range.
    #[error("{message}: {field} is {got}, expected a value in [0, 1]")]
    Range {
        /// Message type.
        message: &'static str,
        /// The field.
        field: &'static str,
        /// The value received.
        got: f64,
    },
}

fn check_finite(message: &'static str, field: &'static str, v: &[f32]) -> Result<(), WireError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(WireError::NonFinite { message, field, index }),
        None => Ok(()),
    }
}

fn check_protocol(message: &'static str, got: u32) -> Result<(), WireError> {
    if got == PROTOCOL_VERSION { Ok(()) } else { Err(WireError::Protocol { message, got, expected: PROTOCOL_VERSION }) }
}

/// Check that `got` is exactly the sequence number we wait for, classifying the failure.
pub fn check_seq(message: &'static str, got: u64, expected: u64) -> Result<(), WireError> {
    let kind = match got.cmp(&expected) {
        core::cmp::Ordering::Equal => return Ok(()),
        core::cmp::Ordering::Greater => "gap",
        core::cmp::Ordering::Less if got + 1 == expected => "repeat",
        core::cmp::Ordering::Less => "reorder",
    };
    Err(WireError::Sequence { message, got, expected, kind })
}

/// Bits of [`Step::flags`].
pub mod flags {
    /// The episode ended in a terminal state (success or fail); no bootstrap.
    pub const TERMINATED: u32 = 1;
    /// The episode hit its time limit.
    pub const TRUNCATED: u32 = 1 << 1;
    /// The task's success predicate holds in this state.
    pub const SUCCESS: u32 = 1 << 2;
    /// `obs` is the first observation of a new episode; this message completes no transition.
    pub const FIRST: u32 = 1 << 3;
    /// All defined bits.
    pub const ALL: u32 = TERMINATED | TRUNCATED | SUCCESS | FIRST;
}

/// Stream phase: before or after the scenario's first perturbation started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u32)]
pub enum Phase {
    /// Unchanged world (M0).
    WarmStart = 0,
    /// At least one perturbation active (M1).
    Adaptation = 1,
}

impl Phase {
    /// Decode, treating unknown values as adaptation.
    pub fn from_u32(v: u32) -> Self {
        if v == 0 { Phase::WarmStart } else { Phase::Adaptation }
    }
    /// Column value in CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Phase::WarmStart => "warm-start",
            Phase::Adaptation => "adaptation",
        }
    }
    /// Parse a CSV column value.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "warm-start" => Some(Phase::WarmStart),
            "adaptation" => Some(Phase::Adaptation),
            _ => None,
        }
    }
}

/// sim-proc → learner-proc: one environment step (or the first observation of an episode).
///
/// Unless `FIRST` is set, the message completes the transition `(s, a, r, s')` whose `s` and `a` the
/// learner remembers from the previous exchange; `obs` is then `s'` before any reset. After a
/// terminated or truncated step, sim-proc resets and sends a `FIRST` step with the new episode's `s0`.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("streamrl::Step")]
pub struct Step {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// Valid entries in `obs`.
    pub obs_len: u32,
    /// Lockstep sequence number (every message, FIRST ones included), from 0.
    pub seq: u64,
    /// Transitions completed so far, including this one.
    pub step: u64,
    /// Episode index, from 0.
    pub episode: u64,
    /// Reward of the transition (0 for FIRST).
    pub reward: f32,
    /// [`flags`] bits.
    pub flags: u32,
    /// [`Phase`] of the world that produced this step.
    pub phase: u32,
    /// Explicit padding (keeps the layout free of implicit holes).
    pub reserved: u32,
    /// Observation; entries past `obs_len` are zero.
    pub obs: [f32; MAX_OBS],
}

impl Step {
    /// An empty step of our protocol version.
    pub fn empty() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            obs_len: 0,
            seq: 0,
            step: 0,
            episode: 0,
            reward: 0.0,
            flags: 0,
            phase: 0,
            reserved: 0,
            obs: [0.0; MAX_OBS],
        }
    }
    /// The valid observation.
    pub fn obs(&self) -> &[f32] {
        &self.obs[..(self.obs_len as usize).min(MAX_OBS)]
    }
    /// Whether a flag bit is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }
    /// Protocol, length (`obs_dim`), flags and finiteness checks.
    pub fn validate(&self, obs_dim: usize) -> Result<(), WireError> {
        const M: &str = "Step";
        check_protocol(M, self.protocol)?;
        if self.obs_len as usize != obs_dim || obs_dim > MAX_OBS {
            return Err(WireError::Dimension {
                message: M,
                field: "obs_len",
                got: self.obs_len as u64,
                expected: obs_dim as u64,
            });
        }
        if self.flags & !flags::ALL != 0 {
            return Err(WireError::Flags { message: M, bits: self.flags & !flags::ALL });
        }
        check_finite(M, "obs", self.obs())?;
        check_finite(M, "reward", &[self.reward])
    }
}

/// Bits of [`Action::flags`].
pub mod action_flags {
    /// The learner has done all its steps: sim-proc stops after this message.
    pub const STOP: u32 = 1;
    /// With `STOP`: a clean shutdown. The learner has saved its state (with the answer it did not send)
    /// as the checkpoint of the current step; sim-proc saves its own state, unchanged, and stops.
    pub const CHECKPOINT: u32 = 1 << 1;
    /// All defined bits.
    pub const ALL: u32 = STOP | CHECKPOINT;
}

/// learner-proc → sim-proc: the action for the state of `Step{seq}`.
///
/// `act_len == 0` acknowledges a terminated/truncated step (the episode is over; no action is needed).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("streamrl::Action")]
pub struct Action {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// Valid entries in `act` (0 = acknowledgement only).
    pub act_len: u32,
    /// Sequence number of the `Step` answered.
    pub seq: u64,
    /// [`action_flags`] bits.
    pub flags: u32,
    /// Explicit padding.
    pub reserved: u32,
    /// Action as the policy intended it (unclipped, unmasked); entries past `act_len` are zero.
    pub act: [f32; MAX_ACT],
}

impl Action {
    /// An empty action of our protocol version.
    pub fn empty() -> Self {
        Self { protocol: PROTOCOL_VERSION, act_len: 0, seq: 0, flags: 0, reserved: 0, act: [0.0; MAX_ACT] }
    }
    /// The valid action.
    pub fn act(&self) -> &[f32] {
        &self.act[..(self.act_len as usize).min(MAX_ACT)]
    }
    /// Protocol, length and finiteness checks; `act_len` must be `act_dim`, or 0 when `ack_allowed`.
    pub fn validate(&self, act_dim: usize, ack_allowed: bool) -> Result<(), WireError> {
        const M: &str = "Action";
        check_protocol(M, self.protocol)?;
        if self.flags & !action_flags::ALL != 0 {
            return Err(WireError::Flags { message: M, bits: self.flags & !action_flags::ALL });
        }
        let len = self.act_len as usize;
        let ok = (len == act_dim && act_dim <= MAX_ACT) || (ack_allowed && len == 0);
        if !ok {
            let expected = if ack_allowed { 0 } else { act_dim as u64 };
            return Err(WireError::Dimension { message: M, field: "act_len", got: len as u64, expected });
        }
        check_finite(M, "act", self.act())
    }
}

/// learner-proc → eval-proc: header of a weight snapshot; the payload is the actor's flat `[f32]`
/// (layout [`nn::Arch::actor_tensors`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("streamrl::SnapshotHeader")]
pub struct SnapshotHeader {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// [`Phase`] at the snapshot's step.
    pub phase: u32,
    /// Updates the weights have seen.
    pub step: u64,
    /// Run seed (eval seeds its episodes from it).
    pub seed: u64,
    /// [`nn::Arch::id`] of the actor.
    pub arch_id: u64,
    /// Number of `f32` in the payload.
    pub param_count: u64,
    /// Snapshot index, from 0 (lets eval detect a lost snapshot).
    pub index: u64,
}

impl SnapshotHeader {
    /// Check protocol, architecture and payload length against what this process expects.
    pub fn validate(&self, arch_id: u64, param_count: usize, payload_len: usize) -> Result<(), WireError> {
        const M: &str = "Snapshot";
        check_protocol(M, self.protocol)?;
        if self.arch_id != arch_id {
            return Err(WireError::Architecture { message: M, got: self.arch_id, expected: arch_id });
        }
        if self.param_count != param_count as u64 {
            return Err(WireError::Dimension {
                message: M,
                field: "param_count",
                got: self.param_count,
                expected: param_count as u64,
            });
        }
        if payload_len != param_count {
            return Err(WireError::Dimension {
                message: M,
                field: "payload length",
                got: payload_len as u64,
                expected: param_count as u64,
            });
        }
        Ok(())
    }
}

/// Length of a snapshot payload: the actor's flat parameters, followed, when observation normalisation
/// is on, by its statistics (`obs_dim` means, then `obs_dim` inverse standard deviations).
pub fn snapshot_len(actor_params: usize, obs_dim: usize, normalize_obs: bool) -> usize {
    actor_params + if normalize_obs { 2 * obs_dim } else { 0 }
}

/// eval-proc → learner-proc and supervisor: the result of evaluating one snapshot.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, PartialEq)]
#[type_name("streamrl::EvalReport")]
pub struct EvalReport {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// [`Phase`] of the evaluated world.
    pub phase: u32,
    /// Updates the evaluated weights had seen.
    pub step: u64,
    /// Snapshot index evaluated.
    pub index: u64,
    /// Episodes run.
    pub episodes: u32,
    /// Episodes that ended in success.
    pub successes: u32,
    /// successes / episodes.
    pub success_rate: f32,
    /// Mean undiscounted return.
    pub mean_return: f32,
    /// Mean episode length in steps.
    pub mean_length: f32,
    /// Wall time of the evaluation in seconds.
    pub wall_seconds: f32,
}

impl EvalReport {
    /// Protocol, finiteness and consistency checks (successes ≤ episodes, success rate in [0, 1]).
    pub fn validate(&self) -> Result<(), WireError> {
        const M: &str = "EvalReport";
        check_protocol(M, self.protocol)?;
        check_finite(M, "metrics", &[self.success_rate, self.mean_return, self.mean_length, self.wall_seconds])?;
        if self.successes > self.episodes {
            return Err(WireError::Dimension {
                message: M,
                field: "successes",
                got: self.successes as u64,
                expected: self.episodes as u64,
            });
        }
        if !(0.0..=1.0).contains(&self.success_rate) {
            return Err(WireError::Range { message: M, field: "success_rate", got: self.success_rate as f64 });
        }
        Ok(())
    }
}

/// learner-proc → supervisor: progress, published a few times per second.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, PartialEq)]
#[type_name("streamrl::Status")]
pub struct Status {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// [`Phase`] of the latest step.
    pub phase: u32,
    /// Updates done.
    pub step: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Return of the last finished training episode.
    pub last_return: f32,
    /// 1 once the learner has finished all steps and written its results.
    pub done: u32,
    /// Median time to handle a step (update and answer) since the previous status, µs.
    pub step_p50_us: f32,
    /// 99th percentile of the same, µs.
    pub step_p99_us: f32,
}

/// Kinds of [`WorldRequest`] (an external world's link, docs/protocol.md, "External worlds").
pub mod world_request {
    /// Ask for the world's [`super::WorldInfo`] (its sizes); answered on the info service.
    pub const HELLO: u32 = 0;
    /// Start an episode; answered by a `FIRST` [`super::Step`].
    pub const RESET: u32 = 1;
    /// Apply `act`; answered by the next [`super::Step`].
    pub const STEP: u32 = 2;
    /// The run is over: the world process exits (no answer).
    pub const CLOSE: u32 = 3;
    /// Bit of [`super::WorldRequest::flags`]: a `RESET` passes `seed` to `reset(seed=…)`.
    pub const SEEDED: u32 = 1;
}

/// sim-proc or eval-proc → an external world process (e.g. Python's `streamrl_world`): one request,
/// answered by a [`Step`] of the same `seq` (or, for `HELLO`, a [`WorldInfo`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("streamrl::WorldRequest")]
pub struct WorldRequest {
    /// [`PROTOCOL_VERSION`].
    pub protocol: u32,
    /// [`world_request`] kind.
    pub kind: u32,
    /// Request number, from 0; the answer carries it.
    pub seq: u64,
    /// Seed of a `RESET` with [`world_request::SEEDED`].
    pub seed: u64,
    /// [`world_request::SEEDED`] or 0.
    pub flags: u32,
    /// Valid entries in `act` (a `STEP`'s action size).
    pub act_len: u32,
    /// The action, in [-1, 1] per entry (the world rescales it to its bounds); entries past `act_len`
    /// are zero.
    pub act: [f32; MAX_ACT],
}

impl WorldRequest {
    /// An empty request of our protocol version.
    pub fn empty() -> Self {
        Self { protocol: PROTOCOL_VERSION, kind: 0, seq: 0, seed: 0, flags: 0, act_len: 0, act: [0.0; MAX_ACT] }
    }
}

/// Bits of [`WorldInfo::flags`].
pub mod world_flags {
    /// The world reports success (`info["success"]`); without it evaluations report returns only.
    pub const HAS_SUCCESS: u32 = 1;
}

/// An external world → its requester: the answer to `HELLO`, the start-up handshake.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("streamrl::WorldInfo")]
pub struct WorldInfo {
    /// [`PROTOCOL_VERSION`] the world speaks.
    pub protocol: u32,
    /// Observation size.
    pub obs_dim: u32,
    /// Action size.
    pub act_dim: u32,
    /// [`world_flags`] bits.
    pub flags: u32,
    /// `seq` of the `HELLO` answered.
    pub seq: u64,
    /// The world's name (e.g. a gymnasium id), UTF-8, NUL-padded.
    pub name: [u8; 64],
}

impl WorldInfo {
    /// The name as text.
    pub fn name(&self) -> String {
        let end = self.name.iter().position(|&b| b == 0).unwrap_or(self.name.len());
        String::from_utf8_lossy(&self.name[..end]).into_owned()
    }
    /// Protocol and size checks: the sizes must fit the wire.
    pub fn validate(&self) -> Result<(), WireError> {
        const M: &str = "WorldInfo";
        check_protocol(M, self.protocol)?;
        for (field, got, max) in [("obs_dim", self.obs_dim, MAX_OBS), ("act_dim", self.act_dim, MAX_ACT)] {
            if got == 0 || got as usize > max {
                return Err(WireError::Dimension { message: M, field, got: got as u64, expected: max as u64 });
            }
        }
        Ok(())
    }
}

const _: () = assert!(core::mem::size_of::<Step>() == 48 + 4 * MAX_OBS);
const _: () = assert!(core::mem::size_of::<Action>() == 24 + 4 * MAX_ACT);
const _: () = assert!(core::mem::size_of::<WorldRequest>() == 32 + 4 * MAX_ACT);
const _: () = assert!(core::mem::size_of::<WorldInfo>() == 88);

/// One wire type's layout: type name, size, alignment, and each field's name and offset.
pub type Layout = (&'static str, usize, usize, Vec<(&'static str, usize)>);

/// Size, alignment and field offsets of every wire type: what another language's mirror
/// (python/streamrl_world/wire.py) must match exactly.
pub fn layout() -> Vec<Layout> {
    use core::mem::{align_of, offset_of, size_of};
    macro_rules! layout {
        ($name:literal, $t:ty, [$($f:ident),*]) => {
            ($name, size_of::<$t>(), align_of::<$t>(), vec![$((stringify!($f), offset_of!($t, $f))),*])
        };
    }
    vec![
        layout!("streamrl::Step", Step, [protocol, obs_len, seq, step, episode, reward, flags, phase, reserved, obs]),
        layout!("streamrl::Action", Action, [protocol, act_len, seq, flags, reserved, act]),
        layout!("streamrl::WorldRequest", WorldRequest, [protocol, kind, seq, seed, flags, act_len, act]),
        layout!("streamrl::WorldInfo", WorldInfo, [protocol, obs_dim, act_dim, flags, seq, name]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_validation() {
        let mut s = Step::empty();
        s.obs_len = 3;
        s.obs[..3].copy_from_slice(&[1.0, 2.0, 3.0]);
        assert!(s.validate(3).is_ok());
        assert!(matches!(s.validate(4), Err(WireError::Dimension { got: 3, expected: 4, .. })));
        s.obs[1] = f32::NAN;
        assert!(matches!(s.validate(3), Err(WireError::NonFinite { index: 1, .. })));
        s.obs[1] = 0.0;
        s.protocol = 7;
        let e = s.validate(3).unwrap_err().to_string();
        assert!(e.contains("v7") && e.contains(&format!("v{PROTOCOL_VERSION}")), "{e}");
        s.protocol = PROTOCOL_VERSION;
        s.flags = 1 << 9;
        assert!(matches!(s.validate(3), Err(WireError::Flags { .. })));
        s.obs_len = 1000;
        s.flags = 0;
        assert!(s.validate(3).is_err());
    }

    #[test]
    fn action_and_snapshot_validation() {
        let mut a = Action::empty();
        assert!(a.validate(12, true).is_ok());
        assert!(a.validate(12, false).is_err());
        a.act_len = 12;
        assert!(a.validate(12, false).is_ok());
        a.act[11] = f32::INFINITY;
        assert!(a.validate(12, false).is_err());
        let h = SnapshotHeader {
            protocol: PROTOCOL_VERSION,
            phase: 0,
            step: 0,
            seed: 0,
            arch_id: 5,
            param_count: 10,
            index: 0,
        };
        assert!(h.validate(5, 10, 10).is_ok());
        let e = h.validate(6, 10, 10).unwrap_err().to_string();
        assert!(e.contains("0x0000000000000005") && e.contains("0x0000000000000006"), "{e}");
        assert!(h.validate(5, 11, 10).is_err());
    }

    #[test]
    fn sequence_kinds() {
        assert!(check_seq("Step", 4, 4).is_ok());
        assert!(matches!(check_seq("Step", 5, 4), Err(WireError::Sequence { kind: "gap", .. })));
        assert!(matches!(check_seq("Step", 3, 4), Err(WireError::Sequence { kind: "repeat", .. })));
        assert!(matches!(check_seq("Step", 1, 4), Err(WireError::Sequence { kind: "reorder", .. })));
    }
}
