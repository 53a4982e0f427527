//! What a control step reports about its solve.

use std::time::Duration;

pub use crate::qp::QpFailure;

/// How the optimisation of one control step ended.
///
/// What each status returns, and how it counts:
///
/// | Status | The input returned (the plan's first) | [`is_converged`](Status::is_converged) | [`is_failure`](Status::is_failure) | [`Report::fallback`] |
/// |---|---|---|---|---|
/// | [`Converged`](Status::Converged) | the solution: the plan after the last accepted step (the warm start, when it already met the test) | yes | no | no |
/// | [`Stationary`](Status::Stationary) | the current iterate, stationary to the merit's rounding | no | no | no |
/// | [`MaxIterations`](Status::MaxIterations) | the last accepted iterate | no | no | no |
/// | [`Stalled`](Status::Stalled) | the last accepted iterate | no | no | no |
/// | [`MaxTime`](Status::MaxTime) | the last accepted iterate | no | no | no |
/// | [`RealTimeIteration`](Status::RealTimeIteration) | the plan after its one step | no | no | no |
/// | [`LineSearchFailed`](Status::LineSearchFailed) | the last accepted iterate; the warm start when no step was accepted | no | yes | when no step was accepted |
/// | [`QpFailed`](Status::QpFailed) | the last accepted iterate; the warm start when the first QP failed | no | yes | when the first QP failed |
/// | [`NonFiniteModel`](Status::NonFiniteModel) | the last accepted iterate; the warm start when it is not finite itself | no | yes | when the warm start is not finite |
///
/// The warm start is the last plan shifted by one sample and clamped to the
/// input bounds (at the first step and after `Controller::reset`, the
/// initial input held over the horizon). Whatever the status, an input
/// whose next state the model does not predict finitely is never returned
/// while another is at hand: [`Report::input_source`] says what replaced it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Status {
    /// The KKT residual met the tolerance (`Settings::kkt_tolerance`), or,
    /// with a positive `Settings::objective_tolerance`, a full step changed
    /// the merit by a negligible amount or the line search failed on a step
    /// that promised a negligible decrease. A step whose KKT residual meets
    /// the tolerance is converged whatever its last line search did.
    Converged,
    /// The KKT residual is above the tolerance, but the QP's step promises
    /// a change of the merit function within its rounding error (below
    /// `2^13` units in the last place of the merit, or of 1 for a merit
    /// below 1: 1.8e-12 relative), so that no line search can tell a better point from this
    /// one: the point is stationary to the precision of the merit's
    /// arithmetic. Reported where the line search fails on such a step, or
    /// where the residual stalls at the iteration cap with such a step
    /// last. The report's [`Report::kkt_residual`] says how close to the
    /// tolerance the point is (its `Display` shows both); a tolerance tighter
    /// than the problem's scaling allows is the usual cause. Neither
    /// converged nor a failure, and not a fallback.
    Stationary,
    /// The iteration cap was reached first, with the KKT residual still
    /// decreasing.
    MaxIterations,
    /// The iteration cap was reached with a KKT residual that stopped
    /// decreasing: over the last 5 SQP iterations it never fell below half
    /// of its value 5 iterations earlier (only judged on steps of more than
    /// 5 iterations; a shorter cap reports [`Status::MaxIterations`]), at a
    /// point that is not stationary (else [`Status::Stationary`]).
    /// More iterations would not help; badly scaled variables are the
    /// usual cause (see `ControllerBuilder::scaling`). Like
    /// [`Status::MaxIterations`] it is neither converged nor a failure, and
    /// not a fallback: the input is the last accepted iterate's.
    Stalled,
    /// The time budget ran out first.
    MaxTime,
    /// Real-time iteration: the one SQP iteration of this step was taken.
    RealTimeIteration,
    /// The line search found no step that decreases the merit function
    /// enough, at a point that is not stationary (the KKT residual above the
    /// tolerance, and a promised decrease above the merit's rounding); the
    /// last accepted iterate is returned. [`Report::non_finite_trials`]
    /// counts the trial points refused because their prediction was not
    /// finite, and names the first.
    LineSearchFailed,
    /// A QP failed; the last accepted iterate is returned (the warm start
    /// when no iteration succeeded).
    QpFailed(QpFailure),
    /// The model, cost or constraints returned NaN or infinite values at
    /// the point the iteration stands on: the warm start (then returned, as
    /// a fallback) or a later iterate's derivatives (the last accepted
    /// iterate is returned). Says where: the first stage and component
    /// found non-finite.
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
    /// Whether the step converged ([`Status::Converged`]).
    pub fn is_converged(&self) -> bool {
        matches!(self, Status::Converged)
    }

    /// Whether the optimisation failed (as opposed to stopping at a limit
    /// or at a stationary point): a failed line search, a failed QP or a
    /// non-finite model.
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
            Status::Stationary => "stationary",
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
            Status::Stationary => f.write_str(
                "stationary to rounding (the step's promised decrease is below the merit's \
                 rounding error)",
            ),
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

