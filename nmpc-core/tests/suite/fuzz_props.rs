//! A bounded run of the controller's fuzz target (`fuzz/fuzz_targets/
//! controller_step.rs` runs the same body under cargo-fuzz): arbitrary
//! settings, bounds, weights, states and times never panic, and every
//! returned input is finite and within its bounds.

use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..160)) {
        nmpc_core::fuzzing::controller_step(&data);
    }
}

/// Inputs the fuzzers found, kept as regressions.
#[test]
fn regressions() {
    // Lower and upper input bounds both +inf: accepted, then the clamped
    // fallback input was +inf.
    let mut inf = vec![1u8, 0, 0, 0, 0, 1, 0, 0, 0, 0];
    inf.extend([0u8; 8]);
    nmpc_core::fuzzing::controller_step(&inf);
    let err = nmpc_core::Bounds::new(
        "input",
        nmpc_core::nalgebra::SVector::from([f64::INFINITY]),
        nmpc_core::nalgebra::SVector::from([f64::INFINITY]),
    )
    .unwrap_err();
    assert!(err.to_string().contains("admits no finite value"), "{err}");
    // An iteration cap of billions: a failing step iterated for minutes.
    let err = {
        let mut s = nmpc_core::Settings::default();
        s.max_iterations = 4_000_000_000;
        s
    }
    .validate()
    .unwrap_err();
    assert!(err.to_string().contains("`max_iterations`"), "{err}");
}
