//! cargo fuzz target `step_command_limits`: the body is `refgov_fuzz::step_command_limits` (shared with tests/smoke.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_fuzz::step_command_limits(data));
