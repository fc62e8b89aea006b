//! Networks: flat-parameter MLPs with optional LayerNorm, the Gaussian policy head, sparse init and
//! safetensors checkpoints, and the seeded RNG. Math only — nothing here knows of IPC or physics.
//!
//! * [`arch`]: sizes and the flat parameter layout (PyTorch names and order).
//! * [`mlp`]: per-layer views, activations, forward pass, reference backward pass.
//! * [`kernels`]: the vectorised single-sample kernels, one compiled version per [`Isa`].
//! * [`policy`]: Gaussian head (log-std or softplus, [`Gaussian`]), [`PolicyEval`] for frozen weights.
//! * [`init`]: sparse init (docs/algorithms/stream-ac.md (S4)).
//! * [`checkpoint`]: safetensors load/save.
//! * [`rng`]: the seeded random streams every draw of a run comes from.
//! * [`progress`]: how a long batch update tells its process's supervisor it is alive.

#![warn(missing_docs)]

pub mod arch;
pub mod batch;
pub mod checkpoint;
pub mod init;
pub mod kernels;
pub mod mlp;
pub mod policy;
pub mod progress;
pub mod rng;
pub mod simd;

pub use arch::{Activation, Arch, LEAKY_RELU_SLOPE, LN_EPS, LayerNorm, Net, PolicyHead, TensorRole, TensorSpec};
pub use checkpoint::{Checkpoint, NnError, load_checkpoint, load_tensors, save_checkpoint, save_tensors};
pub use init::{init_actor, init_critic, sparse_init};
pub use mlp::{Activations, LayerLayout, Layout};
pub use policy::{
    Gaussian, PolicyEval, Scale, entropy, log_prob, log_prob_grad, log_std_of, sample_gaussian, sigmoid, softplus,
};
pub use simd::{FlushDenormals, Isa};
