//! Parameters changed between steps through `model_mut`, `cost_mut` and
//! `constraints_mut`: the plan after a change is the plan of a controller
//! built with the new values, in both formulations, under SQP and under
//! real-time iteration (whose preparation a change discards), and a model
//! whose sample time changed is refused.

use crate::common::Unicycle;
use nmpc_core::nalgebra::{SVector, Vector2, Vector4};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Error, Fixed, Formulation, IterationMode, Model, Number,
    Settings, Softening, Stage,
};

const NP: usize = 20;
const DT: f64 = 0.1;

/// To the point `goal` (a reference from a planner, per stage: the goal of
/// stage `j` is `goal + j * drift`), with move penalties.
#[derive(Clone, Debug)]
struct ToGoal {
    goal: Vector2<f64>,
    drift: Vector2<f64>,
}

impl ToGoal {
    fn at(&self, stage: usize) -> Vector2<f64> {
        self.goal + self.drift * stage as f64
    }
}

impl Cost<4, 2> for ToGoal {
    type Weights = ();
    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 2>, _: &()) -> D {
        let g = self.at(s.index);
        let (x, u, p) = (s.x, s.u, s.u_prev);
        let (ex, ey) = (x[0] - g[0], x[1] - g[1]);
        let (d0, d1) = (u[0] - p[0], u[1] - p[1]);
        ex * ex
            + ey * ey
            + x[3] * x[3] * 0.1
            + (u[0] * u[0] + u[1] * u[1]) * 0.01
            + (d0 * d0 + d1 * d1) * 0.5
    }
    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 4>, _: &()) -> D {
        let g = self.at(NP);
        let (ex, ey) = (x[0] - g[0], x[1] - g[1]);
        (ex * ex + ey * ey) * 10.0 + x[3] * x[3]
    }
}

/// A disc to keep out of whose centre is measured (a parameter), softened.
#[derive(Clone, Debug)]
struct Obstacle {
    centre: Vector2<f64>,
}

impl Constraint<4, 2> for Obstacle {
    fn count(&self) -> usize {
        1
    }
    fn softening(&self, _row: usize) -> Option<Softening> {
        Some(Softening::Soft { penalty: 100.0 })
    }
    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 2>, out: &mut [D]) {
        let (dx, dy) = (s.x[0] - self.centre[0], s.x[1] - self.centre[1]);
        out[0] = -(dx * dx + dy * dy) + 0.16;
    }
}

type Ctrl = Controller<4, 2, Unicycle, ToGoal, Fixed<()>, Obstacle>;

#[derive(Clone, Debug)]
struct Values {
    drag: f64,
    cost: ToGoal,
    obstacle: Obstacle,
}

fn before() -> Values {
    Values {
        drag: 0.2,
        cost: ToGoal {
            goal: Vector2::new(3.0, 0.0),
            drift: Vector2::zeros(),
        },
        obstacle: Obstacle {
            centre: Vector2::new(1.5, 0.5),
        },
    }
}

fn after() -> Values {
    Values {
        drag: 0.5,
        cost: ToGoal {
            goal: Vector2::new(2.5, 0.8),
            drift: Vector2::new(0.02, -0.01),
        },
        obstacle: Obstacle {
            centre: Vector2::new(1.2, 0.6),
        },
    }
}

