//! Single and multiple shooting formulate the same optimal control problem:
//! solved to a tight tolerance from the same state they reach the same
//! optimum (first input, whole plan, objective).

use crate::common::{CartPole, SwingUpCost};
use nmpc_core::nalgebra::SVector;
use nmpc_core::{
    Bounds, Controller, Discretized, Fixed, Formulation, Integrator, Settings, Softening, Status,
};

fn solve(
    formulation: Formulation,
    np: usize,
    nc: usize,
    x0: SVector<f64, 4>,
    cart_limit: Option<f64>,
) -> (SVector<f64, 1>, Vec<f64>, f64, Status) {
    let model = Discretized::new(CartPole::EXAMPLE, Integrator::Rk4 { substeps: 2 }, 0.05).unwrap();
    let settings = Settings::builder()
        .prediction_horizon(np)
        .control_horizon(nc)
        .formulation(formulation)
        .max_iterations(200)
        .kkt_tolerance(1e-8)
        .state_bound_softening(Softening::Soft { penalty: 1.0e4 })
        .build()
        .expect("valid settings");
    let state_bounds = match cart_limit {
        Some(l) => Bounds::new(
            "state",
            SVector::from([-l, f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY]),
            SVector::from([l, f64::INFINITY, f64::INFINITY, f64::INFINITY]),
        )
        .unwrap(),
        None => Bounds::unbounded(),
    };
    let mut c = Controller::builder(model, SwingUpCost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([8.0])).unwrap())
        .state_bounds(state_bounds)
        .build()
        .unwrap();
    let step = c.step(0.0, &x0).unwrap();
    let plan = step.predicted_inputs.iter().map(|u| u[0]).collect();
    (step.input, plan, step.report.objective, step.report.status)
}

fn same_optimum(np: usize, nc: usize, x0: SVector<f64, 4>, cart_limit: Option<f64>) {
    let (u_s, plan_s, j_s, st_s) = solve(Formulation::SingleShooting, np, nc, x0, cart_limit);
    let (u_m, plan_m, j_m, st_m) = solve(Formulation::MultipleShooting, np, nc, x0, cart_limit);
    assert!(
        st_s.is_converged() && st_m.is_converged(),
        "{st_s} / {st_m}"
    );
    assert!(
        (j_s - j_m).abs() <= 1e-7 * j_s.abs().max(1.0),
        "objective {j_s} vs {j_m}"
    );
    assert!(
        (u_s[0] - u_m[0]).abs() <= 1e-5 * u_s[0].abs().max(1.0),
        "input {} vs {}",
        u_s[0],
        u_m[0]
    );
    for (a, b) in plan_s.iter().zip(&plan_m) {
        assert!(
            (a - b).abs() <= 1e-4 * a.abs().max(1.0),
            "plan {plan_s:?} vs {plan_m:?}"
        );
    }
}

#[test]
fn same_optimum_near_upright() {
    let x0 = SVector::from([0.2, std::f64::consts::PI - 0.3, 0.0, 0.5]);
    same_optimum(15, 15, x0, None);
}

#[test]
fn same_optimum_with_move_blocking() {
    let x0 = SVector::from([-0.1, std::f64::consts::PI + 0.2, 0.3, 0.0]);
    same_optimum(12, 4, x0, None);
}

#[test]
fn same_optimum_with_an_active_state_bound() {
    // The cart would move beyond 0.05 m; the (soft, exact-penalty) bound holds it.
    let x0 = SVector::from([0.0, std::f64::consts::PI - 0.4, 0.0, 0.0]);
    same_optimum(15, 15, x0, Some(0.05));
}
