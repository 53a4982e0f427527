//! Resource limits and physical validation: each refusal names its field
//! and the limit broken.

use super::*;

const LINE: &str = r#"
name = "t"
[path]
kind = "polyline"
points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2]]
speed = 0.04
"#;

/// `LINE` with `extra` appended (TOML tables after the path).
fn refused(extra: &str) -> String {
    let text = format!("{LINE}\n{extra}");
    Scenario::from_str(&text, "bad.toml")
        .expect_err("the scenario should be refused")
        .to_string()
}

fn assert_names(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "expected {p:?} in: {msg}");
    }
}

#[test]
fn the_step_count_is_capped_before_anything_is_allocated() {
    for d in ["1e308", "1e9"] {
        let msg = refused(&format!("[simulation]\nduration = {d}"));
        assert_names(&msg, &["`simulation.duration`", "at most 1200000"]);
    }
    let msg = refused("[controller]\nsample_time = 1e-9");
    assert_names(&msg, &["`simulation.duration`", "1e-9", "at most 1200000"]);
}

#[test]
fn horizons_and_substeps_have_named_limits() {
    for np in ["4294967296", "9223372036854775807", "18446744073709551615"] {
        let msg = refused(&format!("[controller]\nprediction_horizon = {np}"));
        assert_names(&msg, &["`controller.prediction_horizon`", "at most 100000"]);
    }
    let msg = refused("[controller]\nmax_iterations = 4000000000");
    assert_names(&msg, &["`max_iterations`", "limit 10000"]);
    let msg = refused("[controller]\nprediction_substeps = 18446744073709551615");
    assert_names(
        &msg,
        &["`controller.prediction_substeps`", "at most 100000"],
    );
    let msg = refused("[simulation]\nplant_substeps = 18446744073709551615");
    assert_names(&msg, &["`simulation.plant_substeps`", "at most 100000"]);
}

#[test]
fn a_run_that_would_not_fit_in_memory_is_refused_up_front() {
    // Np = 10000 with a state-bound slack and an epigraph variable per
    // stage: a dense condensed QP of 20004 variables, 20004^2 doubles alone
    // being 3.2 GB.
    let msg = refused("[controller]\nprediction_horizon = 10000");
    assert_names(
        &msg,
        &[
            "`controller.prediction_horizon`",
            "GiB of memory",
            "limit of 4 GiB",
        ],
    );
}

#[test]
fn a_run_that_would_take_hours_is_refused_up_front() {
    // A day of samples with a horizon of 200: within the step and memory
    // limits, but some 10^11 dual-number RK4 steps.
    let msg = refused(
        "[controller]\nprediction_horizon = 200\nprediction_substeps = 50\n\
         [simulation]\nduration = 86400",
    );
    assert_names(&msg, &["`simulation.duration`", "on one core", "3600 s"]);
}

#[test]
fn the_estimate_of_the_paper_loop_is_modest() {
    let s = Scenario::from_str(LINE, "ok.toml").unwrap();
    let e = s.estimate().unwrap();
    assert_eq!(e.steps, s.steps());
    // 110 steps of a 4-input condensed QP: far below a megabyte per step,
    // and seconds, not hours, at the iteration cap.
    assert!(e.bytes < 16e6, "{e:?}");
    assert!(e.seconds > 0.0 && e.seconds < 60.0, "{e:?}");
}

#[test]
fn weights_and_smoothing_that_overflow_the_cost_are_refused() {
    let msg = refused("[controller]\nr = 1e308");
    assert_names(&msg, &["`controller.r`", "1e308", "at most 1e6"]);
    let msg = refused("[controller]\nq = 2e6");
    assert_names(&msg, &["`controller.q`", "at most 1e6"]);
    let msg = refused("[controller]\ntracking_smoothing = 1e155");
    assert_names(
        &msg,
        &[
            "`controller.tracking_smoothing`",
            "1e155",
            "path distance range",
        ],
    );
}

