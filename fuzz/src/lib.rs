//! Fuzz bodies of refgov, shared by the cargo-fuzz targets (`fuzz_targets/`, libFuzzer on
//! nightly) and the smoke test (`tests/smoke.rs`, plain `cargo test` on stable): each body
//! takes arbitrary bytes and panics exactly when a promise is broken. docs/fuzz.md says what
//! each target checks and how far it was run.

pub mod bundle;
pub mod capi;
pub mod design;
pub mod input;
pub mod persist;
pub mod promise;
pub mod step;

pub use bundle::{bundle_corrupt, bundle_load};
pub use capi::{capi, capi_open};
pub use step::{step_command, step_command_limits, step_scalar};
