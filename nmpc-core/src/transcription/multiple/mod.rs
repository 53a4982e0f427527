//! Multiple shooting: the states `x_1..x_Np` are decision variables beside
//! the `Nc * nu` free inputs, the dynamics are equality constraints, and each
//! SQP iteration solves one sparse QP whose size, and whose factorisation's
//! cost, grow linearly with the horizon. The SQP driver
//! ([`crate::sqp::driver`]) runs the iterations over the roles in [`roles`];
//! real-time iteration's preparation and feedback phases are here.

// Dense blocks over several parallel arrays read best with indices.
#![allow(clippy::needless_range_loop)]

use std::time::Duration;

use nalgebra::{SMatrix, SVector};

use crate::problem::cost::Objective;
use crate::qp::{Assembler, SparseQpSolver};
use crate::report::{NonFinite, Report, Status};
use crate::sqp::driver::{self, LineSearch, Transcription};
use crate::sqp::{self, Pricing, Problem, RowPrices};
use crate::transcription::{Prediction, input_rows};

mod roles;
use crate::{Bounds, Constraint, IterationRecord, Model, Settings};

mod stages;
mod structured;
mod threads;

use stages::{DynamicsOut, MeritAt, MeritOut, RowsOut, StageMerit, StageScratch, StagesOut};
use structured::Structured;
pub(crate) use threads::{Job, Threads, run_threaded};

/// The largest diagonal damping the SQP's adaptive regularisation adds.
const MAX_REGULARIZATION: f64 = 1.0;

/// The most iterations a step's log keeps (steps allocate nothing).
const LOG_CAPACITY: usize = 1000;

/// The QP's variable layout.
#[derive(Clone, Copy, Debug)]
struct Layout {
    np: usize,
    nc: usize,
    nuf: usize,
    ng: usize,
    nh: usize,
    g_slack: Option<usize>,
    x_slack: Option<usize>,
    tau: Option<usize>,
    n_slack: usize,
    /// Whether the cost (and its max part) and the constraints read the
    /// previous input, which couples each stage to `u_{j-2}`.
    cost_prev: bool,
    g_prev: bool,
    /// The order of a stage's Hessian block: `(x_j, u_{j-1})`, and
    /// `u_{j-2}` after them when the cost reads it.
    kh: usize,
}

impl Layout {
    fn x_col<const NX: usize>(&self, j: usize) -> usize {
        self.nuf + (j - 1) * NX
    }
}

pub(crate) struct MultipleShooting<const NX: usize, const NU: usize> {
    lay: Layout,
    input_rows: Vec<(usize, bool)>,
    state_rows: Vec<(usize, bool)>,
    /// The prices of the constraint rows and of the state rows; each soft
    /// class has a slack per stage, at `slack0 + (j - 1) * classes + class`.
    g_price: Pricing,
    x_price: Pricing,
    rows_eq: usize,
    row_in: usize,
    row_g: usize,
    row_x: usize,
    row_h: usize,
    row_s: usize,

    u: Vec<f64>,
    u_trial: Vec<f64>,
    xs: Vec<SVector<f64, NX>>,
    xs_trial: Vec<SVector<f64, NX>>,
    us: Vec<SVector<f64, NU>>,
    /// The defects and stage inputs of the last trial point, and its
    /// merit: an accepted trial becomes the current point without being
    /// evaluated again.
    us_trial: Vec<SVector<f64, NU>>,
    defect_trial: Vec<SVector<f64, NX>>,
    trial_merit: Option<Merit>,
    /// This step's QPs that the Riccati path failed on and Clarabel solved.
    rescues: usize,
    a: Vec<SMatrix<f64, NX, NX>>,
    b: Vec<SMatrix<f64, NX, NU>>,
    /// `F(x_i, u_i)` from the last linearisation of the dynamics.
    next: Vec<SVector<f64, NX>>,
    /// The merit's terms per stage, at the point it last evaluated.
    terms: Vec<StageMerit>,
    defect: Vec<SVector<f64, NX>>,
    /// Per stage: gradient and Hessian in `(x_j, u_{j-1}[, u_{j-2}])`,
    /// `Layout::kh` square.
    grad_x: Vec<SVector<f64, NX>>,
    grad_u: Vec<f64>,
    /// Per stage: the cost's gradient in its own input and in the previous
    /// one, summed into `grad_u` after the stages.
    grad_own: Vec<SVector<f64, NU>>,
    grad_prev: Vec<SVector<f64, NU>>,
    hess: Vec<f64>,
    g_val: Vec<f64>,
    g_jx: Vec<SVector<f64, NX>>,
    g_ju: Vec<SVector<f64, NU>>,
    g_jp: Vec<SVector<f64, NU>>,
    h_val: Vec<f64>,
    h_jx: Vec<SVector<f64, NX>>,
    h_ju: Vec<SVector<f64, NU>>,
    h_jp: Vec<SVector<f64, NU>>,
    /// One stage linearisation's scratch per thread.
    scratch: Vec<StageScratch<NX, NU>>,
    p_asm: Assembler,
    a_asm: Assembler,
    solver: SparseQpSolver,
    pred: Prediction<NX, NU>,
    has_states: bool,
    shift_pending: bool,
    /// The merit's penalties, grown with the QP's multipliers: per stage
    /// on its defects (entry `j - 1` prices the defect into `x_j`), and on
    /// the hard rows of the constraints and of the state bounds.
    eq_pen: Vec<f64>,
    g_merit: f64,
    x_merit: f64,
    /// The penalties of the step's last accepted iteration (`eq_pen`, then
    /// `[g_merit, x_merit]`); at the step's start zeros, or under real-time
    /// iteration the defects' from what the step before asked for.
    committed_eq: Vec<f64>,
    committed: [f64; 2],
    /// Per stage: the defects' penalty the latest QP's multipliers asked
    /// for.
    eq_needed: Vec<f64>,
    /// Whether one penalty prices every stage's defects
    /// ([`crate::DefectPricing::Uniform`]).
    uniform_prices: bool,
    /// The merit at the current point.
    current: Merit,
    /// The step's adaptive regularisation.
    reg: f64,
    lag: Vec<f64>,
    act: Vec<f64>,
    /// A real-time iteration's preparation phase, waiting for its feedback.
    prepared: Option<Result<Prepared, Status>>,
    /// The last step's iterations, within the capacity set at build.
    log: Vec<IterationRecord>,
    /// Per stage: the largest max-term at the last linearisation.
    top_terms: Vec<usize>,
    /// Per inequality row: whether the last QP's multiplier was positive.
    active_rows: Vec<bool>,
    /// The Riccati QP, when it solves the QPs in Clarabel's place.
    structured: Option<Box<Structured<NX, NU>>>,
}

