//! Multiple shooting's QP solved by the stage-structured interior point of
//! [`crate::ocp_qp`], whose Newton systems cost time linear in the horizon.
//!
//! Multiple shooting pairs each stage's cost and rows with `(x_j, u_{j-1})`,
//! the state a step reaches and the input that reached it; the Riccati QP
//! pairs `(x_k, u_k)`. On the QP's feasible set `dx_j = A dx_{j-1} + B du +
//! d` holds exactly, so each stage's input part and its rows are rewritten
//! onto the preceding stage by that substitution: the cross term
//! `dx_j' H_xu du` becomes `dx_{j-1}' A' H_xu du + du' B' H_xu du + d' H_xu
//! du`, and a row `c' dx_j + e' du` becomes `(A' c)' dx_{j-1} + (B' c + e)'
//! du + c' d`. The two QPs have the same feasible set and the same objective
//! on it, hence the same solution and the same inequality multipliers; the
//! dynamics' multipliers, which the substitution changes, are recovered in
//! multiple shooting's own form by a backward pass over the states'
//! stationarity, so that the line search and the KKT test read the same
//! multipliers whichever solver ran.
//!
//! A stage that reads the previous input `u_{j-2}` (an input-move
//! penalty, a rate bound) keeps that part as the Riccati QP's previous-input
//! blocks at stage `j - 1` (`s_vx`, `s_uv`, `rows_v`): the substitution
//! rewrites `dx_j' H_xp dv` into `dv' H_px A dx_{j-1} + du' B' H_xp dv + d'
//! H_xp dv`, and the own block `H_pp` and its gradient go to stage `j - 2`,
//! whose input `u_{j-2}` is.
//!
//! Soft rows keep multiple shooting's pricing: the rows of one class share a
//! stage-local slack, scaled as in the Clarabel layout (cost 1, coefficient
//! `-1 / penalty` in each row: with the penalty as its cost the interior
//! point's first steps are cut to nothing), and the max terms share a
//! stage-local epigraph variable.

// Stage blocks over several parallel arrays read best with indices.
#![allow(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};

use super::{Layout, MultipleShooting};
use crate::Bounds;
use crate::ocp_qp::{IpmSettings, OcpQp, OcpQpError, OcpQpSolver, OcpQpStatus, StageDims};
use crate::report::QpFailure;
use crate::sqp::Pricing;

/// The Riccati QP's data and solver, and where multiple shooting's rows sit
/// in it.
pub(super) struct Structured<const NX: usize, const NU: usize> {
    qp: OcpQp<NX, NU>,
    solver: OcpQpSolver<NX, NU>,
    /// Per state-bound side: its index among the soft sides (a general row
    /// with the class's slack), or `None` for a hard side (a box bound).
    soft_side: Vec<Option<usize>>,
    /// The input box (in the solver's units).
    input_bounds: Bounds<NU>,
    /// The tightest tolerances, those a converging SQP needs.
    finest: IpmSettings,
    /// Whether the tolerances follow the SQP's KKT residual
    /// ([`Self::follow`]); tests that compare steps with Clarabel's keep the
    /// finest.
    adaptive: bool,
    /// The absolute accuracy asked of the next QP (0: the finest).
    target: f64,
    /// Whether every QP of this control step is solved to the finest
    /// tolerances (a cold start's, [`crate::sqp`]'s `solve_qps_fully`).
    pub fully: bool,
    /// Below this KKT residual (a multiple of the SQP's tolerance) the QPs
    /// are solved to the finest: the last iterations' steps must be exact
    /// for the SQP to reach its tolerance rather than stop short of it on
    /// the merit's rounding.
    near: f64,
    /// Whether every QP is solved to the finest: asked for
    /// ([`crate::QpAccuracy::Full`]), or the stages read the previous
    /// input, whose coupled recursion loses digits that a coarse QP's
    /// warm-started refinement does not recover.
    always_full: bool,
    /// Whether the last solve succeeded at tolerances coarser than the
    /// finest.
    coarse: bool,
    /// Whether the next QP (only) starts from the last one's multipliers
    /// ([`OcpQpSolver::solve_warm`]): within one control step's SQP
    /// iterations the QPs change little.
    pub warm: bool,
}

/// An SQP iterate with KKT residual `r` asks its next QP for an accuracy
/// of `FORCING * r` (an inexact Newton method's forcing term)...
const FORCING: f64 = 0.1;
/// ... but never less than this, relative to the QP's scales.
const LOOSEST: f64 = 1e-1;
/// Within this factor of the SQP's KKT tolerance, QPs are solved to the
/// finest ([`Structured::follow`]).
const NEAR: f64 = 100.0;

/// Where a stage's rows and locals start: `(g rows, max-term rows, soft
/// state rows)` and `(g slacks, epigraph, state slacks)`.
#[derive(Clone, Copy)]
struct Offsets {
    h_row: usize,
    x_row: usize,
    tau: usize,
    x_local: usize,
}

