//! Derivatives against central finite differences, and the integrators'
//! order of accuracy.
//!
//! - [`Model::linearize`] (the provided two-pass dual implementation) and the
//!   derive's one-pass seeding ([`seed_vector_at`], [`jacobian_rows`]) on the
//!   cart-pole discretised by RK4.
//! - The cost's gradient and Hessian blocks, the constraint Jacobians and the
//!   Gauss-Newton residual Jacobians, with dual numbers seeded exactly as the
//!   solver seeds them (`ad/second_order.rs`: `stage_second_order_x`,
//!   `stage_input_terms`, `terminal_second_order`, the constraint rows in
//!   `transcription/single`'s `linearize`, `condense_residuals`).
//! - The solver's condensed gradient and Hessian, which are not public, where
//!   they are observable: the first SQP step of an unconstrained problem is
//!   `-H^-1 g` and its KKT residual is `|g|_inf`, with `g` and the
//!   (generalised Gauss-Newton) `H` rebuilt here from finite-difference
//!   sensitivities; and a converged plan has a zero finite-difference gradient.
//!   The control horizons drawn (1 to 12 inputs) cover both of the solver's
//!   linearisation paths: dual numbers over the free inputs carried through
//!   the horizon (at most 8 free inputs) and per-stage Jacobians chained
//!   through the sensitivities (more).
//! - RK4 is fourth order and Euler first order, and both reproduce their
//!   stability polynomials exactly on `x' = -x`.
//! - [`rk4_linearization`] and [`euler_linearization`] give the exact
//!   transition matrices of a linear system, `x' = A x + B u`, whose
//!   6 + 3 columns of sensitivities fill neither the propagation's groups of
//!   four columns nor a whole number of them.

use crate::common::{CartPole, SwingUpCost};
use nmpc_core::nalgebra::{DMatrix, DVector, Matrix2, SMatrix, SVector, Vector1, Vector2, Vector4};
use nmpc_core::num_dual::{Dual2SVec64, DualSVec64, HyperDualSVec64};
use nmpc_core::{
    Constraint, ContinuousLinearization, Controller, Cost, Discretized, Dynamics, Fixed,
    Integrator, LeastSquares, Model, Number, Settings, Stage, euler, euler_linearization,
    jacobian_rows, rk4, rk4_linearization, seed_vector, seed_vector_at,
};
use proptest::prelude::*;

const CASES: u32 = 48;

fn cart_pole_model() -> Discretized<CartPole> {
    Discretized::new(CartPole::EXAMPLE, Integrator::Rk4 { substeps: 2 }, 0.05).expect("valid model")
}

/// Central differences of `f` at `v`, column `i` for direction `i`.
fn central_jacobian<const M: usize, const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    v: &SVector<f64, N>,
) -> SMatrix<f64, M, N> {
    let mut jac = SMatrix::<f64, M, N>::zeros();
    for i in 0..N {
        let h = 1e-6 * v[i].abs().max(1.0);
        let mut plus = *v;
        let mut minus = *v;
        plus[i] += h;
        minus[i] -= h;
        jac.set_column(i, &((f(&plus) - f(&minus)) / (2.0 * h)));
    }
    jac
}

/// Central differences of a scalar: the gradient (`h = 1e-6`) and the
/// Hessian (`h = 1e-4`, four-point formula for every pair).
fn central_gradient_hessian<const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> f64,
    v: &SVector<f64, N>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let grad = central_jacobian(|v| Vector1::new(f(v)), v).transpose();
    let mut hess = SMatrix::<f64, N, N>::zeros();
    let h = 1e-4;
    let at = |i: usize, si: f64, k: usize, sk: f64| {
        let mut w = *v;
        w[i] += si * h;
        w[k] += sk * h;
        f(&w)
    };
    for i in 0..N {
        for k in 0..N {
            hess[(i, k)] = (at(i, 1.0, k, 1.0) - at(i, 1.0, k, -1.0) - at(i, -1.0, k, 1.0)
                + at(i, -1.0, k, -1.0))
                / (4.0 * h * h);
        }
    }
    (grad, hess)
}

/// `|a - b|_inf <= tol * max(1, |b|_inf)`.
fn assert_close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
    what: &str,
) {
    let scale = b.amax().max(1.0);
    assert!((a - b).amax() <= tol * scale, "{what}:\n dual {a}\n fd {b}");
}

