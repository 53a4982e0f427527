//! Softening per bound side and per constraint row, on the integrator
//! `x(k+1) = x(k) + u(k)` (an [`Integrator::Discrete`] predictor), where
//! every optimum is known in closed form: with a quadratic pull towards a
//! target and an L1 price `p` on the violation of `x <= b`, the optimum of
//! `0.5 (x - r)^2 + p max(0, x - b)` is `max(b, r - p)`.

use nmpc_core::nalgebra::{SVector, Vector1, Vector2};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Discretized, Dynamics, Error, Fixed, Formulation,
    Integrator, Number, Settings, Softening, Stage,
};

const TOL: f64 = 1e-6;

/// The predictor `x + u`.
#[derive(Clone, Copy, Debug)]
struct Integrate;

impl<const N: usize> Dynamics<N, N> for Integrate {
    fn derivative<D: Number>(&self, x: &SVector<D, N>, u: &SVector<D, N>) -> SVector<D, N> {
        x + u
    }
}

fn model() -> Discretized<Integrate> {
    Discretized::new(Integrate, Integrator::Discrete, 0.5).expect("valid model")
}

/// `weight / 2 |x_j - target|^2` per stage.
#[derive(Clone, Copy, Debug)]
struct Pull<const N: usize> {
    target: SVector<f64, N>,
    weight: f64,
}

impl<const N: usize> Cost<N, N> for Pull<N> {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, N, N>, _w: &()) -> D {
        let x = s.x;
        let squares = (0..N).map(|i| {
            let e = x[i] - self.target[i];
            e * e
        });
        squares.fold(x[0] * 0.0, |sum, e2| sum + e2) * (0.5 * self.weight)
    }
}

fn settings(formulation: Formulation, np: usize) -> Settings {
    Settings::builder()
        .prediction_horizon(np)
        .control_horizon(np)
        .formulation(formulation)
        .max_iterations(50)
        // A cheap default, so that a side that ignored its own hardness
        // would show: it would give way by 1.
        .state_bound_softening(Softening::Soft { penalty: 1.0 })
        .build()
        .expect("valid settings")
}

#[test]
fn one_soft_and_one_hard_state_bound() {
    // Both states pulled to 3 over x <= 1. The first side is soft at 0.5:
    // max(1, 3 - 0.5) = 2.5. The second is hard: 1 (soft at the settings'
    // default of 1 it would be max(1, 3 - 1) = 2).
    let bounds = Bounds::new(
        "state",
        Vector2::repeat(f64::NEG_INFINITY),
        Vector2::new(1.0, 1.0),
    )
    .and_then(|b| b.soft_upper(0, 0.5))
    .and_then(|b| b.hard(1))
    .expect("bounds");
    let want = Vector2::new(2.5, 1.0);
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let pull = Pull {
            target: Vector2::new(3.0, 3.0),
            weight: 1.0,
        };
        let mut ctrl = Controller::builder(model(), pull, Fixed(()))
            .settings(settings(formulation, 3))
            .state_bounds(bounds)
            .build()
            .expect("build");
        let step = ctrl.step(0.0, &Vector2::zeros()).expect("step");
        assert!(
            step.report.status.is_converged(),
            "{formulation:?}: {}",
            step.report.status
        );
        // Every stage is reached in one move from the one before: each is
        // at the same optimum.
        for x in step.predicted_states {
            assert!((x - want).amax() <= TOL, "{formulation:?}: {x:?}");
        }
        assert!(
            (step.report.constraint_violation - 1.5).abs() <= TOL,
            "{formulation:?}: {}",
            step.report.constraint_violation
        );
    }
}

#[test]
fn sides_without_their_own_share_the_settings_default_price() {
    // The same bounds with no side of their own: both at the default price
    // 1, so they share a stage's slack s, charged once: both states at
    // 1 + s, minimising 2 * 0.5 (2 - s)^2 + s gives s = 1.5 (alone, each
    // would stop at max(1, 3 - 1) = 2).
    let bounds = Bounds::new(
        "state",
        Vector2::repeat(f64::NEG_INFINITY),
        Vector2::new(1.0, 1.0),
    )
    .expect("bounds");
    let pull = Pull {
        target: Vector2::new(3.0, 3.0),
        weight: 1.0,
    };
    let mut ctrl = Controller::builder(model(), pull, Fixed(()))
        .settings(settings(Formulation::SingleShooting, 2))
        .state_bounds(bounds)
        .build()
        .expect("build");
    let step = ctrl.step(0.0, &Vector2::zeros()).expect("step");
    assert!(step.report.status.is_converged(), "{}", step.report.status);
    for x in step.predicted_states {
        assert!((x - Vector2::new(2.5, 2.5)).amax() <= TOL, "{x:?}");
    }
}

