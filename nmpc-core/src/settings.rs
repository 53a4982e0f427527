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

/// The largest iteration cap of a control step ([`Settings::max_iterations`],
/// [`Settings::cold_start_max_iterations`]).
///
/// A solve that has not converged in this many SQP iterations will not; a
/// larger cap only turns a failing step into an apparent hang.
pub const MAX_ITERATIONS: usize = 10_000;

/// The prediction horizon of [`Settings::default`], and of a builder or a
/// settings file that sets neither horizon: 10 samples. One that sets only
/// the control horizon gets the longer of this and the control horizon.
pub const DEFAULT_PREDICTION_HORIZON: usize = 10;

/// The default of [`Settings::memory_limit`]: 4 GiB.
pub const DEFAULT_MEMORY_LIMIT: usize = 4 << 30;

/// How the optimal control problem becomes a nonlinear program.
///
/// With the `serde` feature it reads and writes as `"single"` or
/// `"multiple"` (also `"single-shooting"`, `"multiple-shooting"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Formulation {
    /// Condensed single shooting: the decision variables are the `Nc * nu`
    /// free inputs; states are functions of them (the paper's formulation).
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "single", alias = "single-shooting"))]
    SingleShooting,
    /// Multiple shooting: the predicted states are decision variables too,
    /// the dynamics are equality constraints of a sparse QP, and the cost of
    /// an iteration grows linearly with the horizon. The Hessian is the exact
    /// cost Hessian per stage (generalised Gauss-Newton), made positive
    /// semi-definite per stage, plus the regularisation on the diagonal:
    /// [`HessianApproximation::Exact`] is the only Hessian it accepts
    /// ([`Settings::validate`] refuses the others rather than ignore them).
    #[cfg_attr(
        feature = "serde",
        serde(rename = "multiple", alias = "multiple-shooting")
    )]
    MultipleShooting,
}

/// The solver of multiple shooting's QPs.
///
/// With the `serde` feature it reads and writes as `"auto"`, `"clarabel"`
/// or `"riccati"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
#[non_exhaustive]
pub enum QpMethod {
    /// The Riccati interior point wherever multiple shooting's QP has its
    /// stage structure (`Nc = Np`; terms of the previous input, such as
    /// input-move penalties and rate bounds, keep it); Clarabel elsewhere.
    /// Single shooting ignores the choice: its condensed QP is dense.
    #[default]
    Auto,
    /// Clarabel, the general sparse interior point, always.
    Clarabel,
    /// The stage-structured interior point of [`crate::ocp_qp`], whose
    /// Newton systems are solved by a Riccati recursion in time linear in the
    /// horizon. Needs multiple shooting with `Nc = Np`: settings and
    /// controllers without them are refused, naming which is missing.
    Riccati,
}

/// How accurately multiple shooting's Riccati interior point solves each
/// QP ([`QpMethod`]); Clarabel always solves to its tolerances.
///
/// With the `serde` feature it reads and writes as `"adaptive"` or
/// `"full"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum QpAccuracy {
    /// An inexact Newton method: far from a solution a QP is solved to a
    /// tenth of the SQP's KKT residual, and to the finest tolerances within
    /// 100 times the KKT tolerance, throughout a cold start and wherever
    /// stages read the previous input. Fewer interior-point iterations per
    /// QP; more SQP iterations where the SQP converges, and a real-time
    /// iteration's one step is less exact. Suits loops that stop at the
    /// iteration cap or the time budget (the arm's long horizons).
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "adaptive"))]
    Adaptive,
    /// Every QP to the finest tolerances, as Clarabel's. On acados's chain
    /// of masses the SQP then takes Clarabel's iteration counts and less
    /// time than with [`QpAccuracy::Adaptive`], and real-time iteration
    /// tracks as well as converged SQP, at more time per step
    /// (`docs/performance.md` in the repository).
    #[cfg_attr(feature = "serde", serde(rename = "full"))]
    Full,
}

