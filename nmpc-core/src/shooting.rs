//! Condensed single shooting: the decision variables are the `Nc * nu` free
//! inputs, the states follow from the model, and each SQP iteration solves one
//! dense QP in the input increments.
//!
//! A multiple-shooting formulation would sit beside this type with the same
//! `solve` contract, keeping states as variables and the QP sparse.

// Dense numerics over several parallel arrays read best with indices.
#![allow(clippy::needless_range_loop)]

use std::any::Any;
use std::time::Instant;

use nalgebra::{SMatrix, SVector};
use num_dual::{Derivative, Dual2SVec64, DualSVec64, HyperDualSVec64};

use crate::fwd::{self, Fwd64};

use crate::active_set::ActiveSet;
use crate::dense::clip_eigenvalues;
use crate::model::seed_vector;
use crate::qp::{DenseQp, QpSolver};
use crate::report::{Report, Status};
use crate::sqp::{self, Penalties, Problem};
use crate::{Bounds, Constraint, Cost, HessianApproximation, Model, Settings, Softening};

/// The plan a formulation returns: the predicted states `x_1..x_Np` and
/// inputs `u_0..u_{Np-1}`, and whether they are finite.
pub(crate) struct Prediction<const NX: usize, const NU: usize> {
    pub states: Vec<SVector<f64, NX>>,
    pub inputs: Vec<SVector<f64, NU>>,
    pub valid: bool,
}

impl<const NX: usize, const NU: usize> Prediction<NX, NU> {
    pub fn new(np: usize) -> Self {
        Self {
            states: vec![SVector::zeros(); np],
            inputs: vec![SVector::zeros(); np],
            valid: false,
        }
    }

    /// The predicted states, or nothing when there is no valid prediction.
    pub fn last(&self) -> &[SVector<f64, NX>] {
        if self.valid { &self.states } else { &[] }
    }
}

/// Which side of a bound a QP row encodes.
#[derive(Clone, Copy, Debug)]
struct BoundRow {
    component: usize,
    upper: bool,
}

/// The most free inputs (`Nc * nu`) the few-inputs dual pass carries
/// through the horizon; above it the general path chains per-stage
/// Jacobians.
const DIRECT_INPUTS: usize = 8;

pub(crate) struct SingleShooting<const NX: usize, const NU: usize> {
    np: usize,
    nc: usize,
    /// Free input variables, `Nc * NU`.
    nuf: usize,
    ng: usize,
    nr: usize,
    input_rows: Vec<(usize, bool)>,
    state_rows: Vec<BoundRow>,
    g_slack: Option<usize>,
    x_slack: Option<usize>,
    nvar: usize,
    /// Terms of the cost's max part per stage, and the first epigraph variable.
    nh: usize,
    tau: Option<usize>,
    n_slack: usize,
    row_g: usize,
    row_x: usize,
    row_h: usize,
    row_s: usize,

    u: Vec<f64>,
    u_trial: Vec<f64>,
    xs: Vec<SVector<f64, NX>>,
    us: Vec<SVector<f64, NU>>,
    a: Vec<SMatrix<f64, NX, NX>>,
    b: Vec<SMatrix<f64, NX, NU>>,
    /// `S_j = dx_j/dU` for `j = 1..Np`, each `NX x nuf`, column-major.
    sens: Vec<f64>,
    grad: Vec<f64>,
    hess: Vec<f64>,
    bfgs: Vec<f64>,
    lag_prev: Vec<f64>,
    u_prev: Vec<f64>,
    tmp: Vec<f64>,
    work: Vec<f64>,
    g_val: Vec<f64>,
    g_jac: Vec<f64>,
    h_val: Vec<f64>,
    h_jac: Vec<f64>,
    hf: Vec<f64>,
    hx: Vec<Fwd64<NX>>,
    hu: Vec<Fwd64<NU>>,
    gx: Vec<Fwd64<NX>>,
    gu: Vec<Fwd64<NU>>,
    gf: Vec<f64>,
    rx: Vec<Fwd64<NX>>,
    ru: Vec<Fwd64<NU>>,
    rf: Vec<f64>,
    qp: DenseQp,
    solver: QpSolver,
    /// The active-set method tried before Clarabel, its start and working set.
    active: ActiveSet,
    start_x: Vec<f64>,
    start_w: Vec<usize>,
    /// The rows active at the last QP solution (a warm working set).
    last_w: Vec<usize>,
    /// QPs left to Clarabel after the active-set method failed.
    active_pause: usize,
    /// Typed scratch of the few-inputs path ([`Self::linearize_direct`]).
    direct_g: Option<Box<dyn Any + Send>>,
    direct_r: Option<Box<dyn Any + Send>>,
    direct_h: Option<Box<dyn Any + Send>>,
    direct_h2: Option<Box<dyn Any + Send>>,
    pred: Prediction<NX, NU>,
    shift_pending: bool,
    /// Whether `xs` and `us` are the rollout of `u` (not of a trial).
    xs_current: bool,
    /// Whether full steps may be tried through the dual pass (always on; a
    /// test compares with it off).
    speculate: bool,
    /// Accepted full steps whose dual pass served the next iteration.
    speculated: usize,
}

/// The merit function's parts at one point.
#[derive(Clone, Copy, Debug)]
struct Merit {
    objective: f64,
    g_violation: f64,
    x_violation: f64,
    max_violation: f64,
}

impl Merit {
    /// Not evaluated yet.
    const NONE: Self = Self {
        objective: f64::NAN,
        g_violation: f64::NAN,
        x_violation: f64::NAN,
        max_violation: f64::NAN,
    };
}

impl<const NX: usize, const NU: usize> SingleShooting<NX, NU> {
    pub fn new(
        settings: &Settings,
        input_bounds: &Bounds<NU>,
        state_bounds: &Bounds<NX>,
        ng: usize,
        nr: usize,
        nh: usize,
        initial_input: SVector<f64, NU>,
    ) -> Self {
        let np = settings.prediction_horizon;
        let nc = settings.control_horizon;
        let nuf = nc * NU;
        let input_rows = crate::multiple::input_rows(input_bounds, nc);
        let state_rows: Vec<BoundRow> = state_bounds
            .finite_sides()
            .into_iter()
            .map(|(component, upper)| BoundRow { component, upper })
            .collect();
        let mut nvar = nuf;
        let g_slack = match settings.constraint_softening {
            Softening::Soft { .. } if ng > 0 => {
                nvar += np;
                Some(nvar - np)
            }
            _ => None,
        };
        let x_slack = match settings.state_bound_softening {
            Softening::Soft { .. } if !state_rows.is_empty() => {
                nvar += np;
                Some(nvar - np)
            }
            _ => None,
        };
        let n_slack = nvar - nuf;
        let tau = if nh > 0 {
            nvar += np;
            Some(nvar - np)
        } else {
            None
        };
        let row_g = input_rows.len();
        let row_x = row_g + np * ng;
        let row_h = row_x + np * state_rows.len();
        let row_s = row_h + np * nh;
        let m = row_s + n_slack;

        let ncols = |j: usize| j.min(nc) * NU;
        let ir = input_rows.clone();
        let sr_len = state_rows.len();
        let a_pattern = move |row: usize, col: usize| -> bool {
            if row < row_g {
                ir[row].0 == col
            } else if row < row_x {
                let j = (row - row_g) / ng + 1;
                col < ncols(j) || g_slack.is_some_and(|s| col == s + j - 1)
            } else if row < row_h {
                let j = (row - row_x) / sr_len + 1;
                col < ncols(j) || x_slack.is_some_and(|s| col == s + j - 1)
            } else if row < row_s {
                let j = (row - row_h) / nh + 1;
                col < ncols(j) || tau.is_some_and(|s| col == s + j - 1)
            } else {
                col == nuf + (row - row_s)
            }
        };
        let solver = QpSolver::new(nvar, m, |i, j| i < nuf && j < nuf, a_pattern);

        let mut u = vec![0.0; nuf];
        for blk in 0..nc {
            u[blk * NU..(blk + 1) * NU].copy_from_slice(initial_input.as_slice());
        }
        Self {
            np,
            nc,
            nuf,
            ng,
            nr,
            input_rows,
            state_rows,
            g_slack,
            x_slack,
            nvar,
            nh,
            tau,
            n_slack,
            row_g,
            row_x,
            row_h,
            row_s,
            u_trial: u.clone(),
            u,
            xs: vec![SVector::zeros(); np + 1],
            us: vec![SVector::zeros(); np],
            a: vec![SMatrix::zeros(); np],
            b: vec![SMatrix::zeros(); np],
            sens: vec![0.0; np * NX * nuf],
            grad: vec![0.0; nuf],
            hess: vec![0.0; nuf * nuf],
            bfgs: vec![0.0; nuf * nuf],
            lag_prev: vec![0.0; nuf],
            u_prev: vec![0.0; nuf],
            tmp: vec![0.0; NX.max(nr) * nuf],
            work: vec![0.0; 2 * nuf * nuf + nuf],
            g_val: vec![0.0; np * ng],
            g_jac: vec![0.0; np * ng * nuf],
            h_val: vec![0.0; np * nh],
            h_jac: vec![0.0; np * nh * nuf],
            hf: vec![0.0; nh],
            hx: vec![Fwd64::from(0.0); nh],
            hu: vec![Fwd64::from(0.0); nh],
            gx: vec![Fwd64::from(0.0); ng],
            gu: vec![Fwd64::from(0.0); ng],
            gf: vec![0.0; ng],
            rx: vec![Fwd64::from(0.0); nr],
            ru: vec![Fwd64::from(0.0); nr],
            rf: vec![0.0; nr],
            qp: DenseQp::new(nvar, m),
            solver,
            active: ActiveSet::new(nvar, m),
            start_x: vec![0.0; nvar],
            start_w: Vec::with_capacity(nvar),
            last_w: Vec::with_capacity(nvar),
            active_pause: 0,
            direct_g: None,
            direct_r: None,
            direct_h: None,
            direct_h2: None,
            pred: Prediction::new(np),
            shift_pending: false,
            xs_current: false,
            speculate: true,
            speculated: 0,
        }
    }