fn offsets(lay: &Layout, g_classes: usize, k: usize) -> Offsets {
    // Stage `k` carries the rows of multiple shooting's stage `k + 1`
    // (rewritten onto it) and the soft state rows of its own state.
    let carries = k < lay.np;
    let (ng, nh) = if carries { (lay.ng, lay.nh) } else { (0, 0) };
    let (gc, tau) = if carries {
        (g_classes, usize::from(lay.nh > 0))
    } else {
        (0, 0)
    };
    Offsets {
        h_row: ng,
        x_row: ng + nh,
        tau: gc,
        x_local: gc + tau,
    }
}

impl<const NX: usize, const NU: usize> Structured<NX, NU> {
    /// The QP's shape and its constant parts (the slacks' and epigraph's
    /// costs and coefficients, the soft state rows' coefficients).
    pub fn new(
        lay: &Layout,
        input_bounds: &Bounds<NU>,
        state_rows: &[(usize, bool)],
        (g_price, x_price): (&Pricing, &Pricing),
        (kkt_tolerance, accuracy): (f64, crate::QpAccuracy),
    ) -> Self {
        let (gc, xc) = (g_price.classes(), x_price.classes());
        let mut soft_side = Vec::with_capacity(state_rows.len());
        let mut n_soft = 0;
        for k in 0..state_rows.len() {
            if x_price.class(k).is_some() {
                soft_side.push(Some(n_soft));
                n_soft += 1;
            } else {
                soft_side.push(None);
            }
        }
        let dims = |k: usize| {
            let o = offsets(lay, gc, k);
            let own = k >= 1;
            StageDims {
                rows: o.x_row + if own { n_soft } else { 0 },
                locals: o.x_local + if own { xc } else { 0 },
            }
        };
        let mut qp = OcpQp::<NX, NU>::new(lay.np, dims);
        for k in 0..=lay.np {
            let o = offsets(lay, gc, k);
            let st = &mut qp.stages[k];
            let locals = st.local_cost.len();
            if k < lay.np {
                for c in 0..gc {
                    st.local_cost[c] = 1.0;
                    st.local_bounds.lower[c] = 0.0;
                }
                for r in 0..lay.ng {
                    if let Some(c) = g_price.class(r) {
                        st.rows_e[r * locals + c] = -1.0 / g_price.penalty(c);
                    }
                }
                if lay.nh > 0 {
                    st.local_cost[o.tau] = 1.0;
                    for r in 0..lay.nh {
                        st.rows_e[(o.h_row + r) * locals + o.tau] = -1.0;
                    }
                }
            }
            if k >= 1 {
                for c in 0..xc {
                    st.local_cost[o.x_local + c] = 1.0;
                    st.local_bounds.lower[o.x_local + c] = 0.0;
                }
                for (side, &(i, upper)) in state_rows.iter().enumerate() {
                    if let (Some(s), Some(c)) = (soft_side[side], x_price.class(side)) {
                        let row = o.x_row + s;
                        st.rows_x[row][i] = if upper { 1.0 } else { -1.0 };
                        st.rows_e[row * locals + o.x_local + c] = -1.0 / x_price.penalty(c);
                    }
                }
            }
        }
        // The finest accuracy: the SQP's line search and KKT test read the
        // step and multipliers to about that of its own tolerances; tighter
        // ones cost iterations at a complementarity that rounding already
        // limits. [`Self::follow`] coarsens it while the SQP is far from a
        // solution. An SQP asked for a KKT residual below them gets a tenth
        // of its tolerance.
        let finer = 0.1 * kkt_tolerance;
        let settings = IpmSettings {
            tol_stationarity: 1e-9f64.min(finer),
            tol_feasibility: 1e-10f64.min(finer),
            tol_complementarity: 1e-10f64.min(finer),
            ..IpmSettings::default()
        };
        #[cfg(not(test))]
        let adaptive = true;
        // Steps compared with Clarabel's come from QPs at the finest.
        #[cfg(test)]
        let adaptive =
            !TIGHT.with(std::cell::Cell::get) && COMPARISON.with(|c| c.borrow().is_none());
        // A comparison of steps with Clarabel's (at 1e-10) asks for more
        // digits.
        #[cfg(test)]
        let settings = if TIGHT.with(std::cell::Cell::get) {
            IpmSettings {
                tol_stationarity: 1e-11,
                tol_feasibility: 1e-11,
                tol_complementarity: 1e-13,
                ..settings
            }
        } else {
            settings
        };
        Self {
            solver: OcpQpSolver::new(&qp, settings),
            qp,
            soft_side,
            input_bounds: *input_bounds,
            finest: settings,
            adaptive,
            target: 0.0,
            fully: false,
            near: NEAR * kkt_tolerance,
            always_full: lay.cost_prev || lay.g_prev || accuracy == crate::QpAccuracy::Full,
            coarse: false,
            warm: false,
        }
    }

