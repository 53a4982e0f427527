//! The unconstrained linear-quadratic problem against solutions computed here
//! by independent code: a backward Riccati recursion (full control horizon)
//! and a least-squares solve of the explicitly condensed problem (move
//! blocking), both with nalgebra.
//!
//! The cost follows the crate's convention: stage `j = 1..Np` costs
//! `x_j' Q x_j + u_{j-1}' R u_{j-1}`, the terminal cost adds `x_Np' P x_Np`,
//! and `x_0` carries no cost (a constant, so the optimal inputs are those of
//! the textbook problem with the state cost on `x_0..x_{Np-1}` shifted by one).

use crate::common::{Linear, quadratic_form, transpose_times};
use nmpc_core::nalgebra::{DMatrix, DVector, Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use nmpc_core::{
    Controller, Cost, Fixed, Formulation, HessianApproximation, IterationMode, LeastSquares,
    NoConstraints, Number, Settings, Stage, Status, WithResiduals,
};

/// A fixed, open-loop unstable 3-state, 2-input system (eigenvalues of `A`
/// outside the unit circle), sampled at 0.1 s.
fn plant() -> Linear<3, 2> {
    Linear {
        a: Matrix3::new(1.10, 0.20, 0.00, 0.00, 0.90, 0.30, 0.10, -0.05, 1.05),
        b: SMatrix::<f64, 3, 2>::new(0.10, 0.00, 0.00, 0.20, 0.05, 0.10),
        sample_time: 0.1,
    }
}

/// `x' Q x + u' R u` per stage, `x' P x` at the end; `Q`, `R`, `P` symmetric
/// positive definite and not diagonal. The residuals `sqrt(2) Lq' x`,
/// `sqrt(2) Lr' u` (with `Q = Lq Lq'`, `R = Lr Lr'`) give the same stage cost
/// as `1/2 |r|^2`, for Gauss-Newton.
#[derive(Clone, Debug)]
struct Quadratic {
    q: Matrix3<f64>,
    r: Matrix2<f64>,
    p: Matrix3<f64>,
    lq: Matrix3<f64>,
    lr: Matrix2<f64>,
}

impl Quadratic {
    fn new() -> Self {
        let q = Matrix3::new(2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 1.5);
        let r = Matrix2::new(0.5, 0.1, 0.1, 0.3);
        let p = Matrix3::new(5.0, 1.0, 0.5, 1.0, 4.0, 0.0, 0.5, 0.0, 3.0);
        let lq = q.cholesky().expect("Q is positive definite").l();
        let lr = r.cholesky().expect("R is positive definite").l();
        Self { q, r, p, lq, lr }
    }
}

impl Cost<3, 2> for Quadratic {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 3, 2>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        quadratic_form(&self.q, x) + quadratic_form(&self.r, u)
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 3>, _w: &()) -> D {
        quadratic_form(&self.p, x)
    }
}

impl LeastSquares<3, 2> for Quadratic {
    fn residual_count(&self) -> usize {
        5
    }

    fn residuals<D: Number>(&self, s: &Stage<'_, D, 3, 2>, _w: &(), out: &mut [D]) {
        let (x, u) = (s.x, s.u);
        let s2 = std::f64::consts::SQRT_2;
        let rx = transpose_times(&self.lq, x);
        let ru = transpose_times(&self.lr, u);
        for i in 0..3 {
            out[i] = rx[i] * s2;
        }
        for i in 0..2 {
            out[3 + i] = ru[i] * s2;
        }
    }
}

/// The finite-horizon LQR gains `K_0..K_{N-1}` (`u_k = -K_k x_k`) and the
/// cost-to-go matrix `P_0` (optimal cost `x_0' P_0 x_0`), by the backward
/// Riccati recursion for the crate's cost convention:
///
/// ```text
/// P_N = P,  M_k = Q + P_{k+1},
/// K_k = (R + B' M_k B)^-1 B' M_k A,  P_k = A' M_k A - A' M_k B K_k.
/// ```
fn riccati(n: usize) -> (Vec<SMatrix<f64, 2, 3>>, Matrix3<f64>) {
    let (sys, c) = (plant(), Quadratic::new());
    let (a, b) = (sys.a, sys.b);
    let mut p = c.p;
    let mut gains = vec![SMatrix::<f64, 2, 3>::zeros(); n];
    for k in (0..n).rev() {
        let m = c.q + p;
        let s = c.r + b.transpose() * m * b;
        let gain = s.try_inverse().expect("R + B'MB is invertible") * b.transpose() * m * a;
        p = a.transpose() * m * a - a.transpose() * m * b * gain;
        p = (p + p.transpose()) * 0.5;
        gains[k] = gain;
    }
    (gains, p)
}