    pub fn qp_pattern_sizes(&self) -> (usize, usize) {
        self.solver.pattern_sizes()
    }

    pub fn prediction(&self) -> &Prediction<NX, NU> {
        &self.pred
    }

    pub fn first_input(&self) -> SVector<f64, NU> {
        SVector::from_column_slice(&self.u[..NU])
    }

    pub fn reset(&mut self, input: SVector<f64, NU>) {
        for blk in 0..self.nc {
            self.u[blk * NU..(blk + 1) * NU].copy_from_slice(input.as_slice());
        }
        self.pred.valid = false;
        self.shift_pending = false;
        self.last_w.clear();
    }

    #[inline]
    fn block(&self, stage_input: usize) -> usize {
        stage_input.min(self.nc - 1)
    }

    /// Writes the stage inputs of the plan (or of the trial) into `us` and
    /// `x0` into `xs[0]`, the start of a rollout (the rest of `xs` is then
    /// stale).
    fn set_stage_inputs(&mut self, x0: &SVector<f64, NX>, trial: bool) {
        self.xs_current = false;
        self.xs[0] = *x0;
        for i in 0..self.np {
            let off = self.block(i) * NU;
            let src = if trial { &self.u_trial } else { &self.u };
            self.us[i] = SVector::<f64, NU>::from_column_slice(&src[off..off + NU]);
        }
    }

