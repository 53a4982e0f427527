//! The controller's input (and its whole plan) stays within the input bounds
//! whatever the state and however starved the solver is: one iteration, a
//! time budget of a nanosecond, real-time iteration, infeasible hard state
//! bounds, and models or costs that return NaN.

use std::time::Duration;

use crate::common::{CartPole, SwingUpCost};
use nmpc_core::nalgebra::{Matrix2, SVector, Vector1, Vector2, Vector4};
use nmpc_core::{
    Bounds, Controller, Cost, Discretized, Fixed, HessianApproximation, Integrator, IterationMode,
    Model, Number, Settings, Softening, Stage, Status,
};
use proptest::prelude::*;

const CASES: u32 = 48;

/// Asymmetric, so that clamping to the wrong side would show.
fn force_bounds() -> Bounds<1> {
    Bounds::new("input", Vector1::new(-6.0), Vector1::new(11.0)).expect("valid bounds")
}

/// The ways of starving or stressing the solver.
#[derive(Clone, Copy, Debug)]
enum Starve {
    OneIteration,
    NanosecondBudget,
    RealTime,
    FewIterations,
    HardInfeasibleStateBounds,
}

/// The settings of a starved solver; the caps hold at the first (cold)
/// step too.
fn settings(starve: Starve, hessian: HessianApproximation) -> Settings {
    let base = Settings::builder()
        .prediction_horizon(10)
        .control_horizon(10)
        .hessian(hessian)
        .cold_start_max_iterations(1)
        .build()
        .expect("valid settings");
    match starve {
        Starve::OneIteration => {
            let mut s = base;
            s.max_iterations = 1;
            s
        }
        Starve::NanosecondBudget => {
            let mut s = base;
            s.time_budget = Some(Duration::from_nanos(1));
            s
        }
        Starve::RealTime => {
            let mut s = base;
            s.mode = IterationMode::RealTimeIteration;
            s
        }
        Starve::FewIterations => {
            let mut s = base;
            s.max_iterations = 3;
            s
        }
        Starve::HardInfeasibleStateBounds => {
            let mut s = base;
            s.state_bound_softening = Softening::Hard;
            s.max_iterations = 3;
            s
        }
    }
}

fn starve_strategy() -> impl Strategy<Value = Starve> {
    prop_oneof![
        Just(Starve::OneIteration),
        Just(Starve::NanosecondBudget),
        Just(Starve::RealTime),
        Just(Starve::FewIterations),
        Just(Starve::HardInfeasibleStateBounds),
    ]
}

fn hessian_strategy() -> impl Strategy<Value = HessianApproximation> {
    prop_oneof![
        Just(HessianApproximation::Exact),
        Just(HessianApproximation::DampedBfgs)
    ]
}

prop_compose! {
    fn cart_pole_state()(
        p in -3.0..3.0f64,
        th in -7.0..7.0f64,
        v in -8.0..8.0f64,
        w in -15.0..15.0f64,
    ) -> Vector4<f64> {
        Vector4::new(p, th, v, w)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn the_input_and_the_plan_stay_within_the_bounds(
        starve in starve_strategy(),
        hessian in hessian_strategy(),
        initial in -50.0..50.0f64,
        states in proptest::collection::vec(cart_pole_state(), 3),
    ) {
        let model = Discretized::new(CartPole::EXAMPLE, Integrator::Rk4 { substeps: 1 }, 0.05)
            .expect("model");
        let bounds = force_bounds();
        let mut builder = Controller::builder(model, SwingUpCost, Fixed(()))
            .settings(settings(starve, hessian))
            .input_bounds(bounds)
            .initial_input(Vector1::new(initial));
        if let Starve::HardInfeasibleStateBounds = starve {
            // |cart| <= 0.2 m: infeasible from most sampled states.
            let inf = f64::INFINITY;
            let cart = Bounds::symmetric("state", Vector4::new(0.2, inf, inf, inf)).expect("bounds");
            builder = builder.state_bounds(cart);
        }
        let mut ctrl = builder.build().expect("build");
        for (k, x) in states.iter().enumerate() {
            let step = ctrl.step(k as f64 * 0.05, x).expect("a finite state is never an error");
            let status = step.report.status;
            prop_assert!(bounds.contains(&step.input), "{starve:?}: input {:?} ({status})", step.input);
            prop_assert!(step.input.iter().all(|v| v.is_finite()));
            for u in step.predicted_inputs {
                prop_assert!(bounds.contains(u), "{starve:?}: planned {u:?} ({status})");
            }
            match starve {
                Starve::OneIteration | Starve::NanosecondBudget | Starve::RealTime => {
                    prop_assert!(step.report.sqp_iterations <= 1, "{}", step.report.sqp_iterations);
                }
                Starve::FewIterations | Starve::HardInfeasibleStateBounds => {
                    prop_assert!(step.report.sqp_iterations <= 3);
                }
            }
            if step.report.fallback {
                prop_assert!(!step.report.status.is_converged());
            }
        }
    }
}

/// A double integrator whose predictor is NaN for `x_0 > 1` (the square root
/// of a negative number): a model defined only on part of the state space.
#[derive(Clone, Copy, Debug)]
struct Fragile;

impl Model<2, 1> for Fragile {
    fn sample_time(&self) -> f64 {
        0.1
    }

    fn predict<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        let stiffness = (-x[0] + 1.0).sqrt();
        SVector::from([x[0] + x[1] * 0.1, x[1] + (u[0] - stiffness * x[0]) * 0.1])
    }
}

