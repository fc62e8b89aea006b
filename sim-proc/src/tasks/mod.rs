//! The paper's tasks, each a world + robot + episode logic with ManiSkill3's semantics (spec `tasks.md`).

pub mod quadruped_reach;

pub use quadruped_reach::QuadrupedReach;

/// One of the simulated tasks.
pub enum Task {
    /// ManiSkill3 AnymalC-Reach-v1.
    QuadrupedReach(Box<QuadrupedReach>),
}
