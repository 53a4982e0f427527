//! Each invalid setting and bad measurement gives its error, and the error's
//! message names the offending setting and value.

use std::time::Duration;

use crate::common::Linear;
use nmpc_core::nalgebra::{Matrix2, SMatrix, SVector, Vector1, Vector2};
use nmpc_core::simulate::IntegratedPlant;
use nmpc_core::{
    Bounds, Controller, Cost, Discretized, Dynamics, Error, Fixed, HessianApproximation,
    Integrator, Number, SchedulerContext, SchedulerError, Settings, Softening, Stage,
    WeightScheduler,
};

fn plant(sample_time: f64) -> Linear<2, 1> {
    Linear {
        a: Matrix2::new(1.0, 0.1, 0.0, 1.0),
        b: SMatrix::<f64, 2, 1>::new(0.0, 0.1),
        sample_time,
    }
}

/// `|x|^2 + |u|^2`, without a least-squares form.
#[derive(Clone, Copy, Debug)]
struct Energy;

impl Cost<2, 1> for Energy {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        x[0] * x[0] + x[1] * x[1] + u[0] * u[0]
    }
}

fn build(settings: Settings) -> Result<Controller<2, 1, Linear<2, 1>, Energy, Fixed<()>>, Error> {
    Controller::builder(plant(0.1), Energy, Fixed(()))
        .settings(settings)
        .build()
}

/// Asserts an `InvalidSetting` naming `name` whose message contains every
/// fragment of `value`.
fn assert_invalid(result: Result<impl Sized, Error>, name: &str, value: &[&str]) {
    let Err(err) = result else {
        panic!("`{name}` should be refused");
    };
    let msg = err.to_string();
    match &err {
        Error::InvalidSetting { name: n, .. } => assert_eq!(*n, name, "{msg}"),
        other => panic!("expected InvalidSetting for `{name}`, got {other:?}"),
    }
    assert!(msg.contains(&format!("`{name}`")), "{msg}");
    for v in value {
        assert!(msg.contains(v), "`{msg}` should contain `{v}`");
    }
}

#[test]
fn the_default_settings_are_valid() {
    assert!(Settings::default().validate().is_ok());
    assert!(build(Settings::default()).is_ok());
}

#[test]
fn a_control_horizon_above_the_prediction_horizon_is_refused() {
    assert_invalid(
        build(Settings::with_horizons(10, 12)),
        "control_horizon",
        &["12", "prediction_horizon = 10"],
    );
}

#[test]
fn setting_one_horizon_alone_is_never_an_error() {
    // The rule of `Settings::control_horizon`'s docs: an unset control
    // horizon is the prediction horizon; an unset prediction horizon is 10,
    // or the control horizon if longer.
    for n in [1, 2, 5, 9, 10, 11, 30, 500] {
        let s = Settings::builder()
            .prediction_horizon(n)
            .build()
            .expect("only Np");
        assert_eq!((s.prediction_horizon, s.control_horizon), (n, n));
        let s = Settings::builder()
            .control_horizon(n)
            .build()
            .expect("only Nc");
        assert_eq!(
            (s.prediction_horizon, s.control_horizon),
            (n.max(10), n),
            "Nc = {n}"
        );
    }
    // The order of the calls does not matter, and both set means both.
    let both = Settings::builder()
        .control_horizon(3)
        .prediction_horizon(7)
        .build()
        .expect("both");
    assert_eq!((both.prediction_horizon, both.control_horizon), (7, 3));
    // A controller from the prediction horizon alone steps.
    let mut ctrl = build(Settings::builder().prediction_horizon(5).build().unwrap()).unwrap();
    let step = ctrl.step(0.0, &Vector2::new(1.0, 0.0)).expect("step");
    assert_eq!(step.predicted_inputs.len(), 5);
    // Both set and inconsistent is still refused, naming the control horizon.
    assert_invalid(
        Settings::builder()
            .prediction_horizon(5)
            .control_horizon(6)
            .build(),
        "control_horizon",
        &["6", "prediction_horizon = 5"],
    );
}

#[test]
fn state_bounds_are_hard_unless_softened() {
    assert_eq!(Settings::default().state_bound_softening, Softening::Hard);
    assert_eq!(
        Settings::builder().build().unwrap().state_bound_softening,
        Softening::Hard
    );
}

#[test]
fn zero_horizons_are_refused() {
    assert_invalid(
        build(Settings::with_horizons(0, 0)),
        "prediction_horizon",
        &["= 0"],
    );
    assert_invalid(
        build(Settings::with_horizons(5, 0)),
        "control_horizon",
        &["= 0"],
    );
}

#[test]
fn zero_iterations_are_refused() {
    let settings = {
        let mut s = Settings::default();
        s.max_iterations = 0;
        s
    };
    assert_invalid(build(settings), "max_iterations", &["= 0"]);
}

