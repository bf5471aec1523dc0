//! cargo fuzz target `capi_open`: arbitrary bytes as a bundle into refgov_open,
//! refgov_workspace_size and refgov_open_in (exact, short, misaligned, NULL memory), answers
//! compared with the core's loader. The body is `refgov_fuzz::capi_open` (shared with
//! tests/smoke.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_fuzz::capi_open(data));