/// What a real-time iteration's preparation phase leaves for its feedback
/// phase: the merit at the prepared point.
#[derive(Clone, Copy, Debug)]
struct Prepared {
    merit: Merit,
}

#[derive(Clone, Copy, Debug)]
struct Merit {
    objective: f64,
    defect: f64,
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
        defect: f64::NAN,
        g_violation: f64::NAN,
        x_violation: f64::NAN,
        soft: f64::NAN,
        max_violation: f64::NAN,
    };
}

impl<const NX: usize, const NU: usize> MultipleShooting<NX, NU> {
    #[expect(
        clippy::too_many_arguments,
        reason = "the controller's build hands over each part it validated"
    )]
    pub fn new(
        settings: &Settings,
        input_bounds: &Bounds<NU>,
        state_bounds: &Bounds<NX>,
        nh: usize,
        (cost_prev, g_prev): (bool, bool),
        initial_input: SVector<f64, NU>,
        prices: RowPrices,
        riccati: bool,
    ) -> Self {
        let RowPrices {
            constraints: g_price,
            state_bounds: x_price,
        } = prices;
        let ng = g_price.rows();
        let kh = NX + NU + if cost_prev { NU } else { 0 };
        let np = settings.prediction_horizon;
        let nc = settings.control_horizon;
        let nuf = nc * NU;
        let input_rows = input_rows(input_bounds, nc);
        let state_rows = state_bounds.finite_sides();
        debug_assert_eq!(x_price.rows(), state_rows.len());
        let mut nvar = nuf + np * NX;
        let mut slacks = |classes: usize| {
            (classes > 0).then(|| {
                nvar += np * classes;
                nvar - np * classes
            })
        };
        let g_slack = slacks(g_price.classes());
        let x_slack = slacks(x_price.classes());
        let n_slack = nvar - nuf - np * NX;
        let tau = if nh > 0 {
            nvar += np;
            Some(nvar - np)
        } else {
            None
        };
        let lay = Layout {
            np,
            nc,
            nuf,
            ng,
            nh,
            g_slack,
            x_slack,
            tau,
            n_slack,
            cost_prev,
            g_prev,
            kh,
        };
        let rows_eq = np * NX;
        let row_in = rows_eq;
        let row_g = row_in + input_rows.len();
        let row_x = row_g + np * ng;
        let row_h = row_x + np * state_rows.len();
        let row_s = row_h + np * nh;
        let m = row_s + n_slack;
        let mut u = vec![0.0; nuf];
        for blk in 0..nc {
            u[blk * NU..(blk + 1) * NU].copy_from_slice(initial_input.as_slice());
        }
        let mut me = Self {
            lay,
            input_rows,
            state_rows,
            g_price,
            x_price,
            rows_eq,
            row_in,
            row_g,
            row_x,
            row_h,
            row_s,
            u_trial: u.clone(),
            u,
            xs: vec![SVector::zeros(); np + 1],
            xs_trial: vec![SVector::zeros(); np + 1],
            us: vec![SVector::zeros(); np],
            us_trial: vec![SVector::zeros(); np],
            defect_trial: vec![SVector::zeros(); np + 1],
            trial_merit: None,
            rescues: 0,
            a: vec![SMatrix::zeros(); np],
            b: vec![SMatrix::zeros(); np],
            next: vec![SVector::zeros(); np],
            terms: vec![StageMerit::default(); np],
            defect: vec![SVector::zeros(); np + 1],
            grad_x: vec![SVector::zeros(); np + 1],
            grad_u: vec![0.0; nuf],
            grad_own: vec![SVector::zeros(); np],
            grad_prev: vec![SVector::zeros(); np],
            hess: vec![0.0; np * kh * kh],
            g_val: vec![0.0; np * ng],
            g_jx: vec![SVector::zeros(); np * ng],
            g_ju: vec![SVector::zeros(); np * ng],
            g_jp: vec![SVector::zeros(); np * ng],
            h_val: vec![0.0; np * nh],
            h_jx: vec![SVector::zeros(); np * nh],
            h_ju: vec![SVector::zeros(); np * nh],
            h_jp: vec![SVector::zeros(); np * nh],
            scratch: vec![StageScratch::new(&lay)],
            p_asm: Assembler::recording(),
            a_asm: Assembler::recording(),
            solver: SparseQpSolver::new(0, 0, 0, &[], &[]),
            pred: Prediction::new(np),
            has_states: false,
            shift_pending: false,
            eq_pen: vec![0.0; np],
            g_merit: 0.0,
            x_merit: 0.0,
            committed_eq: vec![0.0; np],
            committed: [0.0; 2],
            eq_needed: vec![0.0; np],
            uniform_prices: settings.defect_pricing == crate::DefectPricing::Uniform,
            current: Merit::NONE,
            reg: settings.regularization,
            lag: vec![0.0; nuf + np * NX],
            act: vec![0.0; m],
            prepared: None,
            log: Vec::with_capacity(
                settings
                    .max_iterations
                    .max(settings.cold_start_max_iterations)
                    .clamp(1, LOG_CAPACITY),
            ),
            top_terms: vec![0; np],
            active_rows: vec![false; m - rows_eq],
            structured: None,
        };
        // Record the structure with the assembly routines themselves.
        me.assemble_p(1.0);
        me.assemble_a();
        me.p_asm.finish_recording();
        me.a_asm.finish_recording();
        // Clarabel's wrapper also holds the right-hand sides, the step and
        // the multipliers in the layout the line search reads, whichever
        // solver fills them (it builds Clarabel itself only at a first solve).
        me.solver = SparseQpSolver::new(nvar, m, rows_eq, me.p_asm.entries(), me.a_asm.entries());
        if riccati {
            debug_assert!(riccati_structure(np, nc).is_ok());
            me.structured = Some(Box::new(Structured::new(
                &me.lay,
                input_bounds,
                &me.state_rows,
                (&me.g_price, &me.x_price),
                (settings.kkt_tolerance, settings.qp_accuracy),
            )));
        }
        me
    }

    #[inline]
    fn block(&self, i: usize) -> usize {
        i.min(self.lay.nc - 1)
    }

    fn stage_input(u: &[f64], off: usize) -> SVector<f64, NU> {
        SVector::from_column_slice(&u[off..off + NU])
    }

    /// The Hessian's structure and values: per stage the upper triangle of the
    /// `(x_j, u_{j-1})` block (inputs shared by blocked stages accumulate in
    /// the values), then a diagonal floor on every input and state.
    fn assemble_p(&mut self, reg: f64) {
        let lay = self.lay;
        let k = lay.kh;
        // The stage block's previous-input rows: `u_{j-2}` after `u_{j-1}`.
        let pr = NX + NU;
        self.p_asm.begin();
        // u-u blocks: one per input block, summed over the stages that use it
        // (as `u_{j-1}`, and as `u_{j-2}` when the cost reads it; a held
        // input is both).
        for blk in 0..lay.nc {
            for c in 0..NU {
                for r in 0..=c {
                    let mut v = 0.0;
                    for j in 1..=lay.np {
                        let h = &self.hess[(j - 1) * k * k..j * k * k];
                        let own = self.block(j - 1) == blk;
                        let prev = lay.cost_prev && j >= 2 && self.block(j - 2) == blk;
                        if own {
                            v += h[(NX + c) * k + NX + r];
                        }
                        if prev {
                            v += h[(pr + c) * k + pr + r];
                        }
                        if own && prev {
                            v += h[(pr + c) * k + NX + r] + h[(NX + c) * k + pr + r];
                        }
                    }
                    if r == c {
                        v += reg;
                    }
                    self.p_asm.put(blk * NU + r, blk * NU + c, v);
                }
            }
        }
        // The blocks coupling two neighbouring input blocks: stage j with
        // `u_{j-1}` and `u_{j-2}` in different blocks (j - 1 < Nc).
        if lay.cost_prev {
            for j in 2..=lay.np {
                let (bu, bp) = (self.block(j - 1), self.block(j - 2));
                if bu == bp {
                    continue;
                }
                let h = &self.hess[(j - 1) * k * k..j * k * k];
                // Rows of `u_{j-2}` (smaller columns), columns of `u_{j-1}`.
                for c in 0..NU {
                    for r in 0..NU {
                        self.p_asm
                            .put(bp * NU + r, bu * NU + c, h[(NX + c) * k + pr + r]);
                    }
                }
            }
        }
        for j in 1..=lay.np {
            let h = &self.hess[(j - 1) * k * k..j * k * k];
            let xc = lay.x_col::<NX>(j);
            let uc = self.block(j - 1) * NU;
            let held = lay.cost_prev && j >= 2 && self.block(j - 2) == self.block(j - 1);
            // u (rows, smaller columns) - x (columns) cross block; a held
            // input's previous-input cross block adds to it.
            for c in 0..NX {
                for r in 0..NU {
                    let mut v = h[c * k + NX + r];
                    if held {
                        v += h[c * k + pr + r];
                    }
                    self.p_asm.put(uc + r, xc + c, v);
                }
            }
            if lay.cost_prev && j >= 2 && !held {
                let pc = self.block(j - 2) * NU;
                for c in 0..NX {
                    for r in 0..NU {
                        self.p_asm.put(pc + r, xc + c, h[c * k + pr + r]);
                    }
                }
            }
            for c in 0..NX {
                for r in 0..=c {
                    let v = h[c * k + r] + if r == c { reg } else { 0.0 };
                    self.p_asm.put(xc + r, xc + c, v);
                }
            }
        }
    }

    /// The constraint matrix: dynamics, input box, nonlinear rows, state
    /// bounds, max-term rows, slack signs.
    fn assemble_a(&mut self) {
        let lay = self.lay;
        self.a_asm.begin();
        // Column-major order is not needed: the solver sorts once.
        for j in 1..=lay.np {
            let row0 = (j - 1) * NX;
            let xc = lay.x_col::<NX>(j);
            let uc = self.block(j - 1) * NU;
            for i in 0..NX {
                self.a_asm.put(row0 + i, xc + i, 1.0);
            }
            if j >= 2 {
                let xp = lay.x_col::<NX>(j - 1);
                let a = self.a[j - 1];
                for c in 0..NX {
                    for r in 0..NX {
                        self.a_asm.put(row0 + r, xp + c, -a[(r, c)]);
                    }
                }
            }
            let b = self.b[j - 1];
            for c in 0..NU {
                for r in 0..NX {
                    self.a_asm.put(row0 + r, uc + c, -b[(r, c)]);
                }
            }
        }
        for k in 0..self.input_rows.len() {
            let (col, upper) = self.input_rows[k];
            self.a_asm
                .put(self.row_in + k, col, if upper { 1.0 } else { -1.0 });
        }
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            for r in 0..lay.ng {
                let row = self.row_g + (j - 1) * lay.ng + r;
                let src = (j - 1) * lay.ng + r;
                for i in 0..NX {
                    self.a_asm.put(row, xc + i, self.g_jx[src][i]);
                }
                self.put_input_jacobian(row, j, lay.g_prev, self.g_ju[src], self.g_jp[src]);
                if let (Some(s0), Some(c)) = (lay.g_slack, self.g_price.class(r)) {
                    let col = s0 + (j - 1) * self.g_price.classes() + c;
                    self.a_asm.put(row, col, -1.0 / self.g_price.penalty(c));
                }
            }
        }
        let nsr = self.state_rows.len();
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            for k in 0..nsr {
                let (i, upper) = self.state_rows[k];
                let row = self.row_x + (j - 1) * nsr + k;
                self.a_asm.put(row, xc + i, if upper { 1.0 } else { -1.0 });
                if let (Some(s0), Some(c)) = (lay.x_slack, self.x_price.class(k)) {
                    let col = s0 + (j - 1) * self.x_price.classes() + c;
                    self.a_asm.put(row, col, -1.0 / self.x_price.penalty(c));
                }
            }
        }
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            for k in 0..lay.nh {
                let row = self.row_h + (j - 1) * lay.nh + k;
                let src = (j - 1) * lay.nh + k;
                for i in 0..NX {
                    self.a_asm.put(row, xc + i, self.h_jx[src][i]);
                }
                self.put_input_jacobian(row, j, lay.cost_prev, self.h_ju[src], self.h_jp[src]);
                if let Some(t0) = lay.tau {
                    self.a_asm.put(row, t0 + j - 1, -1.0);
                }
            }
        }
        for k in 0..lay.n_slack {
            self.a_asm
                .put(self.row_s + k, lay.nuf + lay.np * NX + k, -1.0);
        }
    }

    /// A row's entries in the input columns of stage `j`: its derivatives in
    /// `u_{j-1}`, and in `u_{j-2}` when the row reads it (added to the same
    /// columns for a held input).
    fn put_input_jacobian(
        &mut self,
        row: usize,
        j: usize,
        prev: bool,
        du: SVector<f64, NU>,
        dp: SVector<f64, NU>,
    ) {
        let uc = self.block(j - 1) * NU;
        let prev = prev && j >= 2;
        let held = prev && self.block(j - 2) == self.block(j - 1);
        for i in 0..NU {
            let v = if held { du[i] + dp[i] } else { du[i] };
            self.a_asm.put(row, uc + i, v);
        }
        if prev && !held {
            let pc = self.block(j - 2) * NU;
            for i in 0..NU {
                self.a_asm.put(row, pc + i, dp[i]);
            }
        }
    }

    /// Initial states: the plan simulated from `x0` (no defects).
    fn rollout_into_states<M: Model<NX, NU>>(&mut self, model: &M, x0: &SVector<f64, NX>) {
        self.xs[0] = *x0;
        for i in 0..self.lay.np {
            let off = self.block(i) * NU;
            let ui = Self::stage_input(&self.u, off);
            self.xs[i + 1] = model.predict(&self.xs[i], &ui);
        }
    }

    /// Objective, defects and violations at `(xs, u)` or the trial point.
    fn merit<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        at: Point,
    ) -> Merit {
        let trial = matches!(at, Point::Trial | Point::Simulated);
        for i in 0..self.lay.np {
            let off = self.block(i) * NU;
            let (u, us) = if trial {
                (&self.u_trial, &mut self.us_trial)
            } else {
                (&self.u, &mut self.us)
            };
            us[i] = Self::stage_input(u, off);
        }
        match p.threads {
            Some(t) => {
                (t.run)(t.team, p, self, Job::Merit { at });
            }
            None => {
                let np = self.lay.np;
                let (m, out, scratch) = self.merit_parts(at);
                stages::merit(p, &m, 1..np + 1, out, &mut scratch[0]);
            }
        }
        // Summed in stage order, whichever threads computed the terms.
        let mut m = Merit {
            objective: 0.0,
            defect: 0.0,
            g_violation: 0.0,
            x_violation: 0.0,
            soft: 0.0,
            max_violation: 0.0,
        };
        for (i, s) in self.terms.iter().enumerate() {
            m.defect += s.defect;
            m.objective += s.stage_cost;
            if i + 1 == self.lay.np {
                m.objective += s.terminal_cost;
            }
            if self.lay.nh > 0 {
                m.objective += s.max_term;
            }
            if self.lay.ng > 0 {
                m.g_violation += s.g_hard;
                m.soft += s.g_soft;
                m.max_violation = m.max_violation.max(s.g_max);
            }
            m.x_violation += s.x_hard;
            m.soft += s.x_soft;
            m.max_violation = m.max_violation.max(s.x_max);
        }
        m
    }

    /// What the merit's terms at `at` read and write (see [`Self::stage_parts`]).
    fn merit_parts(
        &mut self,
        at: Point,
    ) -> (
        MeritAt<'_, NX, NU>,
        MeritOut<'_, NX>,
        &mut [StageScratch<NX, NU>],
    ) {
        let trial = matches!(at, Point::Trial | Point::Simulated);
        let (xs, us, defect) = if trial {
            (&self.xs_trial, &self.us_trial, &mut self.defect_trial)
        } else {
            (&self.xs, &self.us, &mut self.defect)
        };
        let m = MeritAt {
            lay: &self.lay,
            g_price: &self.g_price,
            x_price: &self.x_price,
            state_rows: &self.state_rows,
            xs,
            us,
            next: &self.next,
            at,
        };
        let out = MeritOut {
            defect: &mut defect[1..],
            terms: &mut self.terms,
        };
        (m, out, &mut self.scratch)
    }

    /// Jacobians of the dynamics, the stage-wise second-order cost models
    /// (made positive semi-definite per stage), and the constraint rows.
    fn linearize<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        self.linearize_dynamics(p) && self.linearize_stages(p)
    }

    /// The dynamics' Jacobians at every stage, and the predictions
    /// `F(x_i, u_i)` the same evaluation gives (in `next`). False when a
    /// Jacobian is not finite.
    fn linearize_dynamics<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        if let Some(t) = p.threads {
            return (t.run)(t.team, p, self, Job::Dynamics);
        }
        let np = self.lay.np;
        let out = DynamicsOut {
            a: &mut self.a,
            b: &mut self.b,
            next: &mut self.next,
        };
        stages::dynamics(p.model, &self.xs, &self.us, 0..np, out)
    }

    /// The stage-wise second-order cost models and the constraint rows.
    fn linearize_stages<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
    ) -> bool {
        match p.threads {
            Some(t) => {
                (t.run)(t.team, p, self, Job::Stages);
            }
            None => {
                let lay = self.lay;
                let (out, xs, us, scratch) = self.stage_parts();
                stages::stages(p, &lay, xs, us, 1..lay.np + 1, out, &mut scratch[0]);
            }
        }
        self.sum_input_gradients();
        self.grad_u
            .iter()
            .chain(self.hess.iter())
            .chain(&self.g_val)
            .chain(&self.h_val)
            .all(|v| v.is_finite())
            && self.grad_x.iter().all(|g| g.iter().all(|v| v.is_finite()))
    }

    /// What the stage linearisation reads and writes: every stage's slices
    /// of its results, the states and stage inputs, the threads' scratch.
    #[expect(clippy::type_complexity, reason = "disjoint borrows of the fields")]
    fn stage_parts(
        &mut self,
    ) -> (
        StagesOut<'_, NX, NU>,
        &[SVector<f64, NX>],
        &[SVector<f64, NU>],
        &mut [StageScratch<NX, NU>],
    ) {
        let lay = self.lay;
        let out = StagesOut {
            hess: &mut self.hess,
            grad_x: &mut self.grad_x[1..],
            grad_own: &mut self.grad_own,
            grad_prev: &mut self.grad_prev,
            g: RowsOut {
                val: &mut self.g_val,
                jx: &mut self.g_jx,
                ju: &mut self.g_ju,
                jp: &mut self.g_jp,
            },
            h: RowsOut {
                val: &mut self.h_val,
                jx: &mut self.h_jx,
                ju: &mut self.h_ju,
                jp: &mut self.h_jp,
            },
            sizes: (lay.kh * lay.kh, lay.ng, lay.nh),
        };
        (out, &self.xs, &self.us, &mut self.scratch)
    }

    /// Splits the per-stage work into `pieces` ranges (one per thread of a
    /// team; 1 for none).
    pub fn set_pieces(&mut self, pieces: usize) {
        let pieces = pieces.max(1);
        let lay = self.lay;
        self.scratch.resize_with(pieces, || StageScratch::new(&lay));
    }

    /// The cost's input gradient over the free inputs, stage by stage in
    /// order (blocked stages share an input).
    fn sum_input_gradients(&mut self) {
        self.grad_u.fill(0.0);
        for j in 1..=self.lay.np {
            let off = self.block(j - 1) * NU;
            if j >= 2 {
                let offp = self.block(j - 2) * NU;
                for l in 0..NU {
                    self.grad_u[offp + l] += self.grad_prev[j - 1][l];
                }
            }
            for l in 0..NU {
                self.grad_u[off + l] += self.grad_own[j - 1][l];
            }
        }
    }

    /// Right-hand sides and linear cost of the QP.
    fn fill_qp_vectors(&mut self, input_bounds: &Bounds<NU>, state_bounds: &Bounds<NX>) {
        let lay = self.lay;
        let q = &mut self.solver.q;
        q.fill(0.0);
        q[..lay.nuf].copy_from_slice(&self.grad_u);
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            q[xc..xc + NX].copy_from_slice(self.grad_x[j].as_slice());
        }
        if let Some(s0) = lay.g_slack {
            q[s0..s0 + lay.np * self.g_price.classes()].fill(1.0);
        }
        if let Some(s0) = lay.x_slack {
            q[s0..s0 + lay.np * self.x_price.classes()].fill(1.0);
        }
        if let Some(t0) = lay.tau {
            q[t0..t0 + lay.np].fill(1.0);
        }
        let b = &mut self.solver.b;
        for j in 1..=lay.np {
            for i in 0..NX {
                b[(j - 1) * NX + i] = self.defect[j][i];
            }
        }
        for (k, &(col, upper)) in self.input_rows.iter().enumerate() {
            let i = col % NU;
            b[self.row_in + k] = if upper {
                input_bounds.upper()[i] - self.u[col]
            } else {
                self.u[col] - input_bounds.lower()[i]
            };
        }
        for r in 0..lay.np * lay.ng {
            b[self.row_g + r] = -self.g_val[r];
        }
        let nsr = self.state_rows.len();
        for j in 1..=lay.np {
            for (k, &(i, upper)) in self.state_rows.iter().enumerate() {
                b[self.row_x + (j - 1) * nsr + k] = if upper {
                    state_bounds.upper()[i] - self.xs[j][i]
                } else {
                    self.xs[j][i] - state_bounds.lower()[i]
                };
            }
        }
        for r in 0..lay.np * lay.nh {
            b[self.row_h + r] = -self.h_val[r];
        }
        for k in 0..lay.n_slack {
            b[self.row_s + k] = 0.0;
        }
    }

    /// The QP's matrices (the Hessian only for Clarabel) and vectors, with
    /// the regularisation `reg`.
    fn assemble_qp(&mut self, input_bounds: &Bounds<NU>, state_bounds: &Bounds<NX>) {
        if self.structured.is_none() {
            self.assemble_p(self.reg);
        }
        self.assemble_a();
        self.fill_qp_vectors(input_bounds, state_bounds);
    }

    /// Solves the assembled QP (with the Riccati QP or Clarabel), leaving
    /// the step in `solver.x` and the multipliers in `solver.z`.
    pub(super) fn solve_assembled_qp(&mut self) -> Result<(), crate::QpFailure> {
        let reg = self.reg;
        #[cfg(test)]
        if self.structured.is_some() && structured::comparing() {
            return self.compare_qp_solvers(reg);
        }
        if self.structured.is_some() {
            if self.solve_structured(reg).is_ok() {
                return Ok(());
            }
            self.rescues += 1;
        }
        // Clarabel is the general path, and the rescue of a Riccati QP
        // that failed (on rounding near the end, or on an infeasible QP,
        // whose verdict Clarabel then confirms or corrects).
        if self.structured.is_some() {
            self.assemble_p(reg);
        }
        self.solver.solve(self.p_asm.values(), self.a_asm.values())
    }

    /// `A' z` over the inputs and states plus the cost gradient: the
    /// Lagrangian's gradient, whose infinity norm is the stationarity part of
    /// the KKT residual.
    fn kkt_residual(&mut self, merit: &Merit) -> f64 {
        let lay = self.lay;
        let ncols = lay.nuf + lay.np * NX;
        let z = &self.solver.z;
        let mut res: f64 = 0.0;
        // Stationarity, entry by entry over the recorded structure.
        let grad = &mut self.lag;
        grad[..lay.nuf].copy_from_slice(&self.grad_u);
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            grad[xc..xc + NX].copy_from_slice(self.grad_x[j].as_slice());
        }
        for ((r, c), v) in self.a_asm.entries().iter().zip(self.a_asm.values()) {
            if *c < ncols {
                grad[*c] += v * z[*r];
            }
        }
        for g in grad.iter() {
            res = res.max(g.abs());
        }
        res = res.max(merit.defect);
        let b = &self.solver.b;
        for row in self.row_in..self.row_h {
            let hard = row < self.row_g
                || (row < self.row_x && self.g_price.is_hard((row - self.row_g) % self.lay.ng))
                || (row >= self.row_x
                    && self
                        .x_price
                        .is_hard((row - self.row_x) % self.state_rows.len()));
            let slack = if hard { b[row] } else { b[row].max(0.0) };
            res = res.max(z[row] * slack.max(0.0));
            if hard {
                res = res.max((-slack).max(0.0));
            }
        }
        res
    }

    /// The merit's directional derivative along the QP's step: the cost's
    /// gradient, the max part's and the soft groups' linearised changes, and
    /// minus the defects (the step closes them).
    fn slope(&self, merit: &Merit, g_merit: f64, x_merit: f64) -> f64 {
        let lay = self.lay;
        let d = &self.solver.x;
        let mut slope = 0.0;
        for c in 0..lay.nuf {
            slope += self.grad_u[c] * d[c];
        }
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            for i in 0..NX {
                slope += self.grad_x[j][i] * d[xc + i];
            }
        }
        // Row activities `A d` over inputs and states (not slacks).
        let act = &self.act;
        let b = &self.solver.b;
        let stage_group = |first: usize, price: &Pricing, pen: f64| -> f64 {
            // The group's linearised violation part of the merit: per stage,
            // the hard rows' largest (A d - b) at the merit penalty, and the
            // soft rows' price.
            let per = price.rows();
            (0..lay.np)
                .map(|j| {
                    let (hard, soft) = price.stage_violation(|r| {
                        let row = first + j * per + r;
                        act[row] - b[row]
                    });
                    pen * hard + soft
                })
                .sum()
        };
        if lay.nh > 0 {
            for j in 0..lay.np {
                let rows = self.row_h + j * lay.nh..self.row_h + (j + 1) * lay.nh;
                let now = rows
                    .clone()
                    .map(|r| -b[r])
                    .fold(f64::NEG_INFINITY, f64::max);
                let after = rows
                    .map(|r| act[r] - b[r])
                    .fold(f64::NEG_INFINITY, f64::max);
                slope += after - now;
            }
        }
        if lay.ng > 0 {
            slope += stage_group(self.row_g, &self.g_price, g_merit);
        }
        if !self.state_rows.is_empty() {
            slope += stage_group(self.row_x, &self.x_price, x_merit);
        }
        slope -= g_merit * merit.g_violation + x_merit * merit.x_violation + merit.soft;
        slope - self.priced_defects(merit, false)
    }

    /// The defects' part of the merit at `m` (the current point, or the
    /// trial): each stage's defects in the L1 norm at its penalty; with one
    /// penalty for all, that penalty times `m`'s summed defects.
    fn priced_defects(&self, m: &Merit, trial: bool) -> f64 {
        if self.uniform_prices {
            return self.eq_pen[0] * m.defect;
        }
        let defect = if trial {
            &self.defect_trial
        } else {
            &self.defect
        };
        self.eq_pen
            .iter()
            .zip(&defect[1..])
            .map(|(pen, d)| pen * d.iter().map(|v| v.abs()).sum::<f64>())
            .sum()
    }

    /// Keeps the merit's penalties of an accepted iteration: the next
    /// iteration's raise starts from them.
    fn commit_penalties(&mut self) {
        self.committed_eq.copy_from_slice(&self.eq_pen);
        self.committed = [self.g_merit, self.x_merit];
    }

    /// `act = A d` over the input and state columns.
    fn row_activities(&mut self) {
        let ncols = self.lay.nuf + self.lay.np * NX;
        self.act.fill(0.0);
        let d = &self.solver.x;
        for ((r, c), v) in self.a_asm.entries().iter().zip(self.a_asm.values()) {
            if *c < ncols {
                self.act[*r] += v * d[*c];
            }
        }
    }
}

