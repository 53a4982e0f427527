//! The stage view's previous input: input-move penalties and input-rate
//! bounds, checked against solutions computed here by linear algebra (a
//! linear-quadratic problem condensed by hand) and by a closed-form ramp.
//! Both formulations, the few-inputs and the general single-shooting paths,
//! and move blocking (held inputs, whose move is zero) are covered.

use nmpc_core::nalgebra::{DMatrix, DVector, Matrix2, SVector, Vector1, Vector2};
use nmpc_core::{
    Constraint, Controller, Cost, Fixed, Formulation, HessianApproximation, LeastSquares, Model,
    Number, Settings, Softening, Stage,
};

const DT: f64 = 0.1;

/// A double integrator, exact discretisation.
#[derive(Clone, Copy, Debug)]
struct DoubleIntegrator;

fn a() -> Matrix2<f64> {
    Matrix2::new(1.0, DT, 0.0, 1.0)
}

fn b() -> Vector2<f64> {
    Vector2::new(0.5 * DT * DT, DT)
}

impl Model<2, 1> for DoubleIntegrator {
    fn sample_time(&self) -> f64 {
        DT
    }

    fn predict<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[0] + x[1] * DT + u[0] * (0.5 * DT * DT), x[1] + u[0] * DT])
    }
}

/// `sum_j q0 x0^2 + q1 x1^2 + r u^2 + s du^2`, terminal `p (x0^2 + x1^2)`.
#[derive(Clone, Copy, Debug)]
struct MovePenalty {
    q: [f64; 2],
    r: f64,
    s: f64,
    p: f64,
}

const WEIGHTS: MovePenalty = MovePenalty {
    q: [4.0, 0.5],
    r: 0.02,
    s: 3.0,
    p: 10.0,
};

impl Cost<2, 1> for MovePenalty {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _: &()) -> D {
        let du = s.du()[0];
        s.x[0] * s.x[0] * self.q[0]
            + s.x[1] * s.x[1] * self.q[1]
            + s.u[0] * s.u[0] * self.r
            + du * du * self.s
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 2>, _: &()) -> D {
        (x[0] * x[0] + x[1] * x[1]) * self.p
    }
}

/// The same stage cost as residuals (`l = 1/2 |r|^2`, so each scaled by
/// `sqrt(2 w)`).
impl LeastSquares<2, 1> for MovePenalty {
    fn residual_count(&self) -> usize {
        4
    }

    fn residuals<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _: &(), out: &mut [D]) {
        out[0] = s.x[0] * (2.0 * self.q[0]).sqrt();
        out[1] = s.x[1] * (2.0 * self.q[1]).sqrt();
        out[2] = s.u[0] * (2.0 * self.r).sqrt();
        out[3] = s.du()[0] * (2.0 * self.s).sqrt();
    }
}

/// The plan minimising [`MovePenalty`] from `x0` after the applied input
/// `u_last`, by linear least squares on the condensed problem: each term is
/// a weighted row `w (R U - d)`, the input of stage `i` is block
/// `min(i, nc - 1)` of `U`.
fn least_squares_plan(
    c: &MovePenalty,
    np: usize,
    nc: usize,
    x0: Vector2<f64>,
    u_last: f64,
) -> DVector<f64> {
    let block = |i: usize| i.min(nc - 1);
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
    // x_j = A^j x0 + sum_{i<j} A^{j-1-i} B u_i: Phi_j and Gamma_j.
    let mut phi = Matrix2::identity();
    let mut gamma: Vec<Vector2<f64>> = vec![Vector2::zeros(); nc];
    for j in 1..=np {
        phi = a() * phi;
        for g in gamma.iter_mut() {
            *g = a() * *g;
        }
        gamma[block(j - 1)] += b();
        let free = phi * x0;
        let mut weights = vec![c.q[0], c.q[1]];
        if j == np {
            weights = vec![c.q[0] + c.p, c.q[1] + c.p];
        }
        for (i, w) in weights.iter().enumerate() {
            let row = gamma.iter().map(|g| w.sqrt() * g[i]).collect();
            rows.push((row, -w.sqrt() * free[i]));
        }
        let mut row = vec![0.0; nc];
        row[block(j - 1)] += c.r.sqrt();
        rows.push((row, 0.0));
        let mut row = vec![0.0; nc];
        row[block(j - 1)] += c.s.sqrt();
        let mut d = 0.0;
        if j >= 2 {
            row[block(j - 2)] -= c.s.sqrt();
        } else {
            d = c.s.sqrt() * u_last;
        }
        rows.push((row, d));
    }
    let r = DMatrix::from_fn(rows.len(), nc, |i, k| rows[i].0[k]);
    let d = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    (r.transpose() * &r)
        .lu()
        .solve(&(r.transpose() * d))
        .expect("regular")
}

