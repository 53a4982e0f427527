//! The interior-point iteration: one inequality "side" per finite bound or
//! row side, each with its slack `t >= 0` and multiplier `lam >= 0` (and for
//! a soft side the violation `s >= 0` with its multiplier `mu`, where
//! `lam + mu = rho`); Mehrotra's predictor-corrector on the Riccati-solved
//! Newton system.

// The iteration runs over several parallel per-stage arrays.
#![expect(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};

use super::riccati::Riccati;
use super::{IpmSettings, OcpQp, OcpQpError, OcpQpSolution, OcpQpStatus, StageDims, VecBounds};

/// How far [`OcpQpStatus::AlmostSolved`] widens every tolerance.
const NEAR: f64 = 10.0;

/// A warm start's smallest multiplier: a side inactive at the last
/// solution (multiplier near zero) must stay interior enough to become
/// active in the next QP within a few iterations.
const WARM_FLOOR: f64 = 1e-2;

/// The relative rounding of a coupled recursion's blocks (see
/// [`OcpQpSolver::factorize`]'s last retry), times the largest barrier weight.
const COUPLED_ROUNDING: f64 = 1e-13;

/// What a side bounds.
#[derive(Clone, Copy, Debug)]
enum Target {
    X(usize),
    U(usize),
    Local(usize),
    Row(usize),
}

/// One side `sigma * a'z - beta + s = t >= 0` (`sigma` is `+1` for a lower
/// bound, `-1` for an upper one).
#[derive(Clone, Copy, Debug)]
struct Side {
    target: Target,
    upper: bool,
    sigma: f64,
    beta: f64,
    /// The penalty; infinite for a hard side.
    rho: f64,
    t: f64,
    lam: f64,
    s: f64,
    mu: f64,
    dt: f64,
    dlam: f64,
    ds: f64,
    dmu: f64,
    /// The barrier weight `1 / (t/lam + s/mu)`.
    omega: f64,
    /// The value `a'z` at the iterate, then `a'dz` of the step.
    az: f64,
    rp: f64,
    rs: f64,
    rc: f64,
    rm: f64,
    /// The Newton step's barrier right-hand side ([`nu`]), kept between
    /// its two uses in [`OcpQpSolver::direction`].
    nu: f64,
}

impl Side {
    fn soft(&self) -> bool {
        self.rho.is_finite()
    }
}

/// A general row's pattern in `(x, u)`, read from each QP: a row on one
/// state alone (a softened state bound, say) costs a scalar per use rather
/// than a pass over the stage's vectors.
#[derive(Clone, Copy, Debug)]
enum RowShape {
    /// No `(x, u)` part: a row on the stage's locals alone (such as a max
    /// term's constant branch).
    Empty,
    /// `c x_i`.
    Unit(usize, f64),
    Dense,
}

impl RowShape {
    /// The row's shape at a stage with (`inputs`) or without its inputs;
    /// a row that reads the previous input (`previous`) is dense.
    fn of<const NX: usize, const NU: usize>(
        cx: &SVector<f64, NX>,
        cu: &SVector<f64, NU>,
        inputs: bool,
        previous: bool,
    ) -> Self {
        if previous || (inputs && cu.iter().any(|v| *v != 0.0)) {
            return Self::Dense;
        }
        let mut nonzero = cx.iter().enumerate().filter(|(_, v)| **v != 0.0);
        match (nonzero.next(), nonzero.next()) {
            (None, _) => Self::Empty,
            (Some((i, &c)), None) => Self::Unit(i, c),
            _ => Self::Dense,
        }
    }

    /// `c' x + d' u` (`u` only where the stage has inputs).
    #[inline]
    fn dot<const NX: usize, const NU: usize>(
        self,
        cx: &SVector<f64, NX>,
        cu: &SVector<f64, NU>,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        inputs: bool,
    ) -> f64 {
        match self {
            Self::Empty => 0.0,
            Self::Unit(i, c) => c * x[i],
            Self::Dense if inputs => cx.dot(x) + cu.dot(u),
            Self::Dense => cx.dot(x),
        }
    }

    /// `gx += a c`, `gu += a d`.
    #[inline]
    fn axpy<const NX: usize, const NU: usize>(
        self,
        a: f64,
        cx: &SVector<f64, NX>,
        cu: &SVector<f64, NU>,
        gx: &mut SVector<f64, NX>,
        gu: &mut SVector<f64, NU>,
        inputs: bool,
    ) {
        match self {
            Self::Empty => {}
            Self::Unit(i, c) => gx[i] += a * c,
            Self::Dense => {
                gx.axpy(a, cx, 1.0);
                if inputs {
                    gu.axpy(a, cu, 1.0);
                }
            }
        }
    }
}

/// Solves [`OcpQp`]s of one shape; allocates only at construction.
pub struct OcpQpSolver<const NX: usize, const NU: usize> {
    settings: IpmSettings,
    dims: Vec<StageDims>,
    sides: Vec<Side>,
    side_off: Vec<usize>,
    x: Vec<SVector<f64, NX>>,
    u: Vec<SVector<f64, NU>>,
    e: Vec<f64>,
    pi: Vec<SVector<f64, NX>>,
    /// Stationarity without the dynamics' terms, per stage.
    rzx: Vec<SVector<f64, NX>>,
    rzu: Vec<SVector<f64, NU>>,
    rze: Vec<f64>,
    /// Per general row (flat over stages): `a'z` or `a'dz`, the summed
    /// barrier weight and the summed right-hand side coefficient.
    row_off: Vec<usize>,
    row_shape: Vec<RowShape>,
    /// Per general row, whether it reads the previous input (`rows_v`).
    row_v: Vec<bool>,
    row_val: Vec<f64>,
    row_w: Vec<f64>,
    /// The largest barrier weight of the last factorisation.
    omega_max: f64,
    row_g: Vec<f64>,
    ric: Riccati<NX, NU>,
    /// Iterative refinement: the Newton system's right-hand side and the
    /// step, kept while a correction is solved for.
    keep_gx: Vec<SVector<f64, NX>>,
    keep_gu: Vec<SVector<f64, NU>>,
    keep_ge: Vec<f64>,
    keep_f: Vec<SVector<f64, NX>>,
    keep_dx: Vec<SVector<f64, NX>>,
    keep_du: Vec<SVector<f64, NU>>,
    keep_de: Vec<f64>,
    keep_pi: Vec<SVector<f64, NX>>,
    a: Vec<SMatrix<f64, NX, NX>>,
    b: Vec<SMatrix<f64, NX, NU>>,
    /// The best iterate near the tolerances.
    best: Iterate<NX, NU>,
    /// The last solution's multipliers per side `(lam, mu)`, when it solved
    /// (for [`OcpQpSolver::solve_warm`]).
    warm: Vec<[f64; 2]>,
    /// Where each stage's sides start in `warm`.
    warm_off: Vec<usize>,
    warm_valid: bool,
    solution: OcpQpSolution<NX, NU>,
}

