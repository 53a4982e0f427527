//! A QP solver for the optimal-control structure: a primal-dual interior
//! point method (Mehrotra predictor-corrector) whose Newton systems are
//! solved stage by stage with a Riccati recursion, so that a solve costs time
//! linear in the horizon.
//!
//! The problem, over stages `k = 0..=N` with states `x_k` (`NX`), inputs
//! `u_k` (`NU`, stages `0..N`) and a few stage-local variables `e_k`
//! (`ne_k`, any number, usually 0 or 1):
//!
//! ```text
//! min  sum_k 1/2 [x;u]' [Q S'; S R] [x;u] + q'x + r'u + c'e  + sum of soft penalties
//! s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,     x_0 = the given initial state,
//!      box bounds on x_k, u_k, e_k,
//!      lower_k <= C_k x_k + D_k u_k + E_k e_k <= upper_k   (general rows),
//! ```
//!
//! Every bound side and every row side is optional (an infinite bound is
//! absent) and may be soft: with a finite penalty `rho` the side may be
//! violated by a slack `s >= 0` that costs `rho * s` (an L1 penalty, as
//! HPIPM's soft constraints). An infinite penalty makes the side hard.
//!
//! A stage may also read the input before it, `v_k = u_{k-1}` (an input
//! move penalty, a rate bound): a cost cross term `u_k' S_uv v_k + v_k'
//! S_vx x_k` and row coefficients `F_k v_k`. The solver treats `v_k` as a
//! state of the recursion (`v_{k+1} = u_k`), as acados users do by hand when
//! they lift the previous input into the model, but without enlarging the
//! state: the Riccati matrices carry the blocks of `u_{k-1}` beside those of
//! `x_k`. Stage 0's previous input is data, not a variable, so those parts of
//! stage 0 are ignored (fold their constant into `r_u` and the row bounds);
//! the own Hessian of `u_{k-1}` belongs in stage `k - 1`'s `r_uu`. Stages
//! that read no previous input cost nothing extra.
//!
//! `x_0` is not a decision variable: it is fixed to
//! [`OcpQp::initial_state`]; bounds on `x_0` and the `x_0` part of stage 0's
//! rows act on that constant (a violated one makes the QP infeasible).
//!
//! Stage-local variables express what is neither state nor input and lives
//! in one stage only: the epigraph variable of a max term (`e >= c_i'[x;u] +
//! d_i` for several `i`, cost `e`: one local with cost 1 and one row per term,
//! `c_i'[x;u] - e <= -d_i`), or a slack shared by several rows of a stage
//! (one local with cost `rho`, lower bound 0, coefficient `-1` in each row).
//! The solver eliminates them stage by stage, so they never enlarge the
//! Riccati recursion.
//!
//! The stage Hessians must be positive semi-definite. The Riccati matrices
//! are kept positive definite by the barrier terms of the inequalities and a
//! small regularisation ([`IpmSettings::regularization`]).
//!
//! Build the data once with [`OcpQp::new`] (this sizes every per-stage row
//! and local), fill it in place, and solve with an [`OcpQpSolver`] built for
//! the same shape: after construction a solve allocates nothing. For a
//! sequence of similar QPs (an SQP's iterations),
//! [`OcpQpSolver::solve_warm`] starts from the last solution's multipliers.

mod ipm;
mod riccati;

use nalgebra::{SMatrix, SVector};

pub use ipm::OcpQpSolver;

/// Lower and upper bounds on `N` components, each side with its penalty.
///
/// A side with an infinite bound (`-inf` lower, `+inf` upper) is absent. A
/// side with an infinite penalty is hard; a finite positive penalty `rho`
/// makes it soft (violation `s` costs `rho * s`).
#[derive(Clone, Debug, PartialEq)]
pub struct BoxBounds<const N: usize> {
    /// Lower bounds (`-inf`: none).
    pub lower: SVector<f64, N>,
    /// Upper bounds (`+inf`: none).
    pub upper: SVector<f64, N>,
    /// Penalties of the lower sides (`+inf`: hard).
    pub lower_penalty: SVector<f64, N>,
    /// Penalties of the upper sides (`+inf`: hard).
    pub upper_penalty: SVector<f64, N>,
}

impl<const N: usize> Default for BoxBounds<N> {
    fn default() -> Self {
        Self {
            lower: SVector::repeat(f64::NEG_INFINITY),
            upper: SVector::repeat(f64::INFINITY),
            lower_penalty: SVector::repeat(f64::INFINITY),
            upper_penalty: SVector::repeat(f64::INFINITY),
        }
    }
}