    /// The linearisation along the stage inputs `us` from `xs[0]`: the
    /// few-inputs dual pass (which also rolls out `xs`) up to
    /// [`DIRECT_INPUTS`] free inputs, the general path on the rollout in `xs`
    /// otherwise. False when not finite.
    fn linearize_any<M: Model<NX, NU>, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        match self.nuf {
            1 => self.linearize_direct::<1, _, _, _>(p),
            2 => self.linearize_direct::<2, _, _, _>(p),
            3 => self.linearize_direct::<3, _, _, _>(p),
            4 => self.linearize_direct::<4, _, _, _>(p),
            5..=DIRECT_INPUTS => self.linearize_direct::<DIRECT_INPUTS, _, _, _>(p),
            _ => self.linearize(p),
        }
    }

    /// Simulates the plan `u` from `x0` into `xs`, `us`; false when not finite.
    fn rollout<M: Model<NX, NU>>(&mut self, model: &M, x0: &SVector<f64, NX>, trial: bool) -> bool {
        // A trial's states replace the plan's until the trial is accepted; a
        // rollout that fails leaves no plan's states either.
        self.xs_current = false;
        self.xs[0] = *x0;
        for i in 0..self.np {
            let off = self.block(i) * NU;
            let src = if trial { &self.u_trial } else { &self.u };
            let ui = SVector::<f64, NU>::from_column_slice(&src[off..off + NU]);
            self.us[i] = ui;
            self.xs[i + 1] = model.predict(&self.xs[i], &ui);
            if !self.xs[i + 1].iter().all(|v| v.is_finite()) {
                return false;
            }
        }
        self.xs_current = !trial;
        true
    }

    /// Objective and violations along the current rollout.
    fn merit<M, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> Merit {
        let Problem {
            cost,
            constraints,
            w,
            settings,
            state_bounds,
            t0,
            dt,
            ..
        } = *p;
        let gauss_newton = settings.hessian == HessianApproximation::GaussNewton;
        let mut objective = 0.0;
        let mut g_violation = 0.0;
        let mut x_violation = 0.0;
        let mut max_violation: f64 = 0.0;
        for j in 1..=self.np {
            let t = t0 + j as f64 * dt;
            let (x, u) = (&self.xs[j], &self.us[j - 1]);
            if gauss_newton {
                cost.residuals(j, t, x, u, w, &mut self.rf);
                objective += 0.5 * self.rf.iter().map(|r| r * r).sum::<f64>();
            } else {
                objective += cost.stage(j, t, x, u, w);
            }
            if j == self.np {
                objective += cost.terminal(t, x, w);
            }
            if self.nh > 0 {
                cost.max_terms(j, t, x, u, w, &mut self.hf);
                objective += self.hf.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
            if self.ng > 0 {
                constraints.evaluate(j, t, x, u, &mut self.gf);
                let v = self.gf.iter().fold(0.0f64, |m, &g| m.max(g));
                g_violation += v;
                max_violation = max_violation.max(v);
            }
            let mut v: f64 = 0.0;
            for r in &self.state_rows {
                let xi = x[r.component];
                v = v.max(if r.upper {
                    xi - state_bounds.upper()[r.component]
                } else {
                    state_bounds.lower()[r.component] - xi
                });
            }
            x_violation += v;
            max_violation = max_violation.max(v);
        }
        Merit {
            objective,
            g_violation,
            x_violation,
            max_violation,
        }
    }

    fn merit_value(m: &Merit, g_pen: f64, x_pen: f64) -> f64 {
        m.objective + g_pen * m.g_violation + x_pen * m.x_violation
    }

    pub fn solve<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        start: Instant,
    ) -> Report
    where
        M: Model<NX, NU>,
        C: Cost<NX, NU>,
        G: Constraint<NX, NU>,
    {
        let Problem {
            model,
            settings,
            input_bounds,
            state_bounds,
            ..
        } = *p;
        // Warm start: the last plan shifted by one sample, clamped.
        if self.shift_pending && self.nc > 1 {
            self.u.copy_within(NU.., 0);
        }
        self.shift_pending = true;
        for blk in 0..self.nc {
            for i in 0..NU {
                let k = blk * NU + i;
                self.u[k] = self.u[k].clamp(input_bounds.lower()[i], input_bounds.upper()[i]);
            }
        }

        let Penalties {
            g: mut g_pen,
            x: mut x_pen,
            g_hard,
            x_hard,
        } = Penalties::new(settings);
        let mut report = sqp::initial_report();

        // The few-inputs path rolls the plan out inside its first dual pass
        // (the real parts), so the start needs no separate rollout there.
        let direct = self.nuf <= DIRECT_INPUTS;
        let mut merit = Merit::NONE;
        if direct {
            self.set_stage_inputs(x0, false);
        } else {
            if self.rollout(model, x0, false) {
                merit = self.merit(p);
            }
            if !merit.objective.is_finite() {
                report.status = self.non_finite(p, x0);
                return self.finish(p, x0, report);
            }
        }

        let cap = sqp::iteration_cap(settings);
        let mut kkt = sqp::KktHistory::new();
        let mut linearized = false;
        let mut last_full = false;
        for iter in 0..cap {
            if sqp::out_of_time(settings, iter, start) {
                report.status = Status::MaxTime;
                break;
            }
            report.sqp_iterations += 1;
            // A full step taken through the dual pass left its linearisation.
            let ok = std::mem::take(&mut linearized) || self.linearize_any(p);
            if !ok {
                report.status = self.non_finite(p, x0);
                break;
            }
            if iter == 0 && direct {
                // The first pass left the plan's rollout in `xs`.
                self.xs_current = true;
                merit = self.merit(p);
                if !merit.objective.is_finite() {
                    report.status = self.non_finite(p, x0);
                    break;
                }
            }
            // The QP's rows first: the BFGS update needs the new constraint
            // Jacobian with the old multipliers.
            self.build_qp(input_bounds, state_bounds, g_pen, x_pen);
            self.hessian_model(settings, iter);
            self.fill_qp_hessian();
            if self.solve_by_active_set() {
                // The active-set method reached the QP's KKT point: the
                // interior-point solve is not needed.
            } else if let Err(why) = self.solver.solve(&self.qp) {
                report.status = Status::QpFailed(why);
                break;
            } else {
                report.qp_iterations += self.solver.iterations as usize;
            }
            report.kkt_residual = self.kkt_residual(g_hard, x_hard);
            kkt.record(report.kkt_residual);
            if settings.hessian == HessianApproximation::DampedBfgs {
                self.store_lagrangian_gradient();
            }
            // Exact penalties for hard constraints: above the multipliers' sums.
            if g_hard && self.ng > 0 {
                g_pen = g_pen.max(1.1 * self.stage_multiplier_sum(self.row_g, self.ng) + 1e-6);
            }
            if x_hard && !self.state_rows.is_empty() {
                x_pen = x_pen
                    .max(1.1 * self.stage_multiplier_sum(self.row_x, self.state_rows.len()) + 1e-6);
            }

            // Directional derivative of the L1 merit along the QP step.
            // The violation terms use the linearised constraints at the step
            // (not the QP's slack variables, which an interior-point method
            // leaves slightly positive and would spoil the slope near a
            // solution).
            let slope = self
                .grad
                .iter()
                .zip(&self.solver.x)
                .map(|(g, d)| g * d)
                .sum::<f64>()
                + self.linearised_max_change()
                + g_pen * (self.linearised_violation(self.row_g, self.ng) - merit.g_violation)
                + x_pen
                    * (self.linearised_violation(self.row_x, self.state_rows.len())
                        - merit.x_violation);
            let phi0 = Self::merit_value(&merit, g_pen, x_pen);

            let mut alpha = 1.0;
            let mut accepted = None;
            while alpha >= settings.min_step {
                for k in 0..self.nuf {
                    let lo = input_bounds.lower()[k % NU];
                    let hi = input_bounds.upper()[k % NU];
                    self.u_trial[k] = (self.u[k] + alpha * self.solver.x[k]).clamp(lo, hi);
                }
                let mut next = 0.5 * alpha;
                // The full step of an iteration that has a successor is tried
                // through the few-inputs dual pass when the last full step was
                // accepted (then most are: on the arm's paper loop, 626 of
                // the 656 so tried): its real parts are the trial's rollout,
                // and when the step is accepted its derivatives are the next
                // iteration's linearisation, so that iteration needs no pass
                // of its own. A refused trial costs a dual pass instead of a
                // rollout (about four times as much), which is why the first
                // iteration, whose full steps are refused more often, does not
                // speculate.
                let speculate =
                    self.speculate && direct && alpha == 1.0 && iter + 1 < cap && last_full;
                let rolled = if speculate {
                    self.set_stage_inputs(x0, true);
                    self.linearize_any(p)
                } else {
                    self.rollout(model, x0, true)
                };
                if rolled {
                    let m = self.merit(p);
                    let phi = Self::merit_value(&m, g_pen, x_pen);
                    if sqp::accepts(settings, phi, phi0, alpha, slope) {
                        accepted = Some((m, phi));
                        linearized = speculate;
                        self.speculated += usize::from(speculate);
                        break;
                    }
                    next = sqp::next_step(settings, alpha, phi0, phi, slope);
                }
                alpha = next;
            }
            let Some((m, phi)) = accepted else {
                // A step that promises next to nothing may fail the line search
                // on rounding alone.
                let negligible = sqp::decrease_negligible(settings, phi0, -slope);
                sqp::end_without_step(&mut report, settings, negligible);
                break;
            };
            if settings.hessian == HessianApproximation::DampedBfgs {
                self.u_prev.copy_from_slice(&self.u);
            }
            last_full = alpha == 1.0;
            std::mem::swap(&mut self.u, &mut self.u_trial);
            // The accepted trial's rollout is the plan's now.
            self.xs_current = true;
            merit = m;
            let negligible = sqp::full_step_negligible(settings, alpha, phi0, phi);
            if sqp::after_step(&mut report, settings, negligible) {
                break;
            }
        }
        sqp::mark_stall(&mut report, &kkt);
        self.finish(p, x0, report)
    }

    /// The status naming where the plan's prediction went non-finite.
    fn non_finite<M: Model<NX, NU>, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> Status {
        let plan = |i: usize| {
            let off = self.block(i) * NU;
            SVector::<f64, NU>::from_column_slice(&self.u[off..off + NU])
        };
        Status::NonFiniteModel(crate::diagnose::locate(p, x0, plan, None))
    }

    /// Rolls out the returned plan for the prediction and the report.
    fn finish<M: Model<NX, NU>, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        mut report: Report,
    ) -> Report {
        // The states of the plan are at hand unless a rejected trial
        // overwrote them or no rollout of the plan succeeded.
        let finite = self.xs_current || self.rollout(p.model, x0, false);
        let m = self.merit(p);
        report.objective = if finite { m.objective } else { f64::NAN };
        report.constraint_violation = m.max_violation;
        if finite {
            self.pred.states.copy_from_slice(&self.xs[1..]);
        } else {
            // No prediction: the rollout stopped where it went non-finite.
            self.pred.states.fill(SVector::repeat(f64::NAN));
        }
        // From the plan itself: a rollout that stopped early left later
        // stage inputs of an earlier trial.
        for i in 0..self.np {
            let off = self.block(i) * NU;
            self.pred.inputs[i] = SVector::<f64, NU>::from_column_slice(&self.u[off..off + NU]);
        }
        self.pred.valid = finite;
        report
    }

    /// Jacobians of the dynamics along the rollout, the sensitivities, and
    /// the condensed gradient, Hessian and constraint rows.
    fn linearize<M: Model<NX, NU>, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        let Problem {
            model,
            cost,
            constraints,
            w,
            settings,
            t0,
            dt,
            ..
        } = *p;
        let (np, nuf) = (self.np, self.nuf);
        for i in 0..np {
            let lin = model.linearize(&self.xs[i], &self.us[i]);
            if !(lin.a.iter().chain(lin.b.iter()).all(|v| v.is_finite())) {
                return false;
            }
            self.a[i] = lin.a;
            self.b[i] = lin.b;
        }
        // S_1 = B_0 E_0, S_{j+1} = A_j S_j + B_j E_j.
        let stride = NX * nuf;
        self.sens.fill(0.0);
        for j in 1..=np {
            let i = j - 1;
            let off = self.block(i) * NU;
            let (before, cur) = self.sens.split_at_mut(i * stride);
            let cur = &mut cur[..stride];
            if i > 0 {
                let prev = &before[(i - 1) * stride..];
                let ncol = i.min(self.nc) * NU;
                let a = &self.a[i];
                for c in 0..ncol {
                    for r in 0..NX {
                        let mut s = 0.0;
                        for k in 0..NX {
                            s += a[(r, k)] * prev[c * NX + k];
                        }
                        cur[c * NX + r] = s;
                    }
                }
            }
            let b = &self.b[i];
            for l in 0..NU {
                for r in 0..NX {
                    cur[(off + l) * NX + r] += b[(r, l)];
                }
            }
        }

        self.grad.fill(0.0);
        self.hess.fill(0.0);
        let gauss_newton = settings.hessian == HessianApproximation::GaussNewton;
        for j in 1..=np {
            let t = t0 + j as f64 * dt;
            let x = self.xs[j];
            let u = self.us[j - 1];
            let off = self.block(j - 1) * NU;
            let ncol = j.min(self.nc) * NU;
            if gauss_newton {
                self.condense_residuals(cost, w, j, t, &x, &u, off, ncol);
                if j == np {
                    let (_, gx, hxx) = terminal_second_order(cost, t, &x, w);
                    self.condense_stage(j, off, ncol, &gx, &hxx, None);
                }
            } else {
                let (_, mut gx, mut hxx) = stage_second_order_x(cost, j, t, &x, &u, w);
                if j == np {
                    let (_, tgx, thxx) = terminal_second_order(cost, t, &x, w);
                    gx += tgx;
                    hxx += thxx;
                }
                let uterms = stage_input_terms(cost, j, t, &x, &u, w);
                self.condense_stage(j, off, ncol, &gx, &hxx, uterms.as_ref());
            }
        }
        if !self.grad.iter().chain(&self.hess).all(|v| v.is_finite()) {
            return false;
        }

        // Constraint rows: G_j = Gx_j S_j + Gu_j E_{j-1}.
        if self.ng > 0 {
            let ng = self.ng;
            for j in 1..=np {
                let t = t0 + j as f64 * dt;
                let xd = fwd::seed_at::<NX, NX>(&self.xs[j], 0);
                let ud = self.us[j - 1].map(Fwd64::<NX>::from);
                constraints.evaluate(j, t, &xd, &ud, &mut self.gx);
                let xf = self.xs[j].map(Fwd64::<NU>::from);
                let uf = fwd::seed_at::<NU, NU>(&self.us[j - 1], 0);
                constraints.evaluate(j, t, &xf, &uf, &mut self.gu);
                let off = self.block(j - 1) * NU;
                let ncol = j.min(self.nc) * NU;
                let s = &self.sens[(j - 1) * stride..j * stride];
                for r in 0..ng {
                    let row = (j - 1) * ng + r;
                    self.g_val[row] = self.gx[r].re;
                    let jac = &mut self.g_jac[row * nuf..(row + 1) * nuf];
                    jac.fill(0.0);
                    let e = &self.gx[r].eps.0;
                    for c in 0..ncol {
                        let mut v = 0.0;
                        for k in 0..NX {
                            v += e[k] * s[c * NX + k];
                        }
                        jac[c] = v;
                    }
                    let e = &self.gu[r].eps.0;
                    for l in 0..NU {
                        jac[off + l] += e[l];
                    }
                }
            }
            if !self.g_val.iter().chain(&self.g_jac).all(|v| v.is_finite()) {
                return false;
            }
        }
        // The max part's rows (first order only on this path: its curvature
        // is left to the regularisation).
        if self.nh > 0 {
            let nh = self.nh;
            for j in 1..=np {
                let t = t0 + j as f64 * dt;
                let xd = fwd::seed_at::<NX, NX>(&self.xs[j], 0);
                let ud = self.us[j - 1].map(Fwd64::<NX>::from);
                cost.max_terms(j, t, &xd, &ud, w, &mut self.hx);
                let xf = self.xs[j].map(Fwd64::<NU>::from);
                let uf = fwd::seed_at::<NU, NU>(&self.us[j - 1], 0);
                cost.max_terms(j, t, &xf, &uf, w, &mut self.hu);
                let off = self.block(j - 1) * NU;
                let ncol = j.min(self.nc) * NU;
                let s = &self.sens[(j - 1) * stride..j * stride];
                for k in 0..nh {
                    let row = (j - 1) * nh + k;
                    self.h_val[row] = self.hx[k].re;
                    let jac = &mut self.h_jac[row * nuf..(row + 1) * nuf];
                    jac.fill(0.0);
                    let e = &self.hx[k].eps.0;
                    for c in 0..ncol {
                        jac[c] = (0..NX).map(|i| e[i] * s[c * NX + i]).sum();
                    }
                    let e = &self.hu[k].eps.0;
                    for l in 0..NU {
                        jac[off + l] += e[l];
                    }
                }
            }
            if !self.h_val.iter().chain(&self.h_jac).all(|v| v.is_finite()) {
                return false;
            }
        }
        true
    }

    /// The same quantities as [`Self::linearize`] for few free inputs
    /// (`nuf <= N`): dual numbers seeded over the `N >= Nc * nu` input
    /// directions are carried through the whole horizon, so the states'
    /// derivative parts are the sensitivities `S_j` themselves (no Jacobians
    /// of `NX + NU` directions per stage, no matrix products), and the cost is
    /// evaluated on second-order duals over the same `N` directions, seeded
    /// from `S_j`, which yields `S_j' H S_j` and `S_j' g` at once.
    fn linearize_direct<
        const N: usize,
        M: Model<NX, NU>,
        C: Cost<NX, NU>,
        G: Constraint<NX, NU>,
    >(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        debug_assert!(self.nuf <= N);
        self.grad.fill(0.0);
        self.hess.fill(0.0);
        let gauss_newton = p.settings.hessian == HessianApproximation::GaussNewton;
        let zero = Fwd64::<N>::from(0.0);
        let mut gbuf = take_buffer(&mut self.direct_g, self.ng, zero);
        let mut rbuf = take_buffer(&mut self.direct_r, self.nr, zero);
        let mut hbuf = take_buffer(&mut self.direct_h, self.nh, zero);
        let mut h2buf = take_buffer(&mut self.direct_h2, self.nh, Dual2SVec64::<N>::from(0.0));
        let ok = self.direct_pass::<N, M, C, G>(
            p,
            gauss_newton,
            &mut DirectBuffers {
                g: &mut gbuf,
                r: &mut rbuf,
                h: &mut hbuf,
                h2: &mut h2buf,
            },
        );
        put_buffer(&mut self.direct_g, gbuf);
        put_buffer(&mut self.direct_r, rbuf);
        put_buffer(&mut self.direct_h, hbuf);
        put_buffer(&mut self.direct_h2, h2buf);
        ok
    }

    fn direct_pass<const N: usize, M: Model<NX, NU>, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        gauss_newton: bool,
        bufs: &mut DirectBuffers<'_, N>,
    ) -> bool {
        let Problem {
            model,
            cost,
            constraints,
            w,
            t0,
            dt,
            ..
        } = *p;
        let DirectBuffers {
            g: gbuf,
            r: rbuf,
            h: hbuf,
            h2: h2buf,
        } = bufs;
        let (np, nuf) = (self.np, self.nuf);
        let stride = NX * nuf;
        let mut x: SVector<Fwd64<N>, NX> = self.xs[0].map(Fwd64::<N>::from);
        for j in 1..=np {
            let off = self.block(j - 1) * NU;
            let u: SVector<Fwd64<N>, NU> =
                SVector::from_fn(|l, _| Fwd64::<N>::seeded(self.us[j - 1][l], off + l));
            x = model.predict(&x, &u);
            let s = &mut self.sens[(j - 1) * stride..j * stride];
            for (k, xk) in x.iter().enumerate() {
                if !xk.re.is_finite() {
                    return false;
                }
                // The real parts are the rollout (the same operations).
                self.xs[j][k] = xk.re;
                for c in 0..nuf {
                    s[c * NX + k] = xk.eps.0[c];
                }
            }
            // Keep the rollout's values: they are the same numbers.
            let t = t0 + j as f64 * dt;
            let last = j == np;
            if gauss_newton {
                cost.residuals(j, t, &x, &u, w, rbuf);
                for r in rbuf.iter() {
                    let (re, e) = (r.re, r.eps.0);
                    for c in 0..nuf {
                        self.grad[c] += e[c] * re;
                        for c2 in 0..nuf {
                            self.hess[c2 * nuf + c] += e[c] * e[c2];
                        }
                    }
                }
                if last {
                    let v = cost.terminal(t, &to_second_order(&x), w);
                    self.add_second_order(&v);
                }
            } else {
                let x2 = to_second_order(&x);
                let u2 = to_second_order(&u);
                let mut v = cost.stage(j, t, &x2, &u2, w);
                if last {
                    v += cost.terminal(t, &x2, w);
                }
                self.add_second_order(&v);
            }
            if self.ng > 0 {
                let ng = self.ng;
                constraints.evaluate(j, t, &x, &u, gbuf);
                for r in 0..ng {
                    let row = (j - 1) * ng + r;
                    self.g_val[row] = gbuf[r].re;
                    self.g_jac[row * nuf..(row + 1) * nuf]
                        .copy_from_slice(&gbuf[r].eps.0.as_slice()[..nuf]);
                }
            }
            if self.nh > 0 {
                let nh = self.nh;
                cost.max_terms(j, t, &x, &u, w, hbuf);
                let mut top = 0;
                for k in 0..nh {
                    let row = (j - 1) * nh + k;
                    self.h_val[row] = hbuf[k].re;
                    if hbuf[k].re > hbuf[top].re {
                        top = k;
                    }
                    self.h_jac[row * nuf..(row + 1) * nuf]
                        .copy_from_slice(&hbuf[k].eps.0.as_slice()[..nuf]);
                }
                // The curvature of the largest term (its gradient enters
                // through the epigraph rows, not the objective).
                let (x2, u2) = (to_second_order(&x), to_second_order(&u));
                let top_term = match cost.max_term(j, t, &x2, &u2, w, top) {
                    Some(v) => v,
                    None => {
                        cost.max_terms(j, t, &x2, &u2, w, h2buf);
                        h2buf[top]
                    }
                };
                if let Some(h) = &top_term.v2.0 {
                    for c2 in 0..nuf {
                        for c1 in 0..nuf {
                            self.hess[c2 * nuf + c1] += h[(c1, c2)];
                        }
                    }
                }
            }
        }
        self.grad
            .iter()
            .chain(&self.hess)
            .chain(&self.g_val)
            .chain(&self.g_jac)
            .chain(&self.h_val)
            .chain(&self.h_jac)
            .all(|v| v.is_finite())
    }

    fn add_second_order<const N: usize>(&mut self, v: &Dual2SVec64<N>) {
        let nuf = self.nuf;
        if let Some(g) = &v.v1.0 {
            for c in 0..nuf {
                self.grad[c] += g[c];
            }
        }
        if let Some(h) = &v.v2.0 {
            for c2 in 0..nuf {
                for c1 in 0..nuf {
                    self.hess[c2 * nuf + c1] += h[(c1, c2)];
                }
            }
        }
    }

    /// Adds one stage's gradient and Hessian, in `(x, u)`, condensed through
    /// `S_j` and the input block at `off`.
    fn condense_stage(
        &mut self,
        j: usize,
        off: usize,
        ncol: usize,
        gx: &SVector<f64, NX>,
        hxx: &SMatrix<f64, NX, NX>,
        uterms: Option<&InputTerms<NX, NU>>,
    ) {
        let nuf = self.nuf;
        let stride = NX * nuf;
        let s = &self.sens[(j - 1) * stride..j * stride];
        for c in 0..ncol {
            let mut v = 0.0;
            for k in 0..NX {
                v += gx[k] * s[c * NX + k];
            }
            self.grad[c] += v;
        }
        // T = Hxx S, then S' T.
        for c in 0..ncol {
            for r in 0..NX {
                let mut v = 0.0;
                for k in 0..NX {
                    v += hxx[(r, k)] * s[c * NX + k];
                }
                self.tmp[c * NX + r] = v;
            }
        }
        for c2 in 0..ncol {
            for c1 in 0..=c2 {
                let mut v = 0.0;
                for k in 0..NX {
                    v += s[c1 * NX + k] * self.tmp[c2 * NX + k];
                }
                self.hess[c2 * nuf + c1] += v;
                if c1 != c2 {
                    self.hess[c1 * nuf + c2] += v;
                }
            }
        }
        if let Some(ut) = uterms {
            for l in 0..NU {
                self.grad[off + l] += ut.gu[l];
            }
            for c in 0..ncol {
                for l in 0..NU {
                    let mut v = 0.0;
                    for k in 0..NX {
                        v += s[c * NX + k] * ut.hxu[(k, l)];
                    }
                    self.hess[(off + l) * nuf + c] += v;
                    self.hess[c * nuf + off + l] += v;
                }
            }
            for l1 in 0..NU {
                for l2 in 0..NU {
                    self.hess[(off + l2) * nuf + off + l1] += ut.huu[(l1, l2)];
                }
            }
        }
    }

    /// Gauss-Newton: `J_r = Rx S_j + Ru E`, gradient `J_r' r`, Hessian `J_r' J_r`.
    #[allow(clippy::too_many_arguments)]
    fn condense_residuals<C: Cost<NX, NU>>(
        &mut self,
        cost: &C,
        w: &C::Weights,
        j: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        off: usize,
        ncol: usize,
    ) {
        let (nr, nuf) = (self.nr, self.nuf);
        let stride = NX * nuf;
        cost.residuals(
            j,
            t,
            &fwd::seed_at::<NX, NX>(x, 0),
            &u.map(Fwd64::<NX>::from),
            w,
            &mut self.rx,
        );
        cost.residuals(
            j,
            t,
            &x.map(Fwd64::<NU>::from),
            &fwd::seed_at::<NU, NU>(u, 0),
            w,
            &mut self.ru,
        );
        let s = &self.sens[(j - 1) * stride..j * stride];
        // tmp: J_r, nr x nuf column-major.
        for c in 0..ncol {
            for r in 0..nr {
                let e = &self.rx[r].eps.0;
                let mut v = 0.0;
                for k in 0..NX {
                    v += e[k] * s[c * NX + k];
                }
                self.tmp[c * nr + r] = v;
            }
        }
        for r in 0..nr {
            let e = &self.ru[r].eps.0;
            for l in 0..NU {
                self.tmp[(off + l) * nr + r] += e[l];
            }
        }
        let ncol = ncol.max(off + NU);
        for c in 0..ncol {
            let mut v = 0.0;
            for r in 0..nr {
                v += self.tmp[c * nr + r] * self.rx[r].re;
            }
            self.grad[c] += v;
        }
        for c2 in 0..ncol {
            for c1 in 0..ncol {
                let mut v = 0.0;
                for r in 0..nr {
                    v += self.tmp[c1 * nr + r] * self.tmp[c2 * nr + r];
                }
                self.hess[c2 * nuf + c1] += v;
            }
        }
    }

    /// Makes the condensed Hessian positive definite (or updates BFGS).
    fn hessian_model(&mut self, settings: &Settings, iter: usize) {
        let n = self.nuf;
        match settings.hessian {
            HessianApproximation::DampedBfgs if iter > 0 => {
                self.bfgs_update();
                self.hess.copy_from_slice(&self.bfgs);
            }
            _ => {}
        }
        clip_eigenvalues(&mut self.hess, n, settings.regularization, &mut self.work);
        if settings.hessian == HessianApproximation::DampedBfgs {
            self.bfgs.copy_from_slice(&self.hess);
        }
    }

    /// The gradient of the Lagrangian at the current point with the QP's
    /// multipliers (for the next BFGS update).
    fn store_lagrangian_gradient(&mut self) {
        let nuf = self.nuf;
        let m = self.qp.m;
        for c in 0..nuf {
            let mut v = self.grad[c];
            for row in 0..m {
                v += self.qp.a[c * m + row] * self.solver.z[row];
            }
            self.lag_prev[c] = v;
        }
    }

    /// Powell-damped BFGS update of `bfgs` with `s = u - u_prev` and
    /// `y = grad L(u) - grad L(u_prev)`, both with the last QP's multipliers
    /// (`qp.a` already holds the new point's constraint Jacobian; the old
    /// point's Lagrangian gradient was stored after the last QP).
    fn bfgs_update(&mut self) {
        let n = self.nuf;
        let m = self.qp.m;
        let (y, rest) = self.work.split_at_mut(n);
        let (sv, rest) = rest.split_at_mut(n);
        let bs = &mut rest[..n];
        for c in 0..n {
            let mut v = self.grad[c];
            for row in 0..m {
                v += self.qp.a[c * m + row] * self.solver.z[row];
            }
            y[c] = v - self.lag_prev[c];
            sv[c] = self.u[c] - self.u_prev[c];
        }
        let b = &mut self.bfgs;
        for r in 0..n {
            bs[r] = (0..n).map(|c| b[c * n + r] * sv[c]).sum();
        }
        let sbs: f64 = (0..n).map(|k| sv[k] * bs[k]).sum();
        let sy: f64 = (0..n).map(|k| sv[k] * y[k]).sum();
        if sbs.is_nan() || sbs <= 1e-300 {
            return;
        }
        let theta = if sy >= 0.2 * sbs {
            1.0
        } else {
            0.8 * sbs / (sbs - sy)
        };
        for k in 0..n {
            y[k] = theta * y[k] + (1.0 - theta) * bs[k];
        }
        let sr: f64 = (0..n).map(|k| sv[k] * y[k]).sum();
        if sr.is_nan() || sr <= 1e-300 {
            return;
        }
        for c in 0..n {
            for r in 0..n {
                b[c * n + r] += -bs[r] * bs[c] / sbs + y[r] * y[c] / sr;
            }
        }
    }

    /// Copies the (positive definite) Hessian model into the QP.
    fn fill_qp_hessian(&mut self) {
        let (nuf, n) = (self.nuf, self.nvar);
        for c in 0..nuf {
            self.qp.h[c * n..c * n + nuf].copy_from_slice(&self.hess[c * nuf..(c + 1) * nuf]);
        }
    }

    fn build_qp(
        &mut self,
        input_bounds: &Bounds<NU>,
        state_bounds: &Bounds<NX>,
        g_pen: f64,
        x_pen: f64,
    ) {
        let (nuf, np, ng) = (self.nuf, self.np, self.ng);
        let qp = &mut self.qp;
        qp.q[..nuf].copy_from_slice(&self.grad);
        // Slack variables enter scaled by their penalty (the QP's variable is
        // `penalty * s`, priced 1), so that a large penalty does not dominate
        // the QP's data and with it the interior point's relative accuracy.
        if let Some(s0) = self.g_slack {
            qp.q[s0..s0 + np].fill(1.0);
        }
        if let Some(s0) = self.x_slack {
            qp.q[s0..s0 + np].fill(1.0);
        }
        qp.a.fill(0.0);
        for (row, &(col, upper)) in self.input_rows.iter().enumerate() {
            let i = col % NU;
            if upper {
                *qp.a_mut(row, col) = 1.0;
                qp.b[row] = input_bounds.upper()[i] - self.u[col];
            } else {
                *qp.a_mut(row, col) = -1.0;
                qp.b[row] = self.u[col] - input_bounds.lower()[i];
            }
        }
        for j in 1..=np {
            for r in 0..ng {
                let row = self.row_g + (j - 1) * ng + r;
                let src = (j - 1) * ng + r;
                for c in 0..nuf {
                    *qp.a_mut(row, c) = self.g_jac[src * nuf + c];
                }
                if let Some(s0) = self.g_slack {
                    *qp.a_mut(row, s0 + j - 1) = -1.0 / g_pen;
                }
                qp.b[row] = -self.g_val[src];
            }
        }
        let nsr = self.state_rows.len();
        let stride = NX * nuf;
        for j in 1..=np {
            let s = &self.sens[(j - 1) * stride..j * stride];
            for (k, br) in self.state_rows.iter().enumerate() {
                let row = self.row_x + (j - 1) * nsr + k;
                let i = br.component;
                let sign = if br.upper { 1.0 } else { -1.0 };
                for c in 0..nuf {
                    *qp.a_mut(row, c) = sign * s[c * NX + i];
                }
                if let Some(s0) = self.x_slack {
                    *qp.a_mut(row, s0 + j - 1) = -1.0 / x_pen;
                }
                qp.b[row] = if br.upper {
                    state_bounds.upper()[i] - self.xs[j][i]
                } else {
                    self.xs[j][i] - state_bounds.lower()[i]
                };
            }
        }
        if let Some(t0) = self.tau {
            let nh = self.nh;
            qp.q[t0..t0 + np].fill(1.0);
            for j in 1..=np {
                for k in 0..nh {
                    let row = self.row_h + (j - 1) * nh + k;
                    let src = (j - 1) * nh + k;
                    for c in 0..nuf {
                        *qp.a_mut(row, c) = self.h_jac[src * nuf + c];
                    }
                    *qp.a_mut(row, t0 + j - 1) = -1.0;
                    qp.b[row] = -self.h_val[src];
                }
            }
        }
        for k in 0..self.n_slack {
            let row = self.row_s + k;
            *qp.a_mut(row, nuf + k) = -1.0;
            qp.b[row] = 0.0;
        }
    }

    /// Stationarity, complementarity and hard-constraint violation at the
    /// current point with the QP's multipliers.
    fn kkt_residual(&self, g_hard: bool, x_hard: bool) -> f64 {
        let (nuf, m) = (self.nuf, self.qp.m);
        let z = &self.solver.z;
        let mut res: f64 = 0.0;
        for c in 0..nuf {
            let mut v = self.grad[c];
            for row in 0..m {
                v += self.qp.a[c * m + row] * z[row];
            }
            res = res.max(v.abs());
        }
        // Row slack at (d = 0, s = current violation): b - A (0, s).
        for j in 0..self.np {
            let top = self.stage_max(j);
            for k in 0..self.nh {
                let row = self.row_h + j * self.nh + k;
                // At d = 0 the epigraph variable sits on the largest term.
                res = res.max(z[row] * (self.qp.b[row] + top).max(0.0));
            }
        }
        for row in 0..self.row_h {
            let hard_row =
                row < self.row_g || (row < self.row_x && g_hard) || (row >= self.row_x && x_hard);
            let mut slack = self.qp.b[row];
            if !hard_row {
                // The slack absorbs the violation: the row holds with equality.
                slack = slack.max(0.0);
            }
            res = res.max(z[row] * slack.max(0.0));
            if hard_row {
                res = res.max((-slack).max(0.0));
            }
        }
        res
    }

    /// Solves the QP by the active-set method from the linearisation point
    /// (`d = 0`, each epigraph variable on its stage's largest term, each
    /// slack at its stage's largest violation), with the rows that pin those
    /// variables as the working set; on success the solution and
    /// multipliers are in `self.solver`. False (Clarabel's turn) when the
    /// start is infeasible (a hard row violated) or the method cannot finish.
    fn solve_by_active_set(&mut self) -> bool {
        // Each of its iterations is a dense solve of order up to 2 * nvar and
        // adds or drops one row: cheap for the small QPs it is for, not for
        // long horizons whose steps reach many input bounds (measured on the
        // arm at Np = Nc = 10, 60 variables: 2.5x slower than Clarabel, ~40
        // iterations a QP; on the cart-pole at Np = 50 it was 4.6x faster,
        // so the limit is a compromise).
        if self.nvar > ACTIVE_SET_MAX_VARIABLES {
            return false;
        }
        if self.active_pause > 0 {
            // It failed recently on this problem: Clarabel's turn for a while.
            self.active_pause -= 1;
            return false;
        }
        if !self.qp.is_finite() {
            return false;
        }
        let (nuf, np, nh) = (self.nuf, self.np, self.nh);
        self.start_x.fill(0.0);
        self.start_w.clear();
        // Each soft group's slack at its stage's largest violation (the QP's
        // slack is penalty-scaled: its column holds -1/penalty).
        let groups = [
            (self.g_slack, self.row_g, self.ng),
            (self.x_slack, self.row_x, self.state_rows.len()),
        ];
        for (slack, first_row, rows) in groups {
            let Some(s0) = slack else { continue };
            for j in 0..np {
                let stage_rows = first_row + j * rows..first_row + (j + 1) * rows;
                let coef = self.qp.a[(s0 + j) * self.qp.m + first_row + j * rows];
                let (worst_row, worst) = stage_rows
                    .map(|r| (r, -self.qp.b[r]))
                    .fold((usize::MAX, 0.0), |b, c| if c.1 > b.1 { c } else { b });
                if worst_row == usize::MAX {
                    // No violation: the slack sits on its lower bound.
                    self.start_w.push(self.row_s + (s0 + j - nuf));
                } else {
                    // a d + coef s <= b at d = 0 with coef = -1/penalty.
                    self.start_x[s0 + j] = worst / -coef;
                    self.start_w.push(worst_row);
                }
            }
        }
        if let Some(t0) = self.tau {
            for j in 0..np {
                let top = self.stage_top(j);
                self.start_x[t0 + j] = self.h_val[j * nh + top];
                self.start_w.push(self.row_h + j * nh + top);
            }
        }
        let cap = 3 * self.nvar + 10;
        let pinned = self.start_w.len();
        // Warm start: the rows of the last solution that are active here too
        // (an input left on its bound, a state row on its limit).
        let m = self.qp.m;
        for &r in &self.last_w {
            if self.start_w.len() == self.nvar || self.start_w.contains(&r) {
                continue;
            }
            let ax: f64 = (0..self.nvar)
                .map(|c| self.qp.a[c * m + r] * self.start_x[c])
                .sum();
            if (self.qp.b[r] - ax).abs() <= 1e-12 * (1.0 + self.qp.b[r].abs()) {
                self.start_w.push(r);
            }
        }
        let mut solved = self
            .active
            .solve(&self.qp, &self.start_x, &self.start_w, cap);
        if !solved && self.start_w.len() > pinned {
            // The warm rows may be dependent: once more without them.
            self.start_w.truncate(pinned);
            solved = self
                .active
                .solve(&self.qp, &self.start_x, &self.start_w, cap);
        }
        self.last_w.clear();
        if !solved {
            if self.nvar > ACTIVE_SET_NO_PAUSE_VARIABLES {
                self.active_pause = ACTIVE_SET_PAUSE;
            }
            return false;
        }
        self.last_w.extend_from_slice(self.active.working_set());
        self.solver.x.copy_from_slice(&self.active.x);
        self.solver.z.copy_from_slice(&self.active.z);
        true
    }

    /// The index of stage `j + 1`'s largest term at the linearisation point.
    fn stage_top(&self, j: usize) -> usize {
        let terms = &self.h_val[j * self.nh..(j + 1) * self.nh];
        let mut top = 0;
        for (k, v) in terms.iter().enumerate() {
            if *v > terms[top] {
                top = k;
            }
        }
        top
    }

    /// The largest term of stage `j + 1`'s max part at the linearisation point.
    fn stage_max(&self, j: usize) -> f64 {
        self.h_val[j * self.nh..(j + 1) * self.nh]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The change of the max part predicted by its linearisation along the
    /// QP's step: `sum_j max_k (h_jk + G_jk d) - max_k h_jk`.
    fn linearised_max_change(&self) -> f64 {
        let (nuf, nh) = (self.nuf, self.nh);
        let d = &self.solver.x;
        let mut total = 0.0;
        for j in 0..self.np {
            let mut top = f64::NEG_INFINITY;
            for k in 0..nh {
                let src = j * nh + k;
                let mut v = self.h_val[src];
                for c in 0..nuf {
                    v += self.h_jac[src * nuf + c] * d[c];
                }
                top = top.max(v);
            }
            if nh > 0 {
                total += top - self.stage_max(j);
            }
        }
        total
    }

    /// The sum over stages of the largest violation, at the QP's step, of a
    /// group's linearised rows (input increments only, no slack).
    fn linearised_violation(&self, first_row: usize, rows_per_stage: usize) -> f64 {
        let (nuf, m) = (self.nuf, self.qp.m);
        let d = &self.solver.x;
        let mut total = 0.0;
        for j in 0..self.np {
            let mut worst: f64 = 0.0;
            for row in first_row + j * rows_per_stage..first_row + (j + 1) * rows_per_stage {
                let mut v = -self.qp.b[row];
                for c in 0..nuf {
                    v += self.qp.a[c * m + row] * d[c];
                }
                worst = worst.max(v);
            }
            total += worst;
        }
        total
    }

    /// The largest per-stage sum of multipliers of a row group.
    fn stage_multiplier_sum(&self, first_row: usize, rows_per_stage: usize) -> f64 {
        let z = &self.solver.z;
        (0..self.np)
            .map(|j| {
                z[first_row + j * rows_per_stage..first_row + (j + 1) * rows_per_stage]
                    .iter()
                    .sum::<f64>()
            })
            .fold(0.0, f64::max)
    }
}

