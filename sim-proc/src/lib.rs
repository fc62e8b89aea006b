//! sim-proc library.