/// Second-order duals over `N` directions, component `i` seeded in
/// direction `i` (as `stage_second_order_x` seeds the states).
fn seed_dual2<const N: usize>(v: &SVector<f64, N>) -> SVector<Dual2SVec64<N>, N> {
    SVector::from_fn(|i, _| Dual2SVec64::<N>::from_re(v[i]).derivative(i))
}

/// Hyper-dual numbers with the states in the first and the inputs in the
/// second direction set (as `stage_input_terms` seeds them for `Hxu`).
fn seed_hyper_dual(
    x: &Vector4<f64>,
    u: &Vector1<f64>,
) -> (
    SVector<HyperDualSVec64<4, 1>, 4>,
    SVector<HyperDualSVec64<4, 1>, 1>,
) {
    (
        SVector::from_fn(|i, _| HyperDualSVec64::<4, 1>::from_re(x[i]).derivative1(i)),
        SVector::from_fn(|i, _| HyperDualSVec64::<4, 1>::from_re(u[i]).derivative2(i)),
    )
}

prop_compose! {
    fn cart_pole_point()(
        p in -2.0..2.0f64,
        th in -7.0..7.0f64,
        v in -5.0..5.0f64,
        w in -10.0..10.0f64,
        f in -20.0..20.0f64,
    ) -> (Vector4<f64>, Vector1<f64>) {
        (Vector4::new(p, th, v, w), Vector1::new(f))
    }
}

/// Nonlinear stage constraints mixing states and the input: the pole tip's
/// horizontal position within +-1 m and a power-like limit.
#[derive(Clone, Copy, Debug)]
struct TipAndPower;

impl Constraint<4, 1> for TipAndPower {
    fn count(&self) -> usize {
        3
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 1>, out: &mut [D]) {
        let (j, t, x, u) = (s.index, s.t, s.x, s.u);
        let tip = x[0] + x[1].sin() * 0.5;
        out[0] = tip - 1.0;
        out[1] = -tip - 1.0;
        out[2] = u[0] * x[2] * (1.0 + t) + (x[3] * u[0]).sin() * j as f64 - 5.0;
    }
}

/// A least-squares form for Gauss-Newton: residuals mixing states and input.
#[derive(Clone, Copy, Debug)]
struct SwingUpResiduals;

impl Cost<4, 1> for SwingUpResiduals {
    type Weights = f64;

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 1>, w: &f64) -> D {
        let (j, t, x, u) = (s.index, s.t, s.x, s.u);
        let mut r = [D::from(0.0); 3];
        self.residuals(&Stage::new(j, t, x, u, u), w, &mut r);
        (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) * 0.5
    }
}

impl LeastSquares<4, 1> for SwingUpResiduals {
    fn residual_count(&self) -> usize {
        3
    }