/// The quadratic model of the cost that each SQP iteration minimises.
///
/// Single shooting accepts each; multiple shooting only
/// [`HessianApproximation::Exact`] (see [`Formulation::MultipleShooting`]).
/// With the `serde` feature it reads and writes as `"exact"`,
/// `"gauss-newton"` or `"bfgs"` (also `"damped-bfgs"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum HessianApproximation {
    /// The exact Hessian of the cost with respect to states and inputs (second
    /// order dual numbers), chained through the exact first-order
    /// sensitivities of the dynamics (generalised Gauss-Newton: the dynamics'
    /// curvature is left out), then made positive definite with its
    /// eigenvalues at least `regularization` ([`Settings::convexification`]:
    /// clipped, or mirrored).
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "exact"))]
    Exact,
    /// `J^T J` of the cost's residuals ([`crate::LeastSquares::residuals`]); needs a
    /// cost with a least-squares form.
    #[cfg_attr(feature = "serde", serde(rename = "gauss-newton"))]
    GaussNewton,
    /// A damped (Powell) BFGS update of the condensed Hessian, started from
    /// the exact one at each control step.
    #[cfg_attr(feature = "serde", serde(rename = "bfgs", alias = "damped-bfgs"))]
    DampedBfgs,
}

/// How multiple shooting's L1 merit function prices the dynamics' defects.
/// Both choices are exact penalties (a solution of the optimal-control
/// problem is a minimiser of the merit); they differ in how short they cut
/// a step whose defects grow.
///
/// With the `serde` feature it reads and writes as `"uniform"` or
/// `"per-stage"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum DefectPricing {
    /// One penalty for every stage's defects, 1.1 times the largest
    /// multiplier of the dynamics over the horizon.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "uniform"))]
    Uniform,
    /// Each stage's defects at twice that stage's own largest multiplier
    /// (the margin a coarsely solved QP's step needs to descend the merit).
    /// Over a long horizon the dynamics' multipliers vary by a factor of
    /// ten along it: priced uniformly, every stage's defects pay for the
    /// few stages with the largest, and the line search cuts the one step a
    /// real-time iteration takes to a few per cent. Meant for real-time
    /// iteration over long horizons with clipped curvature
    /// ([`Convexification::Clip`]): on the arm it then tracks better at Np =
    /// 80, worse at 20, about as well at 5, 10 and 40. With the curvature
    /// mirrored (the default under real-time iteration) the steps are long
    /// already, and it tracks a little worse (the workspace's
    /// `docs/performance.md`, "Closed-loop quality at long horizons").
    #[cfg_attr(feature = "serde", serde(rename = "per-stage"))]
    PerStage,
}

/// How the Hessian model is made positive semi-definite for the QP: each
/// stage's block in multiple shooting, the condensed matrix in single
/// shooting. Where the model's eigenvalues all lie above the floor (0 in
/// multiple shooting, whose regularisation comes on the diagonal, and
/// [`Settings::regularization`] in single shooting), every choice leaves it
/// as it is; they differ only in the directions of negative curvature.
///
/// With the `serde` feature it reads and writes as `"auto"`, `"clip"` or
/// `"mirror"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Convexification {
    /// [`Convexification::Mirror`] under real-time iteration in multiple
    /// shooting, [`Convexification::Clip`] otherwise
    /// ([`Convexification::mirrors`]).
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "auto"))]
    Auto,
    /// Each eigenvalue below the floor is raised to it (the projection onto
    /// the positive semi-definite matrices): the model is the exact Hessian
    /// wherever it is convex, and flat along negative curvature. An SQP that
    /// iterates to convergence wants it.
    #[cfg_attr(feature = "serde", serde(rename = "clip"))]
    Clip,
    /// Each eigenvalue below the floor is replaced by its magnitude (at
    /// least the floor), as acados's `MIRROR` regularisation: negative
    /// curvature becomes as much positive curvature. The model is no longer
    /// flat along it, so a QP step does not run far along a direction whose
    /// cost bends away; the one step a real-time iteration takes is then
    /// longer and more often accepted whole.
    #[cfg_attr(feature = "serde", serde(rename = "mirror"))]
    Mirror,
}