/// The largest condensed QP the active-set method is tried on.
const ACTIVE_SET_MAX_VARIABLES: usize = 64;

/// After a failure of the active-set method on a QP of more than
/// [`ACTIVE_SET_NO_PAUSE_VARIABLES`] variables (usually its iteration cap on
/// a step that reaches many bounds), the next QPs go to Clarabel directly:
/// such QPs come in runs, and each failure costs a full set of iterations.
const ACTIVE_SET_PAUSE: usize = 16;

/// Up to this size a failure costs less than an interior-point solve, and
/// the next QP is the active-set method's again (measured on the paper's arm,
/// 14 variables: pausing raised the two-iteration setting's p95 from 0.3 to
/// 0.9 ms).
const ACTIVE_SET_NO_PAUSE_VARIABLES: usize = 32;

/// The input-dependent part of a stage's second-order model.
pub(crate) struct InputTerms<const NX: usize, const NU: usize> {
    pub gu: SVector<f64, NU>,
    pub huu: SMatrix<f64, NU, NU>,
    pub hxu: SMatrix<f64, NX, NU>,
}

/// Value, gradient and Hessian of stage `j` in `x` (second-order duals).
pub(crate) fn stage_second_order_x<C: Cost<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    j: usize,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    w: &C::Weights,
) -> (f64, SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    let xd = SVector::<Dual2SVec64<NX>, NX>::from_fn(|i, _| {
        Dual2SVec64::<NX>::from_re(x[i]).derivative(i)
    });
    let ud = u.map(Dual2SVec64::<NX>::from_re);
    let v = cost.stage(j, t, &xd, &ud, w);
    dual2_parts(&v)
}