    /// Sets the following QPs' accuracy from the KKT residual `r` of the
    /// SQP's latest iterate: far from a solution the step need not be exact
    /// (its line search and the next linearisation correct it), and every
    /// interior-point iteration saved there is a whole factorisation of the
    /// horizon. The tolerances tighten with the residual, and are the
    /// finest within [`NEAR`] times the SQP's KKT tolerance and throughout
    /// a step asked to solve its QPs fully, so the SQP's own convergence
    /// test is unaffected.
    pub fn follow(&mut self, r: f64) {
        if self.adaptive {
            self.target = if r.is_finite() && r > self.near && !self.fully && !self.always_full {
                FORCING * r
            } else {
                0.0
            };
        }
    }

    /// Asks the next QP for the finest tolerances; true when the last one
    /// was solved (by the interior point) to coarser ones. The same QP
    /// solved again starts from the coarse solution's multipliers.
    pub fn tighten(&mut self) -> bool {
        self.target = 0.0;
        self.warm = self.coarse;
        std::mem::take(&mut self.coarse)
    }

    /// The tolerances for `self.qp`: the absolute accuracy [`Self::follow`]
    /// asks for, relative to the QP's scales, between the finest and
    /// [`LOOSEST`].
    fn tolerances(&self) -> IpmSettings {
        let f = self.finest;
        if self.target == 0.0 {
            return f;
        }
        let (scale_d, scale_p) = self.qp.scales();
        let d = (self.target / scale_d).min(LOOSEST);
        let p = (self.target / scale_p).min(LOOSEST);
        IpmSettings {
            tol_stationarity: f.tol_stationarity.max(d),
            tol_feasibility: f.tol_feasibility.max(p),
            tol_complementarity: f.tol_complementarity.max(d),
            ..f
        }
    }
}

impl<const NX: usize, const NU: usize> MultipleShooting<NX, NU> {
    /// Solves the QP that multiple shooting's linearisation, bounds and
    /// right-hand sides (as [`Self::fill_qp_vectors`] leaves them) describe,
    /// and writes its step and multipliers into the Clarabel layout
    /// (`solver.x`, `solver.z`).
    pub(super) fn solve_structured(&mut self, reg: f64) -> Result<(), QpFailure> {
        let Some(mut st) = self.structured.take() else {
            return Err(QpFailure::Numerical);
        };
        self.load_structured(&mut st, reg);
        let tolerances = st.tolerances();
        st.solver.set_settings(tolerances);
        st.coarse = false;
        let mut iterations = 0;
        let solved = if std::mem::take(&mut st.warm) {
            let warm = st.solver.solve_warm(&st.qp);
            // A warm start that ends short of a solution (rare: at tight
            // tolerances, on a factorisation that fails near the end) is
            // retried cold before the QP goes to Clarabel.
            if matches!(
                warm,
                Ok(OcpQpStatus::NumericalError | OcpQpStatus::MaxIterations)
            ) {
                iterations += st.solver.solution().iterations;
                st.solver.solve(&st.qp)
            } else {
                warm
            }
        } else {
            st.solver.solve(&st.qp)
        };
        iterations += st.solver.solution().iterations;
        let result = match solved {
            Ok(OcpQpStatus::Solved | OcpQpStatus::AlmostSolved) => {
                self.unload_structured(&st, reg);
                st.coarse = tolerances != st.finest;
                Ok(())
            }
            Ok(OcpQpStatus::Infeasible) => Err(QpFailure::Infeasible),
            Ok(OcpQpStatus::MaxIterations) => Err(QpFailure::NotConverged),
            Ok(_) => Err(QpFailure::Numerical),
            Err(OcpQpError::NonFinite { .. }) => Err(QpFailure::NonFiniteData),
            Err(_) => Err(QpFailure::Numerical),
        };
        self.solver.iterations = iterations as u32;
        self.structured = Some(st);
        result
    }

    /// The previous-input blocks `(H_px, H_up, H_pp)` of stage `j`'s
    /// Hessian (rows `p`, columns `x`; rows `u`, columns `p`; `p` square),
    /// when the cost reads the previous input.
    fn previous_blocks(
        hess: &[f64],
        k: usize,
        j: usize,
    ) -> (
        SMatrix<f64, NU, NX>,
        SMatrix<f64, NU, NU>,
        SMatrix<f64, NU, NU>,
    ) {
        let h = &hess[(j - 1) * k * k..j * k * k];
        let pr = NX + NU;
        (
            SMatrix::from_fn(|l, c| h[c * k + pr + l]),
            SMatrix::from_fn(|l, l2| h[(pr + l2) * k + NX + l]),
            SMatrix::from_fn(|l, l2| h[(pr + l2) * k + pr + l]),
        )
    }