impl Convexification {
    /// Whether the model's negative curvature is mirrored under this
    /// formulation and iteration mode.
    ///
    /// ```
    /// use nmpc_core::{Convexification, Formulation, IterationMode};
    ///
    /// let (ms, rti) = (Formulation::MultipleShooting, IterationMode::RealTimeIteration);
    /// assert!(Convexification::Auto.mirrors(ms, rti));
    /// assert!(!Convexification::Auto.mirrors(ms, IterationMode::Sqp));
    /// assert!(!Convexification::Auto.mirrors(Formulation::SingleShooting, rti));
    /// assert!(Convexification::Mirror.mirrors(Formulation::SingleShooting, IterationMode::Sqp));
    /// assert!(!Convexification::Clip.mirrors(ms, rti));
    /// ```
    pub fn mirrors(self, formulation: Formulation, mode: IterationMode) -> bool {
        match self {
            Convexification::Auto => {
                formulation == Formulation::MultipleShooting
                    && mode == IterationMode::RealTimeIteration
            }
            Convexification::Clip => false,
            Convexification::Mirror => true,
        }
    }
}

/// How many SQP iterations a control step takes.
///
/// With the `serde` feature it reads and writes as `"sqp"` or `"rti"` (also
/// `"real-time-iteration"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum IterationMode {
    /// Iterate until the KKT tolerance, the iteration cap or the time budget.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "sqp"))]
    Sqp,
    /// Real-time iteration: one SQP iteration per control step, warm-started
    /// from the shifted last solution.
    #[cfg_attr(
        feature = "serde",
        serde(rename = "rti", alias = "real-time-iteration")
    )]
    RealTimeIteration,
}

/// Whether constraints may be violated at a price.
///
/// [`Softening::default`] is soft at a penalty of `1e4`, the default of
/// [`Settings::constraint_softening`]; state bounds are hard unless softened
/// ([`Settings::state_bound_softening`] defaults to [`Softening::Hard`]).
///
/// With the `serde` feature it reads and writes as `"hard"` or
/// `{ soft = { penalty = 1e4 } }` (TOML; `{"soft": {"penalty": 1e4}}` in
/// JSON); a penalty that is not positive and finite is refused.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase", deny_unknown_fields)
)]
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

impl Softening {
    /// The price per unit of violation: the penalty when soft, `None` when
    /// hard.
    pub fn penalty(self) -> Option<f64> {
        match self {
            Softening::Hard => None,
            Softening::Soft { penalty } => Some(penalty),
        }
    }

    /// Checks the penalty of a soft choice (positive and finite); `name`
    /// names the setting or bound in the error.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming `name` and the penalty.
    pub(crate) fn check(self, name: &'static str) -> Result<(), Error> {
        match self {
            Softening::Soft { penalty } if !(penalty.is_finite() && penalty > 0.0) => Err(invalid(
                name,
                penalty,
                "the penalty must be positive and finite",
            )),
            _ => Ok(()),
        }
    }
}