fn settings(
    np: usize,
    nc: usize,
    formulation: Formulation,
    hessian: HessianApproximation,
) -> Settings {
    let mut s = Settings::with_horizons(np, nc);
    s.formulation = formulation;
    s.hessian = hessian;
    s.kkt_tolerance = 1e-10;
    s
}

/// Horizons for the few-inputs path (`Nc * nu <= 8`), the general path, and
/// move blocking in each.
const HORIZONS: [(usize, usize); 4] = [(6, 6), (8, 3), (12, 12), (14, 10)];

#[test]
fn move_penalty_plan_equals_the_least_squares_solution() {
    let x0 = Vector2::new(1.0, -0.5);
    let u_last = 0.7;
    for (np, nc) in HORIZONS {
        let want = least_squares_plan(&WEIGHTS, np, nc, x0, u_last);
        for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
            for hessian in [
                HessianApproximation::Exact,
                HessianApproximation::GaussNewton,
            ] {
                // Multiple shooting has its own Hessian and refuses another.
                if formulation == Formulation::MultipleShooting
                    && hessian != HessianApproximation::Exact
                {
                    continue;
                }
                let mut ctrl = Controller::builder(DoubleIntegrator, WEIGHTS, Fixed(()))
                    .least_squares()
                    .settings(settings(np, nc, formulation, hessian))
                    .initial_input(Vector1::new(u_last))
                    .build()
                    .expect("build");
                let step = ctrl.step(0.0, &x0).expect("step");
                let case = format!("Np {np}, Nc {nc}, {formulation:?}, {hessian:?}");
                assert!(
                    step.report.status.is_converged(),
                    "{case}: {}",
                    step.report.status
                );
                for (k, w) in want.iter().enumerate() {
                    let got = step.predicted_inputs[k][0];
                    assert!(
                        (got - w).abs() < 1e-7 * (1.0 + w.abs()),
                        "{case}, input {k}: {got} vs {w}"
                    );
                }
                // Quadratic: with exact second derivatives (including the
                // blocks that couple neighbouring inputs) single shooting's
                // first step solves it and the next confirms. Multiple
                // shooting takes a few more on any LQ problem (its merit
                // closes the defects): it must need no more than on the
                // same problem without the move penalty, as a wrong or
                // missing coupling block would make it converge linearly.
                let bound = if formulation == Formulation::SingleShooting {
                    2
                } else {
                    {
                        let plain = MovePenalty { s: 0.0, ..WEIGHTS };
                        let mut ctrl = Controller::builder(DoubleIntegrator, plain, Fixed(()))
                            .least_squares()
                            .settings(settings(np, nc, formulation, hessian))
                            .initial_input(Vector1::new(u_last))
                            .build()
                            .expect("build");
                        ctrl.step(0.0, &x0).expect("step").report.sqp_iterations
                    }
                };
                assert!(
                    step.report.sqp_iterations <= bound,
                    "{case}: {} iterations, at most {bound} expected",
                    step.report.sqp_iterations
                );
            }
        }
    }
}

#[test]
fn the_second_step_moves_from_the_input_applied_last() {
    // After a step the first stage's previous input is the returned input:
    // the second plan equals the least-squares plan from that input.
    let (np, nc) = (8, 3);
    let x0 = Vector2::new(1.0, -0.5);
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let mut ctrl = Controller::builder(DoubleIntegrator, WEIGHTS, Fixed(()))
            .settings(settings(np, nc, formulation, HessianApproximation::Exact))
            .build()
            .expect("build");
        let u0 = ctrl.step(0.0, &x0).expect("step").input[0];
        let x1 = DoubleIntegrator.predict(&x0, &Vector1::new(u0));
        let want = least_squares_plan(&WEIGHTS, np, nc, x1, u0);
        let step = ctrl.step(DT, &x1).expect("step");
        assert!(
            (step.input[0] - want[0]).abs() < 1e-7,
            "{formulation:?}: {} vs {}",
            step.input[0],
            want[0]
        );
        // After a reset the reset input is the previous one.
        ctrl.reset(Vector1::new(-0.4));
        let want = least_squares_plan(&WEIGHTS, np, nc, x1, -0.4);
        let step = ctrl.step(DT, &x1).expect("step");
        assert!(
            (step.input[0] - want[0]).abs() < 1e-7,
            "{formulation:?} after reset: {} vs {}",
            step.input[0],
            want[0]
        );
    }
}

/// Drive a single integrator towards a far target: every input wants to be
/// as large as it can be.
#[derive(Clone, Copy, Debug)]
struct Integrator;

impl Model<1, 1> for Integrator {
    fn sample_time(&self) -> f64 {
        DT
    }

    fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        x + u
    }
}

#[derive(Clone, Copy, Debug)]
struct FarTarget;