    fn residuals<D: Number>(&self, s: &Stage<'_, D, 4, 1>, w: &f64, out: &mut [D]) {
        let (t, x, u) = (s.t, s.x, s.u);
        out[0] = (x[1].cos() + 1.0) * w.sqrt();
        out[1] = x[0] * (1.0 + t) + x[2] * x[2] * 0.1;
        out[2] = u[0] * x[3].cos() * 0.03 + u[0] * 0.01;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn model_linearization_matches_central_differences((x, u) in cart_pole_point()) {
        let model = cart_pole_model();
        let lin = model.linearize(&x, &u);
        assert_close(&lin.next, &model.predict(&x, &u), 1e-14, "next");
        let a_fd = central_jacobian(|x| model.predict(x, &u), &x);
        let b_fd = central_jacobian(|u| model.predict(&x, u), &u);
        assert_close(&lin.a, &a_fd, 1e-6, "A = dF/dx");
        assert_close(&lin.b, &b_fd, 1e-6, "B = dF/du");
    }

    #[test]
    fn one_pass_seeding_matches_the_two_pass_linearization((x, u) in cart_pole_point()) {
        // What the derive generates: one pass over all NX + NU directions.
        let model = cart_pole_model();
        let xd: SVector<DualSVec64<5>, 4> = seed_vector_at(&x, 0);
        let ud: SVector<DualSVec64<5>, 1> = seed_vector_at(&u, 4);
        let jac: SMatrix<f64, 4, 5> = jacobian_rows(&model.predict(&xd, &ud));
        let lin = model.linearize(&x, &u);
        assert_close(&jac.fixed_columns::<4>(0).into_owned(), &lin.a, 1e-12, "A");
        assert_close(&jac.fixed_columns::<1>(4).into_owned(), &lin.b, 1e-12, "B");
    }

    #[test]
    fn stage_cost_derivatives_match_central_differences(
        (x, u) in cart_pole_point(),
        j in 1usize..20,
        t in 0.0..10.0f64,
    ) {
        let cost = SwingUpCost;
        let f = |x: &Vector4<f64>, u: &Vector1<f64>| cost.stage(&Stage::new(j, t, x, u, u), &());

        // In x, u held: second-order duals over NX directions.
        let xd = seed_dual2(&x);
        let v = cost.stage(&Stage::new(j, t, &xd, &u.map(Dual2SVec64::<4>::from_re), &u.map(Dual2SVec64::<4>::from_re)), &());
        let gx = v.v1.0.map(|g| g.transpose()).unwrap_or_else(Vector4::zeros);
        let hxx = v.v2.0.unwrap_or_else(SMatrix::zeros);
        let (gx_fd, hxx_fd) = central_gradient_hessian(|x| f(x, &u), &x);
        prop_assert!((v.re - f(&x, &u)).abs() < 1e-12);
        assert_close(&gx, &gx_fd, 1e-6, "dl/dx");
        assert_close(&hxx, &hxx_fd, 1e-4, "d2l/dx2");

        // In u, x held.
        let ud = seed_dual2(&u);
        let v = cost.stage(&Stage::new(j, t, &x.map(Dual2SVec64::<1>::from_re), &ud, &ud), &());
        let gu = v.v1.0.map(|g| g.transpose()).unwrap_or_else(Vector1::zeros);
        let huu = v.v2.0.unwrap_or_else(SMatrix::zeros);
        let (gu_fd, huu_fd) = central_gradient_hessian(|u| f(&x, u), &u);
        assert_close(&gu, &gu_fd, 1e-6, "dl/du");
        assert_close(&huu, &huu_fd, 1e-4, "d2l/du2");

        // The cross block by hyper-dual numbers, against the mixed difference
        // of the stacked (x, u) Hessian.
        let (xh, uh) = seed_hyper_dual(&x, &u);
        let hxu = cost.stage(&Stage::new(j, t, &xh, &uh, &uh), &()).eps1eps2.0.unwrap_or_else(SMatrix::zeros);
        let z = SVector::<f64, 5>::from_fn(|i, _| if i < 4 { x[i] } else { u[0] });
        let split = |z: &SVector<f64, 5>| f(&z.fixed_rows::<4>(0).into_owned(), &Vector1::new(z[4]));
        let (_, hzz_fd) = central_gradient_hessian(split, &z);
        assert_close(&hxu, &hzz_fd.fixed_view::<4, 1>(0, 4).into_owned(), 1e-4, "d2l/dxdu");
    }

    #[test]
    fn terminal_cost_derivatives_match_central_differences(
        (x, _u) in cart_pole_point(),
        t in 0.0..10.0f64,
    ) {
        let cost = SwingUpCost;
        let xd = seed_dual2(&x);
        let v = <SwingUpCost as Cost<4, 1>>::terminal(&cost, t, &xd, &());
        let g = v.v1.0.map(|g| g.transpose()).unwrap_or_else(Vector4::zeros);
        let h = v.v2.0.unwrap_or_else(SMatrix::zeros);
        let terminal = |x: &Vector4<f64>| <SwingUpCost as Cost<4, 1>>::terminal(&cost, t, x, &());
        let (g_fd, h_fd) = central_gradient_hessian(terminal, &x);
        assert_close(&g, &g_fd, 1e-6, "terminal gradient");
        assert_close(&h, &h_fd, 1e-4, "terminal Hessian");
    }

    #[test]
    fn constraint_jacobians_match_central_differences(
        (x, u) in cart_pole_point(),
        j in 1usize..20,
        t in 0.0..10.0f64,
    ) {
        let g = TipAndPower;
        let eval = |x: &Vector4<f64>, u: &Vector1<f64>| {
            let mut out = [0.0; 3];
            g.evaluate(&Stage::new(j, t, x, u, u), &mut out);
            SVector::<f64, 3>::from(out)
        };
        let mut gx = [DualSVec64::<4>::from(0.0); 3];
        g.evaluate(&Stage::new(j, t, &seed_vector(&x), &u.map(DualSVec64::<4>::from), &u.map(DualSVec64::<4>::from)), &mut gx);
        let mut gu = [DualSVec64::<1>::from(0.0); 3];
        g.evaluate(&Stage::new(j, t, &x.map(DualSVec64::<1>::from), &seed_vector(&u), &seed_vector(&u)), &mut gu);
        let jx: SMatrix<f64, 3, 4> = jacobian_rows(&SVector::from(gx));
        let ju: SMatrix<f64, 3, 1> = jacobian_rows(&SVector::from(gu));
        assert_close(&SVector::from(gx.map(|v| v.re)), &eval(&x, &u), 1e-14, "g");
        assert_close(&jx, &central_jacobian(|x| eval(x, &u), &x), 1e-6, "dg/dx");
        assert_close(&ju, &central_jacobian(|u| eval(&x, u), &u), 1e-6, "dg/du");
    }

    #[test]
    fn residual_jacobians_match_central_differences(
        (x, u) in cart_pole_point(),
        t in 0.0..10.0f64,
        w in 0.1..100.0f64,
    ) {
        let c = SwingUpResiduals;
        let eval = |x: &Vector4<f64>, u: &Vector1<f64>| {
            let mut out = [0.0; 3];
            c.residuals(&Stage::new(1, t, x, u, u), &w, &mut out);
            SVector::<f64, 3>::from(out)
        };
        let mut rx = [DualSVec64::<4>::from(0.0); 3];
        c.residuals(&Stage::new(1, t, &seed_vector(&x), &u.map(DualSVec64::<4>::from), &u.map(DualSVec64::<4>::from)), &w, &mut rx);
        let mut ru = [DualSVec64::<1>::from(0.0); 3];
        c.residuals(&Stage::new(1, t, &x.map(DualSVec64::<1>::from), &seed_vector(&u), &seed_vector(&u)), &w, &mut ru);
        let jx: SMatrix<f64, 3, 4> = jacobian_rows(&SVector::from(rx));
        let ju: SMatrix<f64, 3, 1> = jacobian_rows(&SVector::from(ru));
        assert_close(&jx, &central_jacobian(|x| eval(x, &u), &x), 1e-6, "dr/dx");
        assert_close(&ju, &central_jacobian(|u| eval(&x, u), &u), 1e-6, "dr/du");
    }
}

// ---------------------------------------------------------------------------
// The solver's condensed gradient and Hessian, observed through its first step.

/// A damped pendulum, `theta'' = -(g/l) sin(theta) - b theta' + u`.
#[derive(Clone, Copy, Debug)]
struct Pendulum;

impl Dynamics<2, 1> for Pendulum {
    fn derivative<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], -(x[0].sin() * (9.81 / 0.8)) - x[1] * 0.3 + u[0]])
    }
}