/// The condensed problem with move blocking, built explicitly: the stacked
/// predictions `X = Phi x0 + Gamma E U` (`E` repeats the last free input),
/// and `U` minimising `|W_x X|^2 + |W_u E U|^2` solved as a linear
/// least-squares problem by SVD (`W` the Cholesky factors, transposed, of
/// the block-diagonal weights, with `Q + P` on the last state).
fn condensed_least_squares(np: usize, nc: usize, x0: &Vector3<f64>) -> DVector<f64> {
    let (sys, c) = (plant(), Quadratic::new());
    let (nx, nu) = (3, 2);
    let a = DMatrix::from_column_slice(nx, nx, sys.a.as_slice());
    let b = DMatrix::from_column_slice(nx, nu, sys.b.as_slice());
    let mut phi = DMatrix::<f64>::zeros(np * nx, nx);
    let mut gamma = DMatrix::<f64>::zeros(np * nx, np * nu);
    let mut power = DMatrix::<f64>::identity(nx, nx); // A^(j-1)
    for j in 1..=np {
        // x_j = A^j x0 + sum_{i<j} A^(j-1-i) B u_i
        let mut ai = DMatrix::<f64>::identity(nx, nx);
        for i in (0..j).rev() {
            gamma
                .view_mut(((j - 1) * nx, i * nu), (nx, nu))
                .copy_from(&(&ai * &b));
            ai = &ai * &a;
        }
        power = &a * &power;
        phi.view_mut(((j - 1) * nx, 0), (nx, nx)).copy_from(&power);
    }
    let mut e = DMatrix::<f64>::zeros(np * nu, nc * nu);
    for i in 0..np {
        let blk = i.min(nc - 1);
        for l in 0..nu {
            e[(i * nu + l, blk * nu + l)] = 1.0;
        }
    }
    let lq_t = DMatrix::from_column_slice(nx, nx, c.lq.transpose().as_slice());
    let lqp = (c.q + c.p)
        .cholesky()
        .expect("Q + P is positive definite")
        .l();
    let lqp_t = DMatrix::from_column_slice(nx, nx, lqp.transpose().as_slice());
    let lr_t = DMatrix::from_column_slice(nu, nu, c.lr.transpose().as_slice());
    let mut wx = DMatrix::<f64>::zeros(np * nx, np * nx);
    for j in 0..np {
        let w = if j + 1 == np { &lqp_t } else { &lq_t };
        wx.view_mut((j * nx, j * nx), (nx, nx)).copy_from(w);
    }
    let mut wu = DMatrix::<f64>::zeros(np * nu, np * nu);
    for i in 0..np {
        wu.view_mut((i * nu, i * nu), (nu, nu)).copy_from(&lr_t);
    }
    let x0 = DVector::from_column_slice(x0.as_slice());
    // Rows: W_x (Phi x0 + Gamma E U) and W_u E U; solve [W_x Gamma E; W_u E] U = [-W_x Phi x0; 0].
    let top = &wx * &gamma * &e;
    let bottom = &wu * &e;
    let mut lhs = DMatrix::<f64>::zeros(top.nrows() + bottom.nrows(), nc * nu);
    lhs.view_mut((0, 0), top.shape()).copy_from(&top);
    lhs.view_mut((top.nrows(), 0), bottom.shape())
        .copy_from(&bottom);
    let mut rhs = DVector::<f64>::zeros(lhs.nrows());
    rhs.rows_mut(0, np * nx).copy_from(&(-(&wx * &phi * &x0)));
    lhs.svd(true, true).solve(&rhs, 1e-14).expect("SVD solve")
}

fn controller(
    settings: Settings,
) -> Controller<3, 2, Linear<3, 2>, Quadratic, Fixed<()>, NoConstraints, WithResiduals> {
    Controller::builder(plant(), Quadratic::new(), Fixed(()))
        .least_squares()
        .settings(settings)
        .build()
        .expect("valid settings")
}

