//! What the controller says when a prediction goes non-finite: the stage
//! and component named by `NonFiniteModel`, NaN predictions, the closed
//! loop's stop after consecutive fallbacks; non-finite equal bounds.

use nmpc_core::nalgebra::{SVector, Vector1};
use nmpc_core::simulate::{IntegratedPlant, LoopLimits, run_closed_loop_with};
use nmpc_core::{
    Bounds, Controller, Cost, Discretized, Dynamics, Error, Fixed, Formulation, Integrator, Model,
    NonFinite, NonFiniteCause, Number, Settings, Stage, Status,
};

/// A stiff first-order lag `x' = -k (x - u)`, `k = 2000` 1/s.
#[derive(Clone, Copy, Debug)]
struct Lag;

const K: f64 = 2000.0;
const SAMPLE_TIME: f64 = 0.01;

impl Dynamics<1, 1> for Lag {
    fn derivative<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([(x[0] - u[0]) * -K])
    }
}

/// The lag under one RK4 step per 10 ms sample: `h k = 20`, far outside
/// RK4's stability interval (2.78), so each sample multiplies the distance
/// to the input by `R(-20) = 1 - 20 + 200 - 4000/3 + 20000/3`, about 5514,
/// and a prediction over 100 samples overflows.
fn unstable_model() -> Discretized<Lag> {
    Discretized::new(Lag, Integrator::Rk4 { substeps: 1 }, SAMPLE_TIME).unwrap()
}

/// Drives the state to zero; bounded in the state (`atan`), so that its
/// value stays finite for as long as the state does.
struct Track;

impl Cost<1, 1> for Track {
    type Weights = ();
    fn stage<D: Number>(&self, stage: &Stage<'_, D, 1, 1>, _w: &()) -> D {
        let x = stage.x;
        let u = stage.u;
        let a = x[0].atan();
        a * a + u[0] * u[0] * 1e-3
    }
}

const NP: usize = 100;

fn controller(formulation: Formulation) -> Controller<1, 1, Discretized<Lag>, Track, Fixed<()>> {
    Controller::builder(unstable_model(), Track, Fixed(()))
        .settings({
            let mut s = Settings::with_horizons(NP, 2);
            s.formulation = formulation;
            s
        })
        .input_bounds(Bounds::symmetric("input", Vector1::new(1.0)).unwrap())
        .initial_input(Vector1::new(0.5))
        .build()
        .unwrap()
}

/// The first stage whose state is not finite when the plan holds `u` from
/// `x0`, by the amplification factor of RK4 (independent of the solver).
fn overflow_stage(x0: f64, u: f64) -> usize {
    let z = -K * SAMPLE_TIME;
    let r: f64 = 1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0;
    let mut d = x0 - u;
    // The stage whose state's distance to u exceeds f64::MAX. RK4's
    // intermediate stages reach |h k|^3 / 4 times the distance before the
    // new state does; within a factor of 1e4 of the limit the stage is the
    // one before.
    for j in 1..=NP {
        d *= r;
        if d.abs() * 1e4 > f64::MAX {
            return j;
        }
    }
    panic!("no overflow within the horizon");
}

#[test]
fn an_integrator_unstable_model_names_the_stage_and_component() {
    let x0 = 3.0;
    // The initial plan holds u = 0.5 over the horizon.
    let expected = overflow_stage(x0, 0.5);
    assert!(expected > 70 && expected < NP, "{expected}");
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let mut ctrl = controller(formulation);
        let step = ctrl.step(0.0, &Vector1::new(x0)).unwrap();
        let Status::NonFiniteModel(at) = step.report.status else {
            panic!("{formulation:?}: {}", step.report.status);
        };
        match at {
            NonFinite::State {
                stage,
                component,
                input,
                cause,
            } => {
                assert_eq!(component, 0);
                // The lag is finite everywhere: its RK4 step is what
                // overflows.
                assert_eq!(cause, NonFiniteCause::Integration, "{formulation:?}");
                assert_eq!(input.values(), [0.5], "{formulation:?}");
                assert!(
                    stage == expected || stage == expected + 1,
                    "{formulation:?}: stage {stage}, expected {expected} or {}",
                    expected + 1
                );
            }
            other => panic!("{formulation:?}: {other:?}"),
        }
        assert!(step.report.fallback);
        let text = step.report.status.to_string();
        assert!(
            text.contains("stage") && text.contains("substeps"),
            "{text}"
        );
        // No prediction: NaN states; the plan's inputs stay what is applied.
        assert!(
            step.predicted_states
                .iter()
                .all(|x| x.iter().all(|v| v.is_nan())),
            "{formulation:?}: {:?}",
            &step.predicted_states[..3]
        );
        assert!(
            step.predicted_inputs.iter().all(|u| u[0] == 0.5),
            "{formulation:?}: {:?}",
            &step.predicted_inputs[..3]
        );
        assert_eq!(step.input[0], 0.5);
    }
}