fn pendulum_model() -> Discretized<Pendulum> {
    Discretized::new(Pendulum, Integrator::Rk4 { substeps: 2 }, 0.1).expect("valid model")
}

/// `(x - r)' Q (x - r) + rho u^2`, terminal `(x - r)' P (x - r)`: convex in
/// `(x, u)`, so the generalised Gauss-Newton Hessian needs no clipping.
#[derive(Clone, Copy, Debug)]
struct PendulumCost {
    q: Matrix2<f64>,
    p: Matrix2<f64>,
    rho: f64,
    target: Vector2<f64>,
}

const PENDULUM_COST: PendulumCost = PendulumCost {
    q: Matrix2::new(3.0, 0.5, 0.5, 0.4),
    p: Matrix2::new(10.0, 1.0, 1.0, 2.0),
    rho: 0.05,
    target: Vector2::new(1.0, 0.0),
};

impl Cost<2, 1> for PendulumCost {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        let e = SVector::<D, 2>::from_fn(|i, _| x[i] - self.target[i]);
        crate::common::quadratic_form(&self.q, &e) + u[0] * u[0] * self.rho
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 2>, _w: &()) -> D {
        let e = SVector::<D, 2>::from_fn(|i, _| x[i] - self.target[i]);
        crate::common::quadratic_form(&self.p, &e)
    }
}