/// Where a prediction went NaN or infinite ([`Status::NonFiniteModel`],
/// [`Report::first_non_finite_trial`]).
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
    /// Component `component` of the predicted state `x_stage`, from a finite
    /// `x_{stage-1}` under `input`.
    State {
        /// The stage, from 1.
        stage: usize,
        /// The state component.
        component: usize,
        /// The stage's input `u_{stage-1}`, in user units.
        input: StageInput,
        /// The likely cause.
        cause: NonFiniteCause,
    },
    /// Row `component` of the model's Jacobians `dF/dx`, `dF/du` at the step
    /// to `x_stage` (the state is finite, its derivatives are not).
    Jacobian {
        /// The stage, from 1.
        stage: usize,
        /// The state component (the Jacobians' row).
        component: usize,
        /// The stage's input `u_{stage-1}`, in user units.
        input: StageInput,
        /// The likely cause.
        cause: NonFiniteCause,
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

/// Why a model's step went non-finite ([`NonFinite::State`],
/// [`NonFinite::Jacobian`]), as far as the solver can tell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum NonFiniteCause {
    /// The integrator, likely: the continuous dynamics are finite at the
    /// step's state and input while the step integrated over the sample is
    /// not, or the prediction had grown by more than a factor of `10^6`
    /// (relative to the measured state, or to 1) before the step. An
    /// integrator unstable at its step size grows the prediction sample by
    /// sample until it overflows; more substeps (a shorter step) may help.
    Integration,
    /// The model itself: its continuous dynamics (or, for a predictor
    /// written in discrete time, the predictor) are not finite at the
    /// step's state and input, which had not grown: the point lies outside
    /// the model's domain (a square root or logarithm of a negative number,
    /// a division by zero). More substeps would not help.
    Domain,
}

/// The input of one stage as a report keeps it: its first
/// [`StageInput::CAPACITY`] components and its length, so that a
/// [`Report`] stays a plain value whatever the number of inputs. Equality
/// is bit for bit.
#[derive(Clone, Copy, Debug)]
pub struct StageInput {
    values: [f64; StageInput::CAPACITY],
    len: usize,
}

impl StageInput {
    /// The most components kept.
    pub const CAPACITY: usize = 8;

    /// The input `u` (its first [`Self::CAPACITY`] components).
    pub fn new(u: &[f64]) -> Self {
        let mut values = [0.0; Self::CAPACITY];
        let kept = u.len().min(Self::CAPACITY);
        values[..kept].copy_from_slice(&u[..kept]);
        Self {
            values,
            len: u.len(),
        }
    }

    /// The components kept (all of them for up to [`Self::CAPACITY`]
    /// inputs).
    pub fn values(&self) -> &[f64] {
        &self.values[..self.len.min(Self::CAPACITY)]
    }

    /// The input's number of components.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the input has no components.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The same input with each kept component mapped by `f(index, value)`.
    pub(crate) fn map(mut self, f: impl Fn(usize, f64) -> f64) -> Self {
        let kept = self.len.min(Self::CAPACITY);
        for (i, v) in self.values[..kept].iter_mut().enumerate() {
            *v = f(i, *v);
        }
        self
    }
}

impl PartialEq for StageInput {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len
            && self
                .values()
                .iter()
                .zip(other.values())
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

impl Eq for StageInput {}

impl core::fmt::Display for StageInput {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("[")?;
        for (i, v) in self.values().iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{v}")?;
        }
        if self.len > Self::CAPACITY {
            write!(f, ", ... ({} components)", self.len)?;
        }
        f.write_str("]")
    }
}