impl<const NX: usize, const NU: usize> MultipleShooting<NX, NU> {
    /// Appends the iteration `iter` (its linearisation point's `merit` and
    /// KKT residual, its line search) to the step's log, and remembers its
    /// largest max-terms and active rows for the next one's comparison;
    /// `times`: linearisation (with the QP's assembly), QP, line search.
    fn record_iteration(
        &mut self,
        iter: usize,
        merit: &Merit,
        search: &LineSearch,
        kkt: f64,
        [linearization_time, qp_time, line_search_time]: [Duration; 3],
    ) {
        let lay = self.lay;
        let mut max_term_switches = 0;
        if lay.nh > 0 {
            for j in 0..lay.np {
                let vals = &self.h_val[j * lay.nh..(j + 1) * lay.nh];
                let mut top = 0;
                for (r, v) in vals.iter().enumerate() {
                    if *v > vals[top] {
                        top = r;
                    }
                }
                max_term_switches += usize::from(iter > 0 && top != self.top_terms[j]);
                self.top_terms[j] = top;
            }
        }
        let mut active_set_changes = 0;
        for (k, z) in self.solver.z[self.rows_eq..].iter().enumerate() {
            let active = *z > 1e-8;
            active_set_changes += usize::from(iter > 0 && active != self.active_rows[k]);
            self.active_rows[k] = active;
        }
        if self.log.len() < self.log.capacity() {
            self.log.push(IterationRecord {
                kkt_residual: kkt,
                objective: merit.objective,
                defect: merit.defect,
                merit: search.phi0,
                slope: search.slope,
                step_length: search.step_length(),
                trials: search.trials,
                defect_penalty: self.eq_pen.iter().fold(0.0, |a, &v| a.max(v)),
                penalty_raised: search.raised,
                qp_iterations: self.solver.iterations,
                max_term_switches,
                active_set_changes,
                linearization_time,
                qp_time,
                line_search_time,
            });
        }
    }

