//! Fuzzes `fuzzy::fuzz::fcl_target` (the body the property tests run too).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzzy::fuzz::fcl_target(data));
