//! The paper's claims, checked on the shipped scenarios with the default
//! parameters (closed loops on the simulated plant; the model, the
//! scenarios and the claims are in robot-arm/docs/model.md#scenarios).
//!
//! - No run touches an obstacle (minimum clearance > 0 at every step).
//! - On the obstacle-on-path scenario, fuzzy tuning tracks the path more
//!   closely (lower RMS error) than fixed weights.
//! - The fuzzy scheduler returns exactly Q = 10, R = 0 whenever the arm is
//!   outside the 0.2 m boundary region.

use std::path::{Path, PathBuf};

use robot_arm::report::{RunSummary, RunTrace};
use robot_arm::{Scenario, SchedulerKind, run_scenario};

fn scenario(name: &str) -> Scenario {
    let file: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name);
    Scenario::load(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()))
}

fn run(name: &str, kind: &SchedulerKind) -> RunTrace {
    run_scenario(&scenario(name), kind, |_, _| {}).expect("the closed loop runs")
}

#[test]
fn no_run_touches_an_obstacle() {
    for name in ["obstacles-near-path.toml", "obstacle-on-path.toml"] {
        for kind in [SchedulerKind::Fixed, SchedulerKind::FUZZY] {
            let trace = run(name, &kind);
            let s = RunSummary::from_trace(&trace);
            assert!(
                s.min_clearance_m > 0.0 && !s.contact,
                "{name} / {kind}: minimum clearance {} m",
                s.min_clearance_m
            );
            assert_eq!(s.steps, 110, "{name}: 55 s at T = 0.5 s");
        }
    }
}

#[test]
fn fuzzy_tuning_tracks_better_on_the_obstacle_on_path_scenario() {
    let fixed = RunSummary::from_trace(&run("obstacle-on-path.toml", &SchedulerKind::Fixed));
    let fuzzy = RunSummary::from_trace(&run("obstacle-on-path.toml", &SchedulerKind::FUZZY));
    assert!(
        fuzzy.rms_tracking_error_m < fixed.rms_tracking_error_m,
        "fuzzy RMS {} m, fixed RMS {} m",
        fuzzy.rms_tracking_error_m,
        fixed.rms_tracking_error_m
    );
}

#[test]
fn weights_are_exactly_ten_and_zero_outside_the_boundary_region() {
    for name in ["obstacles-near-path.toml", "obstacle-on-path.toml"] {
        let trace = run(name, &SchedulerKind::FUZZY);
        let mut outside = 0;
        let mut inside = 0;
        for row in &trace.rows {
            // The paper's scenarios use the same arm in model and plant, so the
            // trace's clearance is the one the scheduler measured.
            if row.clearance >= 0.2 {
                outside += 1;
                assert_eq!(
                    (row.weight_q, row.weight_r),
                    (10.0, 0.0),
                    "{name} at t = {}",
                    row.t
                );
            } else {
                inside += 1;
                assert!(
                    (5.0..10.0).contains(&row.weight_q)
                        && row.weight_r > 0.0
                        && row.weight_r <= 5.0,
                    "{name} at t = {}: Q = {}, R = {} inside the region",
                    row.t,
                    row.weight_q,
                    row.weight_r
                );
            }
        }
        // Both regimes occur, so the check is not vacuous.
        assert!(
            outside > 0 && inside > 0,
            "{name}: {outside} steps outside, {inside} inside"
        );
    }
}
