//! Condensed single shooting: the decision variables are the `Nc * nu` free
//! inputs, the states follow from the model, and each SQP iteration solves one
//! dense QP in the input increments.
//!
//! The SQP iteration itself is the driver's ([`crate::sqp::driver`]); this
//! module supplies its roles ([`roles`]): the linearisation and the condensed
//! QP, the merit and its directional derivative, the trial steps.

// Dense numerics over several parallel arrays read best with indices.
#![allow(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};
use num_dual::Dual2SVec64;

use crate::ad::fwd::{self, Fwd64};

use crate::ad::second_order::{
    InputTerms, PreviousInputTerms, stage_input_terms, stage_previous_input_terms,
    stage_second_order_x, terminal_second_order, to_second_order,
};
use crate::problem::cost::Objective;
use crate::qp::ActiveSet;
use crate::qp::dense::clip_eigenvalues;
use crate::qp::{DenseQp, QpSolver};
use crate::report::{NonFinite, Status};
use crate::sqp::{Pricing, Problem, RowPrices};
use crate::transcription::{Prediction, input_rows};

mod roles;
use crate::{Bounds, Constraint, Formulation, HessianApproximation, Model, Settings, Stage};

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

/// The QP's sizes, row offsets and column maps: fixed when the controller is
/// built.
struct Layout {
    np: usize,
    nc: usize,
    /// Free input variables, `Nc * NU`.
    nuf: usize,
    ng: usize,
    nr: usize,
    input_rows: Vec<(usize, bool)>,
    state_rows: Vec<BoundRow>,
    /// The prices of the constraint rows and of the state rows; each soft
    /// class has a slack per stage, at `slack0 + (j - 1) * classes + class`.
    g_price: Pricing,
    x_price: Pricing,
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
}

/// The buffers each iteration overwrites: the linearisation, the condensed
/// model, the QP and its solvers.
struct Workspace<const NX: usize, const NU: usize> {
    a: Vec<SMatrix<f64, NX, NX>>,
    b: Vec<SMatrix<f64, NX, NU>>,
    /// `S_j = dx_j/dU` for `j = 1..Np`, each `NX x nuf`, column-major.
    sens: Vec<f64>,
    grad: Vec<f64>,
    hess: Vec<f64>,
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
    gp: Vec<Fwd64<NU>>,
    hp: Vec<Fwd64<NU>>,
    gf: Vec<f64>,
    rx: Vec<Fwd64<NX>>,
    ru: Vec<Fwd64<NU>>,
    rp: Vec<Fwd64<NU>>,
    rf: Vec<f64>,
    qp: DenseQp,
    solver: QpSolver,
    /// The active-set method tried before Clarabel, its start and working set.
    active: ActiveSet,
    start_x: Vec<f64>,
    start_w: Vec<usize>,
    /// The few-inputs path's duals, for the direction count chosen at build.
    direct: Direct,
}

/// What carries over from iteration to iteration and from step to step: the
/// plan and its rollout, the quasi-Newton memory, the active-set method's
/// warm start.
struct State<const NX: usize, const NU: usize> {
    u: Vec<f64>,
    u_trial: Vec<f64>,
    xs: Vec<SVector<f64, NX>>,
    us: Vec<SVector<f64, NU>>,
    bfgs: Vec<f64>,
    lag_prev: Vec<f64>,
    u_prev: Vec<f64>,
    /// The rows active at the last QP solution (a warm working set).
    last_w: Vec<usize>,
    /// QPs left to Clarabel after the active-set method failed.
    active_pause: usize,
    pred: Prediction<NX, NU>,
    shift_pending: bool,
    /// Whether `xs` and `us` are the rollout of `u` (not of a trial).
    xs_current: bool,
    /// Whether full steps may be tried through the dual pass (always on; a
    /// test compares with it off).
    speculate: bool,
    /// Accepted full steps whose dual pass served the next iteration.
    speculated: usize,
    /// The hard rows' merit penalties within a step, grown with their
    /// multipliers.
    g_pen: f64,
    x_pen: f64,
    /// The merit at the current point, and at the last trial.
    merit: Merit,
    trial_merit: Merit,
    /// Whether the last trial went through the dual pass.
    trial_speculated: bool,
    /// Whether the accepted step's dual pass is the next linearisation.
    linearized: bool,
    /// Whether the last accepted step was the full step.
    last_full: bool,
}

pub(crate) struct SingleShooting<const NX: usize, const NU: usize> {
    lay: Layout,
    ws: Workspace<NX, NU>,
    st: State<NX, NU>,
}

/// The merit function's parts at one point.
#[derive(Clone, Copy, Debug)]
struct Merit {
    objective: f64,
    /// The hard rows' violations (summed over stages of each stage's largest).
    g_violation: f64,
    x_violation: f64,
    /// The soft rows' price.
    soft: f64,
    max_violation: f64,
}

impl Merit {
    /// Not evaluated yet.
    const NONE: Self = Self {
        objective: f64::NAN,
        g_violation: f64::NAN,
        x_violation: f64::NAN,
        soft: f64::NAN,
        max_violation: f64::NAN,
    };
}

