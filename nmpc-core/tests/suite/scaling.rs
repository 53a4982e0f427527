//! Per-variable scaling (`ControllerBuilder::scaling`): the optimum of a
//! well-scaled problem does not move, everything returned is in user units,
//! soft state bounds keep their price, and bad factors are refused.

use nmpc_core::nalgebra::{SVector, Vector1, Vector2};
use nmpc_core::{
    Bounds, Controller, Cost, Discretized, Dynamics, Error, Fixed, Formulation, Integrator, Number,
    QpMethod, Settings, Softening, Stage,
};

/// A damped pendulum driven by a torque.
#[derive(Clone, Copy, Debug)]
struct Pendulum;

impl Dynamics<2, 1> for Pendulum {
    fn derivative<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], -(x[0].sin() * 9.81) - x[1] * 0.2 + u[0]])
    }
}

fn model() -> Discretized<Pendulum> {
    Discretized::new(Pendulum, Integrator::Rk4 { substeps: 2 }, 0.05).unwrap()
}

/// Swing to 1 rad, small torque.
struct Target;

impl Cost<2, 1> for Target {
    type Weights = ();
    fn stage<D: Number>(&self, stage: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let x = stage.x;
        let u = stage.u;
        let e = x[0] - 1.0;
        e * e + x[1] * x[1] * 0.01 + u[0] * u[0] * 1e-2
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 2>, _w: &()) -> D {
        let e = x[0] - 1.0;
        (e * e + x[1] * x[1]) * 5.0
    }
}

fn settings(formulation: Formulation, state_bound_softening: Softening) -> Settings {
    let mut s = Settings::with_horizons(15, 15);
    s.formulation = formulation;
    s.kkt_tolerance = 1e-10;
    s.max_iterations = 200;
    s.state_bound_softening = state_bound_softening;
    s
}

/// The first step's planned inputs, predicted states and objective.
fn solve(
    formulation: Formulation,
    softening: Softening,
    velocity_limit: f64,
    scaling: Option<(Vector2<f64>, Vector1<f64>)>,
) -> (Vec<f64>, Vec<Vector2<f64>>, f64, f64) {
    let mut builder = Controller::builder(model(), Target, Fixed(()))
        .settings(settings(formulation, softening))
        .input_bounds(Bounds::symmetric("input", Vector1::new(6.0)).unwrap())
        .state_bounds(
            Bounds::new(
                "state",
                Vector2::new(f64::NEG_INFINITY, -velocity_limit),
                Vector2::new(f64::INFINITY, velocity_limit),
            )
            .unwrap(),
        );
    if let Some((x, u)) = scaling {
        builder = builder.scaling(x, u);
    }
    let mut ctrl = builder.build().unwrap();
    let step = ctrl.step(0.0, &Vector2::new(0.0, 0.0)).unwrap();
    assert!(
        step.report.status.is_converged(),
        "{formulation:?} {scaling:?}: {}",
        step.report.status
    );
    let max_speed = step
        .predicted_states
        .iter()
        .map(|x| x[1].abs())
        .fold(0.0, f64::max);
    (
        step.predicted_inputs.iter().map(|u| u[0]).collect(),
        step.predicted_states.to_vec(),
        step.report.objective,
        max_speed,
    )
}

fn assert_same(
    a: &(Vec<f64>, Vec<Vector2<f64>>, f64, f64),
    b: &(Vec<f64>, Vec<Vector2<f64>>, f64, f64),
    what: &str,
) {
    for (k, (ua, ub)) in a.0.iter().zip(&b.0).enumerate() {
        assert!((ua - ub).abs() < 1e-6, "{what}: input {k}: {ua} vs {ub}");
    }
    for (k, (xa, xb)) in a.1.iter().zip(&b.1).enumerate() {
        assert!((xa - xb).amax() < 1e-6, "{what}: state {k}: {xa} vs {xb}");
    }
    assert!(
        (a.2 - b.2).abs() < 1e-8 * a.2.abs().max(1.0),
        "{what}: objective {} vs {}",
        a.2,
        b.2
    );
}

#[test]
fn scaling_leaves_the_optimum_of_a_well_scaled_problem_in_place() {
    let factors = Some((Vector2::new(2.0, 0.5), Vector1::new(3.0)));
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        // The hard velocity limit is active on the optimum.
        let plain = solve(formulation, Softening::Hard, 1.2, None);
        assert!(
            (plain.3 - 1.2).abs() < 1e-6,
            "the limit is active: {}",
            plain.3
        );
        let scaled = solve(formulation, Softening::Hard, 1.2, factors);
        assert_same(&plain, &scaled, &format!("{formulation:?}"));
        assert!(plain.0.iter().all(|u| u.abs() <= 6.0));
    }
}

#[test]
fn a_soft_state_bound_keeps_its_price_under_scaling() {
    // A cheap penalty: the optimum violates the velocity limit, so the
    // solution depends on the price per unit of violation. Only the
    // velocity is bounded: its factor 4 is the bounded states' common one.
    let soft = Softening::Soft { penalty: 0.05 };
    let factors = Some((Vector2::new(2.0, 4.0), Vector1::new(3.0)));
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let plain = solve(formulation, soft, 0.8, None);
        assert!(
            plain.3 > 0.8 + 1e-3,
            "the soft limit is violated: {}",
            plain.3
        );
        let scaled = solve(formulation, soft, 0.8, factors);
        assert_same(&plain, &scaled, &format!("{formulation:?}"));
    }
}