/// The states `x_1..x_Np` under the free inputs `plan` (held after `nc`).
fn rollout(
    model: &impl Model<2, 1>,
    x0: &Vector2<f64>,
    plan: &[f64],
    np: usize,
) -> Vec<Vector2<f64>> {
    let mut x = *x0;
    (0..np)
        .map(|i| {
            x = model.predict(&x, &Vector1::new(plan[i.min(plan.len() - 1)]));
            x
        })
        .collect()
}

/// The objective of the plan, summed here from the cost's f64 values.
fn objective(
    cost: &impl Cost<2, 1, Weights = ()>,
    x0: &Vector2<f64>,
    plan: &[f64],
    np: usize,
    dt: f64,
) -> f64 {
    let xs = rollout(&pendulum_model(), x0, plan, np);
    let mut j = 0.0;
    for (k, x) in xs.iter().enumerate() {
        let u = Vector1::new(plan[k.min(plan.len() - 1)]);
        j += cost.stage(&Stage::new(k + 1, (k + 1) as f64 * dt, x, &u, &u), &());
    }
    j + cost.terminal(np as f64 * dt, &xs[np - 1], &())
}

/// The condensed gradient and generalised Gauss-Newton Hessian of
/// [`PendulumCost`], built from finite-difference sensitivities
/// `S_j = dx_j/dU`: `g = sum_j S_j' 2Q (x_j - r) + 2 rho E_j' u_{j-1}`
/// (+ terminal), `H = sum_j S_j' 2Q S_j + 2 rho E_j' E_j` (+ terminal).
fn condensed_reference(x0: &Vector2<f64>, plan: &[f64], np: usize) -> (DVector<f64>, DMatrix<f64>) {
    let (model, c) = (pendulum_model(), PENDULUM_COST);
    let n = plan.len();
    let xs = rollout(&model, x0, plan, np);
    let mut sens = vec![DMatrix::<f64>::zeros(2, n); np];
    for col in 0..n {
        let h = 1e-6;
        let mut plus = plan.to_vec();
        let mut minus = plan.to_vec();
        plus[col] += h;
        minus[col] -= h;
        let (xp, xm) = (
            rollout(&model, x0, &plus, np),
            rollout(&model, x0, &minus, np),
        );
        for j in 0..np {
            let d = (xp[j] - xm[j]) / (2.0 * h);
            sens[j][(0, col)] = d[0];
            sens[j][(1, col)] = d[1];
        }
    }
    let mut g = DVector::<f64>::zeros(n);
    let mut hess = DMatrix::<f64>::zeros(n, n);
    for j in 0..np {
        let w = if j + 1 == np { c.q + c.p } else { c.q };
        let w = DMatrix::from_column_slice(2, 2, w.as_slice());
        let e = DVector::from_column_slice((xs[j] - c.target).as_slice());
        g += sens[j].transpose() * (&w * e * 2.0);
        hess += sens[j].transpose() * &w * &sens[j] * 2.0;
        let blk = j.min(n - 1);
        g[blk] += 2.0 * c.rho * plan[blk];
        hess[(blk, blk)] += 2.0 * c.rho;
    }
    (g, hess)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn the_first_sqp_step_is_the_newton_step_of_the_condensed_problem(
        th in -2.0..2.0f64,
        w in -2.0..2.0f64,
        u0 in -3.0..3.0f64,
        nc in 1usize..=12,
    ) {
        let np = 12;
        let x0 = Vector2::new(th, w);
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(nc)
            .max_iterations(1)
            .cold_start_max_iterations(1)
            .build()
.expect("valid settings");
        let mut ctrl = Controller::builder(pendulum_model(), PENDULUM_COST, Fixed(()))
            .settings(settings)
            .initial_input(Vector1::new(u0))
            .build()
            .expect("build");
        let step = ctrl.step(0.0, &x0).expect("step");
        let plan0 = vec![u0; nc];
        let (g, hess) = condensed_reference(&x0, &plan0, np);
        // Without constraints the KKT residual is the gradient's largest entry.
        let g_inf = g.amax();
        prop_assert!(
            (step.report.kkt_residual - g_inf).abs() <= 1e-6 * g_inf.max(1.0),
            "KKT residual {} vs |g| {}", step.report.kkt_residual, g_inf
        );
        let d = -hess.cholesky().expect("H is positive definite").solve(&g);
        let moved = DVector::from_iterator(nc, (0..nc).map(|k| step.predicted_inputs[k][0] - u0));
        // The line search may have halved the step: find the factor.
        let alpha = moved.dot(&d) / d.dot(&d);
        let alpha = 2f64.powi(alpha.log2().round() as i32);
        prop_assert!(alpha > 1e-3 && alpha <= 1.0, "step factor {alpha}");
        let err = (&moved - &d * alpha).amax();
        prop_assert!(
            err <= 1e-6 * d.amax().max(1e-3),
            "step {moved} vs {} (alpha {alpha})",
            &d * alpha
        );
    }

    #[test]
    fn a_converged_plan_has_zero_finite_difference_gradient(
        th in -2.0..2.0f64,
        w in -2.0..2.0f64,
        nc in 1usize..=12,
    ) {
        let (np, dt) = (12, 0.1);
        let x0 = Vector2::new(th, w);
        // The cap is generous: from some starts (near the upright position)
        // the clipped Hessian over-estimates the objective's curvature and
        // the full steps converge linearly, by about 0.87 an iteration.
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(nc)
            .max_iterations(400)
            .build()
.expect("valid settings");
        let mut ctrl = Controller::builder(pendulum_model(), PENDULUM_COST, Fixed(()))
            .settings(settings)
            .build()
            .expect("build");
        let step = ctrl.step(0.0, &x0).expect("step");
        prop_assert!(step.report.status.is_converged(), "{}", step.report.status);
        let plan: Vec<f64> = (0..nc).map(|k| step.predicted_inputs[k][0]).collect();
        let j0 = objective(&PENDULUM_COST, &x0, &plan, np, dt);
        prop_assert!((step.report.objective - j0).abs() <= 1e-10 * j0.max(1.0));
        for k in 0..nc {
            let h = 1e-5;
            let mut plus = plan.clone();
            let mut minus = plan.clone();
            plus[k] += h;
            minus[k] -= h;
            let j_plus = objective(&PENDULUM_COST, &x0, &plus, np, dt);
            let j_minus = objective(&PENDULUM_COST, &x0, &minus, np, dt);
            let dj = (j_plus - j_minus) / (2.0 * h);
            // The KKT tolerance (1e-6) bounds the solver's gradient; the difference
            // quotient adds about 1e-9.
            prop_assert!(dj.abs() < 2e-6, "dJ/dU_{k} = {dj}");
        }
    }
}