impl<const NX: usize, const NU: usize> SingleShooting<NX, NU> {
    pub fn new(
        settings: &Settings,
        input_bounds: &Bounds<NU>,
        state_bounds: &Bounds<NX>,
        nr: usize,
        nh: usize,
        initial_input: SVector<f64, NU>,
        prices: RowPrices,
    ) -> Self {
        let RowPrices {
            constraints: g_price,
            state_bounds: x_price,
        } = prices;
        let ng = g_price.rows();
        let np = settings.prediction_horizon;
        let nc = settings.control_horizon;
        let nuf = nc * NU;
        let input_rows = input_rows(input_bounds, nc);
        let state_rows: Vec<BoundRow> = state_bounds
            .finite_sides()
            .into_iter()
            .map(|(component, upper)| BoundRow { component, upper })
            .collect();
        debug_assert_eq!(x_price.rows(), state_rows.len());
        let mut nvar = nuf;
        let mut slacks = |classes: usize| {
            (classes > 0).then(|| {
                nvar += np * classes;
                nvar - np * classes
            })
        };
        let g_slack = slacks(g_price.classes());
        let x_slack = slacks(x_price.classes());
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
        let (gp, xp) = (g_price.clone(), x_price.clone());
        let a_pattern = move |row: usize, col: usize| -> bool {
            if row < row_g {
                ir[row].0 == col
            } else if row < row_x {
                let (j, r) = ((row - row_g) / ng + 1, (row - row_g) % ng);
                col < ncols(j) || slack_col(g_slack, &gp, j, r) == Some(col)
            } else if row < row_h {
                let (j, r) = ((row - row_x) / sr_len + 1, (row - row_x) % sr_len);
                col < ncols(j) || slack_col(x_slack, &xp, j, r) == Some(col)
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
            lay: Layout {
                np,
                nc,
                nuf,
                ng,
                nr,
                input_rows,
                state_rows,
                g_price,
                x_price,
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
            },
            ws: Workspace {
                a: vec![SMatrix::zeros(); np],
                b: vec![SMatrix::zeros(); np],
                sens: vec![0.0; np * NX * nuf],
                grad: vec![0.0; nuf],
                hess: vec![0.0; nuf * nuf],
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
                gp: vec![Fwd64::from(0.0); ng],
                hp: vec![Fwd64::from(0.0); nh],
                gf: vec![0.0; ng],
                rx: vec![Fwd64::from(0.0); nr],
                ru: vec![Fwd64::from(0.0); nr],
                rp: vec![Fwd64::from(0.0); nr],
                rf: vec![0.0; nr],
                qp: DenseQp::new(nvar, m),
                solver,
                active: ActiveSet::new(nvar, m),
                start_x: vec![0.0; nvar],
                start_w: Vec::with_capacity(nvar),
                direct: Direct::new(nuf, ng, nr, nh),
            },
            st: State {
                u_trial: u.clone(),
                u,
                xs: vec![SVector::zeros(); np + 1],
                us: vec![SVector::zeros(); np],
                bfgs: vec![0.0; nuf * nuf],
                lag_prev: vec![0.0; nuf],
                u_prev: vec![0.0; nuf],
                last_w: Vec::with_capacity(nvar),
                active_pause: 0,
                pred: Prediction::new(np),
                shift_pending: false,
                xs_current: false,
                speculate: true,
                speculated: 0,
                g_pen: 0.0,
                x_pen: 0.0,
                merit: Merit::NONE,
                trial_merit: Merit::NONE,
                trial_speculated: false,
                linearized: false,
                last_full: false,
            },
        }
    }

    #[inline]
    fn block(&self, stage_input: usize) -> usize {
        stage_input.min(self.lay.nc - 1)
    }

    /// Stage `j`'s previous input `u_{j-2}`: the last applied input for
    /// `j = 1`.
    #[inline]
    fn previous_input(&self, j: usize, last_input: &SVector<f64, NU>) -> SVector<f64, NU> {
        if j >= 2 {
            self.st.us[j - 2]
        } else {
            *last_input
        }
    }

    /// Writes the stage inputs of the plan (or of the trial) into `us` and
    /// `x0` into `xs[0]`, the start of a rollout (the rest of `xs` is then
    /// stale).
    fn set_stage_inputs(&mut self, x0: &SVector<f64, NX>, trial: bool) {
        self.st.xs_current = false;
        self.st.xs[0] = *x0;
        for i in 0..self.lay.np {
            let off = self.block(i) * NU;
            let src = if trial { &self.st.u_trial } else { &self.st.u };
            self.st.us[i] = SVector::<f64, NU>::from_column_slice(&src[off..off + NU]);
        }
    }

    /// The linearisation along the stage inputs `us` from `xs[0]`: the
    /// few-inputs dual pass (which also rolls out `xs`) up to
    /// [`DIRECT_INPUTS`] free inputs, the general path on the rollout in `xs`
    /// otherwise. False when not finite.
    fn linearize_any<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        // Moved out for the pass (the buffers' storage moves, nothing is
        // allocated) and back after it.
        let mut direct = std::mem::replace(&mut self.ws.direct, Direct::General);
        let ok = match &mut direct {
            Direct::W1(bufs) => self.linearize_direct(p, bufs),
            Direct::W2(bufs) => self.linearize_direct(p, bufs),
            Direct::W3(bufs) => self.linearize_direct(p, bufs),
            Direct::W4(bufs) => self.linearize_direct(p, bufs),
            Direct::W8(bufs) => self.linearize_direct(p, bufs),
            Direct::General => self.linearize(p),
        };
        self.ws.direct = direct;
        ok
    }

    /// Simulates the plan `u` from `x0` into `xs`, `us`; false when not finite.
    fn rollout<M: Model<NX, NU>>(&mut self, model: &M, x0: &SVector<f64, NX>, trial: bool) -> bool {
        // A trial's states replace the plan's until the trial is accepted; a
        // rollout that fails leaves no plan's states either.
        self.st.xs_current = false;
        self.st.xs[0] = *x0;
        for i in 0..self.lay.np {
            let off = self.block(i) * NU;
            let src = if trial { &self.st.u_trial } else { &self.st.u };
            let ui = SVector::<f64, NU>::from_column_slice(&src[off..off + NU]);
            self.st.us[i] = ui;
            self.st.xs[i + 1] = model.predict(&self.st.xs[i], &ui);
            if !self.st.xs[i + 1].iter().all(|v| v.is_finite()) {
                return false;
            }
        }
        self.st.xs_current = !trial;
        true
    }