/// `x <= 1` (row 0) and `x >= 2` (row 1): they cannot both hold.
#[derive(Clone, Copy, Debug)]
struct Conflict {
    rows: [Softening; 2],
}

impl Constraint<1, 1> for Conflict {
    fn count(&self) -> usize {
        2
    }

    fn softening(&self, row: usize) -> Option<Softening> {
        Some(self.rows[row])
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 1, 1>, out: &mut [D]) {
        out[0] = s.x[0] - 1.0;
        out[1] = -s.x[0] + 2.0;
    }
}

#[test]
fn the_cheaper_constraint_row_gives_way() {
    // 0.005 (x - 1.5)^2 + p0 max(0, x - 1) + p1 max(0, 2 - x): on [1, 2] the
    // slope is 0.01 (x - 1.5) + p0 - p1, of the sign of p0 - p1 here, and
    // outside it the price grows; the optimum is x = 2 (row 0 violated by 1)
    // when p0 < p1, x = 1 (row 1 violated by 1) when p0 > p1. A hard row
    // holds against any price.
    let soft = |penalty| Softening::Soft { penalty };
    let cases = [
        ([soft(1.0), soft(3.0)], 2.0),
        ([soft(3.0), soft(1.0)], 1.0),
        ([soft(50.0), Softening::Hard], 2.0),
        ([Softening::Hard, soft(50.0)], 1.0),
    ];
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        for (rows, want) in cases {
            let pull = Pull {
                target: Vector1::new(1.5),
                weight: 0.01,
            };
            let mut ctrl = Controller::builder(model(), pull, Fixed(()))
                .settings(settings(formulation, 2))
                .constraints(Conflict { rows })
                .build()
                .expect("build");
            let step = ctrl.step(0.0, &Vector1::new(0.0)).expect("step");
            let what = format!("{formulation:?} {rows:?}");
            assert!(
                step.report.status.is_converged(),
                "{what}: {}",
                step.report.status
            );
            for x in step.predicted_states {
                assert!((x[0] - want).abs() <= TOL, "{what}: {x:?}");
            }
            assert!(
                (step.report.constraint_violation - 1.0).abs() <= TOL,
                "{what}: {}",
                step.report.constraint_violation
            );
        }
    }
}

#[test]
fn softening_mistakes_are_refused_by_name() {
    let b = Bounds::symmetric("state", Vector2::new(1.0, 1.0)).expect("bounds");
    for err in [
        b.soft(2, 1.0).unwrap_err(),
        b.soft(0, 0.0).unwrap_err(),
        b.soft_lower(1, f64::NAN).unwrap_err(),
        b.soft_all(-1.0).unwrap_err(),
    ] {
        assert!(
            matches!(
                err,
                Error::InvalidSetting {
                    name: "bound softening",
                    ..
                }
            ),
            "{err}"
        );
    }
    assert!(
        b.soft(2, 1.0)
            .unwrap_err()
            .to_string()
            .contains("component 2")
    );

    // Input bounds are hard.
    let pull = Pull {
        target: Vector2::new(3.0, 3.0),
        weight: 1.0,
    };
    let soft_inputs = b.soft_upper(1, 10.0).expect("bounds");
    let err = Controller::builder(model(), pull, Fixed(()))
        .input_bounds(soft_inputs)
        .build()
        .err()
        .expect("refused");
    let msg = err.to_string();
    assert!(
        msg.contains("input_bounds") && msg.contains("component 1"),
        "{msg}"
    );

    // A row's own penalty is checked when the controller is built.
    let err = Controller::builder(
        model(),
        Pull {
            target: Vector1::new(0.0),
            weight: 1.0,
        },
        Fixed(()),
    )
    .constraints(Conflict {
        rows: [Softening::Hard, Softening::Soft { penalty: -2.0 }],
    })
    .build()
    .err()
    .expect("refused");
    let msg = err.to_string();
    assert!(msg.contains("row 1") && msg.contains("-2"), "{msg}");
}

#[test]
fn multiple_shooting_refuses_a_hessian_it_would_ignore() {
    let err = Settings::builder()
        .formulation(Formulation::MultipleShooting)
        .hessian(nmpc_core::HessianApproximation::DampedBfgs)
        .build()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("hessian") && err.contains("DampedBfgs") && err.contains("MultipleShooting"),
        "{err}"
    );
    // Its own Hessian, and any Hessian in single shooting, are accepted.
    for hessian in [
        nmpc_core::HessianApproximation::Exact,
        nmpc_core::HessianApproximation::DampedBfgs,
        nmpc_core::HessianApproximation::GaussNewton,
    ] {
        Settings::builder()
            .hessian(hessian)
            .build()
            .expect("single shooting");
    }
    Settings::builder()
        .formulation(Formulation::MultipleShooting)
        .build()
        .expect("multiple shooting with its own Hessian");
}
