//! The Hessian approximations and the real-time iteration on a nonlinear
//! problem (a damped pendulum driven to an angle), checked against a
//! first-order optimality condition computed here (the central-difference
//! gradient of the objective vanishes at the solution), and controller
//! bookkeeping: the scheduler is called once per step, the QP's sparsity
//! pattern never changes.

use std::cell::Cell;
use std::rc::Rc;

use crate::common::{Pendulum, fd_gradient_norm, pendulum, quadratic_form};
use nmpc_core::nalgebra::{Matrix2, SVector, Vector1, Vector2};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Discretized, Fixed, HessianApproximation, IterationMode,
    LeastSquares, Model, Number, SchedulerContext, Settings, Softening, Stage, Status,
};

const NP: usize = 10;
const DT: f64 = 0.1;

fn model() -> Discretized<Pendulum> {
    pendulum(DT)
}

/// `(x - r)' Q (x - r) + rho u^2` with the least-squares form
/// `r = (sqrt(2) L' (x - r), sqrt(2 rho) u)`, `Q = L L'`; terminal
/// `5 (x - r)' Q (x - r)`.
#[derive(Clone, Copy, Debug)]
struct Swing {
    q: Matrix2<f64>,
    l: Matrix2<f64>,
    rho: f64,
    target: Vector2<f64>,
}

fn swing() -> Swing {
    let q = Matrix2::new(3.0, 0.5, 0.5, 0.4);
    Swing {
        q,
        l: q.cholesky().expect("positive definite").l(),
        rho: 0.05,
        target: Vector2::new(1.2, 0.0),
    }
}

impl Cost<2, 1> for Swing {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        let e = SVector::<D, 2>::from_fn(|i, _| x[i] - self.target[i]);
        quadratic_form(&self.q, &e) + u[0] * u[0] * self.rho
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 2>, _w: &()) -> D {
        let e = SVector::<D, 2>::from_fn(|i, _| x[i] - self.target[i]);
        quadratic_form(&self.q, &e) * 5.0
    }
}

impl LeastSquares<2, 1> for Swing {
    fn residual_count(&self) -> usize {
        3
    }

    fn residuals<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &(), out: &mut [D]) {
        let (x, u) = (s.x, s.u);
        let e = SVector::<D, 2>::from_fn(|i, _| x[i] - self.target[i]);
        let r = crate::common::transpose_times(&self.l, &e);
        out[0] = r[0] * std::f64::consts::SQRT_2;
        out[1] = r[1] * std::f64::consts::SQRT_2;
        out[2] = u[0] * (2.0 * self.rho).sqrt();
    }
}

/// The objective of the free inputs `plan` (held after its end), summed here.
fn objective(x0: &Vector2<f64>, plan: &[f64]) -> f64 {
    let (m, c) = (model(), swing());
    let mut x = *x0;
    let mut j = 0.0;
    for k in 0..NP {
        let u = Vector1::new(plan[k.min(plan.len() - 1)]);
        x = m.predict(&x, &u);
        j += c.stage(&Stage::new(k + 1, (k + 1) as f64 * DT, &x, &u, &u), &());
    }
    j + c.terminal(NP as f64 * DT, &x, &())
}

/// The largest entry of the objective's central-difference gradient.
fn fd_gradient(x0: &Vector2<f64>, plan: &[f64]) -> f64 {
    fd_gradient_norm(|p| objective(x0, p), plan, 1e-5)
}

fn plan_of(inputs: &[SVector<f64, 1>], nc: usize) -> Vec<f64> {
    inputs[..nc].iter().map(|u| u[0]).collect()
}

fn solve(
    hessian: HessianApproximation,
    x0: &Vector2<f64>,
    nc: usize,
    max_iterations: usize,
) -> (Vec<f64>, Status) {
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(nc)
        .hessian(hessian)
        .max_iterations(max_iterations)
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), swing(), Fixed(()))
        .least_squares()
        .settings(settings)
        .build()
        .expect("build");
    let step = ctrl.step(0.0, x0).expect("step");
    (plan_of(step.predicted_inputs, nc), step.report.status)
}

fn starts() -> [Vector2<f64>; 3] {
    [
        Vector2::new(0.0, 0.0),
        Vector2::new(-0.8, 2.0),
        Vector2::new(2.0, -1.0),
    ]
}

