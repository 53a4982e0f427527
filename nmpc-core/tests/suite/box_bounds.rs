//! Constrained problems whose optimum is known in closed form: bounded inputs
//! of a separable quadratic (the clamp of the unconstrained optimum), an
//! active state bound (hard, and soft with an exact penalty), an infeasible
//! start, and a nonlinear constraint (a projection onto a disc).
//!
//! The model is the integrator `x(k+1) = x(k) + u(k)` in two dimensions,
//! given to [`Discretized`] as an [`Integrator::Discrete`] predictor.

use nmpc_core::nalgebra::{SVector, Vector2};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Discretized, Dynamics, Fixed, Formulation, Integrator,
    Number, Settings, Softening, Stage, Status,
};

const DT: f64 = 0.5;
const TOL: f64 = 1e-6;

/// The predictor `x + u`.
#[derive(Clone, Copy, Debug)]
struct Integrate;

impl Dynamics<2, 2> for Integrate {
    fn derivative<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 2>) -> SVector<D, 2> {
        x + u
    }
}

fn model() -> Discretized<Integrate> {
    Discretized::new(Integrate, Integrator::Discrete, DT).expect("valid model")
}

/// The time-varying input reference of [`InputTracking`].
fn reference(t: f64) -> Vector2<f64> {
    Vector2::new(3.0 * (2.0 * t).sin(), 1.5 - t)
}

/// `sum_i w_i (u_i - r_i(t_j))^2` per stage: separable in every input, so the
/// bounded optimum is the clamp of the unconstrained one (`r(t_j)`).
#[derive(Clone, Copy, Debug)]
struct InputTracking;

impl Cost<2, 2> for InputTracking {
    type Weights = Vector2<f64>;

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 2>, w: &Vector2<f64>) -> D {
        let (t, u) = (s.t, s.u);
        let r = reference(t);
        let e0 = u[0] - r[0];
        let e1 = u[1] - r[1];
        e0 * e0 * w[0] + e1 * e1 * w[1]
    }
}

/// `|x_j - target|^2 + rho |u_{j-1}|^2` per stage.
#[derive(Clone, Copy, Debug)]
struct StateTracking {
    target: Vector2<f64>,
    rho: f64,
}

impl Cost<2, 2> for StateTracking {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 2>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        let e0 = x[0] - self.target[0];
        let e1 = x[1] - self.target[1];
        e0 * e0 + e1 * e1 + (u[0] * u[0] + u[1] * u[1]) * self.rho
    }
}

fn input_bounds() -> Bounds<2> {
    Bounds::new("input", Vector2::new(-1.0, -0.5), Vector2::new(1.0, 2.0)).expect("valid bounds")
}

fn close(a: &Vector2<f64>, b: &Vector2<f64>, tol: f64) -> bool {
    (a - b).amax() <= tol
}

#[test]
fn bounded_inputs_of_a_separable_quadratic_are_the_clamped_reference() {
    let np = 8;
    let bounds = input_bounds();
    let mut ctrl = Controller::builder(model(), InputTracking, Fixed(Vector2::new(1.0, 3.0)))
        .settings(Settings::with_horizons(np, np))
        .input_bounds(bounds)
        .build()
        .expect("build");
    // Several times along the reference: each has components inside and
    // outside the box.
    for t in [0.3, 1.1, 2.4] {
        let step = ctrl.step(t, &Vector2::new(0.2, -0.1)).expect("step");
        assert!(
            step.report.status.is_converged(),
            "t = {t}: {}",
            step.report.status
        );
        for j in 1..=np {
            let want = bounds.clamp(&reference(t + j as f64 * DT));
            let got = step.predicted_inputs[j - 1];
            assert!(
                close(&got, &want, TOL),
                "t = {t}, stage {j}: {got:?} vs {want:?}"
            );
        }
        let want0 = bounds.clamp(&reference(t + DT));
        assert!(close(&step.input, &want0, TOL));
        // The reference leaves the box somewhere along this horizon.
        assert!((1..=np).any(|j| !bounds.contains(&reference(t + j as f64 * DT))));
    }
}