/// Bounds and penalties of a dynamic number of components (general rows,
/// stage-local variables); the same conventions as [`BoxBounds`].
#[derive(Clone, Debug, PartialEq)]
pub struct VecBounds {
    /// Lower bounds (`-inf`: none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf`: none).
    pub upper: Vec<f64>,
    /// Penalties of the lower sides (`+inf`: hard).
    pub lower_penalty: Vec<f64>,
    /// Penalties of the upper sides (`+inf`: hard).
    pub upper_penalty: Vec<f64>,
}

impl VecBounds {
    /// `n` components without bounds.
    pub fn unbounded(n: usize) -> Self {
        Self {
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
            lower_penalty: vec![f64::INFINITY; n],
            upper_penalty: vec![f64::INFINITY; n],
        }
    }

    fn len(&self) -> usize {
        self.lower.len()
    }
}

/// The sizes of one stage's dynamic parts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StageDims {
    /// General rows `C x + D u + E e`.
    pub rows: usize,
    /// Stage-local variables `e`.
    pub locals: usize,
}

/// One stage's data. At the terminal stage `N` everything about the input
/// and the dynamics (`s_ux`, `r_uu`, `r_u`, `a`, `b`, `b_offset`,
/// `u_bounds`, `rows_u`) is ignored.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage<const NX: usize, const NU: usize> {
    /// Hessian block of the states (symmetric; only it is read, not its
    /// transpose).
    pub q_xx: SMatrix<f64, NX, NX>,
    /// Hessian block coupling input and state: the cost has `u' S x`.
    pub s_ux: SMatrix<f64, NU, NX>,
    /// Hessian block of the inputs (symmetric).
    pub r_uu: SMatrix<f64, NU, NU>,
    /// Linear cost of the states.
    pub q_x: SVector<f64, NX>,
    /// Linear cost of the inputs.
    pub r_u: SVector<f64, NU>,
    /// Dynamics `x_{k+1} = a x_k + b u_k + b_offset`.
    pub a: SMatrix<f64, NX, NX>,
    /// Input matrix of the dynamics.
    pub b: SMatrix<f64, NX, NU>,
    /// Constant term of the dynamics.
    pub b_offset: SVector<f64, NX>,
    /// Bounds on the states.
    pub x_bounds: BoxBounds<NX>,
    /// Bounds on the inputs.
    pub u_bounds: BoxBounds<NU>,
    /// Per general row, its coefficients on the states (`C`'s rows).
    pub rows_x: Vec<SVector<f64, NX>>,
    /// Per general row, its coefficients on the inputs (`D`'s rows).
    pub rows_u: Vec<SVector<f64, NU>>,
    /// `E`, row-major: `rows_e[row * locals + j]` multiplies `e_j`.
    pub rows_e: Vec<f64>,
    /// Per general row, its coefficients on the previous input `u_{k-1}`
    /// (`F`'s rows; ignored at stage 0).
    pub rows_v: Vec<SVector<f64, NU>>,
    /// Hessian block coupling this stage's input with the previous one:
    /// the cost has `u_k' S_uv u_{k-1}` (ignored at stage 0 and `N`).
    pub s_uv: SMatrix<f64, NU, NU>,
    /// Hessian block coupling the previous input with the state: the cost
    /// has `u_{k-1}' S_vx x_k` (ignored at stage 0).
    pub s_vx: SMatrix<f64, NU, NX>,
    /// Bounds of the general rows.
    pub row_bounds: VecBounds,
    /// Linear cost of the stage-local variables.
    pub local_cost: Vec<f64>,
    /// Bounds on the stage-local variables.
    pub local_bounds: VecBounds,
}

