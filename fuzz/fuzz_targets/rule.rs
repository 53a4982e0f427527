//! Fuzzes `fuzzy::fuzz::rule_target` (the body the property tests run too).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzzy::fuzz::rule_target(data));
