//! Networks: flat-parameter MLPs with optional LayerNorm, the Gaussian policy head, sparse init and
//! safetensors checkpoints. Math only — nothing here knows of IPC or physics.

pub mod arch;

pub use arch::{Arch, LN_EPS, Net, TensorRole, TensorSpec};
