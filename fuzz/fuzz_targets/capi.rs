//! cargo fuzz target `capi`: the C entry points (refgov_open, refgov_workspace_size +
//! refgov_open_in at exact, short and misaligned sizes, refgov_step with arbitrary x, n, NULL,
//! refgov_reset, refgov_close). The body is capi's `refgov_capi::fuzzing::c_entry_points`
//! (shared with crates/refgov-capi/tests/fuzz_smoke.rs and tests/smoke.rs here).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_capi::fuzzing::c_entry_points(data));