#[test]
fn the_stage_is_the_first_non_finite_one_of_a_direct_rollout() {
    // The model's own rollout, from the test: the named stage is the first
    // whose predicted state is not finite.
    let model = unstable_model();
    let (x0, u): (f64, f64) = (3.0, 0.5);
    let mut x: Vector1<f64> = Vector1::new(x0);
    let mut first = None;
    for j in 1..=NP {
        x = model.predict(&x, &Vector1::new(u));
        if !x[0].is_finite() {
            first = Some(j);
            break;
        }
    }
    let first = first.expect("overflows");
    let mut ctrl = controller(Formulation::SingleShooting);
    let step = ctrl.step(0.0, &Vector1::new(x0)).unwrap();
    assert!(
        matches!(
            step.report.status,
            Status::NonFiniteModel(NonFinite::State { stage, component: 0, .. }) if stage == first
        ),
        "{}, expected stage {first}",
        step.report.status
    );
}

#[test]
fn a_loop_on_the_unstable_model_stops_naming_the_first_step() {
    let mut ctrl = controller(Formulation::SingleShooting);
    // The plant is the same lag integrated stably (h k = 0.2).
    let mut plant = IntegratedPlant::new(Lag, 100).unwrap();
    let err = run_closed_loop_with(
        &mut ctrl,
        &mut plant,
        Vector1::new(3.0),
        1.0,
        20,
        &LoopLimits::max_consecutive_fallbacks(3),
        |_| {},
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("from step 0") && msg.contains("substeps"),
        "{msg}"
    );
    match err {
        Error::Fallbacks {
            first_step,
            first_time,
            count,
            status,
        } => {
            assert_eq!((first_step, count, first_time), (0, 3, 1.0));
            assert!(
                matches!(status, Status::NonFiniteModel(NonFinite::State { .. })),
                "{status}"
            );
        }
        other => panic!("expected Fallbacks, got {other:?}"),
    }
}

#[test]
fn a_stable_integration_of_the_same_lag_predicts_finitely() {
    // Ten RK4 steps per sample (h k = 2) are inside the stability interval.
    let model = Discretized::new(Lag, Integrator::Rk4 { substeps: 10 }, SAMPLE_TIME).unwrap();
    let mut ctrl = Controller::builder(model, Track, Fixed(()))
        .settings(Settings::with_horizons(NP, 2))
        .input_bounds(Bounds::symmetric("input", Vector1::new(1.0)).unwrap())
        .build()
        .unwrap();
    let step = ctrl.step(0.0, &Vector1::new(3.0)).unwrap();
    assert!(!step.report.fallback, "{}", step.report.status);
    assert!(step.predicted_states.iter().all(|x| x[0].is_finite()));
}

#[test]
fn equal_infinite_bounds_are_refused() {
    for v in [f64::INFINITY, f64::NEG_INFINITY] {
        let err = Bounds::new("input", Vector1::new(v), Vector1::new(v)).unwrap_err();
        assert!(
            matches!(err, Error::InfiniteBound { index: 0, lower, upper, .. } if lower == v && upper == v),
            "{err:?}"
        );
        assert!(err.to_string().contains("no finite value"), "{err}");
    }
    let two = SVector::from([0.0, f64::INFINITY]);
    let err = Bounds::new("state", two, two).unwrap_err();
    assert!(
        matches!(err, Error::InfiniteBound { index: 1, .. }),
        "{err:?}"
    );
}

/// A cost that is NaN at stage 7 only.
struct NanAtSeven;

impl Cost<1, 1> for NanAtSeven {
    type Weights = ();
    fn stage<D: Number>(&self, stage: &Stage<'_, D, 1, 1>, _w: &()) -> D {
        let j = stage.index;
        let x = stage.x;
        if j == 7 {
            D::from(f64::NAN)
        } else {
            x[0] * x[0]
        }
    }
}

/// Two rows; row 1 is NaN at stage 3 only.
struct NanRow;

impl nmpc_core::Constraint<1, 1> for NanRow {
    fn count(&self) -> usize {
        2
    }
    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 1, 1>, out: &mut [D]) {
        let (stage, x) = (s.index, s.x);

        out[0] = x[0] - 10.0;
        out[1] = if stage == 3 {
            D::from(f64::NAN)
        } else {
            -x[0] - 10.0
        };
    }
}

fn stable_lag() -> Discretized<Lag> {
    Discretized::new(Lag, Integrator::Rk4 { substeps: 10 }, SAMPLE_TIME).unwrap()
}

#[test]
fn a_non_finite_cost_or_constraint_row_is_named_with_its_stage() {
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let settings = {
            let mut s = Settings::with_horizons(10, 10);
            s.formulation = formulation;
            s
        };
        let mut ctrl = Controller::builder(stable_lag(), NanAtSeven, Fixed(()))
            .settings(settings.clone())
            .build()
            .unwrap();
        let status = ctrl.step(0.0, &Vector1::new(1.0)).unwrap().report.status;
        assert_eq!(
            status,
            Status::NonFiniteModel(NonFinite::Cost { stage: 7 }),
            "{formulation:?}"
        );
        assert!(!status.to_string().contains("substeps"), "{status}");
        let mut ctrl = Controller::builder(stable_lag(), Track, Fixed(()))
            .settings(settings)
            .constraints(NanRow)
            .build()
            .unwrap();
        let status = ctrl.step(0.0, &Vector1::new(1.0)).unwrap().report.status;
        assert_eq!(
            status,
            Status::NonFiniteModel(NonFinite::Constraint { stage: 3, row: 1 }),
            "{formulation:?}"
        );
        assert!(status.to_string().contains("row 1 at stage 3"), "{status}");
    }
}
