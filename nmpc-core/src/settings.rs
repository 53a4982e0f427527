//! Solver and controller settings.

use std::time::Duration;

use nalgebra::SVector;

use crate::Error;

/// The longest prediction horizon a controller accepts, in samples.
///
/// Far beyond real-time horizons; it keeps every size computed from the
/// horizon (rows, columns, non-zeros, bytes) clear of integer overflow.
/// Within it, the memory estimate of [`Settings::memory_limit`] decides.
pub const MAX_PREDICTION_HORIZON: usize = 100_000;

/// The most integration steps per sampling period an integrator or a
/// simulated plant accepts.
///
/// More steps than this per sample only spend time: a model that needs them
/// is stiff, and an implicit integrator (or a shorter sampling time) serves
/// it better.
pub const MAX_SUBSTEPS: usize = 100_000;

/// The largest iteration cap of a control step ([`Settings::max_iterations`]).
///
/// A solve that has not converged in this many SQP iterations will not; a
/// larger cap only turns a failing step into an apparent hang.
pub const MAX_ITERATIONS: usize = 10_000;

/// The default of [`Settings::memory_limit`]: 4 GiB.
pub const DEFAULT_MEMORY_LIMIT: usize = 4 << 30;

/// How the optimal control problem becomes a nonlinear program.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum Formulation {
    /// Condensed single shooting: the decision variables are the `Nc * nu`
    /// free inputs; states are functions of them (the paper's formulation).
    #[default]
    SingleShooting,
    /// Multiple shooting: the predicted states are decision variables too,
    /// the dynamics are equality constraints of a sparse QP, and the cost of
    /// an iteration grows linearly with the horizon. The Hessian is the exact
    /// cost Hessian per stage (generalised Gauss-Newton), made positive
    /// semi-definite per stage, plus the regularisation on the diagonal;
    /// `HessianApproximation` is not used.
    MultipleShooting,
}

/// The quadratic model of the cost that each SQP iteration minimises.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[non_exhaustive]
pub enum HessianApproximation {
    /// The exact Hessian of the cost with respect to states and inputs (second
    /// order dual numbers), chained through the exact first-order
    /// sensitivities of the dynamics (generalised Gauss-Newton: the dynamics'
    /// curvature is left out), then made positive definite by clipping its
    /// eigenvalues at `regularization`.
    #[default]
    Exact,
    /// `J^T J` of the cost's residuals ([`crate::LeastSquares::residuals`]); needs a
    /// cost with a least-squares form.
    GaussNewton,
    /// A damped (Powell) BFGS update of the condensed Hessian, started from
    /// the exact one at each control step.
    DampedBfgs,
}

/// How many SQP iterations a control step takes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum IterationMode {
    /// Iterate until the KKT tolerance, the iteration cap or the time budget.
    #[default]
    Sqp,
    /// Real-time iteration: one SQP iteration per control step, warm-started
    /// from the shifted last solution.
    RealTimeIteration,
}

/// Whether constraints may be violated at a price.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Softening {
    /// Constraints must hold; a QP that cannot satisfy them fails.
    Hard,
    /// Each violation is a slack variable `s >= 0` charged `penalty * s` in
    /// the objective (an exact L1 penalty: with a penalty above the
    /// constraint's multiplier, the soft problem has the hard one's solution
    /// whenever that one is feasible).
    Soft {
        /// The price per unit of violation, positive.
        penalty: f64,
    },
}

impl Default for Softening {
    fn default() -> Self {
        Softening::Soft { penalty: 1.0e4 }
    }
}

