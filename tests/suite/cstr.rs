//! do-mpc's CSTR example (`examples/cstr.rs`): the control result with
//! do-mpc's scaling, and what the solver does without it.
//!
//! Quality only; the step time is the benchmark's (`cstr_np20` in
//! `examples/bench.rs`).

#[path = "../../examples/support/cstr.rs"]
mod example;

use nmpc_core::Status;

#[test]
fn the_scaled_cstr_tracks_the_set_point_within_the_soft_limit() {
    let run = example::run(true, example::STEPS).expect("the loop runs");
    assert_eq!(run.steps(), 50);
    assert!(
        run.converged_fraction() >= 0.95,
        "converged {}: {:?}",
        run.converged_fraction(),
        run.reports.iter().map(|r| r.status).collect::<Vec<_>>()
    );
    assert!(
        (run.cb_final() - example::CB_SET_POINT).abs() <= 2e-3,
        "final C_b {}",
        run.cb_final()
    );
    assert!(run.tr_max() <= 140.5, "highest T_R {}", run.tr_max());
    assert!(run.reports.iter().all(|r| !r.fallback));
    // do-mpc's hard bounds hold on the plant; inputs within theirs.
    let bounds = example::state_bounds();
    for x in &run.states {
        assert!(bounds.contains(x), "{x}");
    }
    let inputs = example::input_bounds();
    assert!(run.inputs.iter().all(|u| inputs.contains(u)));
    let json = run.json();
    for key in [
        "steps",
        "converged_fraction",
        "cb_final",
        "tr_max",
        "median_step_us",
        "p95_step_us",
    ] {
        assert!(json[key].is_number(), "{key}: {json}");
    }
}

#[test]
fn without_scaling_the_solver_stalls_and_scaling_fixes_it() {
    let unscaled = example::run(false, example::STEPS).expect("the loop runs");
    let scaled = example::run(true, example::STEPS).expect("the loop runs");
    let stalled = |run: &example::CstrRun| {
        run.reports
            .iter()
            .filter(|r| r.status == Status::Stalled)
            .count()
    };
    // In natural units (Q_dot spans 8500 kJ/h, the concentrations tenths of
    // mol/l) most steps end at the iteration cap with a residual that no
    // longer falls, and the loop settles off the set point; the status says
    // so.
    assert!(
        unscaled.converged_fraction() < 0.5,
        "unscaled converged {}",
        unscaled.converged_fraction()
    );
    assert!(
        stalled(&unscaled) >= 20,
        "stalled steps {}",
        stalled(&unscaled)
    );
    assert!(
        (unscaled.cb_final() - example::CB_SET_POINT).abs() > 2e-3,
        "unscaled final C_b {}",
        unscaled.cb_final()
    );
    assert!(scaled.converged_fraction() >= 0.95);
    assert!(
        stalled(&scaled) <= 1,
        "scaled stalled steps {}",
        stalled(&scaled)
    );
}

#[test]
fn a_set_point_changed_through_the_cost_parameter_is_tracked() {
    // do-mpc's time-varying set point: 0.6 mol/l for 50 steps, then 0.5.
    let change = example::SetPointChange {
        step: 50,
        set_point: 0.5,
    };
    let run = example::run_with(true, 100, Some(change)).expect("the loop runs");
    assert_eq!(run.steps(), 100);
    assert!(
        run.set_points[..50]
            .iter()
            .all(|&s| s == example::CB_SET_POINT)
    );
    assert!(run.set_points[50..].iter().all(|&s| s == 0.5));
    // The state measured at step 50 is the first loop's result...
    assert!(
        (run.states[50][1] - example::CB_SET_POINT).abs() <= 2e-3,
        "C_b at the change {}",
        run.states[50][1]
    );
    // ... and the loop settles at the new set point within the soft limit.
    assert!(
        (run.cb_final() - 0.5).abs() <= 2e-3,
        "final C_b {}",
        run.cb_final()
    );
    assert!(
        run.converged_fraction() >= 0.9,
        "{}",
        run.converged_fraction()
    );
    assert!(run.tr_max() <= 140.5, "highest T_R {}", run.tr_max());
    assert!(run.reports.iter().all(|r| !r.fallback));
    let bounds = example::state_bounds();
    assert!(run.states.iter().all(|x| bounds.contains(x)));
    assert_eq!(run.json()["set_point_final"], 0.5);
}