#[test]
fn the_controller_reports_in_user_units() {
    let bounds = Bounds::symmetric("input", Vector1::new(6.0)).unwrap();
    let mut ctrl = Controller::builder(model(), Target, Fixed(()))
        .settings(settings(Formulation::SingleShooting, Softening::Hard))
        .input_bounds(bounds)
        .scaling(Vector2::new(10.0, 10.0), Vector1::new(100.0))
        .initial_input(Vector1::new(50.0))
        .build()
        .unwrap();
    assert_eq!(ctrl.input_bounds(), &bounds);
    let x0 = Vector2::new(0.3, -0.2);
    let step = ctrl.step(0.0, &x0).unwrap();
    assert!(bounds.contains(&step.input), "{}", step.input);
    // The first predicted state is the model's step from the measurement
    // under the first planned input, in user units.
    let first = nmpc_core::Model::predict(&model(), &x0, &step.predicted_inputs[0]);
    assert!((first - step.predicted_states[0]).amax() < 1e-12);
    assert_eq!(step.input, step.predicted_inputs[0]);
}

fn build_error(x: Vector2<f64>, u: Vector1<f64>, softening: Softening, bounded: bool) -> Error {
    let mut builder = Controller::builder(model(), Target, Fixed(()))
        .settings(settings(Formulation::SingleShooting, softening))
        .scaling(x, u);
    if bounded {
        builder = builder.state_bounds(Bounds::symmetric("state", Vector2::new(3.0, 2.0)).unwrap());
    }
    builder.build().err().expect("refused")
}

#[test]
fn bad_scale_factors_are_refused_by_name() {
    let one = Vector1::new(1.0);
    let two = Vector2::new(1.0, 1.0);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = build_error(Vector2::new(1.0, bad), one, Softening::Hard, false);
        assert!(
            matches!(&err, Error::InvalidSetting { name: "x_scale", value, .. } if value.contains("index 1")),
            "{err:?}"
        );
        let err = build_error(two, Vector1::new(bad), Softening::Hard, false);
        assert!(
            matches!(
                err,
                Error::InvalidSetting {
                    name: "u_scale",
                    ..
                }
            ),
            "{err:?}"
        );
    }
    // Soft bounds of one price on two states of different factors: they
    // share a slack, which one price per solver unit cannot keep.
    let soft = Softening::Soft { penalty: 10.0 };
    let err = build_error(Vector2::new(1.0, 100.0), one, soft, true);
    assert!(
        matches!(
            err,
            Error::InvalidSetting {
                name: "scaling",
                ..
            }
        ),
        "{err:?}"
    );
    // Hard ones, or one factor, are fine.
    for (x, softening) in [
        (Vector2::new(1.0, 100.0), Softening::Hard),
        (Vector2::new(7.0, 7.0), soft),
    ] {
        Controller::builder(model(), Target, Fixed(()))
            .settings(settings(Formulation::SingleShooting, softening))
            .state_bounds(Bounds::symmetric("state", Vector2::new(3.0, 2.0)).unwrap())
            .scaling(x, one)
            .build()
            .unwrap();
    }
}

/// Both states soft-bounded, at cheap and different prices, under differing
/// factors: each side keeps its price per user unit, so the plan does not
/// move.
#[test]
fn soft_bounds_over_differing_factors_keep_their_prices() {
    let plan = |scaling: Option<(Vector2<f64>, Vector1<f64>)>, formulation| {
        let bounds = Bounds::new(
            "state",
            Vector2::new(f64::NEG_INFINITY, -0.8),
            Vector2::new(0.5, 0.8),
        )
        .unwrap()
        .soft(0, 0.05)
        .unwrap()
        .soft(1, 0.07)
        .unwrap();
        // On Clarabel: at this test's KKT tolerance of 1e-10 the Riccati
        // path's residual stalls just above it (1.3e-10), its rounding floor
        // on these cheap prices.
        let mut s = settings(formulation, Softening::Hard);
        s.qp_method = QpMethod::Clarabel;
        let mut builder = Controller::builder(model(), Target, Fixed(()))
            .settings(s)
            .input_bounds(Bounds::symmetric("input", Vector1::new(6.0)).unwrap())
            .state_bounds(bounds);
        if let Some((x, u)) = scaling {
            builder = builder.scaling(x, u);
        }
        let mut ctrl = builder.build().unwrap();
        let step = ctrl.step(0.0, &Vector2::new(0.0, 0.0)).unwrap();
        assert!(step.report.status.is_converged(), "{}", step.report.status);
        let top = step
            .predicted_states
            .iter()
            .fold(0.0f64, |m, x| m.max(x[0]));
        (
            step.predicted_inputs
                .iter()
                .map(|u| u[0])
                .collect::<Vec<_>>(),
            top,
        )
    };
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let (plain, top) = plan(None, formulation);
        assert!(top > 0.5 + 1e-3, "the soft angle limit is violated: {top}");
        let (scaled, _) = plan(
            Some((Vector2::new(0.25, 8.0), Vector1::new(3.0))),
            formulation,
        );
        for (k, (a, b)) in plain.iter().zip(&scaled).enumerate() {
            assert!(
                (a - b).abs() < 1e-6,
                "{formulation:?}: input {k}: {a} vs {b}"
            );
        }
    }
}