/// Settings of the controller and its SQP solver.
///
/// A plain struct with public fields and a [`Default`]; the builder validates
/// it ([`Settings::validate`]) and refuses invalid values with an error that
/// names them.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Prediction horizon `Np`, in samples (at least 1).
    pub prediction_horizon: usize,
    /// Control horizon `Nc <= Np`: the number of free inputs; inputs after
    /// the first `Nc` are held at the last free one (move blocking).
    pub control_horizon: usize,
    /// Single or multiple shooting.
    pub formulation: Formulation,
    /// The Hessian approximation.
    pub hessian: HessianApproximation,
    /// Full SQP or real-time iteration.
    pub mode: IterationMode,
    /// The cap on SQP iterations per control step (at least 1).
    pub max_iterations: usize,
    /// Stop when the KKT residual (the infinity norm of the gradient of the
    /// Lagrangian, and of the constraint violation) is below this.
    pub kkt_tolerance: f64,
    /// Also stop (converged) when a full QP step (line-search step 1)
    /// decreased the merit function by less than this fraction of its value
    /// (relative to `max(1, |merit|)`; in multiple shooting only with the
    /// dynamics' defects below `kkt_tolerance`), or when the line search
    /// fails on a step that promised less than that. On problems with a
    /// flat direction, such as a redundant arm's self-motion, the KKT test
    /// alone keeps iterating on inputs that no longer change the objective.
    /// Non-negative; `0` (the default) turns the test off.
    pub objective_tolerance: f64,
    /// Also stop when the step has used this much time (checked between
    /// iterations).
    pub time_budget: Option<Duration>,
    /// The smallest eigenvalue allowed in the Hessian model (Levenberg-Marquardt
    /// style regularisation), positive.
    pub regularization: f64,
    /// Softening of the nonlinear stage constraints.
    pub constraint_softening: Softening,
    /// Softening of the state bounds.
    pub state_bound_softening: Softening,
    /// Armijo constant of the line search, in (0, 0.5).
    pub armijo: f64,
    /// The smallest line-search step before the iteration gives up, in (0, 1).
    pub min_step: f64,
    /// The most memory, in bytes, that the solver's workspace may take: the
    /// builder estimates the workspace from the horizons, the dimensions and
    /// the constraint rows before it allocates anything, and refuses a
    /// problem whose estimate exceeds this (default
    /// [`DEFAULT_MEMORY_LIMIT`]).
    pub memory_limit: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            prediction_horizon: 10,
            control_horizon: 10,
            formulation: Formulation::default(),
            hessian: HessianApproximation::default(),
            mode: IterationMode::default(),
            max_iterations: 20,
            kkt_tolerance: 1.0e-6,
            objective_tolerance: 0.0,
            time_budget: None,
            regularization: 1.0e-6,
            constraint_softening: Softening::default(),
            state_bound_softening: Softening::default(),
            armijo: 1.0e-4,
            min_step: 1.0e-3,
            memory_limit: DEFAULT_MEMORY_LIMIT,
        }
    }
}

fn invalid(name: &'static str, value: impl ToString, reason: &'static str) -> Error {
    Error::InvalidSetting {
        name,
        value: value.to_string(),
        reason,
    }
}

impl Settings {
    /// Default settings with the given horizons.
    pub fn with_horizons(prediction_horizon: usize, control_horizon: usize) -> Self {
        Self {
            prediction_horizon,
            control_horizon,
            ..Self::default()
        }
    }

