//! Errors of the simulation library. Each names the file, element or config field at fault and what
//! was expected.

use std::path::PathBuf;

/// Something the simulation cannot be built from.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A resume checkpoint's world state does not fit the world this config builds.
    #[error("resume state: {0}")]
    State(String),
    /// A robot description file could not be read.
    #[error("{path}: cannot read robot description: {source}")]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The URDF is not well-formed XML or does not follow the URDF schema.
    #[error("{path}: malformed URDF: {message}")]
    Urdf {
        /// File that failed.
        path: PathBuf,
        /// What the URDF parser reported (it names the element).
        message: String,
    },
    /// The URDF parses but lacks something the task needs (a joint, link or named collider), or has
    /// it in an unsupported form.
    #[error("{path}: {element}: {message}")]
    Robot {
        /// File that failed.
        path: PathBuf,
        /// The element, e.g. `joint "LF_HAA"` or `collision "LF_FOOT"`.
        element: String,
        /// What was expected.
        message: String,
    },
    /// A perturbation does not fit the task (e.g. an action index out of range).
    #[error("scenario.perturbations[{index}]: {message}")]
    Scenario {
        /// Position of the perturbation in `scenario.perturbations`.
        index: usize,
        /// What was expected.
        message: String,
    },
    /// An external world failed: it answered wrongly, or the link to it broke.
    #[error("external world {world}: {message}")]
    External {
        /// Which world (`train` or `eval`) and its name.
        world: String,
        /// What went wrong.
        message: String,
    },
    /// A termination request arrived while waiting for the external world.
    #[error("interrupted while waiting for the external world")]
    Interrupted,
}