/// A copy of an iterate: states, inputs, locals, dynamics' multipliers, and
/// per side `(t, lam, s, mu)`.
struct Iterate<const NX: usize, const NU: usize> {
    x: Vec<SVector<f64, NX>>,
    u: Vec<SVector<f64, NU>>,
    e: Vec<f64>,
    pi: Vec<SVector<f64, NX>>,
    sides: Vec<[f64; 4]>,
}

impl<const NX: usize, const NU: usize> OcpQpSolver<NX, NU> {
    /// A solver for QPs shaped like `qp` (its horizon and every stage's
    /// [`StageDims`]).
    pub fn new(qp: &OcpQp<NX, NU>, settings: IpmSettings) -> Self {
        let dims: Vec<StageDims> = qp.stages.iter().map(|s| s.dims()).collect();
        let stages = dims.len();
        let locals: Vec<usize> = dims.iter().map(|d| d.locals).collect();
        let mut row_off = vec![0];
        let mut capacity = 0;
        for d in &dims {
            row_off.push(row_off.last().copied().unwrap_or(0) + d.rows);
            capacity += 2 * (NX + NU + d.rows + d.locals);
        }
        let rows = row_off[stages];
        let nloc: usize = locals.iter().sum();
        let zero_side = Side {
            target: Target::X(0),
            upper: false,
            sigma: 1.0,
            beta: 0.0,
            rho: f64::INFINITY,
            t: 0.0,
            lam: 0.0,
            s: 0.0,
            mu: 0.0,
            dt: 0.0,
            dlam: 0.0,
            ds: 0.0,
            dmu: 0.0,
            omega: 0.0,
            az: 0.0,
            rp: 0.0,
            rs: 0.0,
            rc: 0.0,
            rm: 0.0,
            nu: 0.0,
        };
        let mut sides = Vec::with_capacity(capacity);
        sides.push(zero_side);
        sides.clear();
        Self {
            settings,
            sides,
            side_off: vec![0; stages + 1],
            x: vec![SVector::zeros(); stages],
            u: vec![SVector::zeros(); stages],
            e: vec![0.0; nloc],
            pi: vec![SVector::zeros(); stages],
            rzx: vec![SVector::zeros(); stages],
            rzu: vec![SVector::zeros(); stages],
            rze: vec![0.0; nloc],
            row_off,
            row_shape: vec![RowShape::Dense; rows],
            row_v: vec![false; rows],
            row_val: vec![0.0; rows],
            row_w: vec![0.0; rows],
            omega_max: 0.0,
            row_g: vec![0.0; rows],
            ric: Riccati::new(&locals),
            keep_gx: vec![SVector::zeros(); stages],
            keep_gu: vec![SVector::zeros(); stages],
            keep_ge: vec![0.0; nloc],
            keep_f: vec![SVector::zeros(); stages],
            keep_dx: vec![SVector::zeros(); stages],
            keep_du: vec![SVector::zeros(); stages],
            keep_de: vec![0.0; nloc],
            keep_pi: vec![SVector::zeros(); stages],
            a: vec![SMatrix::zeros(); stages],
            b: vec![SMatrix::zeros(); stages],
            best: Iterate {
                x: vec![SVector::zeros(); stages],
                u: vec![SVector::zeros(); stages],
                e: vec![0.0; nloc],
                pi: vec![SVector::zeros(); stages],
                sides: Vec::with_capacity(capacity),
            },
            warm: Vec::with_capacity(capacity),
            warm_off: vec![0; stages + 1],
            warm_valid: false,
            solution: OcpQpSolution::new(qp),
            dims,
        }
    }

    /// The tolerances and limits the next solve uses.
    pub fn settings(&self) -> &IpmSettings {
        &self.settings
    }

    /// Replaces the tolerances and limits for the following solves (an SQP
    /// may ask for accuracy in step with its own progress); the next
    /// [`Self::solve`] refuses invalid ones with [`OcpQpError::Setting`].
    pub fn set_settings(&mut self, settings: IpmSettings) {
        self.settings = settings;
    }

    /// The last solve's result.
    pub fn solution(&self) -> &OcpQpSolution<NX, NU> {
        &self.solution
    }

    /// Solves `qp` from a cold start. Returns the status (also in
    /// [`Self::solution`]), or an error naming what is wrong with the data.
    pub fn solve(&mut self, qp: &OcpQp<NX, NU>) -> Result<OcpQpStatus, OcpQpError> {
        self.solve_from(qp, false)
    }

    /// Solves `qp` starting the inequalities' multipliers from the last
    /// solution's (each at least `1e-2`; states, inputs and slacks start as
    /// in a cold start), stage by stage where the stage has as many bound
    /// and row sides as before (a cold start's elsewhere). For a sequence
    /// of similar QPs, such as an SQP's iterations within one control step,
    /// this saves interior-point iterations. A cold start when the last
    /// solve did not solve (or almost solve) its QP; the result is a
    /// solution to the same tolerances either way.
    pub fn solve_warm(&mut self, qp: &OcpQp<NX, NU>) -> Result<OcpQpStatus, OcpQpError> {
        self.solve_from(qp, true)
    }