#[test]
fn a_long_name_is_refused_before_the_run() {
    let text = LINE.replace("name = \"t\"", &format!("name = \"{}\"", "a".repeat(230)));
    let msg = Scenario::from_str(&text, "bad.toml")
        .unwrap_err()
        .to_string();
    assert_names(&msg, &["`name`", "230 characters", "at most 100"]);
    // Characters, not bytes: 100 two-byte characters are allowed.
    let text = LINE.replace("name = \"t\"", &format!("name = \"{}\"", "é".repeat(100)));
    Scenario::from_str(&text, "ok.toml").unwrap();
}

#[test]
fn a_plant_too_stiff_for_its_substeps_names_the_parameter_and_the_fix() {
    // Joint 4 without a rotor: the rod's 0.015 kg m^2 against 6.02 N m s/rad
    // of reflected damping, a mode near 400 /s; RK4 needs rate * h <= 2.785,
    // h <= 7 ms, more than 50 steps of 0.5 s.
    let msg = refused("[plant]\nmotor_inertia = [0.2, 0.2, 0.2, 0.0]");
    assert_names(
        &msg,
        &[
            "`plant.motor_inertia[3]`",
            "simulation.plant_substeps = 50",
            "plant_substeps >= ",
        ],
    );
    // With enough substeps the same plant is accepted.
    let text = format!(
        "{LINE}\n[plant]\nmotor_inertia = [0.2, 0.2, 0.2, 0.0]\n[simulation]\nplant_substeps = 200"
    );
    Scenario::from_str(&text, "ok.toml").unwrap();

    let msg = refused("[plant]\nviscous_friction = 1e4");
    assert_names(&msg, &["`plant.viscous_friction`", "too stiff"]);
    let msg = refused("[robot]\nmotor_damping = [1e9, 64e-4, 64e-4, 64e-4]");
    assert_names(
        &msg,
        &[
            "`robot.motor_damping[0]`",
            "controller.prediction_substeps = 5",
        ],
    );
    let msg = refused("[robot]\ngear_ratio = [1e9, 0.01, 0.1, 0.1]");
    assert_names(&msg, &["`robot.gear_ratio[0]`"]);
}

#[test]
fn friction_that_would_chatter_and_gravity_that_overflows_are_refused() {
    let msg = refused("[plant]\ncoulomb_friction = 1e9");
    assert_names(&msg, &["`plant.coulomb_friction`", "chatter"]);
    let msg = refused("[plant]\ngravity = -1e308");
    assert_names(&msg, &["`plant`", "not finite", "gravity"]);
}

#[test]
fn an_obstacle_that_runs_into_the_column_is_refused() {
    // From (0.3, 0, -0.15) at -0.1 m/s along x: its centre reaches the
    // column (the z axis below the shoulder, l1 = 0.3 m) at t = 3 s.
    let msg = refused(
        "[[obstacles]]\ncenter = [0.3, 0.0, -0.15]\nradius = 0.05\nvelocity = [-0.1, 0.0, 0.0]",
    );
    assert_names(&msg, &["`obstacles[0].velocity`", "fixed column"]);
    // Moving away from it is fine.
    let text = format!(
        "{LINE}\n[[obstacles]]\ncenter = [0.3, 0.0, -0.15]\nradius = 0.05\nvelocity = [0.1, 0.0, 0.0]"
    );
    Scenario::from_str(&text, "ok.toml").unwrap();
}

#[test]
fn the_fallback_limit_is_a_field() {
    let msg = refused("[simulation]\nmax_consecutive_fallbacks = 0");
    assert_names(
        &msg,
        &["`simulation.max_consecutive_fallbacks`", "at least 1"],
    );
    let text = format!("{LINE}\n[simulation]\nmax_consecutive_fallbacks = 3");
    let s = Scenario::from_str(&text, "ok.toml").unwrap();
    assert_eq!(s.simulation.max_consecutive_fallbacks, 3);
}

#[test]
fn a_long_horizon_that_runs_in_minutes_is_accepted() {
    // Np = 400 for 60 steps: about 1.4 s a step in a release build on a
    // small 2-core machine, a minute and a half in all; the time estimate
    // must not refuse it (an hour is the limit).
    let text =
        format!("{LINE}\n[controller]\nprediction_horizon = 400\n[simulation]\nduration = 30.0");
    let s = Scenario::from_str(&text, "ok.toml").unwrap();
    let e = s.estimate().unwrap();
    assert!(e.seconds < 600.0, "{e:?}");
}