#[test]
fn a_blocked_input_is_the_clamped_mean_of_the_references_it_serves() {
    // With move blocking the last free input serves stages Nc..Np with equal
    // weights: its unconstrained optimum is the mean of those references, and
    // (one-dimensional, convex) its bounded optimum that mean clamped.
    let (np, nc) = (8, 3);
    let bounds = input_bounds();
    let mut ctrl = Controller::builder(model(), InputTracking, Fixed(Vector2::new(2.0, 0.5)))
        .settings(Settings::with_horizons(np, nc))
        .input_bounds(bounds)
        .build()
        .expect("build");
    for t in [0.0, 0.7, 1.9] {
        let step = ctrl.step(t, &Vector2::zeros()).expect("step");
        assert!(step.report.status.is_converged(), "{}", step.report.status);
        for j in 1..nc {
            let want = bounds.clamp(&reference(t + j as f64 * DT));
            assert!(close(&step.predicted_inputs[j - 1], &want, TOL));
        }
        let mean = (nc..=np)
            .map(|j| reference(t + j as f64 * DT))
            .sum::<Vector2<f64>>()
            / (np - nc + 1) as f64;
        let want = bounds.clamp(&mean);
        for j in nc..=np {
            let got = step.predicted_inputs[j - 1];
            assert!(
                close(&got, &want, TOL),
                "t = {t}, stage {j}: {got:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn one_step_state_tracking_is_the_clamped_unconstrained_optimum() {
    // Np = 1: minimise |x0 + u - T|^2 + rho |u|^2, separable per component,
    // unconstrained optimum u = (T - x0) / (1 + rho).
    let rho = 0.25;
    let bounds = input_bounds();
    for (x0, target) in [
        (Vector2::new(0.0, 0.0), Vector2::new(5.0, -3.0)),
        (Vector2::new(1.0, 2.0), Vector2::new(1.5, 3.0)),
        (Vector2::new(-2.0, 0.5), Vector2::new(-4.0, 0.4)),
    ] {
        let cost = StateTracking { target, rho };
        let mut ctrl = Controller::builder(model(), cost, Fixed(()))
            .settings(Settings::with_horizons(1, 1))
            .input_bounds(bounds)
            .build()
            .expect("build");
        let step = ctrl.step(0.0, &x0).expect("step");
        let want = bounds.clamp(&((target - x0) / (1.0 + rho)));
        assert!(
            close(&step.input, &want, TOL),
            "{:?} vs {want:?}",
            step.input
        );
        assert!(step.report.status.is_converged(), "{}", step.report.status);
    }
}

#[test]
fn a_far_target_saturates_every_input() {
    // T is farther than Np steps of the largest input: every x_j falls short,
    // each u_i lowers every later stage's cost, so all inputs sit on the
    // bound that points at the target.
    let np = 6;
    let target = Vector2::new(100.0, -100.0);
    let bounds = input_bounds();
    let mut ctrl = Controller::builder(model(), StateTracking { target, rho: 1e-2 }, Fixed(()))
        .settings(Settings::with_horizons(np, np))
        .input_bounds(bounds)
        .build()
        .expect("build");
    let step = ctrl.step(0.0, &Vector2::new(0.5, 0.5)).expect("step");
    for u in step.predicted_inputs {
        assert!(close(u, &Vector2::new(1.0, -0.5), TOL), "{u:?}");
    }
    assert!(step.report.status.is_converged(), "{}", step.report.status);
}

/// The state bound `x_0 <= 1` (the second component unbounded).
fn state_bounds() -> Bounds<2> {
    Bounds::new(
        "state",
        Vector2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        Vector2::new(1.0, f64::INFINITY),
    )
    .expect("valid bounds")
}

/// Target beyond the state bound. In the variables `x_j` (with
/// `u_{j-1} = x_j - x_{j-1}`) the problem is convex, and `x_j = (1, x0_1)` for
/// every `j` satisfies its KKT conditions when `T_0 - 1 > rho (1 - x0_0)`: the
/// bound's multipliers are `2 (T_0 - 1) - 2 rho (1 - x0_0)` at stage 1 and
/// `2 (T_0 - 1)` after, all positive. So `u_0 = (1 - x0_0, 0)`, then zero.
fn check_bound_solution(softening: Softening) {
    let np = 6;
    let x0 = Vector2::new(0.0, 0.7);
    let cost = StateTracking {
        target: Vector2::new(3.0, x0[1]),
        rho: 0.1,
    };
    let settings = Settings::builder()
        .prediction_horizon(np)
        .control_horizon(np)
        .state_bound_softening(softening)
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), cost, Fixed(()))
        .settings(settings)
        .state_bounds(state_bounds())
        .build()
        .expect("build");
    let step = ctrl.step(0.0, &x0).expect("step");
    assert!(
        step.report.status.is_converged(),
        "{softening:?}: {}",
        step.report.status
    );
    assert!(
        close(&step.input, &Vector2::new(1.0, 0.0), TOL),
        "{softening:?}: {:?}",
        step.input
    );
    for (j, (u, x)) in step
        .predicted_inputs
        .iter()
        .zip(step.predicted_states)
        .enumerate()
        .skip(1)
    {
        assert!(
            close(u, &Vector2::zeros(), TOL),
            "{softening:?}, input {j}: {u:?}"
        );
        assert!(
            close(x, &Vector2::new(1.0, x0[1]), TOL),
            "{softening:?}, state {j}: {x:?}"
        );
    }
    assert!(step.report.constraint_violation < TOL);
}

#[test]
fn an_active_hard_state_bound_gives_the_closed_form_solution() {
    check_bound_solution(Softening::Hard);
}

#[test]
fn a_soft_state_bound_with_a_penalty_above_the_multipliers_gives_the_hard_solution() {
    // The largest multiplier is 2 (T_0 - 1) = 4: any penalty above it is exact.
    check_bound_solution(Softening::Soft { penalty: 1.0e4 });
    check_bound_solution(Softening::Soft { penalty: 10.0 });
}

#[test]
fn a_soft_state_bound_with_a_small_penalty_is_violated_and_says_so() {
    let np = 6;
    let x0 = Vector2::new(0.0, 0.7);
    let cost = StateTracking {
        target: Vector2::new(3.0, x0[1]),
        rho: 0.1,
    };
    let settings = Settings::builder()
        .prediction_horizon(np)
        .control_horizon(np)
        .state_bound_softening(Softening::Soft { penalty: 1.0 })
        .build()
        .expect("valid settings");
    let mut ctrl = Controller::builder(model(), cost, Fixed(()))
        .settings(settings)
        .state_bounds(state_bounds())
        .build()
        .expect("build");
    let step = ctrl.step(0.0, &x0).expect("step");
    let worst = step
        .predicted_states
        .iter()
        .map(|x| x[0] - 1.0)
        .fold(0.0, f64::max);
    assert!(
        worst > 0.1,
        "the cheap bound should be violated: {:?}",
        step.predicted_states
    );
    assert!((step.report.constraint_violation - worst).abs() < 1e-9);
}

/// From `x0_0 = 5` with `|u| <= 1` the bound `x_0 <= 1` cannot hold before
/// stage 4.
fn infeasible_start(
    softening: Softening,
) -> Controller<2, 2, Discretized<Integrate>, StateTracking, Fixed<()>> {
    let settings = Settings::builder()
        .prediction_horizon(6)
        .control_horizon(6)
        .state_bound_softening(softening)
        .build()
        .expect("valid settings");
    Controller::builder(
        model(),
        StateTracking {
            target: Vector2::new(3.0, 0.0),
            rho: 0.1,
        },
        Fixed(()),
    )
    .settings(settings)
    .input_bounds(Bounds::symmetric("input", Vector2::new(1.0, 1.0)).expect("bounds"))
    .state_bounds(state_bounds())
    .initial_input(Vector2::new(0.3, -2.0))
    .build()
    .expect("build")
}

#[test]
fn a_soft_state_bound_answers_an_infeasible_start() {
    // With a penalty far above the cost's gradients the L1 violation
    // sum_j max(0, x_j - 1) dominates: the first four inputs are -1 (each
    // lowers every later violation), x_4 = 1, and the largest violation is
    // at stage 1: 5 - 1 - 1 = 3.
    let mut ctrl = infeasible_start(Softening::Soft { penalty: 1.0e4 });
    let step = ctrl.step(0.0, &Vector2::new(5.0, 0.0)).expect("step");
    assert!(!step.report.fallback);
    assert!(!step.report.status.is_failure(), "{}", step.report.status);
    for j in 0..4 {
        assert!(
            (step.predicted_inputs[j][0] + 1.0).abs() < TOL,
            "{:?}",
            step.predicted_inputs
        );
    }
    assert!((step.predicted_states[3][0] - 1.0).abs() < TOL);
    assert!(
        (step.report.constraint_violation - 3.0).abs() < TOL,
        "{}",
        step.report.constraint_violation
    );
}

#[test]
fn a_hard_state_bound_reports_an_infeasible_start_and_returns_a_bounded_input() {
    let mut ctrl = infeasible_start(Softening::Hard);
    let step = ctrl
        .step(0.0, &Vector2::new(5.0, 0.0))
        .expect("an infeasible QP is a status, not an error");
    // The fallback plan holds (0.3, -1) over the six stages: x_j0 = 5 + 0.3 j,
    // above the bound 1 from stage 1 and most at stage 6, by 5.8.
    let Status::Infeasible(bound) = step.report.status else {
        panic!("{}", step.report.status);
    };
    assert_eq!((bound.component, bound.upper, bound.bound), (0, true, 1.0));
    assert_eq!((bound.stage, bound.first_stage), (6, 1));
    assert!((bound.value - 6.8).abs() < 1e-12, "{bound:?}");
    assert!((bound.violation - 5.8).abs() < 1e-12, "{bound:?}");
    let message = step.report.status.to_string();
    for part in [
        "upper bound 1 on state component 0",
        "at stage 6",
        "from stage 1",
    ] {
        assert!(message.contains(part), "`{message}` lacks `{part}`");
    }
    assert!(step.report.status.is_failure());
    assert!(step.report.fallback);
    let bounds = Bounds::symmetric("input", Vector2::new(1.0, 1.0)).expect("bounds");
    assert!(bounds.contains(&step.input), "{:?}", step.input);
    // The fallback is the initial plan clamped to the bounds.
    assert!(
        close(&step.input, &Vector2::new(0.3, -1.0), 0.0),
        "{:?}",
        step.input
    );
    // Feasible again: the same controller solves the problem of the hard test.
    let step = ctrl.step(0.5, &Vector2::new(0.5, 0.0)).expect("step");
    assert!(step.report.status.is_converged(), "{}", step.report.status);
    for x in step.predicted_states {
        assert!(x[0] <= 1.0 + TOL, "{x:?}");
    }
}

/// The disc `|x_j| <= 1` as a nonlinear stage constraint.
#[derive(Clone, Copy, Debug)]
struct Disc;

impl Constraint<2, 2> for Disc {
    fn count(&self) -> usize {
        1
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 2, 2>, out: &mut [D]) {
        let x = s.x;
        out[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
    }
}

#[test]
fn a_nonlinear_constraint_gives_the_projection_onto_the_disc() {
    // Np = 1, no input cost: minimise |x0 + u - T|^2 over |x0 + u| <= 1, the
    // Euclidean projection of T onto the unit disc, T / |T| for |T| > 1.
    for softening in [Softening::Hard, Softening::Soft { penalty: 1.0e4 }] {
        for (x0, target) in [
            (Vector2::new(0.0, 0.0), Vector2::new(3.0, 4.0)),
            (Vector2::new(0.5, -0.5), Vector2::new(-2.0, 0.5)),
            (Vector2::new(0.2, 0.1), Vector2::new(0.3, -0.4)),
        ] {
            let settings = Settings::builder()
                .prediction_horizon(1)
                .control_horizon(1)
                .constraint_softening(softening)
                .max_iterations(50)
                .build()
                .expect("valid settings");
            let mut ctrl =
                Controller::builder(model(), StateTracking { target, rho: 0.0 }, Fixed(()))
                    .settings(settings)
                    .constraints(Disc)
                    .build()
                    .expect("build");
            let step = ctrl.step(0.0, &x0).expect("step");
            let want = target / target.norm().max(1.0);
            let got = step.predicted_states[0];
            assert!(
                step.report.status.is_converged(),
                "{softening:?}: {}",
                step.report.status
            );
            assert!(
                close(&got, &want, 1e-5),
                "{softening:?}: {got:?} vs {want:?}"
            );
        }
    }
}

/// A mass falling onto a hard floor: height `h`, velocity `v`, thrust `u`
/// against gravity, `h+ = h + T v`, `v+ = v + T (u - g)` (explicit Euler as
/// the predictor).
#[derive(Clone, Copy, Debug)]
struct Falling;

const GRAVITY: f64 = 9.81;
const FALL_DT: f64 = 0.1;

impl Dynamics<2, 1> for Falling {
    fn derivative<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[0] + x[1] * FALL_DT, x[1] + (u[0] - GRAVITY) * FALL_DT])
    }
}

