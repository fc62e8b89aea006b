//! Shared pieces of streamrl: wire contracts, the config schema, run records, liveness and IPC names.
//!
//! The maths (networks, seeded RNG) is the `nn` crate, which knows nothing of IPC; the IPC helpers
//! (`ipc`) know nothing of physics.

#![warn(missing_docs)]

pub mod config;
pub mod ipc;
pub mod liveness;
pub mod process;
pub mod records;
pub mod resume;
pub mod wire;