#[test]
fn bad_tolerances_and_regularisations_are_refused() {
    for (value, text) in [
        (0.0, "= 0"),
        (-1e-6, "-0.000001"),
        (f64::NAN, "NaN"),
        (f64::INFINITY, "inf"),
    ] {
        let settings = {
            let mut s = Settings::default();
            s.kkt_tolerance = value;
            s
        };
        assert_invalid(build(settings), "kkt_tolerance", &[text]);
        let settings = {
            let mut s = Settings::default();
            s.regularization = value;
            s
        };
        assert_invalid(build(settings), "regularization", &[text]);
        // Zero turns the objective test off; the rest is refused.
        if value != 0.0 {
            let settings = {
                let mut s = Settings::default();
                s.objective_tolerance = value;
                s
            };
            assert_invalid(build(settings), "objective_tolerance", &[text]);
        }
    }
    let settings = {
        let mut s = Settings::default();
        s.objective_tolerance = 0.0;
        s
    };
    assert!(build(settings).is_ok());
}

#[test]
fn bad_penalties_are_refused() {
    for (value, text) in [
        (0.0, "= 0"),
        (-3.5, "-3.5"),
        (f64::NAN, "NaN"),
        (f64::INFINITY, "inf"),
    ] {
        let settings = {
            let mut s = Settings::default();
            s.constraint_softening = Softening::Soft { penalty: value };
            s
        };
        assert_invalid(build(settings), "constraint_softening", &[text]);
        let settings = {
            let mut s = Settings::default();
            s.state_bound_softening = Softening::Soft { penalty: value };
            s
        };
        assert_invalid(build(settings), "state_bound_softening", &[text]);
    }
    // Hard constraints need no penalty.
    let settings = {
        let mut s = Settings::default();
        s.constraint_softening = Softening::Hard;
        s.state_bound_softening = Softening::Hard;
        s
    };
    assert!(build(settings).is_ok());
}

#[test]
fn bad_line_search_constants_and_time_budget_are_refused() {
    for armijo in [0.0, 0.5, 0.7, -0.1, f64::NAN] {
        let settings = {
            let mut s = Settings::default();
            s.armijo = armijo;
            s
        };
        assert_invalid(build(settings), "armijo", &[&armijo.to_string()]);
    }
    for min_step in [0.0, 1.0, 2.0, f64::NAN] {
        let settings = {
            let mut s = Settings::default();
            s.min_step = min_step;
            s
        };
        assert_invalid(build(settings), "min_step", &[&min_step.to_string()]);
    }
    let settings = {
        let mut s = Settings::default();
        s.time_budget = Some(Duration::ZERO);
        s
    };
    assert_invalid(build(settings), "time_budget", &["0 s"]);
}

#[test]
fn gauss_newton_needs_residuals() {
    let settings = {
        let mut s = Settings::default();
        s.hessian = HessianApproximation::GaussNewton;
        s
    };
    assert_invalid(build(settings), "hessian", &["GaussNewton", "residual"]);
}

#[test]
fn a_non_positive_sampling_time_is_refused() {
    #[derive(Clone, Copy, Debug)]
    struct Still;
    impl Dynamics<2, 1> for Still {
        fn derivative<D: Number>(&self, x: &SVector<D, 2>, _u: &SVector<D, 1>) -> SVector<D, 2> {
            x.map(|v| v * 0.0)
        }
    }
    for (dt, text) in [
        (0.0, "= 0"),
        (-0.01, "-0.01"),
        (f64::NAN, "NaN"),
        (f64::INFINITY, "inf"),
    ] {
        assert_invalid(
            Discretized::new(Still, Integrator::Rk4 { substeps: 1 }, dt),
            "sample_time",
            &[text],
        );
        // A hand-written model is checked when the controller is built.
        assert_invalid(
            Controller::builder(plant(dt), Energy, Fixed(())).build(),
            "sample_time",
            &[text],
        );
    }
    assert_invalid(
        Discretized::new(Still, Integrator::Euler { substeps: 0 }, 0.1),
        "substeps",
        &["= 0"],
    );
    assert_invalid(
        Discretized::new(Still, Integrator::Rk4 { substeps: 0 }, 0.1),
        "substeps",
        &["= 0"],
    );
    assert!(Discretized::new(Still, Integrator::Discrete, 0.1).is_ok());
    assert_invalid(IntegratedPlant::new(Still, 0), "plant_substeps", &["= 0"]);
}