    fn solve_from(&mut self, qp: &OcpQp<NX, NU>, warm: bool) -> Result<OcpQpStatus, OcpQpError> {
        self.validate(qp)?;
        let n = self.dims.len() - 1;
        for k in 0..n {
            self.a[k] = qp.stages[k].a;
            self.b[k] = qp.stages[k].b;
        }
        self.build_sides(qp);
        self.initialise(qp, warm && self.warm_valid);
        let (scale_d, scale_p) = qp.scales();
        let tol = self.settings;
        let mut status = OcpQpStatus::MaxIterations;
        let mut iterations = 0;
        // The best iterate within every tolerance widened by `NEAR`, by its
        // largest residual relative to its tolerance.
        let mut near: Option<f64> = None;
        let count = self.sides.len() + self.sides.iter().filter(|s| s.soft()).count();
        loop {
            let (stat, feas, mu) = self.residuals(qp);
            if !(stat.is_finite() && feas.is_finite() && mu.is_finite()) {
                status = OcpQpStatus::NumericalError;
                break;
            }
            let within = |widen: f64| {
                stat <= widen * tol.tol_stationarity * scale_d
                    && feas <= widen * tol.tol_feasibility * scale_p
                    && mu <= widen * tol.tol_complementarity * scale_d
            };
            if within(1.0) {
                status = OcpQpStatus::Solved;
                break;
            }
            if within(NEAR) {
                let worst = (stat / tol.tol_stationarity)
                    .max(feas / tol.tol_feasibility)
                    .max(mu / tol.tol_complementarity);
                if near.is_none_or(|best| worst < best) {
                    near = Some(worst);
                    self.keep_iterate();
                }
            }
            if self.infeasibility_certificate(qp, scale_d, scale_p) {
                status = OcpQpStatus::Infeasible;
                break;
            }
            if iterations >= tol.max_iterations {
                break;
            }
            iterations += 1;
            // Near the solution the barrier weights span many orders of
            // magnitude: a factorisation that fails is retried with a
            // stronger regularisation, which the refinement then corrects.
            //
            // Where rows couple an input with the previous one (a rate
            // bound), an active row's weight enters two stages' blocks that
            // the recursion then subtracts from each other, losing digits in
            // proportion to the weight: the last retry regularises at that
            // rounding level.
            let factorized = self.factorize(qp, tol.regularization)
                || self.factorize(qp, tol.regularization.max(1e-8) * 1e2)
                || (self.ric.coupled
                    && self.factorize(qp, (COUPLED_ROUNDING * self.omega_max).max(1e-6)));
            if !factorized {
                status = OcpQpStatus::NumericalError;
                break;
            }
            // Predictor: the affine-scaling step (`residuals` set its
            // complementarity residuals).
            // Far from the solution a step's rounding does not matter: refine
            // only once the complementarity is small.
            let refine = mu <= 1e-6 * scale_d;
            let alpha = self.direction(qp, refine, None).min(1.0);
            let mut mu_aff = 0.0;
            for sd in &self.sides {
                mu_aff += (sd.t + alpha * sd.dt) * (sd.lam + alpha * sd.dlam);
                if sd.soft() {
                    mu_aff += (sd.s + alpha * sd.ds) * (sd.mu + alpha * sd.dmu);
                }
            }
            let mu_aff = mu_aff / count.max(1) as f64;
            let centring = if mu > 0.0 {
                (mu_aff / mu).powi(3).min(1.0)
            } else {
                0.0
            };
            // Corrector: centred, with the second-order term of the predictor.
            let alpha =
                (tol.step_fraction * self.direction(qp, refine, Some(centring * mu))).min(1.0);
            self.update(alpha);
        }
        // Near the solution the barrier weights span so many orders that
        // the stationarity may rise again as the complementarity falls; an
        // iterate that stops there within the widened tolerances is the
        // solution to reduced accuracy.
        if near.is_some()
            && matches!(
                status,
                OcpQpStatus::MaxIterations | OcpQpStatus::NumericalError
            )
        {
            self.restore_iterate();
            status = OcpQpStatus::AlmostSolved;
        }
        self.write_solution(qp, status, iterations);
        self.warm.clear();
        self.warm_valid = matches!(status, OcpQpStatus::Solved | OcpQpStatus::AlmostSolved);
        if self.warm_valid {
            for sd in &self.sides {
                self.warm.push([sd.lam, sd.mu]);
            }
            self.warm_off.copy_from_slice(&self.side_off);
        }
        Ok(status)
    }

    /// Keeps the iterate (states, inputs, locals, dynamics' multipliers,
    /// every side's slacks and multipliers) for [`Self::restore_iterate`].
    fn keep_iterate(&mut self) {
        let best = &mut self.best;
        best.x.copy_from_slice(&self.x);
        best.u.copy_from_slice(&self.u);
        best.e.copy_from_slice(&self.e);
        best.pi.copy_from_slice(&self.pi);
        best.sides.clear();
        best.sides
            .extend(self.sides.iter().map(|s| [s.t, s.lam, s.s, s.mu]));
    }

    fn restore_iterate(&mut self) {
        let best = &self.best;
        self.x.copy_from_slice(&best.x);
        self.u.copy_from_slice(&best.u);
        self.e.copy_from_slice(&best.e);
        self.pi.copy_from_slice(&best.pi);
        for (s, &[t, lam, sl, mu]) in self.sides.iter_mut().zip(&best.sides) {
            (s.t, s.lam, s.s, s.mu) = (t, lam, sl, mu);
        }
    }