#[test]
fn every_hessian_approximation_reaches_the_same_stationary_plan() {
    for x0 in starts() {
        let (exact, status) = solve(HessianApproximation::Exact, &x0, NP, 50);
        assert!(status.is_converged(), "exact: {status}");
        // First-order optimality, computed independently of the solver.
        let g = fd_gradient(&x0, &exact);
        assert!(g < 2e-6, "x0 = {x0:?}: |dJ/dU| = {g:.2e}");
        for hessian in [
            HessianApproximation::GaussNewton,
            HessianApproximation::DampedBfgs,
        ] {
            let (plan, status) = solve(hessian, &x0, NP, 200);
            assert!(status.is_converged(), "{hessian:?}: {status}");
            let g = fd_gradient(&x0, &plan);
            assert!(g < 2e-6, "{hessian:?}, x0 = {x0:?}: |dJ/dU| = {g:.2e}");
            let diff = plan
                .iter()
                .zip(&exact)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                diff < 1e-4,
                "{hessian:?}, x0 = {x0:?}: plans differ by {diff:.2e}"
            );
        }
    }
}

#[test]
fn real_time_iterations_at_a_fixed_state_converge_to_the_sqp_solution() {
    // With Nc = 1 the warm start is not shifted (a single held input), so
    // repeated real-time steps at one state are the SQP iterations of one
    // problem, spread over control steps.
    let x0 = Vector2::new(-0.8, 2.0);
    let (sqp, status) = solve(HessianApproximation::Exact, &x0, 1, 50);
    assert!(status.is_converged(), "{status}");
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(1)
        .mode(IterationMode::RealTimeIteration)
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), swing(), Fixed(()))
        .least_squares()
        .settings(settings)
        .build()
        .expect("build");
    let mut errors = Vec::new();
    for k in 0..30 {
        let step = ctrl.step(k as f64 * DT, &x0).expect("step");
        assert_eq!(step.report.sqp_iterations, 1);
        errors.push((step.input[0] - sqp[0]).abs());
    }
    assert!(
        errors[0] > 1e-3,
        "the first iteration is not already the solution: {errors:?}"
    );
    assert!(*errors.last().expect("steps") < 1e-7, "{errors:?}");
}

#[test]
fn real_time_iterations_with_a_shifted_warm_start_settle_near_the_sqp_solution() {
    // With Nc = Np the shift moves the plan by one sample at every step, so
    // the fixed point is one Newton-type step from the shifted optimum: close
    // to, not exactly at, the SQP solution.
    let x0 = Vector2::new(0.0, 0.0);
    let (sqp, _) = solve(HessianApproximation::Exact, &x0, NP, 50);
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(NP)
        .mode(IterationMode::RealTimeIteration)
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), swing(), Fixed(()))
        .least_squares()
        .settings(settings)
        .build()
        .expect("build");
    let mut last = 0.0;
    for k in 0..20 {
        last = ctrl.step(k as f64 * DT, &x0).expect("step").input[0];
    }
    assert!(
        (last - sqp[0]).abs() < 0.05 * sqp[0].abs(),
        "RTI {last} vs SQP {}",
        sqp[0]
    );
}

#[test]
fn a_tight_kkt_tolerance_converges_instead_of_failing_the_line_search() {
    // Near the solution the merit decrease a step promises (about
    // |g|^2 / lambda, ~6e-16 here with |g| = 2.5e-7 and the held input's
    // curvature ~100) is below the rounding of the objective
    // (eps * 55 = 1.2e-14): without the line search's rounding allowance no
    // step would pass the Armijo test and the solve would end in
    // `LineSearchFailed` at a point whose KKT residual is 2.5e-7.
    let x0 = Vector2::new(-1.2, 0.0);
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(1)
        .max_iterations(100)
        .kkt_tolerance(1e-7)
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), swing(), Fixed(()))
        .least_squares()
        .settings(settings)
        .build()
        .expect("build");
    let step = ctrl.step(0.0, &x0).expect("step");
    assert!(
        step.report.status.is_converged(),
        "{} with KKT residual {:.2e}",
        step.report.status,
        step.report.kkt_residual
    );
}