impl<const NX: usize, const NU: usize> Stage<NX, NU> {
    /// A stage of the given shape with zero cost and dynamics, no bounds.
    pub fn new(dims: StageDims) -> Self {
        Self {
            q_xx: SMatrix::zeros(),
            s_ux: SMatrix::zeros(),
            r_uu: SMatrix::zeros(),
            q_x: SVector::zeros(),
            r_u: SVector::zeros(),
            a: SMatrix::zeros(),
            b: SMatrix::zeros(),
            b_offset: SVector::zeros(),
            x_bounds: BoxBounds::default(),
            u_bounds: BoxBounds::default(),
            rows_x: vec![SVector::zeros(); dims.rows],
            rows_u: vec![SVector::zeros(); dims.rows],
            rows_v: vec![SVector::zeros(); dims.rows],
            s_uv: SMatrix::zeros(),
            s_vx: SMatrix::zeros(),
            rows_e: vec![0.0; dims.rows * dims.locals],
            row_bounds: VecBounds::unbounded(dims.rows),
            local_cost: vec![0.0; dims.locals],
            local_bounds: VecBounds::unbounded(dims.locals),
        }
    }

    /// This stage's shape.
    pub fn dims(&self) -> StageDims {
        StageDims {
            rows: self.rows_x.len(),
            locals: self.local_cost.len(),
        }
    }
}

/// A stage-structured QP: stages `0..=N` and the fixed initial state.
#[derive(Clone, Debug, PartialEq)]
pub struct OcpQp<const NX: usize, const NU: usize> {
    /// The value `x_0` is fixed to.
    pub initial_state: SVector<f64, NX>,
    /// Stages `0..=N` (`N + 1` of them).
    pub stages: Vec<Stage<NX, NU>>,
}

impl<const NX: usize, const NU: usize> OcpQp<NX, NU> {
    /// A QP over `horizon` steps (`horizon + 1` stages); `dims(k)` gives
    /// stage `k`'s shape.
    pub fn new(horizon: usize, dims: impl Fn(usize) -> StageDims) -> Self {
        Self {
            initial_state: SVector::zeros(),
            stages: (0..=horizon).map(|k| Stage::new(dims(k))).collect(),
        }
    }

    /// The number of steps `N`.
    pub fn horizon(&self) -> usize {
        self.stages.len().saturating_sub(1)
    }

    /// The scales that the interior point's stationarity and feasibility
    /// tolerances are relative to ([`IpmSettings`]): the largest linear
    /// cost or penalty, and the largest bound, dynamics offset or initial
    /// state component, each at least 1.
    pub fn scales(&self) -> (f64, f64) {
        let n = self.horizon();
        let mut d: f64 = 1.0;
        let mut p: f64 = self.initial_state.amax().max(1.0);
        let finite_max = |v: &[f64]| {
            v.iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()))
        };
        for (k, st) in self.stages.iter().enumerate() {
            d = d
                .max(st.q_x.amax())
                .max(finite_max(&st.local_cost))
                .max(finite_max(st.x_bounds.lower_penalty.as_slice()))
                .max(finite_max(st.x_bounds.upper_penalty.as_slice()))
                .max(finite_max(&st.row_bounds.lower_penalty))
                .max(finite_max(&st.row_bounds.upper_penalty))
                .max(finite_max(&st.local_bounds.lower_penalty))
                .max(finite_max(&st.local_bounds.upper_penalty));
            p = p
                .max(finite_max(st.x_bounds.lower.as_slice()))
                .max(finite_max(st.x_bounds.upper.as_slice()))
                .max(finite_max(&st.row_bounds.lower))
                .max(finite_max(&st.row_bounds.upper))
                .max(finite_max(&st.local_bounds.lower))
                .max(finite_max(&st.local_bounds.upper));
            if k < n {
                d = d
                    .max(st.r_u.amax())
                    .max(finite_max(st.u_bounds.lower_penalty.as_slice()))
                    .max(finite_max(st.u_bounds.upper_penalty.as_slice()));
                p = p
                    .max(st.b_offset.amax())
                    .max(finite_max(st.u_bounds.lower.as_slice()))
                    .max(finite_max(st.u_bounds.upper.as_slice()));
            }
        }
        (d, p)
    }

    /// The objective at a point (with slacks: the soft sides' violations
    /// at that point, times their penalties).
    pub fn objective(&self, solution: &OcpQpSolution<NX, NU>) -> f64 {
        let n = self.horizon();
        let mut total = 0.0;
        for (k, (st, so)) in self.stages.iter().zip(&solution.stages).enumerate() {
            let x = &so.x;
            total += 0.5 * x.dot(&(st.q_xx * x)) + st.q_x.dot(x);
            if k > 0 {
                let v = &solution.stages[k - 1].u;
                total += v.dot(&(st.s_vx * x));
                if k < n {
                    total += so.u.dot(&(st.s_uv * v));
                }
            }
            if k < n {
                let u = &so.u;
                total += 0.5 * u.dot(&(st.r_uu * u)) + u.dot(&(st.s_ux * x)) + st.r_u.dot(u);
            }
            total += st
                .local_cost
                .iter()
                .zip(&so.locals)
                .map(|(c, e)| c * e)
                .sum::<f64>();
        }
        total + solution.penalty_cost(self)
    }
}

