//! Shared pieces of streamrl: wire contracts, the config schema, networks, seeded RNG and IPC names.
//!
//! Math (`nn`) knows nothing of IPC; the IPC helpers (`ipc`) know nothing of physics.

#![warn(missing_docs)]

pub mod config;
pub mod ipc;
pub mod liveness;
pub mod nn;
pub mod process;
pub mod records;
pub mod resume;
pub mod rng;
pub mod wire;
