//! `Settings::convexification` on a problem whose cost has negative
//! curvature: a damped pendulum driven to an angle, with a cosine ripple in
//! the cost (`6 - 7.2 cos(3 theta) < 0` near `theta = 0`, where it starts).
//! Whichever way the Hessian model is made convex, SQP reaches the same
//! stationary plan (checked by the central-difference gradient of the
//! objective, summed here); `Auto` is `Mirror` under real-time iteration in
//! multiple shooting and `Clip` everywhere else, bit for bit.

use crate::common::{Pendulum, fd_gradient_norm, pendulum};
use nmpc_core::nalgebra::{SVector, Vector1, Vector2};
use nmpc_core::{
    Controller, Convexification, Cost, Discretized, Fixed, Formulation, IterationMode, Model,
    Number, Settings, Stage,
};

const NP: usize = 10;
const DT: f64 = 0.1;

fn model() -> Discretized<Pendulum> {
    pendulum(DT)
}

/// `3 (theta - 1.2)^2 + 0.8 cos(3 theta) + 0.4 omega^2 + 0.05 u^2`, terminal
/// five times the state part.
#[derive(Clone, Copy, Debug)]
struct Ripple;

fn state_part<D: Number>(x: &SVector<D, 2>) -> D {
    let e = x[0] - 1.2;
    e * e * 3.0 + (x[0] * 3.0).cos() * 0.8 + x[1] * x[1] * 0.4
}

impl Cost<2, 1> for Ripple {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        state_part(s.x) + s.u[0] * s.u[0] * 0.05
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 2>, _w: &()) -> D {
        state_part(x) * 5.0
    }
}

/// The objective of the inputs `plan` from `x0`, summed here.
fn objective(x0: &Vector2<f64>, plan: &[f64]) -> f64 {
    let (m, c) = (model(), Ripple);
    let mut x = *x0;
    let mut j = 0.0;
    for (k, &u) in plan.iter().enumerate() {
        let u = Vector1::new(u);
        x = m.predict(&x, &u);
        j += c.stage(&Stage::new(k + 1, (k + 1) as f64 * DT, &x, &u, &u), &());
    }
    j + c.terminal(NP as f64 * DT, &x, &())
}

fn controller(
    formulation: Formulation,
    mode: IterationMode,
    convexification: Convexification,
) -> Controller<2, 1, Discretized<Pendulum>, Ripple, Fixed<()>> {
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(NP)
        .formulation(formulation)
        .mode(mode)
        .convexification(convexification)
        .max_iterations(100)
        .kkt_tolerance(1e-9)
        .build()
        .expect("valid settings");
    Controller::builder(model(), Ripple, Fixed(()))
        .settings(settings)
        .build()
        .expect("build")
}

/// Every step's input over an eight-step closed loop on the model itself,
/// from rest at the bottom.
fn closed_loop(mut ctrl: Controller<2, 1, Discretized<Pendulum>, Ripple, Fixed<()>>) -> Vec<f64> {
    let m = model();
    let mut x = Vector2::zeros();
    (0..8)
        .map(|k| {
            let u = ctrl.step(k as f64 * DT, &x).expect("step").input;
            x = m.predict(&x, &u);
            u[0]
        })
        .collect()
}

#[test]
fn the_start_has_negative_curvature_in_the_cost() {
    // The second derivative of the stage cost in theta at theta = 0,
    // by central differences: 6 - 7.2 cos(0) = -1.2.
    let at = |t: f64| state_part(&Vector2::new(t, 0.0));
    let h = 1e-4;
    let second = (at(h) - 2.0 * at(0.0) + at(-h)) / (h * h);
    assert!((second + 1.2).abs() < 1e-5, "{second}");
}

#[test]
fn sqp_reaches_the_same_stationary_plan_whichever_convexification() {
    let x0 = Vector2::zeros();
    let mut plans = Vec::new();
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        for convexification in [Convexification::Clip, Convexification::Mirror] {
            let mut ctrl = controller(formulation, IterationMode::Sqp, convexification);
            let step = ctrl.step(0.0, &x0).expect("step");
            let label = format!("{formulation:?}, {convexification:?}");
            assert!(
                step.report.status.is_converged(),
                "{label}: {}",
                step.report.status
            );
            let plan: Vec<f64> = step.predicted_inputs.iter().map(|u| u[0]).collect();
            let g = fd_gradient_norm(|p| objective(&x0, p), &plan, 1e-6);
            assert!(g < 1e-5, "{label}: gradient {g:e} at {plan:?}");
            plans.push((label, plan));
        }
    }
    let (_, first) = &plans[0];
    for (label, plan) in &plans[1..] {
        for (a, b) in plan.iter().zip(first) {
            assert!((a - b).abs() < 1e-5, "{label}: {plan:?} against {first:?}");
        }
    }
}

#[test]
fn auto_mirrors_under_real_time_iteration_in_multiple_shooting_only() {
    let run = |formulation, mode, convexification| {
        closed_loop(controller(formulation, mode, convexification))
    };
    let (ms, ss) = (Formulation::MultipleShooting, Formulation::SingleShooting);
    let rti = IterationMode::RealTimeIteration;
    let (auto, mirror, clip) = (
        run(ms, rti, Convexification::Auto),
        run(ms, rti, Convexification::Mirror),
        run(ms, rti, Convexification::Clip),
    );
    assert_eq!(auto, mirror);
    assert_ne!(auto, clip, "the ripple's negative curvature is mirrored");
    for (formulation, mode) in [
        (ms, IterationMode::Sqp),
        (ss, rti),
        (ss, IterationMode::Sqp),
    ] {
        let auto = run(formulation, mode, Convexification::Auto);
        assert_eq!(
            auto,
            run(formulation, mode, Convexification::Clip),
            "{formulation:?} {mode:?}"
        );
    }
}
