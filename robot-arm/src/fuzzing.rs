//! Bodies of the fuzz targets, shared by `fuzz/` (cargo-fuzz) and the
//! bounded property tests, so that the two cannot drift apart. Not a public
//! API.

use crate::{Scenario, SchedulerKind, run_scenario};

/// Loads arbitrary bytes as a scenario file; when it is accepted, checks
/// that its estimate is within the limits, and runs its first two control
/// steps with both schedulers. Panics (the fuzzer's finding) when anything
/// panics, when an accepted scenario's estimate breaks a limit, or when a
/// run that succeeds recorded a non-finite number.
pub fn scenario(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let Ok(mut s) = Scenario::from_str(&text, "fuzz.toml") else {
        return;
    };
    let e = s.estimate().expect("an accepted scenario has an estimate");
    assert!(e.bytes <= crate::scenario::MAX_RUN_BYTES, "{e:?}");
    assert!(e.seconds <= crate::scenario::MAX_RUN_SECONDS, "{e:?}");
    // Two samples are enough to exercise the controller on the scenario.
    s.simulation.duration = s.simulation.duration.min(2.0 * s.controller.sample_time);
    for kind in [SchedulerKind::Fixed, SchedulerKind::FUZZY] {
        if let Ok(trace) = run_scenario(&s, &kind, |_, _| {}) {
            for r in &trace.rows {
                let numbers = r.q.iter().chain(&r.qd).chain(&r.v).chain(&r.ee);
                assert!(
                    numbers
                        .copied()
                        .chain([r.objective, r.tracking_error])
                        .all(f64::is_finite),
                    "a non-finite number in a successful run: {r:?}"
                );
            }
        }
    }
}