    /// Checks every setting.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the first setting out of its domain.
    pub fn validate(&self) -> Result<(), Error> {
        if self.prediction_horizon == 0 {
            return Err(invalid(
                "prediction_horizon",
                0,
                "the prediction horizon must be at least 1",
            ));
        }
        if self.prediction_horizon > MAX_PREDICTION_HORIZON {
            return Err(Error::InvalidSetting {
                name: "prediction_horizon",
                value: format!(
                    "{} (limit {MAX_PREDICTION_HORIZON})",
                    self.prediction_horizon
                ),
                reason: "the prediction horizon exceeds the largest one the solver accepts",
            });
        }
        if self.memory_limit == 0 {
            return Err(invalid(
                "memory_limit",
                0,
                "the workspace needs some memory: give a positive limit in bytes",
            ));
        }
        if self.control_horizon == 0 {
            return Err(invalid(
                "control_horizon",
                0,
                "the control horizon must be at least 1",
            ));
        }
        if self.control_horizon > self.prediction_horizon {
            return Err(Error::InvalidSetting {
                name: "control_horizon",
                value: format!(
                    "{} (prediction_horizon = {})",
                    self.control_horizon, self.prediction_horizon
                ),
                reason: "the control horizon cannot exceed the prediction horizon",
            });
        }
        if self.max_iterations > MAX_ITERATIONS {
            return Err(Error::InvalidSetting {
                name: "max_iterations",
                value: format!("{} (limit {MAX_ITERATIONS})", self.max_iterations),
                reason: "more SQP iterations per step than the solver accepts",
            });
        }
        if self.max_iterations == 0 {
            return Err(invalid(
                "max_iterations",
                0,
                "at least one SQP iteration is needed",
            ));
        }
        if !(self.kkt_tolerance.is_finite() && self.kkt_tolerance > 0.0) {
            return Err(invalid(
                "kkt_tolerance",
                self.kkt_tolerance,
                "the tolerance must be positive and finite",
            ));
        }
        if !(self.objective_tolerance.is_finite() && self.objective_tolerance >= 0.0) {
            return Err(invalid(
                "objective_tolerance",
                self.objective_tolerance,
                "the tolerance must be non-negative and finite (0 turns the test off)",
            ));
        }
        if !(self.regularization.is_finite() && self.regularization > 0.0) {
            return Err(invalid(
                "regularization",
                self.regularization,
                "the regularisation must be positive and finite",
            ));
        }
        for (name, s) in [
            ("constraint_softening", self.constraint_softening),
            ("state_bound_softening", self.state_bound_softening),
        ] {
            if let Softening::Soft { penalty } = s
                && !(penalty.is_finite() && penalty > 0.0)
            {
                return Err(invalid(
                    name,
                    penalty,
                    "the penalty must be positive and finite",
                ));
            }
        }
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return Err(invalid("armijo", self.armijo, "must lie in (0, 0.5)"));
        }
        if !(self.min_step > 0.0 && self.min_step < 1.0) {
            return Err(invalid("min_step", self.min_step, "must lie in (0, 1)"));
        }
        if let Some(b) = self.time_budget
            && b.is_zero()
        {
            return Err(invalid(
                "time_budget",
                "0 s",
                "the time budget must be positive",
            ));
        }
        Ok(())
    }
}

/// Lower and upper bounds on a vector; infinite entries are unbounded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds<const N: usize> {
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
}

impl<const N: usize> Bounds<N> {
    /// No bounds.
    pub fn unbounded() -> Self {
        Self {
            lower: SVector::repeat(f64::NEG_INFINITY),
            upper: SVector::repeat(f64::INFINITY),
        }
    }

    /// `lower <= v <= upper`, component-wise.
    ///
    /// # Errors
    /// [`Error::InvalidBounds`] when a lower bound exceeds its upper bound,
    /// [`Error::NanBound`] when a bound is NaN, [`Error::InfiniteBound`] when
    /// a lower bound is `+inf` or an upper bound `-inf` (no finite value
    /// satisfies it).
    pub fn new(
        kind: &'static str,
        lower: SVector<f64, N>,
        upper: SVector<f64, N>,
    ) -> Result<Self, Error> {
        for i in 0..N {
            if lower[i].is_nan() || upper[i].is_nan() {
                return Err(Error::NanBound { kind, index: i });
            }
            if lower[i] == f64::INFINITY || upper[i] == f64::NEG_INFINITY {
                return Err(Error::InfiniteBound {
                    kind,
                    index: i,
                    lower: lower[i],
                    upper: upper[i],
                });
            }
            if lower[i] > upper[i] {
                return Err(Error::InvalidBounds {
                    kind,
                    index: i,
                    lower: lower[i],
                    upper: upper[i],
                });
            }
        }
        Ok(Self { lower, upper })
    }

    /// `-limit <= v <= limit` for every component.
    ///
    /// # Errors
    /// As [`Bounds::new`]; a negative limit is a lower bound above its upper.
    pub fn symmetric(kind: &'static str, limit: SVector<f64, N>) -> Result<Self, Error> {
        Self::new(kind, -limit, limit)
    }

    /// The lower bounds.
    pub fn lower(&self) -> &SVector<f64, N> {
        &self.lower
    }

    /// The upper bounds.
    pub fn upper(&self) -> &SVector<f64, N> {
        &self.upper
    }

    /// `v` clamped into the bounds.
    pub fn clamp(&self, v: &SVector<f64, N>) -> SVector<f64, N> {
        SVector::from_fn(|i, _| v[i].clamp(self.lower[i], self.upper[i]))
    }

    /// The finite sides, in order: `(component, is_upper)` for every finite
    /// lower and upper bound (each a row of the QP).
    pub(crate) fn finite_sides(&self) -> Vec<(usize, bool)> {
        let mut sides = Vec::new();
        for i in 0..N {
            if self.lower[i].is_finite() {
                sides.push((i, false));
            }
            if self.upper[i].is_finite() {
                sides.push((i, true));
            }
        }
        sides
    }

