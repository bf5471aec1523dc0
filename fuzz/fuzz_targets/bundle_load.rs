//! cargo fuzz target `bundle_load`: the body is `refgov_fuzz::bundle_load` (shared with tests/smoke.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_fuzz::bundle_load(data));
