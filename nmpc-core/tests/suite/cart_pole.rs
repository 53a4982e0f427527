//! Closed loop: the cart-pole of `examples/dev_cart_pole.rs` (same dynamics
//! and cost) swings up from hanging down and stays upright.
//!
//! Tolerance: from t = 4 s to t = 6 s every measured state has
//! `|cos(theta) + 1| < 1e-2` (within about 8 degrees of upright) and
//! `|cart| < 0.1 m`; the force stays within +-20 N throughout.
//!
//! Kept fast for debug builds with a shorter horizon than the example
//! (Np = Nc = 20 instead of 30, at most 15 SQP iterations per step): about
//! 3 s on one core of the development machine.

use crate::common::{CartPole, SwingUpCost};
use nmpc_core::nalgebra::{SVector, Vector1};
use nmpc_core::simulate::{ClosedLoop, IntegratedPlant, run_closed_loop};
use nmpc_core::{
    Bounds, Controller, Discretized, Fixed, Formulation, Integrator, Settings, Status,
};

const DT: f64 = 0.05;
const STEPS: usize = 120; // 6 s
const FORCE_LIMIT: f64 = 20.0;

fn swing_up(plant: CartPole) -> ClosedLoop<4, 1, ()> {
    swing_up_with(plant, Formulation::SingleShooting, 20, 15)
}

fn swing_up_with(
    plant: CartPole,
    formulation: Formulation,
    horizon: usize,
    iterations: usize,
) -> ClosedLoop<4, 1, ()> {
    let model =
        Discretized::new(CartPole::EXAMPLE, Integrator::Rk4 { substeps: 2 }, DT).expect("model");
    let settings = Settings::builder()
        .prediction_horizon(horizon)
        .control_horizon(horizon)
        .max_iterations(iterations)
        .formulation(formulation)
        .build()
        .expect("valid settings");
    let mut controller = Controller::builder(model, SwingUpCost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", Vector1::new(FORCE_LIMIT)).expect("bounds"))
        // Hanging at rest is a stationary point of the cost: start from a push.
        .initial_input(Vector1::new(5.0))
        .build()
        .expect("build");
    let mut sim = IntegratedPlant::new(plant, 20).expect("plant");
    run_closed_loop(
        &mut controller,
        &mut sim,
        SVector::zeros(),
        0.0,
        STEPS,
        |_| {},
    )
    .expect("closed loop")
}

fn check_upright(log: &ClosedLoop<4, 1, ()>) {
    assert_eq!(log.records.len(), STEPS);
    let hanging = &log.records[0].state;
    assert!(
        (hanging[1].cos() + 1.0 - 2.0).abs() < 1e-12,
        "starts hanging down"
    );
    for r in &log.records {
        assert!(
            r.input[0].abs() <= FORCE_LIMIT,
            "t = {:.2}: force {}",
            r.time,
            r.input[0]
        );
    }
    let mut checked = 0;
    let tail = log
        .records
        .iter()
        .map(|r| (r.time, r.state))
        .chain([(log.final_time, log.final_state)]);
    for (t, x) in tail.filter(|(t, _)| *t >= 4.0 - 1e-9) {
        let upright = (x[1].cos() + 1.0).abs();
        assert!(
            upright < 1e-2,
            "t = {t:.2}: |cos(theta) + 1| = {upright:.3e}, state {x:?}"
        );
        assert!(x[0].abs() < 0.1, "t = {t:.2}: cart at {:.3} m", x[0]);
        checked += 1;
    }
    assert_eq!(checked, 41, "every sample from 4 s to 6 s");
    let summary = log.summary();
    assert_eq!(summary.fallbacks, 0, "{summary:?}");
}

#[test]
fn the_cart_pole_swings_up_and_stays_upright() {
    let log = swing_up(CartPole::EXAMPLE);
    check_upright(&log);
}

#[test]
fn the_cart_pole_swings_up_with_a_heavier_pole_than_modelled() {
    // The plant's pole is 10 % heavier than the model's.
    let plant = CartPole {
        pole_mass: 0.33,
        ..CartPole::EXAMPLE
    };
    let log = swing_up(plant);
    check_upright(&log);
}

/// Multiple shooting over a long horizon, where each SQP iteration's
/// Riccati QP is solved only as accurately as the iterate needs (down to
/// 1e-1 relative to the QP's scales): the coarse QPs' multipliers must not
/// inflate the merit's penalties. With penalties that were never lowered
/// (kept from every earlier iteration and step) the line search failed on
/// 109 of the 120 steps at that tolerance, and on 16 at 1e-2.
#[test]
fn the_cart_pole_swings_up_by_multiple_shooting_over_a_long_horizon() {
    let log = swing_up_with(CartPole::EXAMPLE, Formulation::MultipleShooting, 60, 30);
    let failed = log
        .records
        .iter()
        .filter(|r| r.report.status == Status::LineSearchFailed)
        .count();
    assert_eq!(failed, 0, "steps whose line search failed");
    check_upright(&log);
}
