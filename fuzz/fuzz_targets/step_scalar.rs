//! cargo fuzz target `step_scalar`: the body is `refgov_fuzz::step_scalar` (shared with tests/smoke.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_fuzz::step_scalar(data));
