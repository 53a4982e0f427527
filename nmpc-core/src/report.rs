//! What a control step reports about its solve.

use std::time::Duration;

pub use crate::qp::QpFailure;

/// How the optimisation of one control step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Status {
    /// The KKT residual fell below the tolerance, or (with a positive
    /// `Settings::objective_tolerance`) a full step changed the merit by a
    /// negligible amount.
    Converged,
    /// The iteration cap was reached first, with the KKT residual still
    /// decreasing.
    MaxIterations,
    /// The iteration cap was reached with a KKT residual that stopped
    /// decreasing: over the last 5 SQP iterations it never fell below half
    /// of its value 5 iterations earlier (only judged on steps of more than
    /// 5 iterations; a shorter cap reports [`Status::MaxIterations`]).
    /// More iterations would not help; badly scaled variables are the
    /// usual cause (see `ControllerBuilder::scaling`). Like
    /// [`Status::MaxIterations`] it is neither converged nor a failure, and
    /// not a fallback: the input is the last accepted iterate's.
    Stalled,
    /// The time budget ran out first.
    MaxTime,
    /// Real-time iteration: the one SQP iteration of this step was taken.
    RealTimeIteration,
    /// The line search found no step that decreases the merit function; the
    /// last accepted iterate is returned.
    LineSearchFailed,
    /// A QP failed; the last accepted iterate is returned (the shifted last
    /// plan, clamped to the bounds, when no iteration succeeded).
    QpFailed(QpFailure),
    /// The model, cost or constraints returned NaN or infinite values along
    /// the prediction; the shifted last plan, clamped, is returned. Says
    /// where: the first stage and component found non-finite.
    NonFiniteModel(NonFinite),
    /// A QP was infeasible ([`QpFailure::Infeasible`]) and the returned
    /// plan's prediction violates a hard state bound: says which bound, where
    /// and by how much. The input returned is as for [`Status::QpFailed`]
    /// (the last accepted iterate, or the shifted last plan clamped to the
    /// bounds). An infeasible QP whose returned prediction keeps every hard
    /// state bound (the infeasibility lies in the linearised constraint rows,
    /// the input-rate bounds, or the linearisation) stays
    /// `QpFailed(QpFailure::Infeasible)`.
    Infeasible(BoundViolation),
}

impl Status {
    /// Whether the KKT tolerance was met.
    pub fn is_converged(&self) -> bool {
        matches!(self, Status::Converged)
    }

    /// Whether the optimisation failed (as opposed to stopping at a limit).
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            Status::LineSearchFailed
                | Status::QpFailed(_)
                | Status::NonFiniteModel(_)
                | Status::Infeasible(_)
        )
    }

    /// A short, stable name for tables and CSV files.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::Stalled => "stalled",
            Status::MaxTime => "max_time",
            Status::RealTimeIteration => "rti",
            Status::LineSearchFailed => "line_search_failed",
            Status::QpFailed(_) => "qp_failed",
            Status::NonFiniteModel(_) => "non_finite_model",
            Status::Infeasible(_) => "infeasible",
        }
    }
}

impl core::fmt::Display for Status {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Status::Converged => f.write_str("converged"),
            Status::MaxIterations => f.write_str("stopped at the iteration cap"),
            Status::Stalled => {
                f.write_str("stalled at the iteration cap (the KKT residual stopped decreasing)")
            }
            Status::MaxTime => f.write_str("stopped at the time budget"),
            Status::RealTimeIteration => f.write_str("real-time iteration"),
            Status::LineSearchFailed => f.write_str("line search failed"),
            Status::QpFailed(why) => write!(f, "QP failed: {why}"),
            Status::NonFiniteModel(at) => write!(f, "the prediction is not finite: {at}"),
            Status::Infeasible(bound) => write!(f, "infeasible: {bound}"),
        }
    }
}

/// Where a prediction went NaN or infinite ([`Status::NonFiniteModel`]).
///
/// Stage `j` (from 1, as in [`crate::Cost::stage`]) is the model's step
/// from `x_{j-1}` with `u_{j-1}` and the cost and constraints at `x_j`; the
/// solver names the first stage at fault, checking in this order the next
/// state, the model's Jacobians, the cost (with its max terms, residuals
/// and, at the last stage, the terminal cost, and their first derivatives)
/// and the constraint rows (with theirs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum NonFinite {
    /// Component `component` of the predicted state `x_stage`.
    State {
        /// The stage, from 1.
        stage: usize,
        /// The state component.
        component: usize,
    },
    /// Row `component` of the model's Jacobians `dF/dx`, `dF/du` at the step
    /// to `x_stage` (the state is finite, its derivatives are not).
    Jacobian {
        /// The stage, from 1.
        stage: usize,
        /// The state component (the Jacobians' row).
        component: usize,
    },
    /// The cost of stage `stage` or its derivatives.
    Cost {
        /// The stage, from 1.
        stage: usize,
    },
    /// Constraint row `row` of stage `stage` or its derivatives.
    Constraint {
        /// The stage, from 1.
        stage: usize,
        /// The constraint row.
        row: usize,
    },
    /// Every value and first derivative checked is finite: a second
    /// derivative (the cost's Hessian) is not.
    Unlocated,
}