    /// The stage blocks `(H_xx, H_ux, H_uu)` of stage `j`'s Hessian.
    fn stage_blocks(
        hess: &[f64],
        k: usize,
        j: usize,
    ) -> (
        SMatrix<f64, NX, NX>,
        SMatrix<f64, NU, NX>,
        SMatrix<f64, NU, NU>,
    ) {
        let h = &hess[(j - 1) * k * k..j * k * k];
        (
            SMatrix::from_fn(|r, c| h[c * k + r]),
            SMatrix::from_fn(|l, c| h[c * k + NX + l]),
            SMatrix::from_fn(|l, l2| h[(NX + l2) * k + NX + l]),
        )
    }

    fn load_structured(&self, st: &mut Structured<NX, NU>, reg: f64) {
        let input_bounds = st.input_bounds;
        let lay = self.lay;
        let gc = self.g_price.classes();
        let b_rhs = &self.solver.b;
        let nsr = self.state_rows.len();
        let eye_x = SMatrix::<f64, NX, NX>::identity() * reg;
        let eye_u = SMatrix::<f64, NU, NU>::identity() * reg;
        for k in 0..lay.np {
            let j = k + 1;
            let o = offsets(&lay, gc, k);
            let (a, b, d) = (self.a[k], self.b[k], self.defect[j]);
            let (hxx, hux, huu) = Self::stage_blocks(&self.hess, lay.kh, j);
            let hub = hux * b;
            let s = &mut st.qp.stages[k];
            s.a = a;
            s.b = b;
            s.b_offset = d;
            s.s_ux = hux * a;
            s.r_uu = huu + hub + hub.transpose() + eye_u;
            s.r_u = SVector::<f64, NU>::from_column_slice(&self.grad_u[k * NU..j * NU]) + hux * d;
            let u = SVector::<f64, NU>::from_column_slice(&self.u[k * NU..j * NU]);
            s.u_bounds.lower = input_bounds.lower() - u;
            s.u_bounds.upper = input_bounds.upper() - u;
            // The previous input is a variable from the second stage on.
            let prev = k >= 1;
            for r in 0..lay.ng {
                let src = (j - 1) * lay.ng + r;
                let c = self.g_jx[src];
                s.rows_x[r] = a.tr_mul(&c);
                s.rows_u[r] = b.tr_mul(&c) + self.g_ju[src];
                if lay.g_prev && prev {
                    s.rows_v[r] = self.g_jp[src];
                }
                s.row_bounds.upper[r] = b_rhs[self.row_g + src] - c.dot(&d);
            }
            for r in 0..lay.nh {
                let src = (j - 1) * lay.nh + r;
                let c = self.h_jx[src];
                s.rows_x[o.h_row + r] = a.tr_mul(&c);
                s.rows_u[o.h_row + r] = b.tr_mul(&c) + self.h_ju[src];
                if lay.cost_prev && prev {
                    s.rows_v[o.h_row + r] = self.h_jp[src];
                }
                s.row_bounds.upper[o.h_row + r] = b_rhs[self.row_h + src] - c.dot(&d);
            }
            if lay.cost_prev && prev {
                let (hpx, hup, hpp) = Self::previous_blocks(&self.hess, lay.kh, j);
                s.s_vx = hpx * a;
                s.s_uv = hup + (hpx * b).transpose();
                let before = &mut st.qp.stages[k - 1];
                before.r_uu += hpp;
                before.r_u += hpx * d;
            }
            // The state's own part of stage `j` sits at stage `j`.
            let s = &mut st.qp.stages[j];
            s.q_xx = hxx + eye_x;
            s.q_x = self.grad_x[j];
            let ox = offsets(&lay, gc, j).x_row;
            for (side, &(i, upper)) in self.state_rows.iter().enumerate() {
                let rhs = b_rhs[self.row_x + (j - 1) * nsr + side];
                match st.soft_side[side] {
                    Some(n) => s.row_bounds.upper[ox + n] = rhs,
                    None if upper => s.x_bounds.upper[i] = rhs,
                    None => s.x_bounds.lower[i] = -rhs,
                }
            }
        }
    }