    /// The iterations of the last step that ran the SQP loop.
    pub fn iteration_log(&self) -> &[IterationRecord] {
        &self.log
    }
}

/// Whether multiple shooting's QP has the stage structure of the Riccati QP
/// ([`crate::ocp_qp`]); `Err` says what breaks it. Terms of the previous
/// input (input-move penalties, rate bounds) are the Riccati QP's
/// previous-input blocks and keep the structure.
pub(crate) fn riccati_structure(np: usize, nc: usize) -> Result<(), &'static str> {
    if nc != np {
        Err(
            "held inputs (control_horizon < prediction_horizon) couple stages beyond the \
             Riccati recursion's structure",
        )
    } else {
        Ok(())
    }
}

/// The regularisation for the next iteration: a tenth of it after a full
/// step (down to the settings' floor), ten times it after a shortened or
/// refused one (up to `cap`).
fn adapted_regularization(reg: f64, floor: f64, cap: f64, full_step: bool) -> f64 {
    if full_step {
        (0.1 * reg).max(floor)
    } else {
        (10.0 * reg).min(cap.max(floor))
    }
}

/// Which point [`MultipleShooting::merit`] evaluates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Point {
    /// The iterate (`u`, `xs`).
    Current,
    /// The line search's trial (`u_trial`, `xs_trial`).
    Trial,
    /// The trial buffers holding the inputs' simulation from the measured
    /// state: its defects are zero by construction, and not computed.
    Simulated,
    /// The iterate just after [`MultipleShooting::linearize_dynamics`]: its
    /// defects come from the predictions the linearisation computed.
    Linearized,
}

