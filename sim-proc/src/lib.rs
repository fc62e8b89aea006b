//! sim-proc library: rapier3d worlds built from URDF, the paper's tasks with ManiSkill3's semantics,
//! and the scenario schedule that changes the robot or its world from a given stream step.
//!
//! * [`world`]: a z-up rapier world with ManiSkill's scene defaults; its state is a plain `Clone`
//!   struct ([`world::PhysicsState`]) so resets and checkpoints are bit-exact.
//! * [`robot`]: URDF loading (rapier3d-urdf), joint-space state, placement, PD drives.
//! * [`friction`]: PhysX's friction averaging, never negative at the solver.
//! * [`tasks`]: `quadruped-reach` (AnymalC-Reach-v1), `push-cube` (PushCube-v1, Panda) and
//!   `transport-box` (UnitreeG1TransportBox-v1, G1 upper body).
//! * [`scenario`]: perturbation schedules (broken leg, slippery floor, goal shift, …).
//! * [`Env`]: what sim-proc and eval-proc drive: one world + task + scenario state.
//! * [`external`]: a world in another process (a gymnasium environment from Python).
//! * [`stream`]: the training world's side of the lockstep stream (written by the lead).

#![warn(missing_docs)]

mod env;
mod error;
pub mod external;
pub mod friction;
pub mod robot;
pub mod scenario;
pub mod stream;
pub mod tasks;
pub mod world;

pub use env::{Env, EnvState, StepOutcome};
pub use error::SimError;
pub use tasks::quadruped_reach::ResetOptions;
pub use tasks::{Setup, Task, TaskState};