    /// The step and multipliers in the Clarabel layout.
    fn unload_structured(&mut self, st: &Structured<NX, NU>, reg: f64) {
        let lay = self.lay;
        let (gc, xc) = (self.g_price.classes(), self.x_price.classes());
        let nsr = self.state_rows.len();
        let sol = st.solver.solution();
        let (x, z) = (&mut self.solver.x, &mut self.solver.z);
        for k in 0..lay.np {
            x[k * NU..(k + 1) * NU].copy_from_slice(sol.stages[k].u.as_slice());
        }
        for j in 1..=lay.np {
            let xc0 = lay.x_col::<NX>(j);
            x[xc0..xc0 + NX].copy_from_slice(sol.stages[j].x.as_slice());
        }
        // The slack locals are the Clarabel layout's slack columns, and
        // their bound multipliers the sign rows' multipliers.
        let mut sign_row = self.row_s;
        if let Some(s0) = lay.g_slack {
            for j in 1..=lay.np {
                let so = &sol.stages[j - 1];
                for c in 0..gc {
                    x[s0 + (j - 1) * gc + c] = so.locals[c];
                    z[sign_row + (j - 1) * gc + c] = so.local_multipliers.lower[c];
                }
            }
            sign_row += lay.np * gc;
        }
        if let Some(s0) = lay.x_slack {
            for j in 1..=lay.np {
                let so = &sol.stages[j];
                let o = offsets(&lay, gc, j).x_local;
                for c in 0..xc {
                    x[s0 + (j - 1) * xc + c] = so.locals[o + c];
                    z[sign_row + (j - 1) * xc + c] = so.local_multipliers.lower[o + c];
                }
            }
        }
        if let Some(t0) = lay.tau {
            for j in 1..=lay.np {
                x[t0 + j - 1] = sol.stages[j - 1].locals[offsets(&lay, gc, j - 1).tau];
            }
        }
        for (n, &(col, upper)) in self.input_rows.iter().enumerate() {
            let m = &sol.stages[col / NU].u_multipliers;
            let side = if upper { &m.upper } else { &m.lower };
            z[self.row_in + n] = side[col % NU];
        }
        for j in 1..=lay.np {
            let so = &sol.stages[j - 1];
            let o = offsets(&lay, gc, j - 1);
            for r in 0..lay.ng {
                z[self.row_g + (j - 1) * lay.ng + r] = so.row_multipliers.upper[r];
            }
            for r in 0..lay.nh {
                z[self.row_h + (j - 1) * lay.nh + r] = so.row_multipliers.upper[o.h_row + r];
            }
            let own = &sol.stages[j];
            let ox = offsets(&lay, gc, j).x_row;
            for (side, &(i, upper)) in self.state_rows.iter().enumerate() {
                z[self.row_x + (j - 1) * nsr + side] = match st.soft_side[side] {
                    Some(n) => own.row_multipliers.upper[ox + n],
                    None if upper => own.x_multipliers.upper[i],
                    None => own.x_multipliers.lower[i],
                };
            }
        }
        // The dynamics' multipliers from the states' stationarity, last
        // stage first: `z_j = A_j' z_{j+1} - (H dx + g + rows' z)_x`.
        let mut next = SVector::<f64, NX>::zeros();
        for j in (1..=lay.np).rev() {
            let (hxx, hux, _) = Self::stage_blocks(&self.hess, lay.kh, j);
            let (dx, du) = (sol.stages[j].x, sol.stages[j - 1].u);
            let mut gx = hxx * dx + hux.tr_mul(&du) + dx * reg + self.grad_x[j];
            if lay.cost_prev && j >= 2 {
                let (hpx, _, _) = Self::previous_blocks(&self.hess, lay.kh, j);
                gx += hpx.tr_mul(&sol.stages[j - 2].u);
            }
            for r in 0..lay.ng {
                let src = (j - 1) * lay.ng + r;
                gx += self.g_jx[src] * z[self.row_g + src];
            }
            for r in 0..lay.nh {
                let src = (j - 1) * lay.nh + r;
                gx += self.h_jx[src] * z[self.row_h + src];
            }
            for (side, &(i, upper)) in self.state_rows.iter().enumerate() {
                let zr = z[self.row_x + (j - 1) * nsr + side];
                gx[i] += if upper { zr } else { -zr };
            }
            let zj = if j < lay.np {
                self.a[j].tr_mul(&next) - gx
            } else {
                -gx
            };
            z[(j - 1) * NX..j * NX].copy_from_slice(zj.as_slice());
            next = zj;
        }
    }
}

#[cfg(test)]
thread_local! {
    /// When set, every QP the Riccati path serves is also solved by Clarabel
    /// and the two are compared (tests only).
    static COMPARISON: std::cell::RefCell<Option<Vec<Comparison>>> =
        const { std::cell::RefCell::new(None) };
}