/// The merit from its parts, with `defects` the defects' priced part.
fn merit_value(m: &Merit, defects: f64, g_pen: f64, x_pen: f64) -> f64 {
    m.objective + defects + m.soft + g_pen * m.g_violation + x_pen * m.x_violation
}

impl<const NX: usize, const NU: usize> MultipleShooting<NX, NU> {
    /// The status naming where the plan went non-finite, at the shooting
    /// nodes.
    fn non_finite<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> Status {
        Status::NonFiniteModel(self.locate(p, x0, false))
    }

    /// Where the prediction at the iterate's nodes (or at the trial's)
    /// went non-finite.
    pub(super) fn locate<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        trial: bool,
    ) -> NonFinite {
        let (u, xs) = if trial {
            (&self.u_trial, &self.xs_trial)
        } else {
            (&self.u, &self.xs)
        };
        let plan = |i: usize| Self::stage_input(u, self.block(i) * NU);
        crate::diagnose::locate(p, x0, plan, Some(xs), (self.lay.nh, 0))
    }
}

/// Real-time iteration split in two: a preparation phase before the
/// measurement and a feedback phase after it. The measured state enters the
/// QP only through the first stage's dynamics rows, so the preparation
/// linearises around the shifted plan from a predicted initial state and
/// builds the whole QP; the feedback recomputes the first stage's defect from
/// the measurement (one model prediction), solves the QP and runs the line
/// search on the merit.
impl<const NX: usize, const NU: usize> MultipleShooting<NX, NU> {
    /// Warm start: inputs and states shifted by one sample, the new last
    /// state the model's prediction from the old last one; the states
    /// simulated from `x0` when there are none (first step, after a reset or
    /// a non-finite plan).
    fn shift_warm_start<M: Model<NX, NU>>(
        &mut self,
        model: &M,
        input_bounds: &Bounds<NU>,
        x0: &SVector<f64, NX>,
    ) {
        let lay = self.lay;
        if self.shift_pending {
            if lay.nc > 1 {
                self.u.copy_within(NU.., 0);
            }
            if self.has_states {
                self.xs.copy_within(2.., 1);
                let last = Self::stage_input(&self.u, self.block(lay.np - 1) * NU);
                self.xs[lay.np] = model.predict(&self.xs[lay.np - 1], &last);
            }
        }
        self.shift_pending = true;
        for k in 0..lay.nuf {
            self.u[k] = self.u[k].clamp(input_bounds.lower()[k % NU], input_bounds.upper()[k % NU]);
        }
        if !self.has_states || !self.xs.iter().all(|x| x.iter().all(|v| v.is_finite())) {
            self.rollout_into_states(model, x0);
        }
        self.xs[0] = *x0;
        self.has_states = true;
    }

