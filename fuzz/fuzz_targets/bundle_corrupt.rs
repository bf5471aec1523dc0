//! cargo fuzz target `bundle_corrupt`: the body is `refgov_fuzz::bundle_corrupt` (shared with tests/smoke.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| refgov_fuzz::bundle_corrupt(data));
