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
    /// The iteration cap was reached first.
    MaxIterations,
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
    /// the prediction; the shifted last plan, clamped, is returned.
    NonFiniteModel,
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
            Status::LineSearchFailed | Status::QpFailed(_) | Status::NonFiniteModel
        )
    }

    /// A short, stable name for tables and CSV files.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::MaxTime => "max_time",
            Status::RealTimeIteration => "rti",
            Status::LineSearchFailed => "line_search_failed",
            Status::QpFailed(_) => "qp_failed",
            Status::NonFiniteModel => "non_finite_model",
        }
    }
}

impl core::fmt::Display for Status {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Status::Converged => f.write_str("converged"),
            Status::MaxIterations => f.write_str("stopped at the iteration cap"),
            Status::MaxTime => f.write_str("stopped at the time budget"),
            Status::RealTimeIteration => f.write_str("real-time iteration"),
            Status::LineSearchFailed => f.write_str("line search failed"),
            Status::QpFailed(why) => write!(f, "QP failed: {why}"),
            Status::NonFiniteModel => f.write_str("the prediction is not finite"),
        }
    }
}

/// The solver's account of one control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// How the optimisation ended.
    pub status: Status,
    /// SQP iterations taken (QPs solved successfully or not).
    pub sqp_iterations: usize,
    /// Interior-point iterations of Clarabel, summed over the step's QPs.
    pub qp_iterations: usize,
    /// The objective at the returned plan (without constraint penalties).
    pub objective: f64,
    /// The KKT residual at the last linearisation point: the infinity norm of
    /// the Lagrangian's gradient, of complementarity and of the violation of
    /// hard constraints, with the last QP's multipliers.
    pub kkt_residual: f64,
    /// The largest violation of a softened constraint or state bound along
    /// the returned prediction (zero when all hold).
    pub constraint_violation: f64,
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
