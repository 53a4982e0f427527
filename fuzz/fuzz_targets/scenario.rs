//! Fuzzes `robot_arm::fuzzing::scenario` (the body the property tests run too).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| robot_arm::fuzzing::scenario(data));
