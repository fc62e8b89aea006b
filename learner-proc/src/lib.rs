//! learner-proc library.