/// Settings of the controller and its SQP solver.
///
/// Made by [`Settings::builder`] (which validates), [`Settings::default`] or
/// [`Settings::with_horizons`]. The fields are public to read, and to set on
/// a value one has (`settings.max_iterations = 50`); the struct is
/// `#[non_exhaustive]`, so that outside this crate it cannot be written as a
/// literal and new settings are not breaking changes. A value changed field
/// by field is validated where it is used: the controller's builder runs
/// [`Settings::validate`] and refuses invalid values, and combinations that
/// would be ignored, with an error that names them.
///
/// ```
/// use nmpc_core::{HessianApproximation, Settings};
///
/// let settings = Settings::builder()
///     .prediction_horizon(20)
///     .control_horizon(5)
///     .hessian(HessianApproximation::DampedBfgs)
///     .build()?;
/// assert_eq!(settings.control_horizon, 5);
///
/// // A horizon left unset follows the one that is set.
/// let short = Settings::builder().prediction_horizon(5).build()?;
/// assert_eq!((short.prediction_horizon, short.control_horizon), (5, 5));
/// let long = Settings::builder().control_horizon(30).build()?;
/// assert_eq!((long.prediction_horizon, long.control_horizon), (30, 30));
///
/// // Errors name the field and its value.
/// let err = Settings::builder()
///     .prediction_horizon(20)
///     .control_horizon(30)
///     .build()
///     .unwrap_err();
/// assert!(err.to_string().contains("control_horizon"), "{err}");
/// # Ok::<(), nmpc_core::Error>(())
/// ```
///
/// With the `serde` feature, `Settings` reads and writes every field under
/// its own name; missing fields take their defaults (a missing horizon
/// follows the other as with the builder), an unknown field is refused by
/// name, `time_budget` is in seconds (a number) and `memory_limit` in bytes,
/// and the result is validated as by the builder.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(remote = "Self", default, deny_unknown_fields)
)]
#[non_exhaustive]
pub struct Settings {
    /// Prediction horizon `Np`, in samples (at least 1). Default
    /// [`DEFAULT_PREDICTION_HORIZON`]; where the builder or a settings file
    /// sets only the control horizon, the longer of that default and `Nc`.
    #[cfg_attr(
        feature = "serde",
        serde(default = "unset_horizon", deserialize_with = "prediction_horizon")
    )]
    pub prediction_horizon: usize,
    /// Control horizon `Nc <= Np`: the number of free inputs; inputs after
    /// the first `Nc` are held at the last free one (move blocking).
    ///
    /// Default: the prediction horizon. A builder or a settings file that
    /// leaves it unset gives it the prediction horizon's value, so that
    /// setting one horizon alone is never an error. `Nc = Np` (no move
    /// blocking) is the full optimal control problem, as acados and do-mpc
    /// solve it by default; move blocking (`min(10, Np)`, say) is an
    /// approximation to choose for its cheaper condensed QP in single
    /// shooting, not one a default should make. A value changed field by
    /// field has no such link: set both fields, or use
    /// [`Settings::with_horizons`].
    #[cfg_attr(
        feature = "serde",
        serde(default = "unset_horizon", deserialize_with = "control_horizon")
    )]
    pub control_horizon: usize,
    /// Single or multiple shooting.
    pub formulation: Formulation,
    /// The Hessian approximation.
    pub hessian: HessianApproximation,
    /// Full SQP or real-time iteration.
    pub mode: IterationMode,
    /// The QP solver of multiple shooting.
    pub qp_method: QpMethod,
    /// How accurately the Riccati interior point solves each QP.
    pub qp_accuracy: QpAccuracy,
    /// How multiple shooting's merit function prices the defects.
    pub defect_pricing: DefectPricing,
    /// How the Hessian model is made positive semi-definite.
    pub convexification: Convexification,
    /// The cap on SQP iterations per control step (at least 1).
    pub max_iterations: usize,
    /// The cap on SQP iterations of a cold start: the first step after the
    /// controller is built or reset (and the first after an input replaced a
    /// plan whose prediction was not finite), whose plan is an input held
    /// over the horizon rather than the last solution shifted, and so needs
    /// more iterations than the steps after it (a 4-state, 2-input plant at
    /// `Np = 30` from a plan of zeros: 40 to 60). A cold start iterates
    /// beyond [`Settings::max_iterations`], up to this, for as long as its
    /// KKT residual has not stalled ([`crate::Status::Stalled`]); the time
    /// budget still applies, and real-time iteration takes its one
    /// iteration cold or not. At least 1, at most [`MAX_ITERATIONS`];
    /// default 100 (a value below `max_iterations` adds nothing).
    pub cold_start_max_iterations: usize,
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
    #[cfg_attr(
        feature = "serde",
        serde(with = "seconds", skip_serializing_if = "Option::is_none")
    )]
    pub time_budget: Option<Duration>,
    /// The smallest eigenvalue allowed in the Hessian model (Levenberg-Marquardt
    /// style regularisation), positive.
    pub regularization: f64,
    /// Softening of the nonlinear stage constraints' rows that do not choose
    /// their own ([`crate::Constraint::softening`]).
    pub constraint_softening: Softening,
    /// Softening of the state bounds' sides that do not choose their own
    /// ([`Bounds::soft`], [`Bounds::hard`]). Default [`Softening::Hard`]: a
    /// bound holds unless the user softens it, here or side by side, as in
    /// acados and do-mpc. A step that hard bounds make infeasible reports
    /// [`crate::Status::Infeasible`], naming the bound and by how much the
    /// returned plan's prediction violates it.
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
            prediction_horizon: DEFAULT_PREDICTION_HORIZON,
            control_horizon: DEFAULT_PREDICTION_HORIZON,
            formulation: Formulation::default(),
            hessian: HessianApproximation::default(),
            mode: IterationMode::default(),
            qp_method: QpMethod::default(),
            qp_accuracy: QpAccuracy::default(),
            defect_pricing: DefectPricing::default(),
            convexification: Convexification::default(),
            max_iterations: 20,
            cold_start_max_iterations: 100,
            kkt_tolerance: 1.0e-6,
            objective_tolerance: 0.0,
            time_budget: None,
            regularization: 1.0e-6,
            constraint_softening: Softening::default(),
            state_bound_softening: Softening::Hard,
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

    /// A builder that starts from [`Settings::default`] and validates at
    /// [`SettingsBuilder::build`].
    pub fn builder() -> SettingsBuilder {
        SettingsBuilder {
            settings: Self::default(),
            prediction_horizon: None,
            control_horizon: None,
        }
    }

    /// Checks every setting, and refuses combinations in which one setting
    /// would be ignored (multiple shooting with a Hessian other than
    /// [`HessianApproximation::Exact`]).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the first setting out of its domain
    /// and its value (for a combination, the setting that would be ignored
    /// and the one that overrides it).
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
        if self.cold_start_max_iterations > MAX_ITERATIONS {
            return Err(Error::InvalidSetting {
                name: "cold_start_max_iterations",
                value: format!(
                    "{} (limit {MAX_ITERATIONS})",
                    self.cold_start_max_iterations
                ),
                reason: "more SQP iterations per step than the solver accepts",
            });
        }
        if self.cold_start_max_iterations == 0 {
            return Err(invalid(
                "cold_start_max_iterations",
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
        self.constraint_softening.check("constraint_softening")?;
        self.state_bound_softening.check("state_bound_softening")?;
        if self.formulation == Formulation::MultipleShooting
            && self.hessian != HessianApproximation::Exact
        {
            return Err(Error::InvalidSetting {
                name: "hessian",
                value: format!("{:?} (formulation = MultipleShooting)", self.hessian),
                reason: "multiple shooting uses its own Hessian (the exact cost Hessian per \
                         stage, generalised Gauss-Newton) and would ignore this one: choose \
                         HessianApproximation::Exact with it, or single shooting",
            });
        }
        if self.qp_method == QpMethod::Riccati {
            if self.formulation != Formulation::MultipleShooting {
                return Err(invalid(
                    "qp_method",
                    "Riccati (formulation = SingleShooting)",
                    "the Riccati QP solves multiple shooting's stage-structured QPs; single \
                     shooting's condensed QP is dense: choose multiple shooting or QpMethod::Auto",
                ));
            }
            if self.control_horizon != self.prediction_horizon {
                return Err(Error::InvalidSetting {
                    name: "qp_method",
                    value: format!(
                        "Riccati (control_horizon = {} < prediction_horizon = {})",
                        self.control_horizon, self.prediction_horizon
                    ),
                    reason: "held inputs (move blocking) couple stages beyond the Riccati \
                             recursion's structure: set control_horizon = prediction_horizon or \
                             choose QpMethod::Auto",
                });
            }
        }
        if self.defect_pricing != DefectPricing::Uniform
            && self.formulation != Formulation::MultipleShooting
        {
            return Err(invalid(
                "defect_pricing",
                format!("{:?} (formulation = SingleShooting)", self.defect_pricing),
                "single shooting has no defects to price and would ignore this: choose \
                 multiple shooting or DefectPricing::Uniform",
            ));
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

/// Builds validated [`Settings`]: each method sets the field of its name
/// (documented on [`Settings`]); unset fields keep their defaults, except
/// that a horizon left unset follows the one that is set (see
/// [`Settings::control_horizon`]).
#[derive(Clone, Debug)]
#[must_use = "a builder does nothing until `build` is called"]
pub struct SettingsBuilder {
    settings: Settings,
    prediction_horizon: Option<usize>,
    control_horizon: Option<usize>,
}

/// The horizons `(Np, Nc)` from those that are set: an unset control
/// horizon is the prediction horizon, an unset prediction horizon
/// [`DEFAULT_PREDICTION_HORIZON`] or the control horizon if longer.
fn resolve_horizons(np: Option<usize>, nc: Option<usize>) -> (usize, usize) {
    match (np, nc) {
        (Some(np), Some(nc)) => (np, nc),
        (Some(np), None) => (np, np),
        (None, Some(nc)) => (DEFAULT_PREDICTION_HORIZON.max(nc), nc),
        (None, None) => (DEFAULT_PREDICTION_HORIZON, DEFAULT_PREDICTION_HORIZON),
    }
}

impl SettingsBuilder {
    /// [`Settings::prediction_horizon`]; the control horizon follows it
    /// unless set.
    pub fn prediction_horizon(mut self, value: usize) -> Self {
        self.prediction_horizon = Some(value);
        self
    }

    /// [`Settings::control_horizon`]; without a prediction horizon, the
    /// prediction horizon is [`DEFAULT_PREDICTION_HORIZON`] or this if longer.
    pub fn control_horizon(mut self, value: usize) -> Self {
        self.control_horizon = Some(value);
        self
    }
}

macro_rules! setters {
    ($($(#[$doc:meta])* $name:ident: $ty:ty;)*) => {
        impl SettingsBuilder {
            $(
                $(#[$doc])*
                pub fn $name(mut self, value: $ty) -> Self {
                    self.settings.$name = value;
                    self
                }
            )*
        }
    };
}

setters! {
    /// [`Settings::formulation`].
    formulation: Formulation;
    /// [`Settings::hessian`].
    hessian: HessianApproximation;
    /// [`Settings::mode`].
    mode: IterationMode;
    /// [`Settings::qp_method`].
    qp_method: QpMethod;
    /// [`Settings::qp_accuracy`].
    qp_accuracy: QpAccuracy;
    /// [`Settings::defect_pricing`].
    defect_pricing: DefectPricing;
    /// [`Settings::convexification`].
    convexification: Convexification;
    /// [`Settings::max_iterations`].
    max_iterations: usize;
    /// [`Settings::cold_start_max_iterations`].
    cold_start_max_iterations: usize;
    /// [`Settings::kkt_tolerance`].
    kkt_tolerance: f64;
    /// [`Settings::objective_tolerance`].
    objective_tolerance: f64;
    /// [`Settings::time_budget`].
    time_budget: Option<Duration>;
    /// [`Settings::regularization`].
    regularization: f64;
    /// [`Settings::constraint_softening`].
    constraint_softening: Softening;
    /// [`Settings::state_bound_softening`].
    state_bound_softening: Softening;
    /// [`Settings::armijo`].
    armijo: f64;
    /// [`Settings::min_step`].
    min_step: f64;
    /// [`Settings::memory_limit`], in bytes.
    memory_limit: usize;
}

impl SettingsBuilder {
    /// The settings, validated.
    ///
    /// # Errors
    /// As [`Settings::validate`].
    pub fn build(mut self) -> Result<Settings, Error> {
        let (np, nc) = resolve_horizons(self.prediction_horizon, self.control_horizon);
        self.settings.prediction_horizon = np;
        self.settings.control_horizon = nc;
        self.settings.validate()?;
        Ok(self.settings)
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for Settings {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // The derived field-by-field form (`serde(remote = "Self")`).
        Settings::serialize(self, serializer)
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for Settings {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut settings = Settings::deserialize(deserializer)?;
        // A horizon is 0 here only when missing: a 0 in the input is refused
        // as it is read.
        let given = |h: usize| (h != 0).then_some(h);
        let (np, nc) = resolve_horizons(
            given(settings.prediction_horizon),
            given(settings.control_horizon),
        );
        settings.prediction_horizon = np;
        settings.control_horizon = nc;
        settings.validate().map_err(serde::de::Error::custom)?;
        Ok(settings)
    }
}

/// A horizon missing from the input, for [`resolve_horizons`]: 0, which no
/// input may give (see [`positive_horizon`]).
#[cfg(feature = "serde")]
fn unset_horizon() -> usize {
    0
}

/// A horizon read from the input, refusing 0 there with
/// [`Settings::validate`]'s message, so that 0 after reading means a missing
/// horizon.
#[cfg(feature = "serde")]
fn positive_horizon<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
    name: &'static str,
    reason: &'static str,
) -> Result<usize, D::Error> {
    match <usize as serde::Deserialize>::deserialize(deserializer)? {
        0 => Err(serde::de::Error::custom(invalid(name, 0, reason))),
        value => Ok(value),
    }
}

#[cfg(feature = "serde")]
fn prediction_horizon<'de, D: serde::Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    positive_horizon(
        d,
        "prediction_horizon",
        "the prediction horizon must be at least 1",
    )
}

#[cfg(feature = "serde")]
fn control_horizon<'de, D: serde::Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    positive_horizon(
        d,
        "control_horizon",
        "the control horizon must be at least 1",
    )
}

/// `Option<Duration>` as seconds, a non-negative finite number (or absent).
#[cfg(feature = "serde")]
mod seconds {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(value: &Option<Duration>, s: S) -> Result<S::Ok, S::Error> {
        match value {
            Some(d) => s.serialize_some(&d.as_secs_f64()),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Duration>, D::Error> {
        Option::<f64>::deserialize(d)?
            .map(|secs| {
                Duration::try_from_secs_f64(secs).map_err(|_| {
                    serde::de::Error::custom(format!(
                        "invalid time_budget {secs}: give a non-negative, finite number of seconds"
                    ))
                })
            })
            .transpose()
    }
}

/// Lower and upper bounds on a vector; infinite entries are unbounded.
///
/// Each finite side of a state bound is hard or soft as
/// [`Settings::state_bound_softening`] says, unless it chooses its own
/// ([`Bounds::soft`], [`Bounds::hard`] and their one-sided forms); sides
/// with the same price share a slack per stage, sides with different prices
/// are priced separately (see [`crate::Constraint::softening`]). Input bounds
/// are always hard: the controller's builder refuses input bounds with a
/// softened side.
///
/// ```
/// use nmpc_core::{Bounds, Softening, nalgebra::SVector};
///
/// // Two states: the first may exceed +-1 at 100 per unit, the second's
/// // bound is hard whatever the settings say.
/// let bounds = Bounds::symmetric("state", SVector::from([1.0, 2.0]))?
///     .soft(0, 100.0)?
///     .hard(1)?;
/// assert_eq!(bounds.upper_softening(0), Some(Softening::Soft { penalty: 100.0 }));
/// assert_eq!(bounds.lower_softening(1), Some(Softening::Hard));
/// # Ok::<(), nmpc_core::Error>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds<const N: usize> {
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    /// Each side's own softening; `None`: the settings' default.
    lower_softening: [Option<Softening>; N],
    upper_softening: [Option<Softening>; N],
}

impl<const N: usize> Bounds<N> {
    /// No bounds.
    pub fn unbounded() -> Self {
        Self {
            lower: SVector::repeat(f64::NEG_INFINITY),
            upper: SVector::repeat(f64::INFINITY),
            lower_softening: [None; N],
            upper_softening: [None; N],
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
        Ok(Self {
            lower,
            upper,
            lower_softening: [None; N],
            upper_softening: [None; N],
        })
    }

    /// `-limit <= v <= limit` for every component.
    ///
    /// # Errors
    /// As [`Bounds::new`]; a negative limit is a lower bound above its upper.
    pub fn symmetric(kind: &'static str, limit: SVector<f64, N>) -> Result<Self, Error> {
        Self::new(kind, -limit, limit)
    }

    /// Both sides of component `index` soft at `penalty` per unit of
    /// violation (per stage, in the merit function and the QP).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when `index` is not below `N` or the penalty
    /// is not positive and finite.
    pub fn soft(self, index: usize, penalty: f64) -> Result<Self, Error> {
        self.soften(index, true, true, Softening::Soft { penalty })
    }

    /// The lower side of component `index` soft at `penalty`.
    ///
    /// # Errors
    /// As [`Bounds::soft`].
    pub fn soft_lower(self, index: usize, penalty: f64) -> Result<Self, Error> {
        self.soften(index, true, false, Softening::Soft { penalty })
    }

    /// The upper side of component `index` soft at `penalty`.
    ///
    /// # Errors
    /// As [`Bounds::soft`].
    pub fn soft_upper(self, index: usize, penalty: f64) -> Result<Self, Error> {
        self.soften(index, false, true, Softening::Soft { penalty })
    }

    /// Every side soft at `penalty`.
    ///
    /// # Errors
    /// As [`Bounds::soft`].
    pub fn soft_all(mut self, penalty: f64) -> Result<Self, Error> {
        for i in 0..N {
            self = self.soft(i, penalty)?;
        }
        Ok(self)
    }

    /// Both sides of component `index` hard, whatever the settings' default.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when `index` is not below `N`.
    pub fn hard(self, index: usize) -> Result<Self, Error> {
        self.soften(index, true, true, Softening::Hard)
    }

    /// Component `index`'s sides (`lower`, `upper`: which) softened as
    /// `softening` says.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when `index` is not below `N` or the penalty
    /// is invalid.
    pub fn with_softening(
        self,
        index: usize,
        lower: bool,
        upper: bool,
        softening: Softening,
    ) -> Result<Self, Error> {
        self.soften(index, lower, upper, softening)
    }

    fn soften(
        mut self,
        index: usize,
        lower: bool,
        upper: bool,
        softening: Softening,
    ) -> Result<Self, Error> {
        if index >= N {
            return Err(Error::InvalidSetting {
                name: "bound softening",
                value: format!("component {index} (the bounds have {N})"),
                reason: "no such component",
            });
        }
        softening.check("bound softening")?;
        if lower {
            self.lower_softening[index] = Some(softening);
        }
        if upper {
            self.upper_softening[index] = Some(softening);
        }
        Ok(self)
    }

    /// The lower side of component `index`'s own softening, or `None` when
    /// it takes the settings' default (also for `index >= N`).
    pub fn lower_softening(&self, index: usize) -> Option<Softening> {
        self.lower_softening.get(index).copied().flatten()
    }

    /// The upper side of component `index`'s own softening, or `None` when
    /// it takes the settings' default (also for `index >= N`).
    pub fn upper_softening(&self, index: usize) -> Option<Softening> {
        self.upper_softening.get(index).copied().flatten()
    }

    /// The first finite side that chose to be soft, as `(component,
    /// is_upper)`.
    pub(crate) fn first_soft_side(&self) -> Option<(usize, bool)> {
        self.finite_sides().into_iter().find(|&(i, upper)| {
            let own = if upper {
                self.upper_softening[i]
            } else {
                self.lower_softening[i]
            };
            matches!(own, Some(Softening::Soft { .. }))
        })
    }

    /// The softening of a side, with `default` for sides without their own.
    pub(crate) fn side_softening(
        &self,
        index: usize,
        upper: bool,
        default: Softening,
    ) -> Softening {
        let own = if upper {
            self.upper_softening[index]
        } else {
            self.lower_softening[index]
        };
        own.unwrap_or(default)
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
    /// Slacks per stage of the soft constraint rows and state-bound sides:
    /// one per distinct penalty in each of the two groups (see
    /// [`crate::Constraint::softening`]). The estimate takes at least one per
    /// group present, so that 0 errs on the large side.
    pub soft_classes: usize,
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
        // One slack per stage for each soft class (at least one for each
        // group present), and one epigraph variable per stage.
        let groups = ((ng > 0.0) as u8 + (sx > 0.0) as u8) as f64;
        let slacks = np * (groups.max(size.soft_classes as f64) + (nh > 0.0) as u8 as f64);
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
