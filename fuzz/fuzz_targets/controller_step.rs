//! Fuzzes `nmpc_core::fuzzing::controller_step` (the body the property tests
//! run too).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| nmpc_core::fuzzing::controller_step(data));