#[test]
fn a_lower_bound_above_its_upper_bound_is_refused() {
    let err = Bounds::new("input", Vector2::new(-1.0, 3.0), Vector2::new(1.0, 2.5)).unwrap_err();
    assert!(
        matches!(err, Error::InvalidBounds { kind: "input", index: 1, lower, upper } if lower == 3.0 && upper == 2.5),
        "{err:?}"
    );
    let msg = err.to_string();
    for part in ["input", "index 1", "3", "2.5"] {
        assert!(msg.contains(part), "`{msg}` should contain `{part}`");
    }
    let err = Bounds::symmetric("state", Vector2::new(1.0, -0.25)).unwrap_err();
    assert!(
        matches!(
            err,
            Error::InvalidBounds {
                kind: "state",
                index: 1,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("0.25"), "{err}");
    // Equal bounds fix the value: allowed.
    assert!(Bounds::new("input", Vector2::new(1.0, 2.0), Vector2::new(1.0, 2.0)).is_ok());
}

#[test]
fn a_nan_bound_is_refused() {
    let err =
        Bounds::new("state", Vector2::new(0.0, f64::NAN), Vector2::new(1.0, 1.0)).unwrap_err();
    assert!(
        matches!(
            err,
            Error::NanBound {
                kind: "state",
                index: 1
            }
        ),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("state") && msg.contains("index 1") && msg.contains("NaN"),
        "{msg}"
    );
    let err = Bounds::new("input", Vector1::new(0.0), Vector1::new(f64::NAN)).unwrap_err();
    assert!(
        matches!(
            err,
            Error::NanBound {
                kind: "input",
                index: 0
            }
        ),
        "{err:?}"
    );
    // Infinite bounds mean unbounded.
    assert!(
        Bounds::new(
            "input",
            Vector1::new(f64::NEG_INFINITY),
            Vector1::new(f64::INFINITY)
        )
        .is_ok()
    );
}

#[test]
fn a_non_finite_initial_input_is_refused() {
    let err = Controller::builder(plant(0.1), Energy, Fixed(()))
        .initial_input(Vector1::new(f64::NAN))
        .build()
        .err()
        .expect("refused");
    assert!(
        matches!(
            err,
            Error::NonFinite {
                what: "initial input",
                index: 0,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn non_finite_measurements_name_the_component() {
    let mut ctrl = build(Settings::default()).expect("build");
    for (bad, index, text) in [
        (Vector2::new(f64::NAN, 0.0), 0, "NaN"),
        (Vector2::new(0.0, f64::INFINITY), 1, "inf"),
        (Vector2::new(1.0, f64::NEG_INFINITY), 1, "-inf"),
    ] {
        let err = ctrl.step(0.0, &bad).unwrap_err();
        assert!(
            matches!(err, Error::NonFinite { what: "state", index: i, .. } if i == index),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("state") && msg.contains(&format!("index {index}")) && msg.contains(text),
            "{msg}"
        );
    }
    for t in [f64::NAN, f64::INFINITY] {
        let err = ctrl.step(t, &Vector2::zeros()).unwrap_err();
        assert!(
            matches!(
                err,
                Error::NonFinite {
                    what: "time",
                    index: 0,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(err.to_string().contains("time"), "{err}");
    }
    // The controller is still usable afterwards.
    assert!(ctrl.step(0.0, &Vector2::new(1.0, 0.0)).is_ok());
}

#[test]
fn a_state_slice_of_the_wrong_length_is_a_dimension_error() {
    let mut ctrl = build(Settings::default()).expect("build");
    for len in [0, 1, 3] {
        let x = vec![0.5; len];
        let err = ctrl.step_slice(0.0, &x).unwrap_err();
        assert!(
            matches!(err, Error::Dimension { what: "state", expected: 2, actual } if actual == len),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("expected 2") && msg.contains(&format!("got {len}")),
            "{msg}"
        );
    }
    let step = ctrl.step_slice(0.0, &[0.5, 0.0]).expect("right length");
    assert!(step.input[0].is_finite());
    // A non-finite entry in a slice of the right length is still caught.
    let err = ctrl.step_slice(0.0, &[0.5, f64::NAN]).unwrap_err();
    assert!(matches!(err, Error::NonFinite { index: 1, .. }), "{err:?}");
}

/// A scheduler that fails from its second call on.
struct Flaky;

impl WeightScheduler<2, 1> for Flaky {
    type Weights = ();

    fn weights(&mut self, context: &SchedulerContext<'_, 2, 1>) -> Result<(), SchedulerError> {
        if context.step == 0 {
            Ok(())
        } else {
            Err(format!("no rule fired at step {}", context.step).into())
        }
    }
}

#[test]
fn a_failing_scheduler_is_an_error_with_its_message() {
    let mut ctrl = Controller::builder(plant(0.1), Energy, Flaky)
        .build()
        .expect("build");
    assert!(ctrl.step(0.0, &Vector2::new(1.0, 0.0)).is_ok());
    let err = ctrl.step(0.1, &Vector2::new(1.0, 0.0)).unwrap_err();
    assert!(matches!(err, Error::Scheduler(_)), "{err:?}");
    assert!(err.to_string().contains("no rule fired at step 1"), "{err}");
    assert!(std::error::Error::source(&err).is_some());
}