    /// Makes the last trial the current point. When the trial was the
    /// last point evaluated, its merit, defects and stage inputs become the
    /// current ones and this returns true; otherwise the caller evaluates
    /// the new point.
    fn take_trial(&mut self) -> bool {
        std::mem::swap(&mut self.u, &mut self.u_trial);
        std::mem::swap(&mut self.xs, &mut self.xs_trial);
        match self.trial_merit.take() {
            Some(m) => {
                std::mem::swap(&mut self.defect, &mut self.defect_trial);
                std::mem::swap(&mut self.us, &mut self.us_trial);
                self.current = m;
                true
            }
            None => false,
        }
    }

    /// The state the returned plan predicts at the next sample (`x_1` of the
    /// prediction simulated from the last measurement), if there is a plan.
    pub fn predicted_next_state(&self) -> Option<SVector<f64, NX>> {
        self.pred.valid.then(|| self.pred.states[0])
    }

    /// Whether a preparation waits for its feedback.
    pub fn is_prepared(&self) -> bool {
        self.prepared.is_some()
    }

    /// Forgets a preparation made for another time; its shift stays, so the
    /// next preparation does not shift again.
    pub fn discard_preparation(&mut self) {
        if self.prepared.take().is_some() {
            self.shift_pending = false;
        }
    }