pub(crate) fn terminal_second_order<C: Cost<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    t: f64,
    x: &SVector<f64, NX>,
    w: &C::Weights,
) -> (f64, SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    let xd = SVector::<Dual2SVec64<NX>, NX>::from_fn(|i, _| {
        Dual2SVec64::<NX>::from_re(x[i]).derivative(i)
    });
    let v = cost.terminal(t, &xd, w);
    dual2_parts(&v)
}

/// Second-order duals with the first-order parts of `x` and no second-order
/// part: a point moving linearly along the seeded directions.
fn to_second_order<const N: usize, const R: usize>(
    x: &SVector<Fwd64<N>, R>,
) -> SVector<Dual2SVec64<N>, R> {
    x.map(|v| {
        Dual2SVec64::<N>::new(
            v.re,
            Derivative::some(v.eps.0.transpose()),
            Derivative::none(),
        )
    })
}

/// Typed scratch of the few-inputs path.
struct DirectBuffers<'a, const N: usize> {
    g: &'a mut [Fwd64<N>],
    r: &'a mut [Fwd64<N>],
    h: &'a mut [Fwd64<N>],
    h2: &'a mut [Dual2SVec64<N>],
}

/// Takes a typed buffer of `len` values out of an untyped slot (allocating
/// only the first time, or if the slot held another type), to be put back
/// with [`put_buffer`]. Each controller uses one direction count `N`, so after
/// its first step no allocation happens.
// The slot holds `Box<dyn Any>`; downcasting it yields `Box<Vec<T>>`, moved
// in and out without allocating.
#[expect(clippy::box_collection)]
fn take_buffer<T: Copy + 'static>(
    slot: &mut Option<Box<dyn Any + Send>>,
    len: usize,
    zero: T,
) -> Box<Vec<T>> {
    match slot.take().map(|b| b.downcast::<Vec<T>>()) {
        Some(Ok(v)) if v.len() == len => v,
        _ => Box::new(vec![zero; len]),
    }
}