#[cfg(test)]
thread_local! {
    /// Whether the Riccati QPs built on this thread solve to tighter
    /// tolerances (tests only).
    static TIGHT: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// One QP solved by both solvers.
#[cfg(test)]
#[derive(Clone, Copy, Debug)]
pub(super) struct Comparison {
    /// Whether each solver solved it.
    riccati_solved: bool,
    clarabel_solved: bool,
    /// The largest difference of the steps in the inputs and states (what
    /// the line search moves along), relative to the largest entry (at
    /// least 1). Slacks count in price units, which scale their rounding.
    step: f64,
    /// The KKT residual of each solution in the Clarabel layout.
    kkt: f64,
    reference_kkt: f64,
    /// The reference's strict-complementarity margin: the smallest, over
    /// the inequality rows, of the larger of slack and multiplier. Near
    /// zero a row is weakly active, and interior-point solutions at a
    /// complementarity `mu` may differ by about `sqrt(mu)` there.
    margin: f64,
    /// Inequality rows whose multiplier exceeds 1e-6 (the active set's
    /// size, so that a test can tell that bounds and rows were active).
    active: usize,
}

#[cfg(test)]
pub(super) fn comparing() -> bool {
    COMPARISON.with(|c| c.borrow().is_some())
}

#[cfg(test)]
impl<const NX: usize, const NU: usize> MultipleShooting<NX, NU> {
    /// Solves the QP with Clarabel, then with the Riccati QP, records the
    /// differences, and leaves Clarabel's solution (so that both runs of a
    /// comparison follow the reference's iterates).
    pub(super) fn compare_qp_solvers(&mut self, reg: f64) -> Result<(), QpFailure> {
        self.assemble_p(reg);
        let reference = self.solver.solve(self.p_asm.values(), self.a_asm.values());
        let (x_ref, z_ref) = (self.solver.x.clone(), self.solver.z.clone());
        let riccati = self.solve_structured(reg);
        let rel = |a: &[f64], b: &[f64]| {
            let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
                / scale
        };
        // The KKT residual of a solution in the Clarabel layout's own terms
        // (`P x + q + A' z`, the rows' feasibility, the complementarity and
        // the sign of the multipliers), relative to the data's scale.
        let kkt = |x: &[f64], z: &[f64]| {
            let mut g = self.solver.q.clone();
            for ((r, c), v) in self.p_asm.entries().iter().zip(self.p_asm.values()) {
                g[*r] += v * x[*c];
                if r != c {
                    g[*c] += v * x[*r];
                }
            }
            let mut ax = vec![0.0; z.len()];
            for ((r, c), v) in self.a_asm.entries().iter().zip(self.a_asm.values()) {
                g[*c] += v * z[*r];
                ax[*r] += v * x[*c];
            }
            let mut res = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for r in 0..z.len() {
                let slack = self.solver.b[r] - ax[r];
                if r < self.rows_eq {
                    res = res.max(slack.abs());
                } else {
                    res = res
                        .max((-slack).max(0.0))
                        .max((-z[r]).max(0.0))
                        .max((slack * z[r]).abs());
                }
            }
            let scale = self
                .solver
                .q
                .iter()
                .chain(&self.solver.b)
                .fold(1.0f64, |m, v| m.max(v.abs()));
            res / scale
        };
        let ncols = self.lay.nuf + self.lay.np * NX;
        // How far the reference is from degeneracy: the smallest, over the
        // inequality rows, of the larger of slack and multiplier.
        let mut ax = vec![0.0; z_ref.len()];
        for ((r, c), v) in self.a_asm.entries().iter().zip(self.a_asm.values()) {
            ax[*r] += v * x_ref[*c];
        }
        let margin = (self.rows_eq..z_ref.len())
            .map(|r| (self.solver.b[r] - ax[r]).max(z_ref[r]))
            .fold(f64::INFINITY, f64::min);
        let record = Comparison {
            riccati_solved: riccati.is_ok(),
            clarabel_solved: reference.is_ok(),
            step: rel(&self.solver.x[..ncols], &x_ref[..ncols]),
            kkt: kkt(&self.solver.x, &self.solver.z),
            reference_kkt: kkt(&x_ref, &z_ref),
            margin,
            active: z_ref[self.rows_eq..].iter().filter(|z| **z > 1e-6).count(),
        };
        COMPARISON.with(|c| {
            if let Some(log) = c.borrow_mut().as_mut() {
                log.push(record);
            }
        });
        self.solver.x.copy_from_slice(&x_ref);
        self.solver.z.copy_from_slice(&z_ref);
        reference
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::SVector;

    use super::{COMPARISON, Comparison, TIGHT};
    use crate::{
        Bounds, Constraint, Controller, Cost, Fixed, Formulation, MaxTerms, Model, Number,
        QpMethod, Settings, Softening, Stage, Status,
    };

    /// A unicycle (position, heading; speed and turn rate), explicit Euler
    /// in 4 substeps of a 0.1 s sample.
    #[derive(Clone, Copy)]
    struct Unicycle;

    impl Model<3, 2> for Unicycle {
        fn sample_time(&self) -> f64 {
            0.1
        }

        fn predict<D: Number>(&self, x: &SVector<D, 3>, u: &SVector<D, 2>) -> SVector<D, 3> {
            let h = 0.025;
            let mut s = *x;
            for _ in 0..4 {
                s = SVector::from([
                    s[0] + s[2].cos() * u[0] * h,
                    s[1] + s[2].sin() * u[0] * h,
                    s[2] + u[1] * h,
                ]);
            }
            s
        }
    }

    /// Drives to `(2, 0.3)`; the cross term couples each state with the
    /// input that reached it, the max part penalises the larger of two
    /// lateral excursions. With `moves`, the cost also penalises input
    /// moves and the second max term reads the turn rate's move, so that
    /// stages couple to the previous input.
    #[derive(Clone, Copy)]
    struct Goal {
        moves: bool,
    }

    impl Cost<3, 2> for Goal {
        type Weights = f64;

        fn stage<D: Number>(&self, s: &Stage<'_, D, 3, 2>, w: &f64) -> D {
            let (x, u) = (s.x, s.u);
            let (ex, ey) = (x[0] - 2.0, x[1] - 0.3);
            let cross = x[2] + u[1] * 0.5;
            let l = ex * ex + ey * ey + cross * cross * 0.2 + (u[0] * u[0] + u[1] * u[1]) * *w;
            if self.moves {
                let du = s.du();
                let turn = du[1] + x[2] * 0.2;
                l + du[0] * du[0] * 0.3 + turn * turn * 0.1
            } else {
                l
            }
        }

        fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 3>, _w: &f64) -> D {
            let (ex, ey) = (x[0] - 2.0, x[1] - 0.3);
            (ex * ex + ey * ey) * 5.0
        }

        fn uses_previous_input(&self) -> Option<bool> {
            Some(self.moves)
        }
    }

    impl MaxTerms<3, 2> for Goal {
        fn max_term_count(&self) -> usize {
            2
        }

        fn max_terms<D: Number>(&self, s: &Stage<'_, D, 3, 2>, _w: &f64, out: &mut [D]) {
            out[0] = (s.x[1] - 0.5) * 2.0;
            out[1] = (s.x[2] + s.u[1] * 0.1) * 0.5 - 0.2;
            if self.moves {
                out[1] += s.du()[1] * 0.05;
            }
        }
    }

    /// A round obstacle on the way (soft, its own price), and a hard wall
    /// `y <= 0.8`.
    #[derive(Clone, Copy)]
    struct Obstacle;

    impl Constraint<3, 2> for Obstacle {
        fn count(&self) -> usize {
            2
        }

        fn evaluate<D: Number>(&self, s: &Stage<'_, D, 3, 2>, out: &mut [D]) {
            let (dx, dy) = (s.x[0] - 1.0, s.x[1] - 0.1);
            out[0] = D::from(0.3 * 0.3) - dx * dx - dy * dy;
            out[1] = s.x[1] - 0.8;
        }

        fn softening(&self, row: usize) -> Option<Softening> {
            Some(if row == 0 {
                Softening::Soft { penalty: 50.0 }
            } else {
                Softening::Hard
            })
        }

        fn uses_previous_input(&self) -> Option<bool> {
            Some(false)
        }
    }

    /// A closed loop's steps: the input and the step's status. With
    /// `moves`, the cost reads the previous input and the turn rate's moves
    /// are bounded (hard).
    fn controller(
        np: usize,
        qp: QpMethod,
        state: Bounds<3>,
        regularization: f64,
        cap: usize,
        moves: bool,
    ) -> impl FnMut(&SVector<f64, 3>) -> (SVector<f64, 2>, Status) {
        let settings = Settings::builder()
            .prediction_horizon(np)
            .control_horizon(np)
            .formulation(Formulation::MultipleShooting)
            .qp_method(qp)
            .max_iterations(cap)
            .regularization(regularization)
            .build()
            .expect("valid settings");
        let rate = SVector::from([f64::INFINITY, if moves { 0.4 } else { f64::INFINITY }]);
        let mut c = Controller::builder(Unicycle, Goal { moves }, Fixed(0.05))
            .max_terms()
            .input_rate_bounds(rate, Softening::Hard)
            .expect("valid rate bounds")
            .settings(settings)
            .input_bounds(
                Bounds::new(
                    "input",
                    SVector::from([0.0, -1.5]),
                    SVector::from([1.2, 1.5]),
                )
                .expect("valid bounds"),
            )
            .state_bounds(state)
            .constraints(Obstacle)
            .build()
            .expect("valid controller");
        let mut k = 0;
        move |x| {
            let step = c.step(k as f64 * 0.1, x).expect("a step");
            k += 1;
            (step.input, step.report.status)
        }
    }

    fn state_bounds() -> Bounds<3> {
        // A soft heading limit at its own price and a hard one below.
        Bounds::new(
            "state",
            SVector::from([-1.0, -0.5, -0.6]),
            SVector::from([3.0, 2.0, 0.6]),
        )
        .and_then(|b| b.soft_upper(2, 20.0))
        .and_then(|b| b.hard(1))
        .expect("valid bounds")
    }

    /// Runs `steps` closed-loop steps with every QP solved by both solvers.
    fn compared(
        np: usize,
        steps: usize,
        state: Bounds<3>,
        regularization: f64,
        tight: bool,
        moves: bool,
    ) -> Vec<Comparison> {
        COMPARISON.with(|c| *c.borrow_mut() = Some(Vec::new()));
        TIGHT.with(|t| t.set(tight));
        let mut step = controller(np, QpMethod::Riccati, state, regularization, 8, moves);
        let mut x = SVector::zeros();
        for _ in 0..steps {
            let (u, _) = step(&x);
            x = Unicycle.predict(&x, &u);
        }
        COMPARISON
            .with(|c| c.borrow_mut().take())
            .expect("recording")
    }

    #[test]
    fn riccati_solutions_meet_the_kkt_conditions_of_clarabels_form() {
        // The residual is computed from the matrices assembled for
        // Clarabel, not from the Riccati QP's data: it checks the rewriting
        // onto the preceding stage and the recovered multipliers.
        for (np, moves) in [
            (3, false),
            (12, false),
            (30, false),
            (3, true),
            (12, true),
            (30, true),
        ] {
            let log = compared(np, 12, state_bounds(), 1e-6, false, moves);
            assert!(log.len() >= 12, "Np {np}: {} QPs", log.len());
            let mut active = 0;
            for (i, c) in log.iter().enumerate() {
                assert!(
                    c.clarabel_solved && c.riccati_solved,
                    "Np {np}, QP {i}: {c:?}"
                );
                // The Riccati QP stops at a stationarity of 1e-9 and a
                // mean complementarity of 1e-10; one row's product may
                // exceed the mean by up to the number of rows.
                assert!(c.kkt <= 1e-7, "Np {np}, QP {i}: {c:?}");
                assert!(c.reference_kkt <= 1e-7, "Np {np}, QP {i}: {c:?}");
                // Both are solutions to their tolerances; where rows are
                // weakly active (the margin near zero) or the regularisation
                // is a direction's only curvature, such solutions may differ
                // by far more than their residuals.
                assert!(c.step <= 1e-3, "Np {np}, QP {i}: {c:?}");
                active = active.max(c.active);
            }
            // The input box, the obstacle and the bounds were in play.
            assert!(active >= 3, "Np {np}: at most {active} active rows");
        }
    }

    #[test]
    fn riccati_steps_match_clarabel_on_strictly_complementary_qps() {
        // Well-determined: every direction has curvature 1e-2 at least.
        let mut strict = 0;
        // Not Np = 30 with moves: at these tight tolerances (complementarity
        // 1e-13) its hard rate rows' barrier weights cost the coupled
        // recursion more digits than it has, and a QP is left to Clarabel.
        for (np, moves) in [(3, false), (12, false), (30, false), (3, true), (12, true)] {
            for c in compared(np, 12, state_bounds(), 1e-2, true, moves) {
                assert!(
                    c.clarabel_solved && c.riccati_solved,
                    "Np {np}, moves {moves}: {c:?}"
                );
                if c.margin >= 1e-2 {
                    strict += 1;
                    // The multipliers are not compared: with more rows
                    // active than the step has free entries they are not
                    // unique (the KKT test above checks them).
                    assert!(c.step <= 1e-8, "Np {np}: {c:?}");
                }
            }
        }
        assert!(strict >= 10, "{strict} strictly complementary QPs");
    }

    #[test]
    fn riccati_and_clarabel_agree_on_infeasible_qps() {
        // A hard heading window that the start violates: the first QPs
        // cannot meet it within one step at the turn-rate limit.
        let state = Bounds::new(
            "state",
            SVector::from([-1.0, -0.5, 1.0]),
            SVector::from([3.0, 2.0, 1.05]),
        )
        .and_then(|b| b.hard(0))
        .and_then(|b| b.hard(1))
        .and_then(|b| b.hard(2))
        .expect("valid bounds");
        let log = compared(6, 2, state, 1e-6, false, true);
        assert!(!log.is_empty());
        assert!(log.iter().any(|c| !c.clarabel_solved), "{log:?}");
        for c in &log {
            assert_eq!(c.riccati_solved, c.clarabel_solved, "{c:?}");
        }
    }

    #[test]
    fn riccati_closed_loop_follows_clarabel() {
        // Solved to convergence: the Riccati path's QPs are solved only as
        // accurately as the SQP's progress needs, so the iterates on the
        // way differ from Clarabel's, but both converge to the same plans.
        for moves in [false, true] {
            let mut a = controller(15, QpMethod::Riccati, state_bounds(), 1e-6, 40, moves);
            let mut b = controller(15, QpMethod::Clarabel, state_bounds(), 1e-6, 40, moves);
            let (mut xa, mut xb) = (SVector::<f64, 3>::zeros(), SVector::<f64, 3>::zeros());
            for k in 0..15 {
                let ((ua, sa), (ub, sb)) = (a(&xa), b(&xb));
                assert_eq!(
                    (sa, sb),
                    (Status::Converged, Status::Converged),
                    "moves {moves}, step {k}"
                );
                // Both plans meet the SQP's KKT tolerance (1e-6); with the
                // move penalty's weaker curvature along slow input changes they
                // differ by a few times it.
                let tol = if moves { 1e-5 } else { 1e-6 };
                assert!(
                    (ua - ub).amax() <= tol,
                    "moves {moves}, step {k}: {ua:?} against {ub:?}"
                );
                xa = Unicycle.predict(&xa, &ua);
                xb = Unicycle.predict(&xb, &ub);
            }
        }
    }
}