    /// Objective and violations along the current rollout.
    fn merit<M, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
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
            last_input,
            ..
        } = *p;
        let gauss_newton = settings.hessian == HessianApproximation::GaussNewton;
        let mut objective = 0.0;
        let mut g_violation = 0.0;
        let mut x_violation = 0.0;
        let mut soft = 0.0;
        let mut max_violation: f64 = 0.0;
        for j in 1..=self.lay.np {
            let t = t0 + j as f64 * dt;
            let (x, u) = (&self.st.xs[j], &self.st.us[j - 1]);
            let up = self.previous_input(j, last_input);
            let stage = Stage::new(j, t, x, u, &up);
            if gauss_newton {
                cost.residuals(&stage, w, &mut self.ws.rf);
                objective += 0.5 * self.ws.rf.iter().map(|r| r * r).sum::<f64>();
            } else {
                objective += cost.stage(&stage, w);
            }
            if j == self.lay.np {
                objective += cost.terminal(t, x, w);
            }
            if self.lay.nh > 0 {
                cost.max_terms(&stage, w, &mut self.ws.hf);
                objective += self.ws.hf.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
            if self.lay.ng > 0 {
                constraints.evaluate(&stage, &mut self.ws.gf);
                let gf = &self.ws.gf;
                let (hard, priced) = self.lay.g_price.stage_violation(|r| gf[r]);
                g_violation += hard;
                soft += priced;
                max_violation = gf.iter().fold(max_violation, |m, &g| m.max(g));
            }
            let side = |r: &BoundRow| {
                let xi = x[r.component];
                if r.upper {
                    xi - state_bounds.upper()[r.component]
                } else {
                    state_bounds.lower()[r.component] - xi
                }
            };
            let (hard, priced) = self
                .lay
                .x_price
                .stage_violation(|k| side(&self.lay.state_rows[k]));
            x_violation += hard;
            soft += priced;
            max_violation = self
                .lay
                .state_rows
                .iter()
                .map(side)
                .fold(max_violation, f64::max);
        }
        Merit {
            objective,
            g_violation,
            x_violation,
            soft,
            max_violation,
        }
    }

    fn merit_value(m: &Merit, g_pen: f64, x_pen: f64) -> f64 {
        m.objective + m.soft + g_pen * m.g_violation + x_pen * m.x_violation
    }

    /// The status naming where the plan's prediction went non-finite.
    fn non_finite<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> Status {
        Status::NonFiniteModel(self.locate(p, x0, false))
    }

    /// Where the prediction of the plan (or of the trial) went non-finite.
    fn locate<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        trial: bool,
    ) -> NonFinite {
        let u = if trial { &self.st.u_trial } else { &self.st.u };
        let plan = |i: usize| {
            let off = self.block(i) * NU;
            SVector::<f64, NU>::from_column_slice(&u[off..off + NU])
        };
        crate::diagnose::locate(p, x0, plan, None, (self.lay.nh, self.lay.nr))
    }

    /// Jacobians of the dynamics along the rollout, the sensitivities, and
    /// the condensed gradient, Hessian and constraint rows.
    fn linearize<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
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
            last_input,
            ..
        } = *p;
        let (np, nuf) = (self.lay.np, self.lay.nuf);
        for i in 0..np {
            let lin = model.linearize(&self.st.xs[i], &self.st.us[i]);
            if !(lin.a.iter().chain(lin.b.iter()).all(|v| v.is_finite())) {
                return false;
            }
            self.ws.a[i] = lin.a;
            self.ws.b[i] = lin.b;
        }
        // S_1 = B_0 E_0, S_{j+1} = A_j S_j + B_j E_j.
        let stride = NX * nuf;
        self.ws.sens.fill(0.0);
        for j in 1..=np {
            let i = j - 1;
            let off = self.block(i) * NU;
            let (before, cur) = self.ws.sens.split_at_mut(i * stride);
            let cur = &mut cur[..stride];
            if i > 0 {
                let prev = &before[(i - 1) * stride..];
                let ncol = i.min(self.lay.nc) * NU;
                let a = &self.ws.a[i];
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
            let b = &self.ws.b[i];
            for l in 0..NU {
                for r in 0..NX {
                    cur[(off + l) * NX + r] += b[(r, l)];
                }
            }
        }

        self.ws.grad.fill(0.0);
        self.ws.hess.fill(0.0);
        let gauss_newton = settings.hessian == HessianApproximation::GaussNewton;
        // The previous input is a decision variable from the second stage on
        // (the first stage's is the last applied input, a constant).
        let cost_prev = cost.uses_previous_input();
        for j in 1..=np {
            let t = t0 + j as f64 * dt;
            let x = self.st.xs[j];
            let u = self.st.us[j - 1];
            let up = self.previous_input(j, last_input);
            let off = self.block(j - 1) * NU;
            let offp = (cost_prev && j >= 2).then(|| self.block(j - 2) * NU);
            let ncol = j.min(self.lay.nc) * NU;
            if gauss_newton {
                self.condense_residuals(cost, w, (j, t), (&x, &u, &up), off, offp, ncol);
                if j == np {
                    let (_, gx, hxx) = terminal_second_order(cost, t, &x, w);
                    self.condense_stage(j, off, ncol, &gx, &hxx, None);
                }
            } else {
                let (_, mut gx, mut hxx) = stage_second_order_x(cost, j, t, &x, &u, &up, w);
                if j == np {
                    let (_, tgx, thxx) = terminal_second_order(cost, t, &x, w);
                    gx += tgx;
                    hxx += thxx;
                }
                let uterms = stage_input_terms(cost, j, t, &x, &u, &up, w);
                self.condense_stage(j, off, ncol, &gx, &hxx, uterms.as_ref());
                if let Some(offp) = offp
                    && let Some(pt) = stage_previous_input_terms(cost, j, t, &x, &u, &up, w)
                {
                    self.condense_previous(j, off, offp, ncol, &pt);
                }
            }
        }
        if !self
            .ws
            .grad
            .iter()
            .chain(&self.ws.hess)
            .all(|v| v.is_finite())
        {
            return false;
        }

        // Constraint rows: G_j = Gx_j S_j + Gu_j E_{j-1}.
        if self.lay.ng > 0 {
            let ng = self.lay.ng;
            let g_prev = constraints.uses_previous_input() != Some(false);
            for j in 1..=np {
                let t = t0 + j as f64 * dt;
                let up = self.previous_input(j, last_input);
                let xd = fwd::seed_at::<NX, NX>(&self.st.xs[j], 0);
                let ud = self.st.us[j - 1].map(Fwd64::<NX>::from);
                let upd = up.map(Fwd64::<NX>::from);
                constraints.evaluate(&Stage::new(j, t, &xd, &ud, &upd), &mut self.ws.gx);
                let xf = self.st.xs[j].map(Fwd64::<NU>::from);
                let uf = fwd::seed_at::<NU, NU>(&self.st.us[j - 1], 0);
                let upf = up.map(Fwd64::<NU>::from);
                constraints.evaluate(&Stage::new(j, t, &xf, &uf, &upf), &mut self.ws.gu);
                if g_prev && j >= 2 {
                    let ups = fwd::seed_at::<NU, NU>(&up, 0);
                    let uc = self.st.us[j - 1].map(Fwd64::<NU>::from);
                    constraints.evaluate(&Stage::new(j, t, &xf, &uc, &ups), &mut self.ws.gp);
                }
                let off = self.block(j - 1) * NU;
                let ncol = j.min(self.lay.nc) * NU;
                let s = &self.ws.sens[(j - 1) * stride..j * stride];
                for r in 0..ng {
                    let row = (j - 1) * ng + r;
                    self.ws.g_val[row] = self.ws.gx[r].re;
                    let jac = &mut self.ws.g_jac[row * nuf..(row + 1) * nuf];
                    jac.fill(0.0);
                    let e = &self.ws.gx[r].eps.0;
                    for c in 0..ncol {
                        let mut v = 0.0;
                        for k in 0..NX {
                            v += e[k] * s[c * NX + k];
                        }
                        jac[c] = v;
                    }
                    let e = &self.ws.gu[r].eps.0;
                    for l in 0..NU {
                        jac[off + l] += e[l];
                    }
                    if g_prev && j >= 2 {
                        let offp = (j - 2).min(self.lay.nc - 1) * NU;
                        let e = &self.ws.gp[r].eps.0;
                        for l in 0..NU {
                            jac[offp + l] += e[l];
                        }
                    }
                }
            }
            if !self
                .ws
                .g_val
                .iter()
                .chain(&self.ws.g_jac)
                .all(|v| v.is_finite())
            {
                return false;
            }
        }
        // The max part's rows (first order only on this path: its curvature
        // is left to the regularisation).
        if self.lay.nh > 0 {
            let nh = self.lay.nh;
            for j in 1..=np {
                let t = t0 + j as f64 * dt;
                let up = self.previous_input(j, last_input);
                let xd = fwd::seed_at::<NX, NX>(&self.st.xs[j], 0);
                let ud = self.st.us[j - 1].map(Fwd64::<NX>::from);
                let upd = up.map(Fwd64::<NX>::from);
                cost.max_terms(&Stage::new(j, t, &xd, &ud, &upd), w, &mut self.ws.hx);
                let xf = self.st.xs[j].map(Fwd64::<NU>::from);
                let uf = fwd::seed_at::<NU, NU>(&self.st.us[j - 1], 0);
                let upf = up.map(Fwd64::<NU>::from);
                cost.max_terms(&Stage::new(j, t, &xf, &uf, &upf), w, &mut self.ws.hu);
                if cost_prev && j >= 2 {
                    let ups = fwd::seed_at::<NU, NU>(&up, 0);
                    let uc = self.st.us[j - 1].map(Fwd64::<NU>::from);
                    cost.max_terms(&Stage::new(j, t, &xf, &uc, &ups), w, &mut self.ws.hp);
                }
                let off = self.block(j - 1) * NU;
                let ncol = j.min(self.lay.nc) * NU;
                let s = &self.ws.sens[(j - 1) * stride..j * stride];
                for k in 0..nh {
                    let row = (j - 1) * nh + k;
                    self.ws.h_val[row] = self.ws.hx[k].re;
                    let jac = &mut self.ws.h_jac[row * nuf..(row + 1) * nuf];
                    jac.fill(0.0);
                    let e = &self.ws.hx[k].eps.0;
                    for c in 0..ncol {
                        jac[c] = (0..NX).map(|i| e[i] * s[c * NX + i]).sum();
                    }
                    let e = &self.ws.hu[k].eps.0;
                    for l in 0..NU {
                        jac[off + l] += e[l];
                    }
                    if cost_prev && j >= 2 {
                        let offp = (j - 2).min(self.lay.nc - 1) * NU;
                        let e = &self.ws.hp[k].eps.0;
                        for l in 0..NU {
                            jac[offp + l] += e[l];
                        }
                    }
                }
            }
            if !self
                .ws
                .h_val
                .iter()
                .chain(&self.ws.h_jac)
                .all(|v| v.is_finite())
            {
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
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    >(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        bufs: &mut DirectBuffers<N>,
    ) -> bool {
        debug_assert!(self.lay.nuf <= N);
        self.ws.grad.fill(0.0);
        self.ws.hess.fill(0.0);
        let gauss_newton = p.settings.hessian == HessianApproximation::GaussNewton;
        self.direct_pass::<N, M, C, G>(p, gauss_newton, bufs)
    }

    fn direct_pass<
        const N: usize,
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    >(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        gauss_newton: bool,
        bufs: &mut DirectBuffers<N>,
    ) -> bool {
        let Problem {
            model,
            cost,
            constraints,
            w,
            t0,
            dt,
            last_input,
            ..
        } = *p;
        let DirectBuffers {
            g: gbuf,
            r: rbuf,
            h: hbuf,
            h2: h2buf,
        } = bufs;
        let (np, nuf) = (self.lay.np, self.lay.nuf);
        let stride = NX * nuf;
        let mut x: SVector<Fwd64<N>, NX> = self.st.xs[0].map(Fwd64::<N>::from);
        // The previous input as the cost and the constraints see it: seeded
        // in its block's directions from the second stage on, a constant for
        // the first stage and for a part that does not read it.
        let cost_prev = cost.uses_previous_input();
        let g_prev = constraints.uses_previous_input() != Some(false);
        let mut u: SVector<Fwd64<N>, NU> = last_input.map(Fwd64::<N>::from);
        let last_const = u;
        for j in 1..=np {
            let off = self.block(j - 1) * NU;
            let u_prev = u;
            u = SVector::from_fn(|l, _| Fwd64::<N>::seeded(self.st.us[j - 1][l], off + l));
            let u_prev_const = if j >= 2 {
                u_prev.map(|v| Fwd64::<N>::from(v.re))
            } else {
                last_const
            };
            let up_cost = if cost_prev { &u_prev } else { &u_prev_const };
            let up_g = if g_prev { &u_prev } else { &u_prev_const };
            x = model.predict(&x, &u);
            let s = &mut self.ws.sens[(j - 1) * stride..j * stride];
            for (k, xk) in x.iter().enumerate() {
                if !xk.re.is_finite() {
                    return false;
                }
                // The real parts are the rollout (the same operations).
                self.st.xs[j][k] = xk.re;
                for c in 0..nuf {
                    s[c * NX + k] = xk.eps.0[c];
                }
            }
            // Keep the rollout's values: they are the same numbers.
            let t = t0 + j as f64 * dt;
            let last = j == np;
            let stage = Stage::new(j, t, &x, &u, up_cost);
            if gauss_newton {
                cost.residuals(&stage, w, rbuf);
                for r in rbuf.iter() {
                    let (re, e) = (r.re, r.eps.0);
                    for c in 0..nuf {
                        self.ws.grad[c] += e[c] * re;
                        for c2 in 0..nuf {
                            self.ws.hess[c2 * nuf + c] += e[c] * e[c2];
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
                let up2 = to_second_order(up_cost);
                let mut v = cost.stage(&Stage::new(j, t, &x2, &u2, &up2), w);
                if last {
                    v += cost.terminal(t, &x2, w);
                }
                self.add_second_order(&v);
            }
            if self.lay.ng > 0 {
                let ng = self.lay.ng;
                constraints.evaluate(&Stage::new(j, t, &x, &u, up_g), gbuf);
                for r in 0..ng {
                    let row = (j - 1) * ng + r;
                    self.ws.g_val[row] = gbuf[r].re;
                    self.ws.g_jac[row * nuf..(row + 1) * nuf]
                        .copy_from_slice(&gbuf[r].eps.0.as_slice()[..nuf]);
                }
            }
            if self.lay.nh > 0 {
                let nh = self.lay.nh;
                cost.max_terms(&stage, w, hbuf);
                let mut top = 0;
                for k in 0..nh {
                    let row = (j - 1) * nh + k;
                    self.ws.h_val[row] = hbuf[k].re;
                    if hbuf[k].re > hbuf[top].re {
                        top = k;
                    }
                    self.ws.h_jac[row * nuf..(row + 1) * nuf]
                        .copy_from_slice(&hbuf[k].eps.0.as_slice()[..nuf]);
                }
                // The curvature of the largest term (its gradient enters
                // through the epigraph rows, not the objective).
                let (x2, u2, up2) = (
                    to_second_order(&x),
                    to_second_order(&u),
                    to_second_order(up_cost),
                );
                let stage2 = Stage::new(j, t, &x2, &u2, &up2);
                let top_term = match cost.max_term(&stage2, w, top) {
                    Some(v) => v,
                    None => {
                        cost.max_terms(&stage2, w, h2buf);
                        h2buf[top]
                    }
                };
                if let Some(h) = &top_term.v2.0 {
                    for c2 in 0..nuf {
                        for c1 in 0..nuf {
                            self.ws.hess[c2 * nuf + c1] += h[(c1, c2)];
                        }
                    }
                }
            }
        }
        self.ws
            .grad
            .iter()
            .chain(&self.ws.hess)
            .chain(&self.ws.g_val)
            .chain(&self.ws.g_jac)
            .chain(&self.ws.h_val)
            .chain(&self.ws.h_jac)
            .all(|v| v.is_finite())
    }

    fn add_second_order<const N: usize>(&mut self, v: &Dual2SVec64<N>) {
        let nuf = self.lay.nuf;
        if let Some(g) = &v.v1.0 {
            for c in 0..nuf {
                self.ws.grad[c] += g[c];
            }
        }
        if let Some(h) = &v.v2.0 {
            for c2 in 0..nuf {
                for c1 in 0..nuf {
                    self.ws.hess[c2 * nuf + c1] += h[(c1, c2)];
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
        let nuf = self.lay.nuf;
        let stride = NX * nuf;
        let s = &self.ws.sens[(j - 1) * stride..j * stride];
        for c in 0..ncol {
            let mut v = 0.0;
            for k in 0..NX {
                v += gx[k] * s[c * NX + k];
            }
            self.ws.grad[c] += v;
        }
        // T = Hxx S, then S' T.
        for c in 0..ncol {
            for r in 0..NX {
                let mut v = 0.0;
                for k in 0..NX {
                    v += hxx[(r, k)] * s[c * NX + k];
                }
                self.ws.tmp[c * NX + r] = v;
            }
        }
        for c2 in 0..ncol {
            for c1 in 0..=c2 {
                let mut v = 0.0;
                for k in 0..NX {
                    v += s[c1 * NX + k] * self.ws.tmp[c2 * NX + k];
                }
                self.ws.hess[c2 * nuf + c1] += v;
                if c1 != c2 {
                    self.ws.hess[c1 * nuf + c2] += v;
                }
            }
        }
        if let Some(ut) = uterms {
            for l in 0..NU {
                self.ws.grad[off + l] += ut.gu[l];
            }
            for c in 0..ncol {
                for l in 0..NU {
                    let mut v = 0.0;
                    for k in 0..NX {
                        v += s[c * NX + k] * ut.hxu[(k, l)];
                    }
                    self.ws.hess[(off + l) * nuf + c] += v;
                    self.ws.hess[c * nuf + off + l] += v;
                }
            }
            for l1 in 0..NU {
                for l2 in 0..NU {
                    self.ws.hess[(off + l2) * nuf + off + l1] += ut.huu[(l1, l2)];
                }
            }
        }
    }

    /// Adds the terms of one stage's cost that involve its previous input
    /// `u_{j-2}`, the input block at `offp` (the stage's own input is at
    /// `off`; with held inputs the two blocks coincide and the terms add up
    /// on the same block, as the chain rule says).
    fn condense_previous(
        &mut self,
        j: usize,
        off: usize,
        offp: usize,
        ncol: usize,
        pt: &PreviousInputTerms<NX, NU>,
    ) {
        let nuf = self.lay.nuf;
        let stride = NX * nuf;
        let s = &self.ws.sens[(j - 1) * stride..j * stride];
        for l in 0..NU {
            self.ws.grad[offp + l] += pt.gp[l];
        }
        for c in 0..ncol {
            for l in 0..NU {
                let mut v = 0.0;
                for k in 0..NX {
                    v += s[c * NX + k] * pt.hxp[(k, l)];
                }
                self.ws.hess[(offp + l) * nuf + c] += v;
                self.ws.hess[c * nuf + offp + l] += v;
            }
        }
        for lu in 0..NU {
            for lp in 0..NU {
                let v = pt.hup[(lu, lp)];
                self.ws.hess[(offp + lp) * nuf + off + lu] += v;
                self.ws.hess[(off + lu) * nuf + offp + lp] += v;
            }
        }
        for l1 in 0..NU {
            for l2 in 0..NU {
                self.ws.hess[(offp + l2) * nuf + offp + l1] += pt.hpp[(l1, l2)];
            }
        }
    }

    /// Gauss-Newton: `J_r = Rx S_j + Ru E + Rp E_prev`, gradient `J_r' r`,
    /// Hessian `J_r' J_r` (`offp` the previous input's block when it is a
    /// variable the residuals depend on).
    #[expect(clippy::too_many_arguments)]
    fn condense_residuals<C: Objective<NX, NU>>(
        &mut self,
        cost: &C,
        w: &C::Weights,
        (j, t): (usize, f64),
        (x, u, up): (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NU>),
        off: usize,
        offp: Option<usize>,
        ncol: usize,
    ) {
        let (nr, nuf) = (self.lay.nr, self.lay.nuf);
        let stride = NX * nuf;
        let xd = fwd::seed_at::<NX, NX>(x, 0);
        let (ud, upd) = (u.map(Fwd64::<NX>::from), up.map(Fwd64::<NX>::from));
        cost.residuals(&Stage::new(j, t, &xd, &ud, &upd), w, &mut self.ws.rx);
        let xf = x.map(Fwd64::<NU>::from);
        let (uf, upf) = (fwd::seed_at::<NU, NU>(u, 0), up.map(Fwd64::<NU>::from));
        cost.residuals(&Stage::new(j, t, &xf, &uf, &upf), w, &mut self.ws.ru);
        if offp.is_some() {
            let (uc, ups) = (u.map(Fwd64::<NU>::from), fwd::seed_at::<NU, NU>(up, 0));
            cost.residuals(&Stage::new(j, t, &xf, &uc, &ups), w, &mut self.ws.rp);
        }
        let s = &self.ws.sens[(j - 1) * stride..j * stride];
        // tmp: J_r, nr x nuf column-major.
        for c in 0..ncol {
            for r in 0..nr {
                let e = &self.ws.rx[r].eps.0;
                let mut v = 0.0;
                for k in 0..NX {
                    v += e[k] * s[c * NX + k];
                }
                self.ws.tmp[c * nr + r] = v;
            }
        }
        for r in 0..nr {
            let e = &self.ws.ru[r].eps.0;
            for l in 0..NU {
                self.ws.tmp[(off + l) * nr + r] += e[l];
            }
            if let Some(offp) = offp {
                let e = &self.ws.rp[r].eps.0;
                for l in 0..NU {
                    self.ws.tmp[(offp + l) * nr + r] += e[l];
                }
            }
        }
        let ncol = ncol.max(off + NU);
        for c in 0..ncol {
            let mut v = 0.0;
            for r in 0..nr {
                v += self.ws.tmp[c * nr + r] * self.ws.rx[r].re;
            }
            self.ws.grad[c] += v;
        }
        for c2 in 0..ncol {
            for c1 in 0..ncol {
                let mut v = 0.0;
                for r in 0..nr {
                    v += self.ws.tmp[c1 * nr + r] * self.ws.tmp[c2 * nr + r];
                }
                self.ws.hess[c2 * nuf + c1] += v;
            }
        }
    }

    /// Makes the condensed Hessian positive definite (or updates BFGS).
    fn hessian_model(&mut self, settings: &Settings, iter: usize) {
        let n = self.lay.nuf;
        match settings.hessian {
            HessianApproximation::DampedBfgs if iter > 0 => {
                self.bfgs_update();
                self.ws.hess.copy_from_slice(&self.st.bfgs);
            }
            _ => {}
        }
        let mirror = settings
            .convexification
            .mirrors(Formulation::SingleShooting, settings.mode);
        clip_eigenvalues(
            &mut self.ws.hess,
            n,
            settings.regularization,
            mirror,
            &mut self.ws.work,
        );
        if settings.hessian == HessianApproximation::DampedBfgs {
            self.st.bfgs.copy_from_slice(&self.ws.hess);
        }
    }

    /// The gradient of the Lagrangian at the current point with the QP's
    /// multipliers (for the next BFGS update).
    fn store_lagrangian_gradient(&mut self) {
        let nuf = self.lay.nuf;
        let m = self.ws.qp.m;
        for c in 0..nuf {
            let mut v = self.ws.grad[c];
            for row in 0..m {
                v += self.ws.qp.a[c * m + row] * self.ws.solver.z[row];
            }
            self.st.lag_prev[c] = v;
        }
    }

    /// Powell-damped BFGS update of `bfgs` with `s = u - u_prev` and
    /// `y = grad L(u) - grad L(u_prev)`, both with the last QP's multipliers
    /// (`qp.a` already holds the new point's constraint Jacobian; the old
    /// point's Lagrangian gradient was stored after the last QP).
    fn bfgs_update(&mut self) {
        let n = self.lay.nuf;
        let m = self.ws.qp.m;
        let (y, rest) = self.ws.work.split_at_mut(n);
        let (sv, rest) = rest.split_at_mut(n);
        let bs = &mut rest[..n];
        for c in 0..n {
            let mut v = self.ws.grad[c];
            for row in 0..m {
                v += self.ws.qp.a[c * m + row] * self.ws.solver.z[row];
            }
            y[c] = v - self.st.lag_prev[c];
            sv[c] = self.st.u[c] - self.st.u_prev[c];
        }
        let b = &mut self.st.bfgs;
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
        let (nuf, n) = (self.lay.nuf, self.lay.nvar);
        for c in 0..nuf {
            self.ws.qp.h[c * n..c * n + nuf].copy_from_slice(&self.ws.hess[c * nuf..(c + 1) * nuf]);
        }
    }

    fn build_qp(&mut self, input_bounds: &Bounds<NU>, state_bounds: &Bounds<NX>) {
        let (nuf, np, ng) = (self.lay.nuf, self.lay.np, self.lay.ng);
        let qp = &mut self.ws.qp;
        qp.q[..nuf].copy_from_slice(&self.ws.grad);
        // Slack variables enter scaled by their penalty (the QP's variable is
        // `penalty * s`, priced 1), so that a large penalty does not dominate
        // the QP's data and with it the interior point's relative accuracy.
        if let Some(s0) = self.lay.g_slack {
            qp.q[s0..s0 + np * self.lay.g_price.classes()].fill(1.0);
        }
        if let Some(s0) = self.lay.x_slack {
            qp.q[s0..s0 + np * self.lay.x_price.classes()].fill(1.0);
        }
        qp.a.fill(0.0);
        for (row, &(col, upper)) in self.lay.input_rows.iter().enumerate() {
            let i = col % NU;
            if upper {
                *qp.a_mut(row, col) = 1.0;
                qp.b[row] = input_bounds.upper()[i] - self.st.u[col];
            } else {
                *qp.a_mut(row, col) = -1.0;
                qp.b[row] = self.st.u[col] - input_bounds.lower()[i];
            }
        }
        for j in 1..=np {
            for r in 0..ng {
                let row = self.lay.row_g + (j - 1) * ng + r;
                let src = (j - 1) * ng + r;
                for c in 0..nuf {
                    *qp.a_mut(row, c) = self.ws.g_jac[src * nuf + c];
                }
                if let (Some(col), Some(c)) = (
                    slack_col(self.lay.g_slack, &self.lay.g_price, j, r),
                    self.lay.g_price.class(r),
                ) {
                    *qp.a_mut(row, col) = -1.0 / self.lay.g_price.penalty(c);
                }
                qp.b[row] = -self.ws.g_val[src];
            }
        }
        let nsr = self.lay.state_rows.len();
        let stride = NX * nuf;
        for j in 1..=np {
            let s = &self.ws.sens[(j - 1) * stride..j * stride];
            for (k, br) in self.lay.state_rows.iter().enumerate() {
                let row = self.lay.row_x + (j - 1) * nsr + k;
                let i = br.component;
                let sign = if br.upper { 1.0 } else { -1.0 };
                for c in 0..nuf {
                    *qp.a_mut(row, c) = sign * s[c * NX + i];
                }
                if let (Some(col), Some(c)) = (
                    slack_col(self.lay.x_slack, &self.lay.x_price, j, k),
                    self.lay.x_price.class(k),
                ) {
                    *qp.a_mut(row, col) = -1.0 / self.lay.x_price.penalty(c);
                }
                qp.b[row] = if br.upper {
                    state_bounds.upper()[i] - self.st.xs[j][i]
                } else {
                    self.st.xs[j][i] - state_bounds.lower()[i]
                };
            }
        }
        if let Some(t0) = self.lay.tau {
            let nh = self.lay.nh;
            qp.q[t0..t0 + np].fill(1.0);
            for j in 1..=np {
                for k in 0..nh {
                    let row = self.lay.row_h + (j - 1) * nh + k;
                    let src = (j - 1) * nh + k;
                    for c in 0..nuf {
                        *qp.a_mut(row, c) = self.ws.h_jac[src * nuf + c];
                    }
                    *qp.a_mut(row, t0 + j - 1) = -1.0;
                    qp.b[row] = -self.ws.h_val[src];
                }
            }
        }
        for k in 0..self.lay.n_slack {
            let row = self.lay.row_s + k;
            *qp.a_mut(row, nuf + k) = -1.0;
            qp.b[row] = 0.0;
        }
    }

    /// Stationarity, complementarity and hard-constraint violation at the
    /// current point with the QP's multipliers.
    fn kkt_residual(&self) -> f64 {
        let (nuf, m) = (self.lay.nuf, self.ws.qp.m);
        let z = &self.ws.solver.z;
        let mut res: f64 = 0.0;
        for c in 0..nuf {
            let mut v = self.ws.grad[c];
            for row in 0..m {
                v += self.ws.qp.a[c * m + row] * z[row];
            }
            res = res.max(v.abs());
        }
        // Row slack at (d = 0, s = current violation): b - A (0, s).
        for j in 0..self.lay.np {
            let top = self.stage_max(j);
            for k in 0..self.lay.nh {
                let row = self.lay.row_h + j * self.lay.nh + k;
                // At d = 0 the epigraph variable sits on the largest term.
                res = res.max(z[row] * (self.ws.qp.b[row] + top).max(0.0));
            }
        }
        for row in 0..self.lay.row_h {
            let hard_row = row < self.lay.row_g
                || (row < self.lay.row_x
                    && self
                        .lay
                        .g_price
                        .is_hard((row - self.lay.row_g) % self.lay.ng))
                || (row >= self.lay.row_x
                    && self
                        .lay
                        .x_price
                        .is_hard((row - self.lay.row_x) % self.lay.state_rows.len()));
            let mut slack = self.ws.qp.b[row];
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
    /// multipliers are in `self.ws.solver`. False (Clarabel's turn) when the
    /// start is infeasible (a hard row violated) or the method cannot finish.
    fn solve_by_active_set(&mut self) -> bool {
        // Each of its iterations is a dense solve of order up to 2 * nvar and
        // adds or drops one row: cheap for the small QPs it is for, not for
        // long horizons whose steps reach many input bounds (measured on the
        // arm at Np = Nc = 10, 60 variables: 2.5x slower than Clarabel, ~40
        // iterations a QP; on the cart-pole at Np = 50 it was 4.6x faster,
        // so the limit is a compromise).
        if self.lay.nvar > ACTIVE_SET_MAX_VARIABLES {
            return false;
        }
        if self.st.active_pause > 0 {
            // It failed recently on this problem: Clarabel's turn for a while.
            self.st.active_pause -= 1;
            return false;
        }
        if !self.ws.qp.is_finite() {
            return false;
        }
        let (nuf, np, nh) = (self.lay.nuf, self.lay.np, self.lay.nh);
        self.ws.start_x.fill(0.0);
        self.ws.start_w.clear();
        // Each soft class's slack at its stage's largest violation (the QP's
        // slack is penalty-scaled: its column holds -1/penalty).
        let groups = [
            (self.lay.g_slack, &self.lay.g_price, self.lay.row_g),
            (self.lay.x_slack, &self.lay.x_price, self.lay.row_x),
        ];
        for (slack, price, first_row) in groups {
            let Some(s0) = slack else { continue };
            let rows = price.rows();
            for j in 0..np {
                for c in 0..price.classes() {
                    let col = s0 + j * price.classes() + c;
                    let (worst_row, worst) = (0..rows)
                        .filter(|&r| price.class(r) == Some(c))
                        .map(|r| first_row + j * rows + r)
                        .map(|r| (r, -self.ws.qp.b[r]))
                        .fold((usize::MAX, 0.0), |b, c| if c.1 > b.1 { c } else { b });
                    if worst_row == usize::MAX {
                        // No violation: the slack sits on its lower bound.
                        self.ws.start_w.push(self.lay.row_s + (col - nuf));
                    } else {
                        // a d - s / penalty <= b at d = 0.
                        self.ws.start_x[col] = worst * price.penalty(c);
                        self.ws.start_w.push(worst_row);
                    }
                }
            }
        }
        if let Some(t0) = self.lay.tau {
            for j in 0..np {
                let top = self.stage_top(j);
                self.ws.start_x[t0 + j] = self.ws.h_val[j * nh + top];
                self.ws.start_w.push(self.lay.row_h + j * nh + top);
            }
        }
        let cap = 3 * self.lay.nvar + 10;
        let pinned = self.ws.start_w.len();
        // Warm start: the rows of the last solution that are active here too
        // (an input left on its bound, a state row on its limit).
        let m = self.ws.qp.m;
        for &r in &self.st.last_w {
            if self.ws.start_w.len() == self.lay.nvar || self.ws.start_w.contains(&r) {
                continue;
            }
            let ax: f64 = (0..self.lay.nvar)
                .map(|c| self.ws.qp.a[c * m + r] * self.ws.start_x[c])
                .sum();
            if (self.ws.qp.b[r] - ax).abs() <= 1e-12 * (1.0 + self.ws.qp.b[r].abs()) {
                self.ws.start_w.push(r);
            }
        }
        let mut solved = self
            .ws
            .active
            .solve(&self.ws.qp, &self.ws.start_x, &self.ws.start_w, cap);
        if !solved && self.ws.start_w.len() > pinned {
            // The warm rows may be dependent: once more without them.
            self.ws.start_w.truncate(pinned);
            solved = self
                .ws
                .active
                .solve(&self.ws.qp, &self.ws.start_x, &self.ws.start_w, cap);
        }
        self.st.last_w.clear();
        if !solved {
            if self.lay.nvar > ACTIVE_SET_NO_PAUSE_VARIABLES {
                self.st.active_pause = ACTIVE_SET_PAUSE;
            }
            return false;
        }
        self.st
            .last_w
            .extend_from_slice(self.ws.active.working_set());
        self.ws.solver.x.copy_from_slice(&self.ws.active.x);
        self.ws.solver.z.copy_from_slice(&self.ws.active.z);
        true
    }

    /// The index of stage `j + 1`'s largest term at the linearisation point.
    fn stage_top(&self, j: usize) -> usize {
        let terms = &self.ws.h_val[j * self.lay.nh..(j + 1) * self.lay.nh];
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
        self.ws.h_val[j * self.lay.nh..(j + 1) * self.lay.nh]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The change of the max part predicted by its linearisation along the
    /// QP's step: `sum_j max_k (h_jk + G_jk d) - max_k h_jk`.
    fn linearised_max_change(&self) -> f64 {
        let (nuf, nh) = (self.lay.nuf, self.lay.nh);
        let d = &self.ws.solver.x;
        let mut total = 0.0;
        for j in 0..self.lay.np {
            let mut top = f64::NEG_INFINITY;
            for k in 0..nh {
                let src = j * nh + k;
                let mut v = self.ws.h_val[src];
                for c in 0..nuf {
                    v += self.ws.h_jac[src * nuf + c] * d[c];
                }
                top = top.max(v);
            }
            if nh > 0 {
                total += top - self.stage_max(j);
            }
        }
        total
    }

    /// The violation part of the merit function (the hard rows' at the
    /// merit penalties `g_pen`, `x_pen`, and the soft rows' price) for the
    /// rows linearised at the QP's step (input increments only, no slack).
    fn linearised_violation(&self, g_pen: f64, x_pen: f64) -> f64 {
        let (nuf, m) = (self.lay.nuf, self.ws.qp.m);
        let d = &self.ws.solver.x;
        let row_value = |row: usize| {
            let mut v = -self.ws.qp.b[row];
            for c in 0..nuf {
                v += self.ws.qp.a[c * m + row] * d[c];
            }
            v
        };
        let mut total = 0.0;
        for j in 0..self.lay.np {
            for (price, first_row, pen) in [
                (&self.lay.g_price, self.lay.row_g, g_pen),
                (&self.lay.x_price, self.lay.row_x, x_pen),
            ] {
                let rows = price.rows();
                if rows > 0 {
                    let (hard, soft) =
                        price.stage_violation(|r| row_value(first_row + j * rows + r));
                    total += pen * hard + soft;
                }
            }
        }
        total
    }
}

/// The column of the slack that row `row` of stage `j` (from 1) shares, for
/// a group whose slacks start at `slack0`; `None` for a hard row.
fn slack_col(slack0: Option<usize>, price: &Pricing, j: usize, row: usize) -> Option<usize> {
    Some(slack0? + (j - 1) * price.classes() + price.class(row)?)
}

/// The largest condensed QP the active-set method is tried on.
const ACTIVE_SET_MAX_VARIABLES: usize = 64;

/// After a failure of the active-set method on a QP of more than
/// [`ACTIVE_SET_NO_PAUSE_VARIABLES`] variables (usually its iteration cap on
/// a step that reaches many bounds), the next QPs go to Clarabel directly:
/// such QPs come in runs, and each failure costs a full set of iterations.
const ACTIVE_SET_PAUSE: usize = 16;

/// Up to this size a failure costs less than an interior-point solve, and
/// the next QP is the active-set method's again (on the paper's arm, 14
/// variables, pausing raised the two-iteration setting's p95 step time).
const ACTIVE_SET_NO_PAUSE_VARIABLES: usize = 32;

/// The dual numbers the few-inputs pass evaluates the constraints, the
/// residuals and the max part on, over `N` input directions.
struct DirectBuffers<const N: usize> {
    g: Vec<Fwd64<N>>,
    r: Vec<Fwd64<N>>,
    h: Vec<Fwd64<N>>,
    h2: Vec<Dual2SVec64<N>>,
}

impl<const N: usize> DirectBuffers<N> {
    fn new(ng: usize, nr: usize, nh: usize) -> Self {
        let zero = Fwd64::<N>::from(0.0);
        Self {
            g: vec![zero; ng],
            r: vec![zero; nr],
            h: vec![zero; nh],
            h2: vec![Dual2SVec64::<N>::from(0.0); nh],
        }
    }
}

/// The few-inputs path's buffers at the direction count that `Nc * nu`
/// free inputs need (exactly up to 4, [`DIRECT_INPUTS`] above), or the
/// general path when there are more.
enum Direct {
    W1(DirectBuffers<1>),
    W2(DirectBuffers<2>),
    W3(DirectBuffers<3>),
    W4(DirectBuffers<4>),
    W8(DirectBuffers<DIRECT_INPUTS>),
    General,
}

impl Direct {
    fn new(nuf: usize, ng: usize, nr: usize, nh: usize) -> Self {
        match nuf {
            1 => Self::W1(DirectBuffers::new(ng, nr, nh)),
            2 => Self::W2(DirectBuffers::new(ng, nr, nh)),
            3 => Self::W3(DirectBuffers::new(ng, nr, nh)),
            4 => Self::W4(DirectBuffers::new(ng, nr, nh)),
            5..=DIRECT_INPUTS => Self::W8(DirectBuffers::new(ng, nr, nh)),
            _ => Self::General,
        }
    }

    fn is_general(&self) -> bool {
        matches!(self, Self::General)
    }
}

#[cfg(test)]
mod tests {
    //! The few-inputs path and the general path compute the same condensed
    //! quantities by different routes (dual numbers through the horizon
    //! versus per-stage Jacobians chained by matrix products); they must agree.
    use super::*;
    use crate::problem::cost::Parted;
    use crate::sqp::driver::Plan;
    use crate::{
        Cost, Discretized, Dynamics, Integrator, MaxTerms, NoConstraints, Number, Plain, Softening,
        WithMaxTerms,
    };
    use std::time::Instant;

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
        fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 2>, w: &f64) -> D {
            let (j, t, x, u) = (s.index, s.t, s.x, s.u);
            let e = x[0] - (t * 0.5).sin();
            let du = s.du();
            e * e * e * e * *w
                + x[1] * x[1] * (0.1 * j as f64)
                + u[0] * u[1] * 0.05
                + (u[0] * x[0]).sin() * 0.2
                // Input moves, coupled to the state and the input.
                + (du[0] * x[1]).sin() * 0.3
                + du[1] * du[1] * u[0] * 0.7
                + s.u_prev[0] * s.u_prev[1] * 0.4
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
        fn evaluate<D: Number>(&self, s: &Stage<'_, D, 2, 2>, out: &mut [D]) {
            let (t, x, u) = (s.t, s.x, s.u);
            out[0] = x[0] * x[0] + x[1] * x[1] - 4.0 + t;
            out[1] = u[0] * x[1] - 1.0 + (s.u_prev[1] * x[0]).sin() * 0.5;
        }
    }

    /// A smooth stage cost plus a max of three smooth terms, one clearly on top.
    struct WithMax;

    impl Cost<2, 2> for WithMax {
        type Weights = f64;
        fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 2>, _w: &f64) -> D {
            let (x, u) = (s.x, s.u);
            (x[0] - 0.3) * (x[0] - 0.3) + x[1] * x[1] * 0.1 + (u[0] * u[0] + u[1] * u[1]) * 0.01
        }
    }

    impl MaxTerms<2, 2> for WithMax {
        fn max_term_count(&self) -> usize {
            3
        }
        fn max_terms<D: Number>(&self, s: &Stage<'_, D, 2, 2>, w: &f64, out: &mut [D]) {
            let (x, u) = (s.x, s.u);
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
                3,
                SVector::from([0.2f64.min(umax), (-0.1f64).max(-umax)]),
                RowPrices {
                    constraints: Pricing::new([]),
                    state_bounds: Pricing::of_state_bounds(&xb, settings.state_bound_softening),
                },
            );
            let x0 = SVector::from([0.4, -0.3]);
            assert!(ss.rollout(&model, &x0, false));
            let problem = Problem {
                model: &model,
                cost: &Parted::<_, WithMaxTerms>::new(&WithMax, true),
                constraints: &NoConstraints,
                w: &0.5,
                settings: &settings,
                input_bounds: &ub,
                state_bounds: &xb,
                t0: 0.0,
                dt: 0.2,
                last_input: &SVector::zeros(),
                threads: None,
            };
            assert!(ss.linearize(&problem));
            ss.build_qp(&ub, &xb);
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
            let mine = ss.ws.solver.x.clone();
            let mine_objective = objective(&ss.ws.qp, &mine);
            ss.ws
                .solver
                .solve(&ss.ws.qp)
                .expect("Clarabel solves the QP");
            let reference = objective(&ss.ws.qp, &ss.ws.solver.x);
            assert!(
                (mine_objective - reference).abs() <= 1e-7 * (1.0 + reference.abs()),
                "{umax} {xmax}: {mine_objective} vs {reference}"
            );
            for (a, b) in mine[..ss.lay.nuf].iter().zip(&ss.ws.solver.x) {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + a.abs()),
                    "{umax} {xmax}: {mine:?} vs {:?}",
                    ss.ws.solver.x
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
                    3,
                    0,
                    SVector::from([0.1, -0.1]),
                    RowPrices {
                        constraints: Pricing::new([]),
                        state_bounds: Pricing::new([]),
                    },
                );
                ss.st.speculate = speculate;
                let mut x = SVector::from([0.9, -0.4]);
                let mut trace = Vec::new();
                for k in 0..6 {
                    let problem = Problem {
                        model: &model,
                        cost: &Parted::<_, WithMaxTerms>::new(&WithMax, true),
                        constraints: &NoConstraints,
                        w: &0.5,
                        settings: &settings,
                        input_bounds: &ub,
                        state_bounds: &xb,
                        t0: 0.2 * k as f64,
                        dt: 0.2,
                        last_input: &SVector::zeros(),
                        threads: None,
                    };
                    let r = crate::sqp::driver::solve(&mut ss, &problem, &x, Instant::now(), false);
                    let u = ss.first_input();
                    trace.push((r.sqp_iterations, u));
                    x = model.predict(&x, &u);
                }
                (trace, ss.st.speculated)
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
                0,
                0,
                SVector::from([0.3, -0.2]),
                RowPrices {
                    constraints: Pricing::of_constraints(&Ring, settings.constraint_softening),
                    state_bounds: Pricing::new([]),
                },
            );
            for (k, v) in ss.st.u.iter_mut().enumerate() {
                *v = 0.3 - 0.17 * k as f64;
            }
            let x0 = SVector::from([0.4, -0.3]);
            let last_input = SVector::from([0.15, -0.25]);
            assert!(ss.rollout(&model, &x0, false));
            let problem = Problem {
                model: &model,
                cost: &Parted::<_, Plain>::new(&Quartic, true),
                constraints: &Ring,
                w: &1.5,
                settings: &settings,
                input_bounds: &ub,
                state_bounds: &xb,
                t0: 0.7,
                dt: 0.2,
                last_input: &last_input,
                threads: None,
            };
            assert!(ss.linearize(&problem));
            let general = (
                ss.ws.grad.clone(),
                ss.ws.hess.clone(),
                ss.ws.sens.clone(),
                ss.ws.g_jac.clone(),
                ss.ws.g_val.clone(),
            );
            assert!(ss.linearize_direct(&problem, &mut DirectBuffers::<4>::new(ss.lay.ng, 0, 0)));
            let direct = (
                ss.ws.grad.clone(),
                ss.ws.hess.clone(),
                ss.ws.sens.clone(),
                ss.ws.g_jac.clone(),
                ss.ws.g_val.clone(),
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

            // Against central differences: the gradient and the constraint
            // rows of the objective and constraints as functions of the
            // free inputs (the previous inputs follow them, the first
            // stage's is the constant last input). The condensed Hessian
            // leaves out the dynamics' curvature: it is checked on a linear
            // model below.
            let nuf = ss.lay.nuf;
            let h = 1e-6;
            let base = ss.st.u.clone();
            let at = |ss: &mut SingleShooting<2, 2>, c: usize, d: f64| {
                ss.st.u.copy_from_slice(&base);
                ss.st.u[c] += d;
                assert!(ss.rollout(&model, &x0, false));
                let objective = ss.merit(&problem).objective;
                assert!(ss.linearize(&problem));
                (objective, ss.ws.grad.clone(), ss.ws.g_val.clone())
            };
            for c in 0..nuf {
                let (fp, _, vp) = at(&mut ss, c, h);
                let (fm, _, vm) = at(&mut ss, c, -h);
                let fd = (fp - fm) / (2.0 * h);
                let g = general.0[c];
                assert!(
                    (fd - g).abs() <= 1e-6 * (1.0 + g.abs()),
                    "gradient {c}: {g} vs {fd} (np {np}, nc {nc})"
                );
                for row in 0..vp.len() {
                    let fd = (vp[row] - vm[row]) / (2.0 * h);
                    let jv = general.3[row * nuf + c];
                    assert!(
                        (fd - jv).abs() <= 1e-6 * (1.0 + jv.abs()),
                        "constraint row {row}, input {c}: {jv} vs {fd} (np {np}, nc {nc})"
                    );
                }
            }
        }
    }

    /// `x+ = A x + B u` with two inputs.
    #[derive(Clone, Copy)]
    struct LinearPair;

    impl Model<2, 2> for LinearPair {
        fn sample_time(&self) -> f64 {
            0.2
        }
        fn predict<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 2>) -> SVector<D, 2> {
            SVector::from([
                x[0] + x[1] * 0.2 + u[0] * 0.02 - u[1] * 0.01,
                x[1] * 0.9 - x[0] * 0.1 + u[0] * 0.2 + u[1] * 0.05,
            ])
        }
    }

    /// On a linear model the condensed Hessian is the objective's: both
    /// paths' Hessians, with the blocks of the previous inputs (held ones
    /// too), equal central differences of the gradient.
    #[test]
    fn previous_input_hessian_matches_finite_differences() {
        for (np, nc) in [(4, 1), (5, 2), (4, 4)] {
            let settings = Settings::with_horizons(np, nc);
            let ub = Bounds::<2>::unbounded();
            let xb = Bounds::<2>::unbounded();
            let mut ss = SingleShooting::<2, 2>::new(
                &settings,
                &ub,
                &xb,
                0,
                0,
                SVector::zeros(),
                RowPrices {
                    constraints: Pricing::new([]),
                    state_bounds: Pricing::new([]),
                },
            );
            let x0 = SVector::from([0.4, -0.3]);
            let last_input = SVector::from([0.15, -0.25]);
            let problem = Problem {
                model: &LinearPair,
                cost: &Parted::<_, Plain>::new(&Quartic, true),
                constraints: &NoConstraints,
                w: &1.5,
                settings: &settings,
                input_bounds: &ub,
                state_bounds: &xb,
                t0: 0.7,
                dt: 0.2,
                last_input: &last_input,
                threads: None,
            };
            let nuf = ss.lay.nuf;
            let base: Vec<f64> = (0..nuf).map(|k| 0.3 - 0.17 * k as f64).collect();
            let h = 1e-5;
            for direct in [false, true] {
                let at = |ss: &mut SingleShooting<2, 2>, c: Option<usize>, d: f64| {
                    ss.st.u.copy_from_slice(&base);
                    if let Some(c) = c {
                        ss.st.u[c] += d;
                    }
                    assert!(ss.rollout(&LinearPair, &x0, false));
                    if direct {
                        assert!(
                            ss.linearize_direct(&problem, &mut DirectBuffers::<8>::new(0, 0, 0))
                        );
                    } else {
                        assert!(ss.linearize(&problem));
                    }
                    (ss.ws.grad.clone(), ss.ws.hess.clone())
                };
                let (_, hess) = at(&mut ss, None, 0.0);
                for c in 0..nuf {
                    let (gp, _) = at(&mut ss, Some(c), h);
                    let (gm, _) = at(&mut ss, Some(c), -h);
                    for r in 0..nuf {
                        let fd = (gp[r] - gm[r]) / (2.0 * h);
                        let hv = hess[c * nuf + r];
                        assert!(
                            (fd - hv).abs() <= 1e-6 * (1.0 + hv.abs()),
                            "direct {direct}, hessian ({r}, {c}): {hv} vs {fd} (np {np}, nc {nc})"
                        );
                    }
                }
            }
        }
    }
}