// ---------------------------------------------------------------------------
// Integrators.

/// `x' = -x`.
fn decay<D: Number>(x: &SVector<D, 1>, _u: &SVector<D, 1>) -> SVector<D, 1> {
    -x
}

/// `p' = v, v' = -omega^2 p` with `omega = 2`.
fn oscillator<D: Number>(x: &SVector<D, 2>, _u: &SVector<D, 1>) -> SVector<D, 2> {
    SVector::from([x[1], -(x[0] * 4.0)])
}

/// The errors of `method` with 4, 8, 16, ... substeps over one second.
fn errors(method: impl Fn(usize) -> f64, levels: usize) -> Vec<f64> {
    (0..levels).map(|k| method(1 << (k + 2))).collect()
}

#[test]
fn rk4_is_fourth_order() {
    let u = Vector1::new(0.0);
    let exact_decay = (-1.0f64).exp();
    let e = errors(
        |n| (rk4(decay, &Vector1::new(1.0), &u, 1.0, n)[0] - exact_decay).abs(),
        5,
    );
    for pair in e.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            (14.0..18.0).contains(&ratio),
            "decay: error ratio {ratio} ({e:?})"
        );
    }
    // The oscillator from (1, 0): p = cos 2t, v = -2 sin 2t.
    let exact = Vector2::new(2.0f64.cos(), -2.0 * 2.0f64.sin());
    let e = errors(
        |n| (rk4(oscillator, &Vector2::new(1.0, 0.0), &u, 1.0, n) - exact).norm(),
        5,
    );
    for pair in e.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            (14.0..18.0).contains(&ratio),
            "oscillator: error ratio {ratio} ({e:?})"
        );
    }
}