/// `(h - 1)^2 + 0.01 u^2`: hover at 1 m.
#[derive(Clone, Copy, Debug)]
struct Hover;

impl Cost<2, 1> for Hover {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let e = s.x[0] - 1.0;
        e * e + s.u[0] * s.u[0] * 0.01
    }
}

#[test]
fn a_hard_floor_that_cannot_be_held_names_the_bound() {
    // From h = 1 m at 5 m/s down, with |u| <= 5 below gravity, the mass
    // keeps accelerating down: h_2 <= 1 - 0.5 - 0.1 (5 + 0.1 (9.81 - 5)) < 0
    // whatever the inputs, so the floor h >= 0 cannot hold and every QP is
    // infeasible. The step falls back to the initial plan, u = 0, under
    // which h_j = h0 + T (j v0 - T g j (j - 1) / 2): 0.5 at stage 1, below
    // the floor from stage 2, most at stage Np.
    let np = 10;
    let (h0, v0) = (1.0, -5.0);
    let height = |j: usize| {
        let j = j as f64;
        h0 + FALL_DT * (j * v0 - FALL_DT * GRAVITY * j * (j - 1.0) / 2.0)
    };
    assert!(height(1) > 0.0 && height(2) < 0.0);
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        // Only the prediction horizon: the bounds are hard by default.
        let settings = Settings::builder()
            .prediction_horizon(np)
            .formulation(formulation)
            .build()
            .expect("valid settings");
        let floor = Bounds::new(
            "state",
            SVector::from([0.0, f64::NEG_INFINITY]),
            SVector::from([f64::INFINITY, f64::INFINITY]),
        )
        .expect("valid bounds");
        let model = Discretized::new(Falling, Integrator::Discrete, FALL_DT).expect("model");
        let mut ctrl = Controller::builder(model, Hover, Fixed(()))
            .settings(settings)
            .input_bounds(Bounds::symmetric("input", SVector::from([5.0])).expect("bounds"))
            .state_bounds(floor)
            .build()
            .expect("build");
        let step = ctrl.step(0.0, &SVector::from([h0, v0])).expect("step");
        let Status::Infeasible(bound) = step.report.status else {
            panic!("{formulation:?}: {}", step.report.status);
        };
        assert!(step.report.fallback, "{formulation:?}");
        assert_eq!(
            (bound.component, bound.upper, bound.bound),
            (0, false, 0.0),
            "{formulation:?}"
        );
        assert_eq!((bound.stage, bound.first_stage), (np, 2), "{formulation:?}");
        assert!(
            (bound.violation + height(np)).abs() < 1e-12,
            "{formulation:?}: {bound:?} against {}",
            -height(np)
        );
        let message = step.report.status.to_string();
        assert!(
            message.contains("lower bound 0 on state component 0"),
            "{message}"
        );
    }
}