/// Initial states of different directions and sizes.
fn initial_states() -> [Vector3<f64>; 4] {
    [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(-0.5, 2.0, 0.3),
        Vector3::new(0.0, -1.0, 4.0),
        Vector3::new(10.0, -7.0, 3.0),
    ]
}

/// Relative distance, with an absolute floor for vectors near zero.
fn rel_err<const N: usize>(got: &SVector<f64, N>, want: &SVector<f64, N>) -> f64 {
    (got - want).norm() / want.norm().max(1e-9)
}

const REL_TOL: f64 = 1e-6;

#[test]
fn first_input_is_the_riccati_feedback() {
    let np = 12;
    let (gains, p0) = riccati(np);
    for x0 in initial_states() {
        let mut ctrl = controller(Settings::with_horizons(np, np));
        let step = ctrl.step(0.0, &x0).expect("step");
        let want = -gains[0] * x0;
        assert!(
            rel_err(&step.input, &want) < REL_TOL,
            "x0 = {x0:?}: NMPC {:?} vs LQR {want:?}",
            step.input
        );
        assert!(step.report.status.is_converged(), "{}", step.report.status);
        // The optimal cost is x0' P0 x0 (minus nothing: x0 carries no cost).
        let j_star = x0.dot(&(p0 * x0));
        assert!(
            (step.report.objective - j_star).abs() < REL_TOL * j_star,
            "objective {} vs {j_star}",
            step.report.objective
        );
    }
}

#[test]
fn whole_plan_is_the_time_varying_lqr_feedback_along_the_prediction() {
    let np = 10;
    let (gains, _) = riccati(np);
    let sys = plant();
    let x0 = Vector3::new(-0.5, 2.0, 0.3);
    let mut ctrl = controller(Settings::with_horizons(np, np));
    let step = ctrl.step(0.0, &x0).expect("step");
    let mut x = x0;
    for (k, gain) in gains.iter().enumerate() {
        let want = -gain * x;
        let got = step.predicted_inputs[k];
        assert!(
            (got - want).norm() < REL_TOL * want.norm().max(1e-3),
            "k = {k}: {got:?} vs {want:?}"
        );
        x = sys.a * x + sys.b * want;
        let xs = step.predicted_states[k];
        assert!(
            (xs - x).norm() < 1e-8 * x.norm().max(1.0),
            "k = {k}: {xs:?} vs {x:?}"
        );
    }
}

#[test]
fn receding_horizon_with_warm_start_keeps_giving_the_riccati_feedback() {
    let np = 8;
    let (gains, _) = riccati(np);
    let sys = plant();
    let mut ctrl = controller(Settings::with_horizons(np, np));
    let mut x = Vector3::new(3.0, -1.0, 2.0);
    for k in 0..15 {
        let step = ctrl.step(k as f64 * 0.1, &x).expect("step");
        let want = -gains[0] * x;
        assert!(
            rel_err(&step.input, &want) < REL_TOL,
            "step {k}: {:?} vs {want:?}",
            step.input
        );
        x = sys.a * x + sys.b * step.input;
    }
}

#[test]
fn move_blocking_matches_the_condensed_least_squares_solution() {
    for (np, nc) in [(12, 3), (12, 1), (7, 6), (5, 5)] {
        for x0 in initial_states() {
            let want = condensed_least_squares(np, nc, &x0);
            let mut ctrl = controller(Settings::with_horizons(np, nc));
            let step = ctrl.step(0.0, &x0).expect("step");
            assert!(step.report.status.is_converged(), "{}", step.report.status);
            for i in 0..np {
                let blk = i.min(nc - 1);
                let w = Vector2::new(want[2 * blk], want[2 * blk + 1]);
                let got = step.predicted_inputs[i];
                assert!(
                    (got - w).norm() < REL_TOL * want.norm(),
                    "Np = {np}, Nc = {nc}, x0 = {x0:?}, input {i}: {got:?} vs {w:?}"
                );
            }
        }
    }
}

