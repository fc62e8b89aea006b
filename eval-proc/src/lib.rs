//! eval-proc library.
