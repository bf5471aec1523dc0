//! Thin PyO3 binding of refgov-core, compiled as `refgov._core`.
//!
//! Only translation lives here: numpy arrays in, validated into nalgebra blocks, core calls,
//! numpy arrays out; core errors become `ValueError`s that name the argument.
use pyo3::prelude::*;

mod bundle;
mod command;
mod convert;
mod governor;
mod governor_f32;
mod rt;
mod sim;

#[pymodule]
mod _core {
    #[pymodule_export]
    use super::bundle::{
        load_bundle, read_bundle, replay_bundle, write_command_bundle, write_scalar_bundle,
    };
    #[pymodule_export]
    use super::command::{
        simulate_command, simulate_command_batch, CommandDecision, CommandGovernor,
    };
    #[pymodule_export]
    use super::governor::{Decision, Governor};
    #[pymodule_export]
    use super::governor_f32::GovernorF32;
    #[pymodule_export]
    use super::rt::{control_summary, run_loop, settling_samples, stage_preset};
    #[pymodule_export]
    use super::sim::simulate;
}