#[test]
fn full_control_horizon_least_squares_agrees_with_riccati() {
    // The two references agree with each other (a check of the test itself).
    let np = 9;
    let (gains, _) = riccati(np);
    for x0 in initial_states() {
        let u = condensed_least_squares(np, np, &x0);
        let want = -gains[0] * x0;
        assert!(rel_err(&Vector2::new(u[0], u[1]), &want) < 1e-10);
    }
}

#[test]
fn gauss_newton_reaches_the_riccati_solution() {
    let np = 12;
    let (gains, p0) = riccati(np);
    for x0 in initial_states() {
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(np)
            .hessian(HessianApproximation::GaussNewton)
            .build()
            .expect("valid settings");
        let mut ctrl = controller(settings);
        let step = ctrl.step(0.0, &x0).expect("step");
        let want = -gains[0] * x0;
        assert!(
            rel_err(&step.input, &want) < REL_TOL,
            "{:?} vs {want:?}",
            step.input
        );
        assert!(step.report.status.is_converged(), "{}", step.report.status);
        // Linear-quadratic: the Gauss-Newton model is exact, one step solves it
        // and the second only confirms.
        assert!(
            step.report.sqp_iterations <= 2,
            "{} iterations",
            step.report.sqp_iterations
        );
        let j_star = x0.dot(&(p0 * x0));
        assert!((step.report.objective - j_star).abs() < REL_TOL * j_star);
    }
}

#[test]
fn gauss_newton_reaches_the_least_squares_solution_with_move_blocking() {
    let (np, nc) = (10, 4);
    for x0 in initial_states() {
        let want = condensed_least_squares(np, nc, &x0);
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(nc)
            .hessian(HessianApproximation::GaussNewton)
            .build()
            .expect("valid settings");
        let mut ctrl = controller(settings);
        let step = ctrl.step(0.0, &x0).expect("step");
        for blk in 0..nc {
            let w = Vector2::new(want[2 * blk], want[2 * blk + 1]);
            assert!((step.predicted_inputs[blk] - w).norm() < REL_TOL * want.norm());
        }
    }
}

#[test]
fn damped_bfgs_reaches_the_riccati_solution() {
    let np = 12;
    let (gains, _) = riccati(np);
    for x0 in initial_states() {
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(np)
            .hessian(HessianApproximation::DampedBfgs)
            .max_iterations(50)
            .build()
            .expect("valid settings");
        let mut ctrl = controller(settings);
        // Several steps at the same state: from the second on, the warm start
        // is the shifted plan and BFGS has to do the work.
        for k in 0..4 {
            let step = ctrl.step(0.0, &x0).expect("step");
            let want = -gains[0] * x0;
            assert!(
                rel_err(&step.input, &want) < 1e-5,
                "step {k}, x0 = {x0:?}: {:?} vs {want:?} ({})",
                step.input,
                step.report.status
            );
            assert!(step.report.status.is_converged(), "{}", step.report.status);
        }
    }
}

#[test]
fn real_time_iteration_at_a_fixed_state_gives_the_sqp_solution() {
    // Linear-quadratic: one SQP iteration from any plan is the exact solution,
    // so every real-time step (warm-started from the shifted plan) equals it.
    // The QP's full step is that solution, so the line search accepts it at
    // its first trial, by either transcription.
    let np = 12;
    let (gains, _) = riccati(np);
    let x0 = Vector3::new(-0.5, 2.0, 0.3);
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(np)
            .mode(IterationMode::RealTimeIteration)
            .formulation(formulation)
            .build()
            .expect("valid settings");
        real_time_steps_at(settings, &x0, &(-gains[0] * x0));
    }
}

fn real_time_steps_at(settings: Settings, x0: &Vector3<f64>, want: &SVector<f64, 2>) {
    let mut ctrl = controller(settings);
    for k in 0..5 {
        let step = ctrl.step(0.0, x0).expect("step");
        assert_eq!(step.report.sqp_iterations, 1);
        assert_eq!(
            (step.report.line_search_trials, step.report.step_length),
            (1, 1.0),
            "step {k}"
        );
        assert!(
            matches!(
                step.report.status,
                Status::RealTimeIteration | Status::Converged
            ),
            "{}",
            step.report.status
        );
        assert!(
            rel_err(&step.input, want) < REL_TOL,
            "step {k}: {:?} vs {want:?}",
            step.input
        );
    }
}