/// Values per lower and upper side.
#[derive(Clone, Debug, PartialEq)]
pub struct Sides<T> {
    /// Of the lower sides.
    pub lower: T,
    /// Of the upper sides.
    pub upper: T,
}

/// One stage of a solution. Multipliers are non-negative per side (zero
/// for an absent side); a side's slack is its violation, zero for hard
/// sides.
#[derive(Clone, Debug, PartialEq)]
pub struct StageSolution<const NX: usize, const NU: usize> {
    /// The state (at stage 0 the initial state).
    pub x: SVector<f64, NX>,
    /// The input (zero at stage `N`).
    pub u: SVector<f64, NU>,
    /// The stage-local variables.
    pub locals: Vec<f64>,
    /// Multiplier of the dynamics `x_{k+1} = A x_k + B u_k + b` (zero at
    /// stage `N`): with the Lagrangian `f + pi'(A x_k + B u_k + b - x_{k+1})`
    /// it is the gradient of the optimal cost-to-go at `x_{k+1}`.
    pub dynamics_multiplier: SVector<f64, NX>,
    /// Multipliers of the state bounds.
    pub x_multipliers: Sides<SVector<f64, NX>>,
    /// Multipliers of the input bounds.
    pub u_multipliers: Sides<SVector<f64, NU>>,
    /// Multipliers of the general rows.
    pub row_multipliers: Sides<Vec<f64>>,
    /// Multipliers of the local variables' bounds.
    pub local_multipliers: Sides<Vec<f64>>,
    /// Slacks of the soft state bounds.
    pub x_slacks: Sides<SVector<f64, NX>>,
    /// Slacks of the soft input bounds.
    pub u_slacks: Sides<SVector<f64, NU>>,
    /// Slacks of the soft general rows.
    pub row_slacks: Sides<Vec<f64>>,
    /// Slacks of the soft bounds on local variables.
    pub local_slacks: Sides<Vec<f64>>,
}

impl<const NX: usize, const NU: usize> StageSolution<NX, NU> {
    fn new(dims: StageDims) -> Self {
        let dyn_sides = |n: usize| Sides {
            lower: vec![0.0; n],
            upper: vec![0.0; n],
        };
        Self {
            x: SVector::zeros(),
            u: SVector::zeros(),
            locals: vec![0.0; dims.locals],
            dynamics_multiplier: SVector::zeros(),
            x_multipliers: Sides {
                lower: SVector::zeros(),
                upper: SVector::zeros(),
            },
            u_multipliers: Sides {
                lower: SVector::zeros(),
                upper: SVector::zeros(),
            },
            row_multipliers: dyn_sides(dims.rows),
            local_multipliers: dyn_sides(dims.locals),
            x_slacks: Sides {
                lower: SVector::zeros(),
                upper: SVector::zeros(),
            },
            u_slacks: Sides {
                lower: SVector::zeros(),
                upper: SVector::zeros(),
            },
            row_slacks: dyn_sides(dims.rows),
            local_slacks: dyn_sides(dims.locals),
        }
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum OcpQpStatus {
    /// Converged to the tolerances.
    Solved,
    /// The hard constraints admit no point: the multipliers approximate a
    /// certificate of infeasibility (soften some sides to get a solution).
    Infeasible,
    /// Stopped short of the tolerances, by the iteration limit or a failed
    /// factorisation, at an iterate within ten times each of them: the
    /// solution to reduced accuracy (as Clarabel's `AlmostSolved`).
    AlmostSolved,
    /// The iteration limit was reached first.
    MaxIterations,
    /// A factorisation failed (for example a Hessian that is not positive
    /// semi-definite) or the iterates stopped being finite.
    NumericalError,
}

/// The result of a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct OcpQpSolution<const NX: usize, const NU: usize> {
    /// How the solve ended.
    pub status: OcpQpStatus,
    /// Interior-point iterations taken.
    pub iterations: usize,
    /// The objective at the returned point, soft penalties included.
    pub objective: f64,
    /// Per stage `0..=N`.
    pub stages: Vec<StageSolution<NX, NU>>,
}

impl<const NX: usize, const NU: usize> OcpQpSolution<NX, NU> {
    fn new(qp: &OcpQp<NX, NU>) -> Self {
        Self {
            status: OcpQpStatus::MaxIterations,
            iterations: 0,
            objective: f64::NAN,
            stages: qp
                .stages
                .iter()
                .map(|s| StageSolution::new(s.dims()))
                .collect(),
        }
    }