impl core::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // A model that is finite over one short step and not over a
        // sampling period is usually unstable under its integrator.
        const HINT: &str = "; an integrator unstable at this step size? try more substeps";
        match *self {
            NonFinite::State { stage, component } => {
                write!(f, "state component {component} at stage {stage}{HINT}")
            }
            NonFinite::Jacobian { stage, component } => write!(
                f,
                "the model's Jacobian, row (state component) {component}, at stage {stage}{HINT}"
            ),
            NonFinite::Cost { stage } => write!(f, "the cost at stage {stage}"),
            NonFinite::Constraint { stage, row } => {
                write!(f, "constraint row {row} at stage {stage}")
            }
            NonFinite::Unlocated => f.write_str("a second derivative of the cost"),
        }
    }
}

/// The hard state bound that an infeasible step's plan violates most
/// ([`Status::Infeasible`]), measured along the prediction the step returns
/// (`Step::predicted_states`, in the user's units).
///
/// It is the violation of the plan returned, not the least violation any
/// plan could reach: at a fallback, the shifted last plan's. Among all hard
/// sides (those whose softening, their own or
/// [`crate::Settings::state_bound_softening`], is
/// [`crate::Softening::Hard`]) it is the largest violation over the stages
/// (the earliest stage among equal ones, then the lowest component).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct BoundViolation {
    /// The state component.
    pub component: usize,
    /// Whether the upper bound is violated (else the lower).
    pub upper: bool,
    /// The bound.
    pub bound: f64,
    /// The stage of the largest violation, from 1 (`x_stage`).
    pub stage: usize,
    /// The predicted value there.
    pub value: f64,
    /// How far it lies beyond the bound, positive.
    pub violation: f64,
    /// The first stage at which this side is violated.
    pub first_stage: usize,
}

// Equality is reflexive: the solver reports only finite values here (a
// prediction that is not finite is `Status::NonFiniteModel`).
impl Eq for BoundViolation {}

impl core::fmt::Display for BoundViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (side, beyond) = if self.upper {
            ("upper", "above")
        } else {
            ("lower", "below")
        };
        write!(
            f,
            "the hard {side} bound {} on state component {} is violated along the returned \
             plan: {} at stage {} is {} {beyond} it",
            self.bound, self.component, self.value, self.stage, self.violation
        )?;
        if self.first_stage < self.stage {
            write!(f, " (violated from stage {})", self.first_stage)?;
        }
        f.write_str("; soften the bound, or check that it can be held from this state")
    }
}

/// The solver's account of one control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// How the optimisation ended.
    pub status: Status,
    /// SQP iterations taken (QPs solved successfully or not).
    pub sqp_iterations: usize,
    /// Interior-point iterations of the QP solver (Clarabel, or multiple
    /// shooting's Riccati interior point), summed over the step's QPs.
    pub qp_iterations: usize,
    /// QPs on which multiple shooting's Riccati interior point failed and
    /// that Clarabel solved again ([`crate::QpMethod`]); zero elsewhere.
    pub qp_rescues: usize,
    /// The objective at the returned plan (without constraint penalties).
    pub objective: f64,
    /// The KKT residual at the last linearisation point: the infinity norm of
    /// the Lagrangian's gradient, of complementarity and of the violation of
    /// hard constraints, with the last QP's multipliers. Under
    /// [`crate::ControllerBuilder::scaling`], of the scaled problem.
    pub kkt_residual: f64,
    /// The largest violation of a softened constraint or state bound along
    /// the returned prediction (zero when all hold).
    pub constraint_violation: f64,
    /// Merit evaluations of the line searches, summed over the step's
    /// iterations (a QP solved again to full accuracy searches again).
    pub line_search_trials: usize,
    /// The step length the last line search accepted (1 for the QP's full
    /// step), or 0 when it refused every trial or no line search ran. Under
    /// real-time iteration, the one step the plan moved by.
    pub step_length: f64,
    /// Wall time of the whole step (scheduler, optimisation, bookkeeping).
    pub solve_time: Duration,
    /// True when no iteration succeeded and the input is the shifted last
    /// plan clamped to the bounds.
    pub fallback: bool,
    /// The part of [`Report::solve_time`] after the measurement that a
    /// preparation phase could not take ([`crate::Controller::prepare`]):
    /// the whole step's time, less the preparation it did itself. Equal to
    /// `solve_time` when the step has no preparation phase.
    pub feedback_time: Duration,
}