    fn validate(&self, qp: &OcpQp<NX, NU>) -> Result<(), OcpQpError> {
        let set = &self.settings;
        for (name, value) in [
            ("tol_stationarity", set.tol_stationarity),
            ("tol_feasibility", set.tol_feasibility),
            ("tol_complementarity", set.tol_complementarity),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(OcpQpError::Setting {
                    name,
                    value,
                    reason: "a tolerance is positive and finite",
                });
            }
        }
        if !(set.step_fraction > 0.0 && set.step_fraction < 1.0) {
            return Err(OcpQpError::Setting {
                name: "step_fraction",
                value: set.step_fraction,
                reason: "the fraction of the step to the boundary lies in (0, 1)",
            });
        }
        if !(set.regularization.is_finite() && set.regularization >= 0.0) {
            return Err(OcpQpError::Setting {
                name: "regularization",
                value: set.regularization,
                reason: "the regularisation is non-negative and finite",
            });
        }
        let shape = |stage, what, expected: usize, actual: usize| {
            if expected == actual {
                Ok(())
            } else {
                Err(OcpQpError::Shape {
                    stage,
                    what,
                    expected,
                    actual,
                })
            }
        };
        shape(0, "the horizon (stages)", self.dims.len(), qp.stages.len())?;
        if !qp.initial_state.iter().all(|v| v.is_finite()) {
            return Err(OcpQpError::NonFinite {
                stage: 0,
                what: "the initial state",
            });
        }
        let n = self.dims.len() - 1;
        for (k, (st, d)) in qp.stages.iter().zip(&self.dims).enumerate() {
            shape(k, "rows_x", d.rows, st.rows_x.len())?;
            shape(k, "rows_u", d.rows, st.rows_u.len())?;
            shape(k, "rows_v", d.rows, st.rows_v.len())?;
            shape(k, "rows_e", d.rows * d.locals, st.rows_e.len())?;
            shape(k, "local_cost", d.locals, st.local_cost.len())?;
            for (what, b, len) in [
                ("row_bounds", &st.row_bounds, d.rows),
                ("local_bounds", &st.local_bounds, d.locals),
            ] {
                shape(k, what, len, b.len())?;
                shape(k, what, len, b.upper.len())?;
                shape(k, what, len, b.lower_penalty.len())?;
                shape(k, what, len, b.upper_penalty.len())?;
            }
            let finite = |what, ok: bool| {
                if ok {
                    Ok(())
                } else {
                    Err(OcpQpError::NonFinite { stage: k, what })
                }
            };
            let all = |m: &[f64]| m.iter().all(|v| v.is_finite());
            finite("q_xx", all(st.q_xx.as_slice()))?;
            finite("q_x", all(st.q_x.as_slice()))?;
            finite("rows_x", st.rows_x.iter().all(|r| all(r.as_slice())))?;
            finite("rows_e", all(&st.rows_e))?;
            finite("local_cost", all(&st.local_cost))?;
            if k > 0 {
                finite("s_vx", all(st.s_vx.as_slice()))?;
                finite("rows_v", st.rows_v.iter().all(|r| all(r.as_slice())))?;
            }
            if k > 0 && k < n {
                finite("s_uv", all(st.s_uv.as_slice()))?;
            }
            if k < n {
                finite("s_ux", all(st.s_ux.as_slice()))?;
                finite("r_uu", all(st.r_uu.as_slice()))?;
                finite("r_u", all(st.r_u.as_slice()))?;
                finite("a", all(st.a.as_slice()))?;
                finite("b", all(st.b.as_slice()))?;
                finite("b_offset", all(st.b_offset.as_slice()))?;
                finite("rows_u", st.rows_u.iter().all(|r| all(r.as_slice())))?;
            }
            let bx = &st.x_bounds;
            check_bounds(
                k,
                "state",
                bx.lower.as_slice(),
                bx.upper.as_slice(),
                bx.lower_penalty.as_slice(),
                bx.upper_penalty.as_slice(),
            )?;
            if k < n {
                let bu = &st.u_bounds;
                check_bounds(
                    k,
                    "input",
                    bu.lower.as_slice(),
                    bu.upper.as_slice(),
                    bu.lower_penalty.as_slice(),
                    bu.upper_penalty.as_slice(),
                )?;
            }
            let check_vec = |what, b: &VecBounds| {
                check_bounds(
                    k,
                    what,
                    &b.lower,
                    &b.upper,
                    &b.lower_penalty,
                    &b.upper_penalty,
                )
            };
            check_vec("row", &st.row_bounds)?;
            check_vec("local", &st.local_bounds)?;
        }
        Ok(())
    }

    /// One side per finite bound side, grouped by stage.
    fn build_sides(&mut self, qp: &OcpQp<NX, NU>) {
        let n = self.dims.len() - 1;
        self.sides.clear();
        let push = |sides: &mut Vec<Side>, target, lower: f64, upper: f64, rl: f64, ru: f64| {
            for (is_upper, bound, rho) in [(false, lower, rl), (true, upper, ru)] {
                if bound.is_finite() {
                    sides.push(Side {
                        target,
                        upper: is_upper,
                        sigma: if is_upper { -1.0 } else { 1.0 },
                        beta: if is_upper { -bound } else { bound },
                        rho,
                        t: 0.0,
                        lam: 0.0,
                        s: 0.0,
                        mu: 0.0,
                        dt: 0.0,
                        dlam: 0.0,
                        ds: 0.0,
                        dmu: 0.0,
                        omega: 0.0,
                        az: 0.0,
                        rp: 0.0,
                        rs: 0.0,
                        rc: 0.0,
                        rm: 0.0,
                        nu: 0.0,
                    });
                }
            }
        };
        let nonzero = |m: &[f64]| m.iter().any(|v| *v != 0.0);
        let mut coupled = false;
        for (k, st) in qp.stages.iter().enumerate() {
            let ro = self.row_off[k];
            for r in 0..self.dims[k].rows {
                let previous = k > 0 && nonzero(st.rows_v[r].as_slice());
                coupled |= previous;
                self.row_v[ro + r] = previous;
                self.row_shape[ro + r] =
                    RowShape::of(&st.rows_x[r], &st.rows_u[r], k < n, previous);
            }
            coupled |= k > 0 && nonzero(st.s_vx.as_slice());
            coupled |= k > 0 && k < n && nonzero(st.s_uv.as_slice());
            self.side_off[k] = self.sides.len();
            let bx = &st.x_bounds;
            for i in 0..NX {
                push(
                    &mut self.sides,
                    Target::X(i),
                    bx.lower[i],
                    bx.upper[i],
                    bx.lower_penalty[i],
                    bx.upper_penalty[i],
                );
            }
            if k < n {
                let bu = &st.u_bounds;
                for i in 0..NU {
                    push(
                        &mut self.sides,
                        Target::U(i),
                        bu.lower[i],
                        bu.upper[i],
                        bu.lower_penalty[i],
                        bu.upper_penalty[i],
                    );
                }
            }
            let bl = &st.local_bounds;
            for i in 0..bl.len() {
                push(
                    &mut self.sides,
                    Target::Local(i),
                    bl.lower[i],
                    bl.upper[i],
                    bl.lower_penalty[i],
                    bl.upper_penalty[i],
                );
            }
            let br = &st.row_bounds;
            for i in 0..br.len() {
                push(
                    &mut self.sides,
                    Target::Row(i),
                    br.lower[i],
                    br.upper[i],
                    br.lower_penalty[i],
                    br.upper_penalty[i],
                );
            }
        }
        self.side_off[n + 1] = self.sides.len();
        self.ric.coupled = coupled;
    }

    /// A cold start: states and inputs zero (but `x_0`), slacks at least
    /// one, multipliers one; with `warm`, the multipliers of the last
    /// solution as [`Self::solve_warm`] describes (at least
    /// [`WARM_FLOOR`]).
    fn initialise(&mut self, qp: &OcpQp<NX, NU>, warm: bool) {
        self.x.fill(SVector::zeros());
        self.x[0] = qp.initial_state;
        self.u.fill(SVector::zeros());
        self.e.fill(0.0);
        self.pi.fill(SVector::zeros());
        self.side_values(qp, false);
        let n = self.dims.len() - 1;
        for k in 0..=n {
            let (from, to) = (self.side_off[k], self.side_off[k + 1]);
            let same = warm && self.warm_off[k + 1] - self.warm_off[k] == to - from;
            for i in from..to {
                let sd = &mut self.sides[i];
                let v = sd.sigma * sd.az - sd.beta;
                let [lam, mu] = if same {
                    let [lam, mu] = self.warm[self.warm_off[k] + i - from];
                    [lam.max(WARM_FLOOR), mu.max(WARM_FLOOR)]
                } else {
                    [1.0, 1.0]
                };
                if sd.soft() {
                    sd.s = 1.0;
                    sd.mu = mu;
                }
                sd.t = (v + sd.s).max(1.0);
                sd.lam = lam;
            }
        }
    }

    /// `a'z` of every side at the iterate, or `a'dz` of the step.
    fn side_values(&mut self, qp: &OcpQp<NX, NU>, step: bool) {
        let n = self.dims.len() - 1;
        for k in 0..=n {
            let (x, u) = if step {
                (self.ric.dx[k], self.ric.du[k])
            } else {
                (self.x[k], self.u[k])
            };
            let lo = self.ric.loc_off[k];
            let ne = self.dims[k].locals;
            let e = if step {
                &self.ric.de[lo..lo + ne]
            } else {
                &self.e[lo..lo + ne]
            };
            let st = &qp.stages[k];
            let ro = self.row_off[k];
            for r in 0..self.dims[k].rows {
                let mut v = self.row_shape[ro + r].dot(&st.rows_x[r], &st.rows_u[r], &x, &u, k < n);
                if self.row_v[ro + r] {
                    let up = if step {
                        &self.ric.du[k - 1]
                    } else {
                        &self.u[k - 1]
                    };
                    v += st.rows_v[r].dot(up);
                }
                for j in 0..ne {
                    v += st.rows_e[r * ne + j] * e[j];
                }
                self.row_val[ro + r] = v;
            }
            for sd in &mut self.sides[self.side_off[k]..self.side_off[k + 1]] {
                sd.az = match sd.target {
                    Target::X(i) => x[i],
                    Target::U(i) => u[i],
                    Target::Local(i) => e[i],
                    Target::Row(r) => self.row_val[ro + r],
                };
            }
        }
    }

    /// Computes every residual; returns the largest stationarity residual,
    /// the largest feasibility residual and the mean complementarity.
    fn residuals(&mut self, qp: &OcpQp<NX, NU>) -> (f64, f64, f64) {
        let n = self.dims.len() - 1;
        self.side_values(qp, false);
        let mut feas: f64 = 0.0;
        let mut comp = 0.0;
        let mut count = 0usize;
        for sd in &mut self.sides {
            sd.rp = sd.sigma * sd.az - sd.beta + sd.s - sd.t;
            feas = feas.max(sd.rp.abs());
            // The predictor's complementarity residuals.
            sd.rc = sd.t * sd.lam;
            sd.rm = sd.s * sd.mu;
            comp += sd.t * sd.lam;
            count += 1;
            if sd.soft() {
                sd.rs = sd.rho - sd.lam - sd.mu;
                feas = feas.max(sd.rs.abs());
                comp += sd.s * sd.mu;
                count += 1;
            }
        }
        let mut stat: f64 = 0.0;
        for k in 0..=n {
            let st = &qp.stages[k];
            let (x, u) = (self.x[k], self.u[k]);
            let mut gx = st.q_xx * x + st.q_x;
            let mut gu = SVector::<f64, NU>::zeros();
            if k < n {
                gx += st.s_ux.tr_mul(&u);
                gu = st.s_ux * x + st.r_uu * u + st.r_u;
                let d = st.a * x + st.b * u + st.b_offset - self.x[k + 1];
                feas = feas.max(d.amax());
                self.ric.f[k] = d;
            }
            // The previous input's cross terms: on this stage's gradients,
            // and (through `v_k = u_{k-1}`) on stage `k - 1`'s input.
            let coupled = self.ric.coupled && k > 0;
            let mut gv = SVector::<f64, NU>::zeros();
            if coupled {
                let v = self.u[k - 1];
                gx += st.s_vx.tr_mul(&v);
                gv = st.s_vx * x;
                if k < n {
                    gu += st.s_uv * v;
                    gv += st.s_uv.tr_mul(&u);
                }
            }
            let lo = self.ric.loc_off[k];
            let ne = self.dims[k].locals;
            let ge = &mut self.rze[lo..lo + ne];
            ge.copy_from_slice(&st.local_cost);
            let ro = self.row_off[k];
            self.row_g[ro..ro + self.dims[k].rows].fill(0.0);
            for sd in &self.sides[self.side_off[k]..self.side_off[k + 1]] {
                let c = sd.sigma * sd.lam;
                match sd.target {
                    Target::X(i) => gx[i] -= c,
                    Target::U(i) => gu[i] -= c,
                    Target::Local(i) => ge[i] -= c,
                    Target::Row(r) => self.row_g[ro + r] += c,
                }
            }
            for r in 0..self.dims[k].rows {
                let c = self.row_g[ro + r];
                if c != 0.0 {
                    self.row_shape[ro + r].axpy(
                        -c,
                        &st.rows_x[r],
                        &st.rows_u[r],
                        &mut gx,
                        &mut gu,
                        k < n,
                    );
                    if self.row_v[ro + r] {
                        gv.axpy(-c, &st.rows_v[r], 1.0);
                    }
                    for j in 0..ne {
                        ge[j] -= st.rows_e[r * ne + j] * c;
                    }
                }
            }
            self.rzx[k] = gx;
            self.rzu[k] = gu;
            if coupled {
                self.rzu[k - 1] += gv;
            }
            for &g in ge.iter() {
                stat = stat.max(g.abs());
            }
            if k > 0 {
                let mut full = gx - self.pi[k - 1];
                if k < n {
                    full += st.a.tr_mul(&self.pi[k]);
                }
                stat = stat.max(full.amax());
            }
            // Stage `k - 1`'s input stationarity is complete once stage `k`
            // added its previous-input terms.
            if k > 0 {
                let prev = &qp.stages[k - 1];
                stat = stat.max((self.rzu[k - 1] + prev.b.tr_mul(&self.pi[k - 1])).amax());
            }
        }
        let mu = if count > 0 { comp / count as f64 } else { 0.0 };
        (stat, feas, mu)
    }

    /// Barrier weights and the stage Hessians of the Newton system, then the
    /// Riccati factorisation.
    fn factorize(&mut self, qp: &OcpQp<NX, NU>, regularization: f64) -> bool {
        let n = self.dims.len() - 1;
        let ric = &mut self.ric;
        let mut omega_max: f64 = 0.0;
        for k in 0..=n {
            let st = &qp.stages[k];
            let mut q = st.q_xx;
            let mut s = SMatrix::<f64, NU, NX>::zeros();
            let mut r = SMatrix::<f64, NU, NU>::zeros();
            if k < n {
                s = st.s_ux;
                r = st.r_uu;
            }
            let lo = ric.loc_off[k];
            let ne = self.dims[k].locals;
            let hee = &mut ric.hee[ric.hee_off[k]..ric.hee_off[k + 1]];
            hee.fill(0.0);
            for j in 0..ne {
                ric.hex[lo + j] = SVector::zeros();
                ric.heu[lo + j] = SVector::zeros();
                ric.hev[lo + j] = SVector::zeros();
            }
            let coupled = ric.coupled && k > 0;
            if coupled {
                ric.mvx[k] = st.s_vx;
                ric.muv[k] = if k < n { st.s_uv } else { SMatrix::zeros() };
            }
            // The rows' `v v'` terms belong to stage `k - 1`'s input block.
            let mut rows_vv = SMatrix::<f64, NU, NU>::zeros();
            let ro = self.row_off[k];
            let rows = self.dims[k].rows;
            self.row_w[ro..ro + rows].fill(0.0);
            // The dense rows' terms, on the lower triangles only, mirrored
            // and added once: the stage's own blocks are used as given.
            let mut rows_q = SMatrix::<f64, NX, NX>::zeros();
            let mut rows_r = SMatrix::<f64, NU, NU>::zeros();
            for sd in &mut self.sides[self.side_off[k]..self.side_off[k + 1]] {
                sd.omega = if sd.soft() {
                    1.0 / (sd.t / sd.lam + sd.s / sd.mu)
                } else {
                    sd.lam / sd.t
                };
                omega_max = omega_max.max(sd.omega);
                match sd.target {
                    Target::X(i) => q[(i, i)] += sd.omega,
                    Target::U(i) => r[(i, i)] += sd.omega,
                    Target::Local(i) => hee[i * ne + i] += sd.omega,
                    Target::Row(j) => self.row_w[ro + j] += sd.omega,
                }
            }
            for j in 0..rows {
                let w = self.row_w[ro + j];
                if w == 0.0 {
                    continue;
                }
                let cx = st.rows_x[j];
                let cu = if k < n {
                    st.rows_u[j]
                } else {
                    SVector::zeros()
                };
                match self.row_shape[ro + j] {
                    RowShape::Empty => {}
                    RowShape::Unit(i, c) => q[(i, i)] += w * c * c,
                    RowShape::Dense => {
                        rows_q.syger(w, &cx, &cx, 1.0);
                        if k < n {
                            s.ger(w, &cu, &cx, 1.0);
                            rows_r.syger(w, &cu, &cu, 1.0);
                        }
                    }
                }
                let previous = self.row_v[ro + j];
                if previous {
                    let cv = st.rows_v[j];
                    ric.mvx[k].ger(w, &cv, &cx, 1.0);
                    if k < n {
                        ric.muv[k].ger(w, &cu, &cv, 1.0);
                    }
                    rows_vv.syger(w, &cv, &cv, 1.0);
                }
                for a in 0..ne {
                    let ca = st.rows_e[j * ne + a] * w;
                    if ca == 0.0 {
                        continue;
                    }
                    self.row_shape[ro + j].axpy(
                        ca,
                        &cx,
                        &cu,
                        &mut ric.hex[lo + a],
                        &mut ric.heu[lo + a],
                        k < n,
                    );
                    if previous {
                        ric.hev[lo + a].axpy(ca, &st.rows_v[j], 1.0);
                    }
                    for b in 0..ne {
                        hee[b * ne + a] += ca * st.rows_e[j * ne + b];
                    }
                }
            }
            rows_q.fill_upper_triangle_with_lower_triangle();
            rows_r.fill_upper_triangle_with_lower_triangle();
            ric.q[k] = q + rows_q;
            ric.s[k] = s;
            ric.r[k] = r + rows_r;
            if coupled {
                rows_vv.fill_upper_triangle_with_lower_triangle();
                ric.r[k - 1] += rows_vv;
            }
        }
        self.omega_max = omega_max;
        ric.factorize(&self.a[..n], &self.b[..n], regularization)
    }

    /// The Newton step for the current `rc`, `rm` of every side; with
    /// `centred = Some(sigma mu)`, the corrector's, whose `rc`, `rm` (the
    /// predictor's step's second-order term, less `sigma mu`) are set
    /// first. Returns the longest step that keeps every slack and
    /// multiplier non-negative (infinite when none limits it).
    fn direction(&mut self, qp: &OcpQp<NX, NU>, refine: bool, centred: Option<f64>) -> f64 {
        let n = self.dims.len() - 1;
        for k in 0..=n {
            let st = &qp.stages[k];
            let mut gx = self.rzx[k];
            let mut gu = self.rzu[k];
            let lo = self.ric.loc_off[k];
            let ne = self.dims[k].locals;
            let ge = &mut self.ric.ge[lo..lo + ne];
            ge.copy_from_slice(&self.rze[lo..lo + ne]);
            let ro = self.row_off[k];
            let rows = self.dims[k].rows;
            self.row_g[ro..ro + rows].fill(0.0);
            for sd in &mut self.sides[self.side_off[k]..self.side_off[k + 1]] {
                if let Some(sm) = centred {
                    sd.rc = sd.t * sd.lam + sd.dt * sd.dlam - sm;
                    if sd.soft() {
                        sd.rm = sd.s * sd.mu + sd.ds * sd.dmu - sm;
                    }
                }
                sd.nu = nu(sd);
                let c = sd.sigma * sd.omega * sd.nu;
                match sd.target {
                    Target::X(i) => gx[i] -= c,
                    Target::U(i) => gu[i] -= c,
                    Target::Local(i) => ge[i] -= c,
                    Target::Row(j) => self.row_g[ro + j] += c,
                }
            }
            for j in 0..rows {
                let c = self.row_g[ro + j];
                if c == 0.0 {
                    continue;
                }
                self.row_shape[ro + j].axpy(
                    -c,
                    &st.rows_x[j],
                    &st.rows_u[j],
                    &mut gx,
                    &mut gu,
                    k < n,
                );
                if self.row_v[ro + j] {
                    self.ric.gu[k - 1].axpy(-c, &st.rows_v[j], 1.0);
                }
                for a in 0..ne {
                    ge[a] -= st.rows_e[j * ne + a] * c;
                }
            }
            self.ric.gx[k] = gx;
            self.ric.gu[k] = gu;
        }
        self.ric.solve(&self.a[..n], &self.b[..n]);
        for _ in 0..if refine {
            self.settings.refinement_steps
        } else {
            0
        } {
            if !self.refine(qp) {
                break;
            }
        }
        self.side_values(qp, true);
        let mut alpha = f64::INFINITY;
        let mut limit = |v: f64, dv: f64| {
            if dv < 0.0 {
                alpha = alpha.min(-v / dv);
            }
        };
        for sd in &mut self.sides {
            sd.dlam = sd.omega * (sd.nu - sd.sigma * sd.az);
            sd.dt = -(sd.rc + sd.t * sd.dlam) / sd.lam;
            limit(sd.t, sd.dt);
            limit(sd.lam, sd.dlam);
            if sd.soft() {
                sd.ds = sd.s / sd.mu * (sd.dlam - sd.rs) - sd.rm / sd.mu;
                sd.dmu = sd.rs - sd.dlam;
                limit(sd.s, sd.ds);
                limit(sd.mu, sd.dmu);
            }
        }
        alpha
    }

    /// One step of iterative refinement of the Newton system (the barrier
    /// weights make it ill-conditioned near the solution, and the recursion
    /// is regularised): the residual of the computed step in the exact
    /// system, solved for a correction. Returns false when the residual was
    /// already at rounding level.
    fn refine(&mut self, qp: &OcpQp<NX, NU>) -> bool {
        let n = self.dims.len() - 1;
        self.side_values(qp, true);
        let ric = &mut self.ric;
        let mut worst: f64 = 0.0;
        let mut scale: f64 = f64::MIN_POSITIVE;
        for k in 0..=n {
            let st = &qp.stages[k];
            let (dx, du) = (ric.dx[k], ric.du[k]);
            let mut rx = st.q_xx * dx + ric.gx[k];
            let mut ru = SVector::<f64, NU>::zeros();
            scale = scale.max(ric.gx[k].amax());
            let coupled = ric.coupled && k > 0;
            let mut rv = SVector::<f64, NU>::zeros();
            if coupled {
                let dv = ric.du[k - 1];
                rx += st.s_vx.tr_mul(&dv);
                rv = st.s_vx * dx;
                if k < n {
                    ru += st.s_uv * dv;
                    rv += st.s_uv.tr_mul(&du);
                }
            }
            if k < n {
                rx += st.s_ux.tr_mul(&du) + st.a.tr_mul(&ric.pi[k]);
                ru += st.s_ux * dx + st.r_uu * du + ric.gu[k] + st.b.tr_mul(&ric.pi[k]);
                scale = scale.max(ric.gu[k].amax());
                let rf = st.a * dx + st.b * du + ric.f[k] - ric.dx[k + 1];
                worst = worst.max(rf.amax());
                scale = scale.max(ric.f[k].amax());
                self.keep_f[k] = ric.f[k];
                ric.f[k] = rf;
            }
            if k > 0 {
                rx -= ric.pi[k - 1];
            }
            let lo = ric.loc_off[k];
            let ne = self.dims[k].locals;
            let re = &mut self.keep_ge[lo..lo + ne];
            re.copy_from_slice(&ric.ge[lo..lo + ne]);
            for v in re.iter() {
                scale = scale.max(v.abs());
            }
            for sd in &self.sides[self.side_off[k]..self.side_off[k + 1]] {
                let c = sd.omega * sd.az;
                match sd.target {
                    Target::X(i) => rx[i] += c,
                    Target::U(i) => ru[i] += c,
                    Target::Local(i) => ric.ge[lo + i] += c,
                    Target::Row(_) => {}
                }
            }
            let ro = self.row_off[k];
            for j in 0..self.dims[k].rows {
                let c = self.row_w[ro + j] * self.row_val[ro + j];
                if c == 0.0 {
                    continue;
                }
                self.row_shape[ro + j].axpy(
                    c,
                    &st.rows_x[j],
                    &st.rows_u[j],
                    &mut rx,
                    &mut ru,
                    k < n,
                );
                if self.row_v[ro + j] {
                    rv.axpy(c, &st.rows_v[j], 1.0);
                }
                for a in 0..ne {
                    ric.ge[lo + a] += st.rows_e[j * ne + a] * c;
                }
            }
            for a in 0..ne {
                worst = worst.max(ric.ge[lo + a].abs());
            }
            if k > 0 {
                worst = worst.max(rx.amax());
            }
            self.keep_gx[k] = ric.gx[k];
            self.keep_gu[k] = ric.gu[k];
            ric.gx[k] = rx;
            ric.gu[k] = ru;
            // Stage `k - 1`'s input residual is complete once stage `k`
            // added its previous-input terms.
            if k > 0 {
                if coupled {
                    ric.gu[k - 1] += rv;
                }
                worst = worst.max(ric.gu[k - 1].amax());
            }
        }
        worst = worst.max(ric.gu[n].amax());
        let needed = worst > 1e-13 * scale.max(1.0);
        if needed {
            self.keep_dx.copy_from_slice(&ric.dx);
            self.keep_du.copy_from_slice(&ric.du);
            self.keep_de.copy_from_slice(&ric.de);
            self.keep_pi.copy_from_slice(&ric.pi);
            ric.solve(&self.a[..n], &self.b[..n]);
            for k in 0..=n {
                ric.dx[k] += self.keep_dx[k];
                ric.du[k] += self.keep_du[k];
                ric.pi[k] += self.keep_pi[k];
            }
            for (d, k) in ric.de.iter_mut().zip(&self.keep_de) {
                *d += k;
            }
        }
        ric.gx.copy_from_slice(&self.keep_gx);
        ric.gu.copy_from_slice(&self.keep_gu);
        ric.ge.copy_from_slice(&self.keep_ge);
        ric.f[..n].copy_from_slice(&self.keep_f[..n]);
        needed
    }

    fn update(&mut self, alpha: f64) {
        let n = self.dims.len() - 1;
        for k in 1..=n {
            self.x[k] += self.ric.dx[k] * alpha;
        }
        for k in 0..n {
            self.u[k] += self.ric.du[k] * alpha;
            let step = self.ric.pi[k] - self.pi[k];
            self.pi[k] += step * alpha;
        }
        for (e, de) in self.e.iter_mut().zip(&self.ric.de) {
            *e += alpha * de;
        }
        for sd in &mut self.sides {
            sd.t += alpha * sd.dt;
            sd.lam += alpha * sd.dlam;
            if sd.soft() {
                sd.s += alpha * sd.ds;
                sd.mu += alpha * sd.dmu;
            }
        }
    }

    /// Whether the hard sides' multipliers and the dynamics' multipliers
    /// prove the hard constraints infeasible (Farkas): `G'lam + E'pi = 0`
    /// and `h'lam + c'pi > 0` for the hard rows `G z >= h` and the dynamics
    /// `E z = c` over the variables (with `x_0` fixed). Accepted when the
    /// residual is small enough that every point meeting the constraints
    /// would need components beyond `1e6` times the data's scale.
    fn infeasibility_certificate(&self, qp: &OcpQp<NX, NU>, _scale_d: f64, scale_p: f64) -> bool {
        let n = self.dims.len() - 1;
        let lam_max = self
            .sides
            .iter()
            .filter(|s| !s.soft())
            .fold(0.0f64, |m, s| m.max(s.lam));
        if lam_max < 1e3 {
            return false;
        }
        let x0 = &qp.initial_state;
        let mut value = 0.0;
        let mut residual = 0.0;
        // Stage `k - 1`'s input part, completed by stage `k`'s rows on the
        // previous input.
        let mut pending = SVector::<f64, NU>::zeros();
        for k in 0..=n {
            let st = &qp.stages[k];
            let mut vx = SVector::<f64, NX>::zeros();
            let mut vu = SVector::<f64, NU>::zeros();
            let ro = self.row_off[k];
            let ne = self.dims[k].locals;
            for sd in &self.sides[self.side_off[k]..self.side_off[k + 1]] {
                if sd.soft() {
                    continue;
                }
                let c = sd.sigma * sd.lam;
                let mut beta = sd.beta;
                match sd.target {
                    Target::X(i) => {
                        vx[i] += c;
                        if k == 0 {
                            beta -= sd.sigma * x0[i];
                        }
                    }
                    Target::U(i) => vu[i] += c,
                    Target::Local(_) => {}
                    Target::Row(r) => {
                        vx += st.rows_x[r] * c;
                        if k < n {
                            vu += st.rows_u[r] * c;
                        }
                        if self.row_v[ro + r] {
                            pending += st.rows_v[r] * c;
                        }
                        if k == 0 {
                            beta -= sd.sigma * st.rows_x[r].dot(x0);
                        }
                    }
                }
                value += sd.lam * beta;
            }
            // Locals: one pass per local over this stage's hard sides.
            for j in 0..ne {
                let mut v = 0.0;
                for sd in &self.sides[self.side_off[k]..self.side_off[k + 1]] {
                    if sd.soft() {
                        continue;
                    }
                    match sd.target {
                        Target::Local(i) if i == j => v += sd.sigma * sd.lam,
                        Target::Row(r) => v += sd.sigma * sd.lam * st.rows_e[r * ne + j],
                        _ => {}
                    }
                }
                residual += v.abs();
            }
            if k > 0 {
                vx += self.pi[k - 1];
            }
            if k < n {
                vx -= st.a.tr_mul(&self.pi[k]);
                vu -= st.b.tr_mul(&self.pi[k]);
                let mut c = st.b_offset;
                if k == 0 {
                    c += st.a * x0;
                }
                value += self.pi[k].dot(&c);
            }
            if k > 0 {
                residual += vx.lp_norm(1) + pending.lp_norm(1);
            }
            pending = vu;
        }
        value > 0.0 && residual * 1e6 * scale_p < value
    }

    fn write_solution(&mut self, qp: &OcpQp<NX, NU>, status: OcpQpStatus, iterations: usize) {
        let n = self.dims.len() - 1;
        let sol = &mut self.solution;
        sol.status = status;
        sol.iterations = iterations;
        for k in 0..=n {
            let so = &mut sol.stages[k];
            so.x = self.x[k];
            so.u = self.u[k];
            so.dynamics_multiplier = self.pi[k];
            let lo = self.ric.loc_off[k];
            so.locals
                .copy_from_slice(&self.e[lo..lo + self.dims[k].locals]);
            so.x_multipliers.lower.fill(0.0);
            so.x_multipliers.upper.fill(0.0);
            so.u_multipliers.lower.fill(0.0);
            so.u_multipliers.upper.fill(0.0);
            so.x_slacks.lower.fill(0.0);
            so.x_slacks.upper.fill(0.0);
            so.u_slacks.lower.fill(0.0);
            so.u_slacks.upper.fill(0.0);
            for v in [
                &mut so.row_multipliers.lower,
                &mut so.row_multipliers.upper,
                &mut so.local_multipliers.lower,
                &mut so.local_multipliers.upper,
                &mut so.row_slacks.lower,
                &mut so.row_slacks.upper,
                &mut so.local_slacks.lower,
                &mut so.local_slacks.upper,
            ] {
                v.fill(0.0);
            }
            for sd in &self.sides[self.side_off[k]..self.side_off[k + 1]] {
                let (lam, s) = (sd.lam, if sd.soft() { sd.s } else { 0.0 });
                match (sd.target, sd.upper) {
                    (Target::X(i), false) => {
                        (so.x_multipliers.lower[i], so.x_slacks.lower[i]) = (lam, s)
                    }
                    (Target::X(i), true) => {
                        (so.x_multipliers.upper[i], so.x_slacks.upper[i]) = (lam, s)
                    }
                    (Target::U(i), false) => {
                        (so.u_multipliers.lower[i], so.u_slacks.lower[i]) = (lam, s)
                    }
                    (Target::U(i), true) => {
                        (so.u_multipliers.upper[i], so.u_slacks.upper[i]) = (lam, s)
                    }
                    (Target::Local(i), false) => {
                        (so.local_multipliers.lower[i], so.local_slacks.lower[i]) = (lam, s)
                    }
                    (Target::Local(i), true) => {
                        (so.local_multipliers.upper[i], so.local_slacks.upper[i]) = (lam, s)
                    }
                    (Target::Row(i), false) => {
                        (so.row_multipliers.lower[i], so.row_slacks.lower[i]) = (lam, s)
                    }
                    (Target::Row(i), true) => {
                        (so.row_multipliers.upper[i], so.row_slacks.upper[i]) = (lam, s)
                    }
                }
            }
        }
        self.solution.objective = qp.objective(&self.solution);
    }
}