impl core::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            NonFinite::State {
                stage,
                component,
                input,
                cause,
            } => {
                write!(
                    f,
                    "state component {component} at stage {stage}, input {input}: "
                )?;
                match cause {
                    NonFiniteCause::Integration => f.write_str(
                        "the dynamics are finite where the step starts, or the prediction had \
                         grown by orders of magnitude, but the integrated step is not; an \
                         integrator unstable at this step size? try more substeps",
                    ),
                    NonFiniteCause::Domain => f.write_str(
                        "the model is not finite at this state and input (outside its domain, \
                         which a finer integration would not change)",
                    ),
                }
            }
            NonFinite::Jacobian {
                stage,
                component,
                input,
                cause,
            } => {
                write!(
                    f,
                    "the model's Jacobian, row (state component) {component}, at stage {stage}, \
                     input {input}: "
                )?;
                match cause {
                    NonFiniteCause::Integration => f.write_str(
                        "the prediction had grown by orders of magnitude; an integrator unstable \
                         at this step size? try more substeps",
                    ),
                    NonFiniteCause::Domain => f.write_str(
                        "the model is finite but not differentiable at this state and input \
                         (a square root at zero, say)",
                    ),
                }
            }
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

/// Where the input a step returned comes from ([`Report::input_source`]).
///
/// The plan's first input is returned unless the model, from the measured
/// state, predicts a non-finite next state under it (which happens only
/// when the plan's own prediction is not finite). The controller then
/// tries, in order, the input it returned last (before the first step, the
/// initial input), the last plan whose prediction was finite (its input for
/// this sample), and zero clamped to the input bounds; the first whose next
/// state is finite is returned, and the next step starts from it held over
/// the horizon (a cold start).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum InputSource {
    /// The plan's first input.
    #[default]
    Plan,
    /// The input returned at the last step (the initial input before the
    /// first step), held.
    HeldInput,
    /// The last plan whose prediction was finite, at this sample (its last
    /// input beyond its horizon).
    LastFinitePlan,
    /// Zero, clamped to the input bounds.
    Zero,
    /// No candidate has a finite next state (the model is not finite from
    /// the measured state under any of them): the input returned last (the
    /// initial input before the first step) is held.
    NoFiniteCandidate,
}

impl core::fmt::Display for InputSource {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            InputSource::Plan => "the plan's first input",
            InputSource::HeldInput => {
                "the last input held (the plan's first input predicts a non-finite state)"
            }
            InputSource::LastFinitePlan => {
                "the last finite plan's input for this sample (the plan's first input and the \
                 last input predict non-finite states)"
            }
            InputSource::Zero => {
                "zero clamped to the bounds (the plan's, the last and the last finite plan's \
                 inputs predict non-finite states)"
            }
            InputSource::NoFiniteCandidate => {
                "the last input held, though its prediction is not finite either (no candidate \
                 input predicts a finite state)"
            }
        })
    }
}

/// The solver's account of one control step.
///
/// Its `Display` gives the status with the KKT residual against the
/// tolerance, the iterations, and what went unusual (a cold start, a
/// fallback, refused non-finite trial points, a replaced input).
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
    /// Infinite when no QP was solved.
    pub kkt_residual: f64,
    /// The tolerance the KKT residual was judged by
    /// (`Settings::kkt_tolerance`).
    pub kkt_tolerance: f64,
    /// The largest violation of a softened constraint or state bound along
    /// the returned prediction (zero when all hold).
    pub constraint_violation: f64,
    /// Merit evaluations of the line searches, summed over the step's
    /// iterations (a QP solved again to full accuracy searches again).
    pub line_search_trials: usize,
    /// The line-search trial points refused because their prediction (the
    /// model's states, the cost or the constraint rows along it) was not
    /// finite; each such refusal halves the step.
    pub non_finite_trials: usize,
    /// Where the first trial point refused as non-finite went non-finite
    /// (`None` when none was).
    pub first_non_finite_trial: Option<NonFinite>,
    /// The step length the last line search accepted (1 for the QP's full
    /// step), or 0 when it refused every trial or no line search ran. Under
    /// real-time iteration, the one step the plan moved by.
    pub step_length: f64,
    /// Wall time of the whole step (scheduler, optimisation, bookkeeping).
    pub solve_time: Duration,
    /// True when no iteration succeeded and the plan is the warm start (the
    /// shifted last plan clamped to the bounds).
    pub fallback: bool,
    /// Whether the step started cold: the first step after the controller
    /// was built or reset, or after an input replaced a plan whose
    /// prediction was not finite. Its plan starts from an input held over
    /// the horizon, not from a shifted solution, and its SQP may take up to
    /// `Settings::cold_start_max_iterations`.
    pub cold_start: bool,
    /// Where the returned input comes from: the plan's first input, or the
    /// input that replaced it because its next state is not finite.
    pub input_source: InputSource,
    /// The part of [`Report::solve_time`] after the measurement that a
    /// preparation phase could not take ([`crate::Controller::prepare`]):
    /// the whole step's time, less the preparation it did itself. Equal to
    /// `solve_time` when the step has no preparation phase.
    pub feedback_time: Duration,
}