#[test]
fn the_objective_tolerance_stops_early_at_a_near_optimal_objective() {
    let x0 = Vector2::new(-1.2, 0.0);
    let solve = |objective_tolerance: f64| {
        let settings = Settings::builder()
            .prediction_horizon(NP)
            .control_horizon(4)
            .max_iterations(100)
            .kkt_tolerance(1e-9)
            .objective_tolerance(objective_tolerance)
            .hessian(HessianApproximation::DampedBfgs)
            .build()
            .expect("valid settings");
        let mut ctrl = Controller::builder(model(), swing(), Fixed(()))
            .least_squares()
            .settings(settings)
            .build()
            .expect("build");
        ctrl.step(0.0, &x0).expect("step").report
    };
    let tight = solve(0.0);
    let loose = solve(1e-4);
    assert!(tight.status.is_converged() && loose.status.is_converged());
    assert!(
        loose.sqp_iterations < tight.sqp_iterations,
        "{} vs {} iterations",
        loose.sqp_iterations,
        tight.sqp_iterations
    );
    // Stopped after a full step that gained less than 1e-4 of the merit:
    // close to the optimum, not at it.
    let gap = (loose.objective - tight.objective) / tight.objective.abs().max(1.0);
    assert!((0.0..1e-3).contains(&gap), "relative gap {gap:e}");
    assert!(loose.kkt_residual > 1e-9);
}

#[test]
fn the_scheduler_is_called_once_per_step_with_the_step_context() {
    let calls = Rc::new(Cell::new(0usize));
    let expected_step = Rc::new(Cell::new(0usize));
    let (seen, expected) = (calls.clone(), expected_step.clone());
    let scheduler = move |ctx: &SchedulerContext<'_, 2, 1>| {
        assert_eq!(
            ctx.step,
            expected.get(),
            "steps are numbered from 0 (and from reset)"
        );
        assert_eq!(ctx.last_input.is_some(), ctx.step > 0);
        assert_eq!(ctx.last_prediction.len(), if ctx.step > 0 { NP } else { 0 });
        seen.set(seen.get() + 1);
        expected.set(expected.get() + 1);
    };
    let mut ctrl = Controller::builder(model(), swing(), scheduler)
        .least_squares()
        .settings(Settings::with_horizons(NP, 4))
        .build()
        .expect("build");
    let mut x = Vector2::new(0.3, 0.0);
    for k in 0..5 {
        let u = ctrl.step(k as f64 * DT, &x).expect("step").input;
        x = model().predict(&x, &u);
        assert_eq!(calls.get(), k + 1);
    }
    // A reset forgets the warm start and numbers the steps from 0 again.
    ctrl.reset(Vector1::new(0.0));
    expected_step.set(0);
    ctrl.step(0.0, &x).expect("step");
    assert_eq!(calls.get(), 6);
}

/// `theta' <= 3` as a stage constraint (with an input term, so that every
/// pattern entry is exercised).
#[derive(Clone, Copy, Debug)]
struct SpeedLimit;

impl Constraint<2, 1> for SpeedLimit {
    fn count(&self) -> usize {
        1
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 2, 1>, out: &mut [D]) {
        let (x, u) = (s.x, s.u);
        out[0] = x[1] + u[0] * 1e-3 - 3.0;
    }
}

#[test]
fn the_qp_sparsity_pattern_never_changes() {
    let settings = Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(5)
        .state_bound_softening(Softening::Hard)
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), swing(), Fixed(()))
        .least_squares()
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", Vector1::new(8.0)).expect("bounds"))
        .state_bounds(
            Bounds::new(
                "state",
                Vector2::new(-1.0, f64::NEG_INFINITY),
                Vector2::new(2.0, f64::INFINITY),
            )
            .expect("bounds"),
        )
        .constraints(SpeedLimit)
        .build()
        .expect("build");
    let pattern = ctrl.qp_pattern_sizes();
    let mut x = Vector2::new(0.0, 0.0);
    for k in 0..15 {
        let u = ctrl.step(k as f64 * DT, &x).expect("step").input;
        x = model().predict(&x, &u);
        assert_eq!(ctrl.qp_pattern_sizes(), pattern, "step {k}");
    }
    // An infeasible measurement (far outside the hard state bounds) neither.
    let _ = ctrl.step(2.0, &Vector2::new(5.0, 0.0)).expect("step");
    assert_eq!(ctrl.qp_pattern_sizes(), pattern);
}