/// The right-hand side `nu` of a side's multiplier step `dlam = omega (nu - sigma a'dz)`.
#[inline]
fn nu(sd: &Side) -> f64 {
    let mut v = -sd.rp - sd.rc / sd.lam;
    if sd.soft() {
        v += sd.s / sd.mu * sd.rs + sd.rm / sd.mu;
    }
    v
}

/// Bounds must be ordered, not NaN, and admit a finite value; penalties
/// positive or infinite.
fn check_bounds(
    stage: usize,
    what: &'static str,
    lower: &[f64],
    upper: &[f64],
    lower_penalty: &[f64],
    upper_penalty: &[f64],
) -> Result<(), OcpQpError> {
    for i in 0..lower.len() {
        let (l, u) = (lower[i], upper[i]);
        if l.is_nan() || u.is_nan() || l > u || l == f64::INFINITY || u == f64::NEG_INFINITY {
            return Err(OcpQpError::Bounds {
                stage,
                what,
                index: i,
                lower: l,
                upper: u,
            });
        }
        for penalty in [lower_penalty[i], upper_penalty[i]] {
            if penalty.is_nan() || penalty <= 0.0 {
                return Err(OcpQpError::Penalty {
                    stage,
                    what,
                    index: i,
                    penalty,
                });
            }
        }
    }
    Ok(())
}