impl core::fmt::Display for Report {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}", self.status)?;
        if self.kkt_residual.is_finite() {
            write!(
                f,
                "; KKT residual {:.3e} (tolerance {:.3e})",
                self.kkt_residual, self.kkt_tolerance
            )?;
        } else {
            f.write_str("; no QP solved")?;
        }
        let plural = if self.sqp_iterations == 1 { "" } else { "s" };
        write!(f, " after {} SQP iteration{plural}", self.sqp_iterations)?;
        if self.cold_start {
            f.write_str(", a cold start")?;
        }
        if self.fallback {
            f.write_str("; fallback: no iteration succeeded")?;
        }
        if self.non_finite_trials > 0 {
            let plural = if self.non_finite_trials == 1 { "" } else { "s" };
            write!(
                f,
                "; {} line-search trial point{plural} refused as not finite",
                self.non_finite_trials
            )?;
            if let Some(at) = &self.first_non_finite_trial {
                write!(f, ", the first at {at}")?;
            }
        }
        if self.input_source != InputSource::Plan {
            write!(f, "; input: {}", self.input_source)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(status: Status) -> Report {
        Report {
            status,
            sqp_iterations: 7,
            qp_iterations: 70,
            qp_rescues: 0,
            objective: 1.0,
            kkt_residual: 1.2e-6,
            kkt_tolerance: 1e-6,
            constraint_violation: 0.0,
            line_search_trials: 9,
            non_finite_trials: 0,
            first_non_finite_trial: None,
            step_length: 0.0,
            solve_time: Duration::ZERO,
            fallback: false,
            cold_start: false,
            input_source: InputSource::Plan,
            feedback_time: Duration::ZERO,
        }
    }

    #[test]
    fn the_display_says_how_close_to_the_tolerance_the_step_ended() {
        let text = report(Status::LineSearchFailed).to_string();
        assert_eq!(
            text,
            "line search failed; KKT residual 1.200e-6 (tolerance 1.000e-6) after 7 SQP iterations"
        );
        let mut r = report(Status::NonFiniteModel(NonFinite::Unlocated));
        r.kkt_residual = f64::INFINITY;
        (r.sqp_iterations, r.cold_start, r.fallback) = (0, true, true);
        r.input_source = InputSource::Zero;
        let text = r.to_string();
        for part in [
            "no QP solved after 0 SQP iterations, a cold start",
            "fallback",
            "input: zero clamped to the bounds",
        ] {
            assert!(text.contains(part), "{part}: {text}");
        }
    }

    #[test]
    fn refused_trials_are_named_with_their_input() {
        let mut r = report(Status::Converged);
        r.non_finite_trials = 3;
        r.first_non_finite_trial = Some(NonFinite::State {
            stage: 4,
            component: 1,
            input: StageInput::new(&[1.5, -0.25]),
            cause: NonFiniteCause::Domain,
        });
        let text = r.to_string();
        assert!(
            text.contains(
                "3 line-search trial points refused as not finite, the first at state \
                 component 1 at stage 4, input [1.5, -0.25]: the model is not finite"
            ),
            "{text}"
        );
        assert!(!text.contains("substeps"), "{text}");
    }

    #[test]
    fn a_long_input_keeps_its_first_components() {
        let u: Vec<f64> = (0..10).map(f64::from).collect();
        let input = StageInput::new(&u);
        assert_eq!(input.len(), 10);
        assert_eq!(input.values(), &u[..StageInput::CAPACITY]);
        assert_eq!(
            input.to_string(),
            "[0, 1, 2, 3, 4, 5, 6, 7, ... (10 components)]"
        );
        assert_eq!(input, StageInput::new(&u));
        assert_ne!(input, StageInput::new(&u[..9]));
    }
}