    /// The soft penalties' cost: each slack times its penalty.
    fn penalty_cost(&self, qp: &OcpQp<NX, NU>) -> f64 {
        fn side(s: &[f64], rho: &[f64]) -> f64 {
            s.iter()
                .zip(rho)
                .filter(|(_, r)| r.is_finite())
                .map(|(s, r)| s * r)
                .sum()
        }
        let mut total = 0.0;
        for (st, so) in qp.stages.iter().zip(&self.stages) {
            total += side(
                so.x_slacks.lower.as_slice(),
                st.x_bounds.lower_penalty.as_slice(),
            ) + side(
                so.x_slacks.upper.as_slice(),
                st.x_bounds.upper_penalty.as_slice(),
            ) + side(
                so.u_slacks.lower.as_slice(),
                st.u_bounds.lower_penalty.as_slice(),
            ) + side(
                so.u_slacks.upper.as_slice(),
                st.u_bounds.upper_penalty.as_slice(),
            ) + side(&so.row_slacks.lower, &st.row_bounds.lower_penalty)
                + side(&so.row_slacks.upper, &st.row_bounds.upper_penalty)
                + side(&so.local_slacks.lower, &st.local_bounds.lower_penalty)
                + side(&so.local_slacks.upper, &st.local_bounds.upper_penalty);
        }
        total
    }
}

/// Tolerances and limits of the interior-point method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IpmSettings {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stationarity, relative to the largest linear cost or penalty (at
    /// least 1).
    pub tol_stationarity: f64,
    /// Dynamics and constraint residuals, relative to the largest bound,
    /// offset or initial state component (at least 1).
    pub tol_feasibility: f64,
    /// Mean complementarity.
    pub tol_complementarity: f64,
    /// Added to the diagonals the recursion factorises.
    pub regularization: f64,
    /// Fraction of the step to the boundary that is taken.
    pub step_fraction: f64,
    /// Iterative refinement steps per Newton system, at most.
    pub refinement_steps: usize,
}

impl Default for IpmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tol_stationarity: 1e-9,
            tol_feasibility: 1e-10,
            tol_complementarity: 1e-13,
            regularization: 1e-12,
            step_fraction: 0.995,
            refinement_steps: 2,
        }
    }
}

/// Why a QP was refused before solving.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OcpQpError {
    /// The QP's shape differs from the one the solver was built for.
    #[error("stage {stage}: {what} has {actual} entries, the solver was built for {expected}")]
    Shape {
        /// The stage.
        stage: usize,
        /// What differs.
        what: &'static str,
        /// The solver's size.
        expected: usize,
        /// The QP's size.
        actual: usize,
    },
    /// A cost, dynamics or row coefficient, or the initial state, is NaN
    /// or infinite.
    #[error("stage {stage}: {what} is not finite")]
    NonFinite {
        /// The stage.
        stage: usize,
        /// Which data.
        what: &'static str,
    },
    /// A bound is NaN, a lower bound lies above its upper bound, or a lower
    /// bound is `+inf` (an upper `-inf`).
    #[error("stage {stage}: {what} {index} has bounds [{lower}, {upper}]")]
    Bounds {
        /// The stage.
        stage: usize,
        /// `"state"`, `"input"`, `"row"` or `"local"`.
        what: &'static str,
        /// The component.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// A penalty is NaN, zero or negative.
    #[error(
        "stage {stage}: {what} {index} has penalty {penalty}; penalties are positive (+inf: hard)"
    )]
    Penalty {
        /// The stage.
        stage: usize,
        /// `"state"`, `"input"`, `"row"` or `"local"`.
        what: &'static str,
        /// The component.
        index: usize,
        /// The penalty.
        penalty: f64,
    },
    /// A tolerance is not positive and finite, the step fraction lies
    /// outside `(0, 1)`, or the regularisation is negative or not finite.
    #[error("the interior point's {name} is {value}; {reason}")]
    Setting {
        /// The [`IpmSettings`] field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
}