impl Cost<1, 1> for FarTarget {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &()) -> D {
        let e = s.x[0] - 100.0;
        e * e
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

/// The rate bound written by hand as a user constraint: the second method.
struct RateByHand(f64);

impl Constraint<1, 1> for RateByHand {
    fn count(&self) -> usize {
        2
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 1, 1>, out: &mut [D]) {
        out[0] = s.u[0] - s.u_prev[0] - self.0;
        out[1] = s.u_prev[0] - s.u[0] - self.0;
    }
}

#[test]
fn a_binding_rate_bound_ramps_the_inputs() {
    // Raising any input lowers every later tracking error, so the optimum
    // puts each on its largest feasible value: u_k = u_last + du_max (k + 1)
    // while free, then held.
    let du_max = 0.1;
    let u_last = 0.3;
    for (np, nc) in [(5, 5), (6, 2), (12, 10)] {
        let want = |k: usize| u_last + du_max * (k.min(nc - 1) + 1) as f64;
        for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
            for softening in [Softening::Hard, Softening::Soft { penalty: 1e5 }] {
                let case = format!("Np {np}, Nc {nc}, {formulation:?}, {softening:?}");
                let mut s = Settings::with_horizons(np, nc);
                s.formulation = formulation;
                s.max_iterations = 50;
                let mut ctrl = Controller::builder(Integrator, FarTarget, Fixed(()))
                    .settings(s.clone())
                    .initial_input(Vector1::new(u_last))
                    .input_rate_bounds(Vector1::new(du_max), softening)
                    .expect("valid rate bound")
                    .build()
                    .expect("build");
                let step = ctrl.step(0.0, &Vector1::new(0.0)).expect("step");
                assert!(
                    step.report.status.is_converged(),
                    "{case}: {}",
                    step.report.status
                );
                for k in 0..np {
                    let got = step.predicted_inputs[k][0];
                    assert!(
                        (got - want(k)).abs() < 1e-6,
                        "{case}, input {k}: {got} vs {}",
                        want(k)
                    );
                }
                let plan: Vec<f64> = step.predicted_inputs.iter().map(|u| u[0]).collect();

                // The same bound as a user constraint gives the same plan.
                s.constraint_softening = softening;
                let mut by_hand = Controller::builder(Integrator, FarTarget, Fixed(()))
                    .settings(s)
                    .initial_input(Vector1::new(u_last))
                    .constraints(RateByHand(du_max))
                    .build()
                    .expect("build");
                let step = by_hand.step(0.0, &Vector1::new(0.0)).expect("step");
                for (k, p) in plan.iter().enumerate() {
                    let got = step.predicted_inputs[k][0];
                    assert!(
                        (got - p).abs() < 1e-6,
                        "{case} by hand, input {k}: {got} vs {p}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_cheap_soft_rate_bound_is_exceeded() {
    // A penalty below the bound's multipliers lets the plan break the bound:
    // the softening is applied, not ignored.
    let mut ctrl = Controller::builder(Integrator, FarTarget, Fixed(()))
        .settings(Settings::with_horizons(5, 5))
        .input_rate_bounds(Vector1::new(0.1), Softening::Soft { penalty: 1.0 })
        .expect("valid rate bound")
        .build()
        .expect("build");
    let step = ctrl.step(0.0, &Vector1::new(0.0)).expect("step");
    assert!(step.input[0] > 0.2, "first input {}", step.input[0]);
}

#[test]
fn bad_rate_bounds_are_refused_by_name() {
    let builder = || Controller::builder(Integrator, FarTarget, Fixed(()));
    for bad in [-1.0, f64::NAN] {
        let err = builder()
            .input_rate_bounds(Vector1::new(bad), Softening::Hard)
            .err()
            .expect("refused");
        assert!(err.to_string().contains("input_rate_bounds"), "{err}");
    }
    let err = builder()
        .input_rate_bounds(Vector1::new(1.0), Softening::Soft { penalty: 0.0 })
        .err()
        .expect("refused");
    assert!(err.to_string().contains("penalty"), "{err}");
    // Rate rows are priced on their own, beside differently softened rows.
    builder()
        .constraints(RateByHand(1.0))
        .input_rate_bounds(Vector1::new(1.0), Softening::Soft { penalty: 10.0 })
        .expect("valid")
        .build()
        .expect("rate rows and constraint rows softened apart");
}

#[test]
fn gauss_newton_settings_without_residuals_fail_at_build_naming_it() {
    let err = Controller::builder(Integrator, FarTarget, Fixed(()))
        .settings({
            let mut s = Settings::with_horizons(3, 3);
            s.hessian = HessianApproximation::GaussNewton;
            s
        })
        .build()
        .err()
        .expect("refused");
    let text = err.to_string();
    assert!(
        text.contains("LeastSquares") && text.contains("gauss_newton"),
        "{text}"
    );
}
