//! cargo fuzz target `capi`: the C entry points on the paper's scalar design and a small
//! command design, opened once per session (refgov_step with arbitrary x, n, NULL;
//! refgov_reset; refgov_step_f32; NULL and bad handles; refgov_status_str), every answer
//! compared with the core's. The body is `refgov_fuzz::capi` (shared with tests/smoke.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_fuzz::capi(data));