    /// The preparation phase of a real-time iteration, from the predicted
    /// initial state `x0`: the warm start's shift, the defects, the
    /// linearisation of the dynamics, cost and constraint rows, and the QP's
    /// matrices and right-hand sides.
    pub fn prepare<M, C, G>(&mut self, p: &Problem<'_, NX, NU, M, C, G>, x0: &SVector<f64, NX>)
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        self.shift_warm_start(p.model, p.input_bounds, x0);
        self.rescues = 0;
        // The dynamics' linearisation first: its predictions give the
        // merit's defects.
        for i in 0..self.lay.np {
            self.us[i] = Self::stage_input(&self.u, self.block(i) * NU);
        }
        let linearized = self.linearize_dynamics(p);
        let at = if linearized {
            Point::Linearized
        } else {
            Point::Current
        };
        let merit = self.merit(p, at);
        if !(merit.objective.is_finite() && merit.defect.is_finite()) {
            self.has_states = false;
            self.prepared = Some(Err(self.non_finite(p, x0)));
            return;
        }
        if !(linearized && self.linearize_stages(p)) {
            self.prepared = Some(Err(self.non_finite(p, x0)));
            return;
        }
        self.reg = p.settings.regularization;
        self.assemble_qp(p.input_bounds, p.state_bounds);
        self.prepared = Some(Ok(Prepared { merit }));
    }