/// `|x - (0.5, 0)|^2 + 0.01 u^2`.
#[derive(Clone, Copy, Debug)]
struct Regulate;

impl Cost<2, 1> for Regulate {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        let e = x[0] - 0.5;
        e * e + x[1] * x[1] + u[0] * u[0] * 0.01
    }
}

/// `Regulate` made NaN for `x_1 > 2`.
#[derive(Clone, Copy, Debug)]
struct FragileCost;

impl Cost<2, 1> for FragileCost {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, w: &()) -> D {
        let (j, t, x, u) = (s.index, s.t, s.x, s.u);
        Regulate.stage(&Stage::new(j, t, x, u, u), w) + (-x[1] + 2.0).ln() * 1e-3
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn a_model_that_returns_nan_gives_a_status_and_a_bounded_input(
        p in -2.0..3.0f64,
        v in -3.0..3.0f64,
        initial in -10.0..10.0f64,
        rti in any::<bool>(),
    ) {
        let bounds = Bounds::symmetric("input", Vector1::new(2.0)).expect("bounds");
        let settings = Settings::builder()
            .prediction_horizon(8)
            .control_horizon(4)
            .mode(if rti { IterationMode::RealTimeIteration } else { IterationMode::Sqp })
            .build()
.expect("valid settings");
        let mut ctrl = Controller::builder(Fragile, Regulate, Fixed(()))
            .settings(settings)
            .input_bounds(bounds)
            .initial_input(Vector1::new(initial))
            .build()
            .expect("build");
        let x = Vector2::new(p, v);
        for k in 0..2 {
            let step = ctrl
                .step(k as f64 * 0.1, &x)
                .expect("a NaN model is a status, not an error");
            prop_assert!(bounds.contains(&step.input), "{:?} ({})", step.input, step.report.status);
            prop_assert!(step.input[0].is_finite());
            if p > 1.0 {
                // Already the first prediction is NaN.
                prop_assert!(matches!(step.report.status, Status::NonFiniteModel(_)), "{}", step.report.status);
                prop_assert!(step.report.fallback);
                prop_assert!(step.report.status.is_failure());
                if k == 0 {
                    // The fallback is the initial plan, clamped.
                    prop_assert_eq!(step.input[0], initial.clamp(-2.0, 2.0));
                }
            }
        }
    }

    #[test]
    fn a_cost_that_returns_nan_gives_a_status_and_a_bounded_input(
        p in -2.0..2.0f64,
        v in -1.0..4.0f64,
        initial in -10.0..10.0f64,
    ) {
        let bounds = Bounds::symmetric("input", Vector1::new(2.0)).expect("bounds");
        let double_integrator = crate::common::Linear {
            a: Matrix2::new(1.0, 0.1, 0.0, 1.0),
            b: Vector2::new(0.0, 0.1),
            sample_time: 0.1,
        };
        let mut ctrl = Controller::builder(
            double_integrator,
            FragileCost,
            Fixed(()),
        )
        .settings(Settings::with_horizons(8, 8))
        .input_bounds(bounds)
        .initial_input(Vector1::new(initial))
        .build()
        .expect("build");
        let step = ctrl
            .step(0.0, &Vector2::new(p, v))
            .expect("a NaN cost is a status, not an error");
        prop_assert!(bounds.contains(&step.input), "{:?} ({})", step.input, step.report.status);
        prop_assert!(step.input[0].is_finite());
        if v > 2.3 {
            // The velocity of the first predicted state is above 2 whatever the
            // bounded input (|u| <= 2, 0.1 s): the initial plan's cost is NaN.
            prop_assert!(matches!(step.report.status, Status::NonFiniteModel(_)), "{}", step.report.status);
            prop_assert!(step.report.fallback);
        }
    }
}