#[expect(clippy::box_collection)]
fn put_buffer<T: Send + 'static>(slot: &mut Option<Box<dyn Any + Send>>, buffer: Box<Vec<T>>) {
    *slot = Some(buffer);
}

fn dual2_parts<const N: usize>(v: &Dual2SVec64<N>) -> (f64, SVector<f64, N>, SMatrix<f64, N, N>) {
    let g = v.v1.0.map(|g| g.transpose()).unwrap_or_else(SVector::zeros);
    let h = v.v2.0.unwrap_or_else(SMatrix::zeros);
    (v.re, g, h)
}

/// The stage's gradient in `u` and Hessian blocks `Huu`, `Hxu`, or `None`
/// when the stage does not depend on `u` at all (detected structurally: the
/// dual part stays empty).
pub(crate) fn stage_input_terms<C: Cost<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    j: usize,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    w: &C::Weights,
) -> Option<InputTerms<NX, NU>> {
    let probe = cost.stage(j, t, &x.map(DualSVec64::<NU>::from), &seed_vector(u), w);
    probe.eps.0?;
    let ud = SVector::<Dual2SVec64<NU>, NU>::from_fn(|i, _| {
        Dual2SVec64::<NU>::from_re(u[i]).derivative(i)
    });
    let (_, gu, huu) = dual2_parts(&cost.stage(j, t, &x.map(Dual2SVec64::<NU>::from_re), &ud, w));
    let xh = SVector::<HyperDualSVec64<NX, NU>, NX>::from_fn(|i, _| {
        HyperDualSVec64::<NX, NU>::from_re(x[i]).derivative1(i)
    });
    let uh = SVector::<HyperDualSVec64<NX, NU>, NU>::from_fn(|i, _| {
        HyperDualSVec64::<NX, NU>::from_re(u[i]).derivative2(i)
    });
    let cross = cost.stage(j, t, &xh, &uh, w);
    let hxu = cross.eps1eps2.0.unwrap_or_else(SMatrix::zeros);
    Some(InputTerms { gu, huu, hxu })
}