#[test]
fn euler_is_first_order() {
    let u = Vector1::new(0.0);
    let exact = Vector2::new(2.0f64.cos(), -2.0 * 2.0f64.sin());
    let e = errors(
        |n| (euler(oscillator, &Vector2::new(1.0, 0.0), &u, 1.0, n) - exact).norm(),
        5,
    )
    .split_off(2);
    for pair in e.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!((1.8..2.2).contains(&ratio), "error ratio {ratio} ({e:?})");
    }
}

/// `x' = -x` as [`Dynamics`], for [`Discretized`].
#[derive(Clone, Copy, Debug)]
struct Decay;

impl Dynamics<1, 1> for Decay {
    fn derivative<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        decay(x, u)
    }
}

#[test]
fn integrators_reproduce_their_stability_polynomials() {
    // On x' = lambda x one step of size h multiplies by R(h lambda):
    // RK4 R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, Euler R(z) = 1 + z.
    let (dt, n) = (0.7, 3);
    let z = -dt / n as f64;
    let rk4_factor = (1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0).powi(n as i32);
    let euler_factor = (1.0 + z).powi(n as i32);
    let (x, u) = (Vector1::new(1.3), Vector1::new(0.0));
    for (integrator, factor) in [
        (Integrator::Rk4 { substeps: n }, rk4_factor),
        (Integrator::Euler { substeps: n }, euler_factor),
    ] {
        let model = Discretized::new(Decay, integrator, dt).expect("model");
        let lin = model.linearize(&x, &u);
        assert!(
            (lin.next[0] - factor * x[0]).abs() < 1e-14,
            "{integrator:?}"
        );
        assert!((lin.a[(0, 0)] - factor).abs() < 1e-14, "{integrator:?}");
        assert_eq!(lin.b[(0, 0)], 0.0);
    }
}

#[test]
fn hand_linearizations_of_a_linear_system_are_its_step_polynomials() {
    // One step of size h of x' = A x + B u (u held) is x <- P(hA) x +
    // Q(hA) h B u, with RK4's P(Z) = I + Z + Z^2/2 + Z^3/6 + Z^4/24 and
    // Q(Z) = I + Z/2 + Z^2/6 + Z^3/24, and Euler's P = I + Z, Q = I; the
    // steps compose.
    let a = SMatrix::<f64, 6, 6>::from_fn(|r, c| {
        ((r * 7 + c * 3) % 11) as f64 / 5.0 - 1.0 + if r == c { -1.5 } else { 0.0 }
    });
    let b = SMatrix::<f64, 6, 3>::from_fn(|r, c| ((r * 5 + c * 2) % 7) as f64 / 3.0 - 1.0);
    let x = SVector::<f64, 6>::from_fn(|r, _| 0.3 * r as f64 - 0.7);
    let u = SVector::<f64, 3>::new(0.4, -1.1, 2.0);
    let f = |x: &SVector<f64, 6>, u: &SVector<f64, 3>| ContinuousLinearization {
        derivative: a * x + b * u,
        a,
        b,
    };
    let (duration, substeps) = (0.35, 3);
    let h = duration / substeps as f64;
    let z = a * h;
    let i6 = SMatrix::<f64, 6, 6>::identity();
    for (name, p, q) in [
        (
            "rk4",
            i6 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0,
            i6 + z / 2.0 + z * z / 6.0 + z * z * z / 24.0,
        ),
        ("euler", i6 + z, i6),
    ] {
        let step_b = q * b * h;
        let (mut phi, mut gamma) = (i6, SMatrix::<f64, 6, 3>::zeros());
        for _ in 0..substeps {
            phi = p * phi;
            gamma = p * gamma + step_b;
        }
        let lin = if name == "rk4" {
            rk4_linearization(f, &x, &u, duration, substeps)
        } else {
            euler_linearization(f, &x, &u, duration, substeps)
        };
        assert!(
            (lin.a - phi).amax() < 1e-13,
            "{name}: A off by {:e}",
            (lin.a - phi).amax()
        );
        assert!(
            (lin.b - gamma).amax() < 1e-13,
            "{name}: B off by {:e}",
            (lin.b - gamma).amax()
        );
        let next = phi * x + gamma * u;
        assert!((lin.next - next).amax() < 1e-13, "{name}: value off");
    }
}