    /// Whether `v` lies within the bounds.
    pub fn contains(&self, v: &SVector<f64, N>) -> bool {
        (0..N).all(|i| v[i] >= self.lower[i] && v[i] <= self.upper[i])
    }
}

/// The sizes of a problem that decide the solver's workspace, for
/// [`Settings::workspace_estimate`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProblemSize {
    /// States per stage (`NX`).
    pub states: usize,
    /// Inputs per stage (`NU`).
    pub inputs: usize,
    /// Finite sides of the input bounds (each a QP row per free input).
    pub input_bound_sides: usize,
    /// Finite sides of the state bounds (each a QP row per stage).
    pub state_bound_sides: usize,
    /// Nonlinear constraint rows per stage ([`crate::Constraint::count`]).
    pub constraints: usize,
    /// Max terms per stage ([`crate::MaxTerms::max_term_count`]).
    pub max_terms: usize,
    /// Least-squares residuals per stage ([`crate::LeastSquares::residual_count`]).
    pub residuals: usize,
}

impl Settings {
    /// An upper estimate, in bytes, of the workspace a controller with these
    /// settings allocates for a problem of this size: the QP's dense or
    /// sparse matrices, Clarabel's copies and its factorisation, the
    /// sensitivities, and the per-stage buffers. It errs on the large side
    /// (it assumes a dense factor where the pattern is dense, and a banded
    /// one where it is banded); the builder compares it with
    /// [`Settings::memory_limit`] before allocating.
    ///
    /// Computed in `f64`, so that absurd sizes give a huge estimate instead
    /// of an integer overflow.
    pub fn workspace_estimate(&self, size: &ProblemSize) -> f64 {
        let np = self.prediction_horizon as f64;
        let nc = self.control_horizon.min(self.prediction_horizon) as f64;
        let (nx, nu) = (size.states as f64, size.inputs as f64);
        let (ng, nh) = (size.constraints as f64, size.max_terms as f64);
        let nr = size.residuals as f64;
        let sx = size.state_bound_sides as f64;
        let nuf = nc * nu;
        // One slack (or epigraph variable) per stage for each kind present.
        let slacks = np * ((ng > 0.0) as u8 + (sx > 0.0) as u8 + (nh > 0.0) as u8) as f64;
        let input_rows = nc * size.input_bound_sides as f64;
        let stage_rows = np * (ng + sx + nh);
        const F64: f64 = 8.0;
        // A CSC entry: its value and its row index; Clarabel keeps the data,
        // its scaled copy and the KKT matrix.
        const ENTRY: f64 = 16.0;
        const COPIES: f64 = 3.0;
        match self.formulation {
            Formulation::SingleShooting => {
                let n = nuf + slacks;
                let m = input_rows + stage_rows + slacks;
                // The dense QP's Hessian and constraint matrix, the
                // active-set method's KKT system (4 n^2), the condensed
                // Hessian with its BFGS twin and scratch, the sensitivities
                // and the constraint Jacobians.
                let dense = 5.0 * n * n + m * n + 4.0 * nuf * nuf + np * (nx + ng + nh + nr) * nuf;
                let nnz = nuf * nuf + m * nuf + 2.0 * slacks;
                // The factor of the KKT system couples every row with the
                // dense input columns.
                let factor = nuf * (n + m) + n + m;
                F64 * dense + ENTRY * (COPIES * nnz + factor)
            }
            Formulation::MultipleShooting => {
                let n = np * nx + nuf + slacks;
                let m = np * nx + input_rows + stage_rows + slacks;
                let stage = nx + nu;
                let vectors = np * (stage * stage + (ng + nh) * stage + 4.0 * nx) + 10.0 * (n + m);
                let nnz = np * (stage * stage + nx * stage + nx + (ng + nh) * stage + sx)
                    + input_rows
                    + 2.0 * slacks;
                // Banded: each stage couples with its neighbours only.
                let band = 2.0 * nx + nu + ng + nh + sx;
                let factor = np * band * band;
                F64 * vectors + ENTRY * (COPIES * nnz + 2.0 * factor)
            }
        }
    }
}