#[cfg(test)]
mod tests {
    //! The few-inputs path and the general path compute the same condensed
    //! quantities by different routes (dual numbers through the horizon
    //! versus per-stage Jacobians chained by matrix products); they must agree.
    use super::*;
    use crate::{Discretized, Dynamics, Integrator, NoConstraints, Number};

    #[derive(Clone, Copy)]
    struct Pendulum;

    impl Dynamics<2, 2> for Pendulum {
        fn derivative<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 2>) -> SVector<D, 2> {
            SVector::from([
                x[1] + u[1] * 0.3,
                -(x[0].sin() * 9.81) - x[1] * 0.1 + u[0] * u[1].cos(),
            ])
        }
    }

    struct Quartic;

    impl Cost<2, 2> for Quartic {
        type Weights = f64;
        fn stage<D: Number>(
            &self,
            j: usize,
            t: f64,
            x: &SVector<D, 2>,
            u: &SVector<D, 2>,
            w: &f64,
        ) -> D {
            let e = x[0] - (t * 0.5).sin();
            e * e * e * e * *w
                + x[1] * x[1] * (0.1 * j as f64)
                + u[0] * u[1] * 0.05
                + (u[0] * x[0]).sin() * 0.2
        }
        fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 2>, _w: &f64) -> D {
            x[0].cos() * x[1] * 3.0
        }
    }

    struct Ring;

    impl Constraint<2, 2> for Ring {
        fn count(&self) -> usize {
            2
        }
        fn evaluate<D: Number>(
            &self,
            _j: usize,
            t: f64,
            x: &SVector<D, 2>,
            u: &SVector<D, 2>,
            out: &mut [D],
        ) {
            out[0] = x[0] * x[0] + x[1] * x[1] - 4.0 + t;
            out[1] = u[0] * x[1] - 1.0;
        }
    }

    /// A smooth stage cost plus a max of three smooth terms, one clearly on top.
    struct WithMax;

    impl Cost<2, 2> for WithMax {
        type Weights = f64;
        fn stage<D: Number>(
            &self,
            _j: usize,
            _t: f64,
            x: &SVector<D, 2>,
            u: &SVector<D, 2>,
            _w: &f64,
        ) -> D {
            (x[0] - 0.3) * (x[0] - 0.3) + x[1] * x[1] * 0.1 + (u[0] * u[0] + u[1] * u[1]) * 0.01
        }
        fn max_term_count(&self) -> usize {
            3
        }
        fn max_terms<D: Number>(
            &self,
            _j: usize,
            _t: f64,
            x: &SVector<D, 2>,
            u: &SVector<D, 2>,
            w: &f64,
            out: &mut [D],
        ) {
            out[0] = (x[0] * 2.0).exp() * *w;
            out[1] = x[1] * 0.5 - 3.0;
            out[2] = u[0] * 0.1 - 2.0;
        }
    }

    #[test]
    fn active_set_solution_equals_the_interior_point_solution() {
        // Free; a binding input bound; violated soft state bounds (slacks
        // positive at the start); hard state bounds that bind on the step.
        let soft = Softening::Soft { penalty: 50.0 };
        let cases = [
            (5.0, f64::INFINITY, soft),
            (0.05, f64::INFINITY, soft),
            (5.0, 0.35, soft),
            (5.0, 0.42, Softening::Hard),
        ];
        let mut by_active_set = 0;
        for (umax, xmax, softening) in cases {
            let settings = Settings {
                state_bound_softening: softening,
                ..Settings::with_horizons(4, 2)
            };
            let model = Discretized::new(Pendulum, Integrator::Rk4 { substeps: 3 }, 0.2).unwrap();
            let ub = Bounds::<2>::symmetric("input", SVector::from([umax, umax])).unwrap();
            let xb = if xmax.is_finite() {
                Bounds::<2>::symmetric("state", SVector::from([xmax, xmax])).unwrap()
            } else {
                Bounds::<2>::unbounded()
            };
            let mut ss = SingleShooting::<2, 2>::new(
                &settings,
                &ub,
                &xb,
                0,
                0,
                3,
                SVector::from([0.2f64.min(umax), (-0.1f64).max(-umax)]),
            );
            let x0 = SVector::from([0.4, -0.3]);
            assert!(ss.rollout(&model, &x0, false));
            let problem = Problem {
                model: &model,
                cost: &WithMax,
                constraints: &NoConstraints,
                w: &0.5,
                settings: &settings,
                input_bounds: &ub,
                state_bounds: &xb,
                t0: 0.0,
                dt: 0.2,
            };
            assert!(ss.linearize(&problem));
            ss.build_qp(&ub, &xb, 1.0, 50.0);
            ss.hessian_model(&settings, 0);
            ss.fill_qp_hessian();
            if !ss.solve_by_active_set() {
                // The hard bounds are violated at d = 0 in the last case: an
                // infeasible start is Clarabel's.
                assert!(
                    softening == Softening::Hard,
                    "{umax} {xmax}: no fallback expected"
                );
                continue;
            }
            by_active_set += 1;
            let objective = |qp: &DenseQp, x: &[f64]| {
                let mut v = 0.0;
                for i in 0..qp.n {
                    v += qp.q[i] * x[i];
                    for j in 0..qp.n {
                        v += 0.5 * x[i] * qp.h[j * qp.n + i] * x[j];
                    }
                }
                v
            };
            let mine = ss.solver.x.clone();
            let mine_objective = objective(&ss.qp, &mine);
            ss.solver.solve(&ss.qp).expect("Clarabel solves the QP");
            let reference = objective(&ss.qp, &ss.solver.x);
            assert!(
                (mine_objective - reference).abs() <= 1e-7 * (1.0 + reference.abs()),
                "{umax} {xmax}: {mine_objective} vs {reference}"
            );
            for (a, b) in mine[..ss.nuf].iter().zip(&ss.solver.x) {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + a.abs()),
                    "{umax} {xmax}: {mine:?} vs {:?}",
                    ss.solver.x
                );
            }
        }
        assert!(
            by_active_set >= 3,
            "{by_active_set} of {} cases",
            cases.len()
        );
    }

    /// Trying full steps through the dual pass changes the work, not the
    /// iterates: a short closed loop with it on and off takes the same
    /// steps (to rounding: the pass's real parts are the rollout's
    /// operations) and the same iteration counts, and it is used.
    #[test]
    fn speculative_dual_pass_leaves_the_iterates_unchanged() {
        let model = Discretized::new(Pendulum, Integrator::Rk4 { substeps: 3 }, 0.2).unwrap();
        let ub = Bounds::<2>::symmetric("input", SVector::from([2.0, 2.0])).unwrap();
        let xb = Bounds::<2>::unbounded();
        for hessian in [
            HessianApproximation::DampedBfgs,
            HessianApproximation::Exact,
        ] {
            let settings = Settings {
                hessian,
                max_iterations: 30,
                ..Settings::with_horizons(4, 1)
            };
            let run = |speculate: bool| {
                let mut ss = SingleShooting::<2, 2>::new(
                    &settings,
                    &ub,
                    &xb,
                    0,
                    3,
                    0,
                    SVector::from([0.1, -0.1]),
                );
                ss.speculate = speculate;
                let mut x = SVector::from([0.9, -0.4]);
                let mut trace = Vec::new();
                for k in 0..6 {
                    let problem = Problem {
                        model: &model,
                        cost: &WithMax,
                        constraints: &NoConstraints,
                        w: &0.5,
                        settings: &settings,
                        input_bounds: &ub,
                        state_bounds: &xb,
                        t0: 0.2 * k as f64,
                        dt: 0.2,
                    };
                    let r = ss.solve(&problem, &x, Instant::now());
                    let u = ss.first_input();
                    trace.push((r.sqp_iterations, u));
                    x = model.predict(&x, &u);
                }
                (trace, ss.speculated)
            };
            let (on, used) = run(true);
            let (off, unused) = run(false);
            assert!(
                used > 0,
                "{hessian:?}: no full step was tried through the pass"
            );
            assert_eq!(unused, 0);
            for (k, ((it_on, u_on), (it_off, u_off))) in on.iter().zip(&off).enumerate() {
                assert_eq!(it_on, it_off, "{hessian:?}, step {k}: iterations");
                assert!(
                    (u_on - u_off).amax() <= 1e-12,
                    "{hessian:?}, step {k}: {u_on} against {u_off}"
                );
            }
        }
    }

    #[test]
    fn few_input_path_matches_general_path() {
        for (np, nc) in [(4, 1), (5, 2)] {
            let settings = Settings::with_horizons(np, nc);
            let model = Discretized::new(Pendulum, Integrator::Rk4 { substeps: 3 }, 0.2).unwrap();
            let ub = Bounds::<2>::unbounded();
            let xb = Bounds::<2>::unbounded();
            let mut ss = SingleShooting::<2, 2>::new(
                &settings,
                &ub,
                &xb,
                2,
                0,
                0,
                SVector::from([0.3, -0.2]),
            );
            for (k, v) in ss.u.iter_mut().enumerate() {
                *v = 0.3 - 0.17 * k as f64;
            }
            let x0 = SVector::from([0.4, -0.3]);
            assert!(ss.rollout(&model, &x0, false));
            let problem = Problem {
                model: &model,
                cost: &Quartic,
                constraints: &Ring,
                w: &1.5,
                settings: &settings,
                input_bounds: &ub,
                state_bounds: &xb,
                t0: 0.7,
                dt: 0.2,
            };
            assert!(ss.linearize(&problem));
            let general = (
                ss.grad.clone(),
                ss.hess.clone(),
                ss.sens.clone(),
                ss.g_jac.clone(),
                ss.g_val.clone(),
            );
            assert!(ss.linearize_direct::<4, _, _, _>(&problem));
            let direct = (
                ss.grad.clone(),
                ss.hess.clone(),
                ss.sens.clone(),
                ss.g_jac.clone(),
                ss.g_val.clone(),
            );
            let close = |a: &[f64], b: &[f64], what: &str| {
                assert_eq!(a.len(), b.len());
                for (x, y) in a.iter().zip(b) {
                    assert!(
                        (x - y).abs() <= 1e-10 * (1.0 + x.abs()),
                        "{what}: {x} vs {y} (np {np}, nc {nc})"
                    );
                }
            };
            close(&general.0, &direct.0, "gradient");
            close(&general.1, &direct.1, "hessian");
            close(&general.2, &direct.2, "sensitivities");
            close(&general.3, &direct.3, "constraint jacobian");
            close(&general.4, &direct.4, "constraint values");
        }
    }
}
