//! Resource limits and closed loops that give up: each refusal names its
//! setting and the limit, each failure the step where it began.

use crate::common::Linear;
use nmpc_core::nalgebra::{Matrix2, SMatrix, SVector};
use nmpc_core::simulate::{LoopLimits, Plant, run_closed_loop, run_closed_loop_with};
use nmpc_core::{
    Controller, Cost, Error, Fixed, Formulation, Integrator, MAX_PREDICTION_HORIZON, MAX_SUBSTEPS,
    Model, Number, Settings, Stage, Status,
};

fn double_integrator() -> Linear<2, 1> {
    Linear {
        a: Matrix2::new(1.0, 0.1, 0.0, 1.0),
        b: SMatrix::<f64, 2, 1>::new(0.0, 0.1),
        sample_time: 0.1,
    }
}

#[derive(Clone, Copy, Debug)]
struct Energy;

impl Cost<2, 1> for Energy {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        x[0] * x[0] + x[1] * x[1] + u[0] * u[0]
    }
}

#[test]
fn horizons_beyond_the_limit_are_refused_by_name() {
    let settings = Settings::with_horizons(MAX_PREDICTION_HORIZON + 1, 1);
    let err = Controller::builder(double_integrator(), Energy, Fixed(()))
        .settings(settings)
        .build()
        .err()
        .expect("refused");
    let msg = err.to_string();
    assert!(
        msg.contains("`prediction_horizon`") && msg.contains("limit 100000"),
        "{msg}"
    );
}

#[test]
fn a_workspace_above_the_memory_limit_is_refused_before_allocating() {
    // Np = Nc = 20000 with one input: the condensed QP is dense in 20000
    // variables, its Hessian alone 20000^2 * 8 B = 3.2 GB (the builder would
    // allocate several such arrays).
    let settings = Settings::with_horizons(20_000, 20_000);
    let estimate = settings.workspace_estimate(&nmpc_core::ProblemSize {
        states: 2,
        inputs: 1,
        ..Default::default()
    });
    assert!(estimate >= 3.2e9, "{estimate}");
    let err = Controller::builder(double_integrator(), Energy, Fixed(()))
        .settings(settings)
        .build()
        .err()
        .expect("refused");
    match &err {
        Error::WorkspaceTooLarge {
            prediction_horizon: 20_000,
            control_horizon: 20_000,
            limit_bytes,
            ..
        } => assert_eq!(*limit_bytes, nmpc_core::DEFAULT_MEMORY_LIMIT),
        other => panic!("expected WorkspaceTooLarge, got {other:?}"),
    }
    assert!(
        err.to_string().contains("`memory_limit` = 4096 MiB"),
        "{err}"
    );
    // The same horizon in multiple shooting is sparse: a few MB per
    // thousand stages, accepted.
    let mut settings = Settings::with_horizons(20_000, 20_000);
    settings.formulation = Formulation::MultipleShooting;
    let estimate = settings.workspace_estimate(&nmpc_core::ProblemSize {
        states: 2,
        inputs: 1,
        ..Default::default()
    });
    assert!(estimate < 1e9, "{estimate}");
}

#[test]
fn a_zero_memory_limit_is_an_invalid_setting() {
    let settings = {
        let mut s = Settings::default();
        s.memory_limit = 0;
        s
    };
    let err = Controller::builder(double_integrator(), Energy, Fixed(()))
        .settings(settings)
        .build()
        .err()
        .expect("refused");
    assert!(err.to_string().contains("`memory_limit`"), "{err}");
}

#[test]
fn substeps_beyond_the_limit_are_refused() {
    let err = Integrator::Rk4 {
        substeps: MAX_SUBSTEPS + 1,
    }
    .validate()
    .unwrap_err();
    assert!(err.to_string().contains("`substeps`"), "{err}");
    let err = nmpc_core::simulate::IntegratedPlant::new((), usize::MAX).unwrap_err();
    assert!(err.to_string().contains("`plant_substeps`"), "{err}");
}

/// A predictor that overflows from its second sample on: every solve sees a
/// non-finite prediction.
#[derive(Clone, Copy, Debug)]
struct Overflowing;

impl Model<2, 1> for Overflowing {
    fn sample_time(&self) -> f64 {
        0.1
    }

    fn predict<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[0] * 1e300 * 1e300 + u[0], x[1]])
    }
}

/// A plant that stays put.
struct Still;

impl Plant<2, 1> for Still {
    fn advance(
        &mut self,
        _t: f64,
        x: &SVector<f64, 2>,
        _u: &SVector<f64, 1>,
        _duration: f64,
    ) -> SVector<f64, 2> {
        *x
    }
}

#[test]
fn consecutive_fallbacks_stop_the_loop_naming_the_first_step() {
    let build = || {
        Controller::builder(Overflowing, Energy, Fixed(()))
            .settings(Settings::with_horizons(3, 1))
            .build()
            .unwrap()
    };
    let x0 = SVector::from([1.0, 0.0]);
    // Without a limit the loop runs to the end, every step a fallback.
    let log = run_closed_loop(&mut build(), &mut Still, x0, 2.0, 6, |_| {}).unwrap();
    assert_eq!(log.records.len(), 6);
    assert!(log.records.iter().all(|r| r.report.fallback));
    // With a limit of 4 it stops at the fourth, naming the first (t0 = 2 s).
    let err = run_closed_loop_with(
        &mut build(),
        &mut Still,
        x0,
        2.0,
        6,
        &LoopLimits::max_consecutive_fallbacks(4),
        |_| {},
    )
    .unwrap_err();
    match err {
        Error::Fallbacks {
            first_step,
            first_time,
            count,
            status,
        } => {
            assert_eq!((first_step, count), (0, 4));
            assert_eq!(first_time, 2.0);
            assert!(matches!(status, Status::NonFiniteModel(_)), "{status}");
        }
        other => panic!("expected Fallbacks, got {other:?}"),
    }
}

#[test]
fn a_healthy_loop_is_not_stopped_by_the_limit() {
    let mut controller = Controller::builder(double_integrator(), Energy, Fixed(()))
        .settings(Settings::with_horizons(10, 3))
        .build()
        .unwrap();
    let mut plant = double_integrator();
    struct Exact<'a>(&'a mut Linear<2, 1>);
    impl Plant<2, 1> for Exact<'_> {
        fn advance(
            &mut self,
            _t: f64,
            x: &SVector<f64, 2>,
            u: &SVector<f64, 1>,
            _d: f64,
        ) -> SVector<f64, 2> {
            self.0.predict(x, u)
        }
    }
    let log = run_closed_loop_with(
        &mut controller,
        &mut Exact(&mut plant),
        SVector::from([1.0, 0.0]),
        0.0,
        20,
        &LoopLimits::max_consecutive_fallbacks(1),
        |_| {},
    )
    .unwrap();
    assert_eq!(log.records.len(), 20);
    assert!(log.records.iter().all(|r| !r.report.fallback));
}
