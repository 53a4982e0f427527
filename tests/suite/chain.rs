//! acados's hanging chain of masses (`examples/chain.rs`) at 3 masses: the
//! rest state, the first step's optimum in both formulations, and the
//! closed loop against acados's.
//!
//! Quality only; the step time is the benchmark's (`chain_m3_sqp` and
//! `chain_m3_rti` in `examples/bench.rs`).

#[path = "../../examples/support/chain.rs"]
mod example;

use example::{Chain, states};
use nmpc_core::nalgebra::SVector;
use nmpc_core::{Dynamics, Formulation, IterationMode};

const NX: usize = states(3);

#[test]
fn the_rest_state_is_at_rest() {
    let rest = example::rest_state::<NX>().expect("the rest state converges");
    let dx = Chain::<NX>.derivative(&rest, &SVector::zeros());
    // Every velocity is zero by construction; every acceleration must be
    // zero to rounding.
    for (i, d) in dx.iter().enumerate() {
        assert!(d.abs() <= 1e-10, "component {i} of dx/dt is {d:e}");
    }
    // The last mass where it is placed, the free mass below the line
    // between the ends, in their vertical plane.
    let end = 6.0 * example::REST_LENGTH * 2.0;
    assert_eq!((rest[3], rest[4], rest[5]), (end, 0.0, 0.0));
    assert!(rest[1].abs() <= 1e-14, "y of the free mass {}", rest[1]);
    assert!(rest[2] < 0.0, "z of the free mass {}", rest[2]);
    assert!(
        (rest[0] - end / 2.0).abs() <= 1e-12,
        "x of the free mass {}",
        rest[0]
    );
}

#[test]
fn single_and_multiple_shooting_reach_the_same_first_optimum() {
    let rest = example::rest_state::<NX>().expect("the rest state converges");
    let x0 = example::initial_state(&rest).expect("the plant runs");
    let mut plans = Vec::new();
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let settings = example::settings(formulation, IterationMode::Sqp).expect("valid settings");
        let mut controller = example::controller(settings, rest).expect("the controller builds");
        let step = controller.step(0.0, &x0).expect("the step runs");
        let r = step.report;
        assert!(r.status.is_converged(), "{formulation:?}: {r}");
        assert!(
            r.kkt_residual <= r.kkt_tolerance && r.kkt_tolerance <= example::KKT_TOLERANCE,
            "{formulation:?}: KKT residual {:e}, tolerance {:e}",
            r.kkt_residual,
            r.kkt_tolerance
        );
        assert_eq!(r.qp_rescues, 0, "{formulation:?}");
        assert_eq!(step.predicted_inputs.len(), example::HORIZON);
        plans.push(step.predicted_inputs.to_vec());
    }
    let gap = plans[0]
        .iter()
        .zip(&plans[1])
        .map(|(a, b)| (a - b).amax())
        .fold(0.0, f64::max);
    // Each plan's gradient of the Lagrangian is below 1e-6 in every one of
    // the 120 input components (a 2-norm of at most 1.1e-5). The input
    // weight bounds the curvature in the inputs from below by Ts R = 0.004
    // (the state terms' Gauss-Newton part and the wall's quadratic price
    // add positive semi-definite terms), so each plan is within
    // 1.1e-5 / 0.004 = 2.7e-3 of the optimum, and the two within twice
    // that of each other: the bound asserted. Another local optimum, or
    // the wall priced differently, moves inputs by tenths.
    assert!(gap <= 5.5e-3, "the plans differ by {gap:e}");
}

#[test]
fn the_closed_loop_costs_what_acados_loop_costs() {
    let settings = example::settings(Formulation::MultipleShooting, IterationMode::Sqp)
        .expect("valid settings");
    let run = example::run(3, settings).expect("the loop runs");
    assert_eq!(run.reports.len(), example::STEPS);
    assert!(
        run.reports.iter().all(|r| r.status.is_converged()),
        "{:?}",
        run.reports.iter().map(|r| r.status).collect::<Vec<_>>()
    );
    assert_eq!(run.qp_rescues(), 0);
    // acados's closed-loop cost of the same loop, HPIPM and Gauss-Newton,
    // 3 masses: 46.64.
    let acados = 46.64;
    assert!(
        (run.closed_loop_cost - acados).abs() <= 0.01 * acados,
        "closed-loop cost {} against acados's {acados}",
        run.closed_loop_cost
    );
    // The soft wall holds on the plant.
    assert!(
        run.min_wall_distance_m >= 0.0,
        "{}",
        run.min_wall_distance_m
    );
    let json = run.json();
    let keys: Vec<&str> = json
        .as_object()
        .expect("an object")
        .keys()
        .map(String::as_str)
        .collect();
    let mut expected = [
        "masses",
        "mode",
        "median_step_us",
        "p95_step_us",
        "max_step_us",
        "sqp_iterations_mean",
        "closed_loop_cost",
        "min_wall_distance_m",
        "first_inputs",
    ];
    expected.sort_unstable();
    let mut keys = keys;
    keys.sort_unstable();
    assert_eq!(keys, expected);
    let first = json["first_inputs"].as_array().expect("an array");
    assert_eq!(first.len(), example::HORIZON);
    assert!(
        first
            .iter()
            .all(|u| u.as_array().is_some_and(|u| u.len() == 3))
    );
}

#[test]
fn a_chain_outside_the_range_is_refused_by_name() {
    let settings = example::settings(Formulation::MultipleShooting, IterationMode::Sqp)
        .expect("valid settings");
    for masses in [2, 7] {
        let err = example::run(masses, settings.clone()).expect_err("outside 3..6");
        let message = err.to_string();
        assert!(message.contains(&format!("{masses} masses")), "{message}");
        assert!(message.contains("3 to 6"), "{message}");
    }
}