fn controller(v: &Values, formulation: Formulation, mode: IterationMode) -> Ctrl {
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .formulation(formulation)
        .mode(mode)
        .kkt_tolerance(1e-8)
        .max_iterations(200)
        .build()
        .expect("valid settings");
    Controller::builder(Unicycle { drag: v.drag }, v.cost.clone(), Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", Vector2::new(2.0, 1.5)).expect("bounds"))
        .constraints(v.obstacle.clone())
        .build()
        .expect("build")
}

fn set(ctrl: &mut Ctrl, v: &Values) {
    ctrl.model_mut().drag = v.drag;
    *ctrl.cost_mut() = v.cost.clone();
    *ctrl.constraints_mut() = v.obstacle.clone();
}

const FORMULATIONS: [Formulation; 2] = [Formulation::SingleShooting, Formulation::MultipleShooting];

fn x0() -> Vector4<f64> {
    Vector4::new(0.0, 0.0, 0.1, 0.3)
}

#[test]
fn a_changed_parameter_plans_as_a_controller_built_with_it() {
    let held = Vector2::new(0.1, 0.0);
    for formulation in FORMULATIONS {
        // Changed after a step with the old values, then both started from
        // the same plan (the input held over the horizon), so that the two
        // solve one problem from one point: the obstacle makes it
        // non-convex, and different warm starts may find different sides.
        let mut changed = controller(&before(), formulation, IterationMode::Sqp);
        changed.step(0.0, &x0()).unwrap();
        set(&mut changed, &after());
        changed.reset(held);
        let mut built = controller(&after(), formulation, IterationMode::Sqp);
        built.reset(held);
        let mut old = controller(&before(), formulation, IterationMode::Sqp);
        old.reset(held);
        let a = changed.step(DT, &x0()).unwrap();
        let (ra, plan_a) = (a.report, a.predicted_inputs.to_vec());
        let b = built.step(DT, &x0()).unwrap();
        assert!(ra.status.is_converged(), "{formulation:?}: {ra}");
        assert!(
            b.report.status.is_converged(),
            "{formulation:?}: {}",
            b.report
        );
        assert_eq!(
            ra.sqp_iterations, b.report.sqp_iterations,
            "{formulation:?}"
        );
        for (j, (pa, pb)) in plan_a.iter().zip(b.predicted_inputs).enumerate() {
            assert!(
                (pa - pb).amax() < 1e-10,
                "{formulation:?}, input {j}: {pa} against {pb}"
            );
        }
        // The change mattered.
        let u_old = old.step(DT, &x0()).unwrap().input;
        assert!(
            (plan_a[0] - u_old).amax() > 1e-2,
            "{formulation:?}: {} against {u_old}",
            plan_a[0]
        );
    }
}

#[test]
fn a_change_after_prepare_is_planned_with_under_real_time_iteration() {
    let (old, new) = (before(), after());
    // The plant is the model, so that the measurement is the state the
    // last plan predicts and a preparation from either is the same.
    let plant = Unicycle { drag: old.drag };
    let run = |change_after_prepare: bool, change: bool| {
        let mut ctrl = controller(
            &old,
            Formulation::MultipleShooting,
            IterationMode::RealTimeIteration,
        );
        let u0 = ctrl.step(0.0, &x0()).unwrap().input;
        let x1 = plant.predict(&x0(), &u0);
        let apply = |ctrl: &mut Ctrl| {
            *ctrl.cost_mut() = new.cost.clone();
            *ctrl.constraints_mut() = new.obstacle.clone();
        };
        if change && !change_after_prepare {
            apply(&mut ctrl);
        }
        ctrl.prepare(DT).unwrap();
        if change && change_after_prepare {
            apply(&mut ctrl);
        }
        ctrl.step(DT, &x1).unwrap().input
    };
    let after_prepare = run(true, true);
    let before_prepare = run(false, true);
    let unchanged = run(false, false);
    // Prepared from the measurement with the new values, or from the
    // prediction with them: the same linearisation point, the same step.
    assert!(
        (after_prepare - before_prepare).amax() < 1e-9,
        "{after_prepare} against {before_prepare}"
    );
    assert!(
        (after_prepare - unchanged).amax() > 1e-3,
        "the change did not reach the step: {after_prepare} against {unchanged}"
    );
}

#[test]
fn a_model_whose_sample_time_changed_is_refused() {
    /// A plant whose sample time is a field.
    #[derive(Clone, Copy, Debug)]
    struct Lag {
        dt: f64,
    }
    impl Model<1, 1> for Lag {
        fn sample_time(&self) -> f64 {
            self.dt
        }
        fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
            SVector::from([x[0] + (u[0] - x[0]) * self.dt])
        }
    }
    struct Track;
    impl Cost<1, 1> for Track {
        type Weights = ();
        fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &()) -> D {
            (s.x[0] - 1.0) * (s.x[0] - 1.0)
        }
    }
    let mut ctrl = Controller::builder(Lag { dt: 0.1 }, Track, Fixed(()))
        .build()
        .unwrap();
    let x = SVector::<f64, 1>::new(0.0);
    ctrl.step(0.0, &x).unwrap();
    ctrl.model_mut().dt = 0.2;
    for err in [ctrl.step(0.1, &x).err(), ctrl.prepare(0.1).err()] {
        let err = err.expect("refused");
        assert!(
            matches!(
                err,
                Error::InvalidSetting {
                    name: "sample_time",
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("0.2"), "{err}");
    }
    // Set back, it steps again.
    ctrl.model_mut().dt = 0.1;
    ctrl.step(0.1, &x).unwrap();
}