    /// The feedback phase from the measured state `x0`: the first stage's
    /// dynamics rows moved to `x0`, one QP, the line search along its step,
    /// and the prediction and report of the new plan. Prepares from `x0` itself when no
    /// preparation waits.
    pub fn feedback<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> Report
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        if self.prepared.is_none() {
            self.prepare(p, x0);
        }
        let mut report = sqp::initial_report(p.settings);
        let prepared = match self.prepared.take() {
            Some(Ok(prepared)) => prepared,
            Some(Err(status)) => {
                report.status = status;
                return self.finish(p, x0, report);
            }
            None => {
                report.status = self.non_finite(p, x0);
                return self.finish(p, x0, report);
            }
        };
        let settings = p.settings;
        report.sqp_iterations = 1;
        // The measured state enters only the first stage's defect.
        let mut merit = prepared.merit;
        let first = p.model.predict(x0, &self.us[0]) - self.xs[1];
        merit.defect += first.iter().map(|v| v.abs()).sum::<f64>()
            - self.defect[1].iter().map(|v| v.abs()).sum::<f64>();
        self.defect[1] = first;
        self.solver.b[..NX].copy_from_slice(first.as_slice());
        self.xs[0] = *x0;
        self.current = merit;
        match self.solve_qp() {
            Ok(iterations) => report.qp_iterations += iterations,
            Err(status) => {
                report.status = status;
                return self.finish(p, x0, report);
            }
        }
        report.kkt_residual = self.residual();
        // The hard rows' merit penalties start afresh at every step; the
        // defects' start from what the last step's QP asked for at the
        // same sample (one stage later in its plan), since one QP (solved
        // coarsely, from a plan that never converges) is too noisy an
        // estimate of the defects' multipliers to price them alone, and a
        // penalty kept from every earlier step would grow without need.
        let np = self.lay.np;
        self.committed_eq[..np - 1].copy_from_slice(&self.eq_needed[1..]);
        self.committed_eq[np - 1] = self.eq_needed[np - 1];
        self.committed = [0.0; 2];
        let search = match driver::search_step(self, p, x0, false, &mut report) {
            Ok(search) => search,
            Err(status) => {
                report.status = status;
                return self.finish(p, x0, report);
            }
        };
        if search.accepted.is_some() {
            self.commit_penalties();
            if !self.take_trial() {
                self.current = self.merit(p, Point::Current);
            }
            sqp::after_step(&mut report, settings, false);
        } else {
            sqp::end_without_step(&mut report, settings, search.phi0, search.slope);
        }
        self.finish(p, x0, report)
    }
}
