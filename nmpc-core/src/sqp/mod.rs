//! The parts of an SQP iteration that do not depend on the transcription:
//! the driver that owns the iteration ([`driver`]), the merit's row pricing,
//! limits, termination tests and the statuses.

use std::time::Instant;

use crate::report::{Report, Status};
use crate::{IterationMode, Settings};

pub(crate) mod driver;
mod merit;

pub(crate) use crate::problem::Problem;
pub(crate) use merit::{Pricing, RowPrices};

/// The report before any iteration: no step taken yet.
pub(crate) fn initial_report(settings: &Settings) -> Report {
    Report {
        status: Status::MaxIterations,
        sqp_iterations: 0,
        qp_iterations: 0,
        qp_rescues: 0,
        objective: f64::NAN,
        kkt_residual: f64::INFINITY,
        kkt_tolerance: settings.kkt_tolerance,
        constraint_violation: 0.0,
        line_search_trials: 0,
        non_finite_trials: 0,
        first_non_finite_trial: None,
        step_length: 0.0,
        solve_time: Default::default(),
        fallback: true,
        cold_start: false,
        input_source: Default::default(),
        feedback_time: Default::default(),
    }
}

/// The merit's rounding, in units in the last place of
/// `max(1, |merit|)`, below which a step's promised change (its
/// directional derivative, itself a sum of rounded terms) cannot be told
/// from the merit's own rounding ([`Status::Stationary`]). The merit sums
/// every stage's cost, penalised defects and violations, each rounded.
/// Measured on 4-state plants at Np = 30: in multiple shooting the merit at
/// the trial points of a line search that failed near a solution scattered
/// by up to 1.5e-12 about 62 (110 units) while the step promised 1e-12;
/// under a tolerance of 1e-14, out of reach, the steps refused promised
/// changes of either sign up to 6500 units of 1; steps refused for other
/// reasons (the defects' second-order growth) promised a million units and
/// more.
pub(crate) const MERIT_ROUNDING_ULPS: f64 = 8192.0;

/// Whether a step from merit `phi0` whose directional derivative is `slope`
/// promises a change within the merit's rounding ([`MERIT_ROUNDING_ULPS`]).
pub(crate) fn within_rounding(phi0: f64, slope: f64) -> bool {
    slope.abs() <= MERIT_ROUNDING_ULPS * f64::EPSILON * phi0.abs().max(1.0)
}

/// The iterations over which [`mark_stall`] judges the KKT residual's
/// progress.
pub(crate) const STALL_WINDOW: usize = 5;

/// The factor by which the KKT residual must fall over [`STALL_WINDOW`]
/// iterations for a step at the iteration cap not to count as stalled.
pub(crate) const STALL_FACTOR: f64 = 0.5;

/// The KKT residuals of a step's last iterations, newest last, in a fixed
/// array (a step allocates nothing).
#[derive(Clone, Copy, Debug)]
pub(crate) struct KktHistory {
    last: [f64; STALL_WINDOW + 1],
    count: usize,
}

impl KktHistory {
    pub fn new() -> Self {
        Self {
            last: [f64::NAN; STALL_WINDOW + 1],
            count: 0,
        }
    }

    /// Records one iteration's residual.
    pub fn record(&mut self, kkt: f64) {
        self.last.rotate_left(1);
        self.last[STALL_WINDOW] = kkt;
        self.count += 1;
    }

    /// Whether the residual stopped decreasing: more than [`STALL_WINDOW`]
    /// iterations were recorded and none of the last [`STALL_WINDOW`]
    /// brought it below [`STALL_FACTOR`] times its value [`STALL_WINDOW`]
    /// iterations earlier (NaN residuals count as no progress).
    pub fn stalled(&self) -> bool {
        let before = self.last[0];
        self.count > STALL_WINDOW && !self.last[1..].iter().any(|&r| r < STALL_FACTOR * before)
    }
}

/// Turns [`Status::MaxIterations`] into [`Status::Stalled`] when the KKT
/// residual stopped decreasing ([`KktHistory::stalled`]); into
/// [`Status::Stationary`] instead when the last step promised a change
/// within the merit's rounding (`last_within_rounding`).
pub(crate) fn mark_stall(report: &mut Report, history: &KktHistory, last_within_rounding: bool) {
    if report.status != Status::MaxIterations {
        return;
    }
    if history.stalled() {
        report.status = if last_within_rounding {
            Status::Stationary
        } else {
            Status::Stalled
        };
    }
}

/// The iterations a step may take: the cap, or one in real-time iteration.
pub(crate) fn iteration_cap(settings: &Settings) -> usize {
    match settings.mode {
        IterationMode::Sqp => settings.max_iterations,
        IterationMode::RealTimeIteration => 1,
    }
}

/// The iterations a cold start may take ([`Settings::cold_start_max_iterations`]):
/// the larger of it and the iteration cap, in SQP; one in real-time
/// iteration.
pub(crate) fn cold_start_cap(settings: &Settings) -> usize {
    match settings.mode {
        IterationMode::Sqp => settings
            .max_iterations
            .max(settings.cold_start_max_iterations),
        IterationMode::RealTimeIteration => 1,
    }
}

/// Whether the time budget is spent before iteration `iter` (the first
/// iteration always runs).
pub(crate) fn out_of_time(settings: &Settings, iter: usize, start: Instant) -> bool {
    iter > 0
        && settings
            .time_budget
            .is_some_and(|budget| start.elapsed() >= budget)
}

/// Whether a decrease of the merit from `phi0` by `decrease` is negligible
/// under the objective tolerance (relative to `max(1, |phi0|)`).
pub(crate) fn decrease_negligible(settings: &Settings, phi0: f64, decrease: f64) -> bool {
    settings.objective_tolerance > 0.0
        && decrease <= settings.objective_tolerance * phi0.abs().max(1.0)
}

/// Whether an accepted step from merit `phi0` to `phi` was the full QP step
/// (`alpha = 1`, so the model is trusted) and decreased the merit negligibly.
pub(crate) fn full_step_negligible(settings: &Settings, alpha: f64, phi0: f64, phi: f64) -> bool {
    alpha == 1.0 && decrease_negligible(settings, phi0, phi0 - phi)
}

/// The outcome when the line search from merit `phi0` along a step of
/// directional derivative `slope` found no point: converged if the KKT
/// residual already meets the tolerance or the step promised a negligible
/// decrease under the objective tolerance (then the current plan is a
/// solution, not a fallback; such a step may fail the line search on
/// rounding alone); stationary if the step promised a change within the
/// merit's rounding ([`within_rounding`]: no line search can resolve it,
/// and the current plan is no fallback either); a failed line search
/// otherwise. A step that does not descend (`slope > 0`) promises nothing
/// and is no sign of convergence under the objective tolerance.
pub(crate) fn end_without_step(report: &mut Report, settings: &Settings, phi0: f64, slope: f64) {
    let negligible = slope <= 0.0 && decrease_negligible(settings, phi0, -slope);
    if report.kkt_residual <= settings.kkt_tolerance || negligible {
        report.status = Status::Converged;
        report.fallback = false;
    } else if within_rounding(phi0, slope) {
        report.status = Status::Stationary;
        report.fallback = false;
    } else {
        report.status = Status::LineSearchFailed;
    }
}

/// Records an accepted step; true when the iteration should stop here
/// (`negligible`: the objective test of [`full_step_negligible`] holds).
pub(crate) fn after_step(report: &mut Report, settings: &Settings, negligible: bool) -> bool {
    report.fallback = false;
    if report.kkt_residual <= settings.kkt_tolerance || negligible {
        report.status = Status::Converged;
        return true;
    }
    report.status = match settings.mode {
        IterationMode::Sqp => Status::MaxIterations,
        IterationMode::RealTimeIteration => Status::RealTimeIteration,
    };
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at_cap() -> Report {
        Report {
            status: Status::MaxIterations,
            fallback: false,
            ..initial_report(&Settings::default())
        }
    }

    fn judged(residuals: &[f64]) -> Status {
        let mut history = KktHistory::new();
        for &r in residuals {
            history.record(r);
        }
        let mut report = at_cap();
        mark_stall(&mut report, &history, false);
        report.status
    }

    #[test]
    fn a_residual_that_stopped_decreasing_is_a_stall() {
        // Flat over the last five iterations.
        assert_eq!(
            judged(&[1.0, 0.1, 2e-5, 2e-5, 1.9e-5, 2.1e-5, 2e-5, 1.5e-5]),
            Status::Stalled
        );
        // Decreasing by 0.9 an iteration: 0.9^5 = 0.59 is not a halving.
        let slow: Vec<f64> = (0..12).map(|k| 0.9f64.powi(k)).collect();
        assert_eq!(judged(&slow), Status::Stalled);
        // NaN residuals make no progress.
        assert_eq!(judged(&[f64::NAN; 8]), Status::Stalled);
    }

    #[test]
    fn a_residual_still_decreasing_stays_at_the_cap() {
        // 0.8 an iteration: 0.8^4 = 0.41 < 0.5 within the window.
        let steady: Vec<f64> = (0..12).map(|k| 0.8f64.powi(k)).collect();
        assert_eq!(judged(&steady), Status::MaxIterations);
        // One big drop at the last iteration counts.
        assert_eq!(
            judged(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.4]),
            Status::MaxIterations
        );
        // Too few iterations to judge.
        assert_eq!(judged(&[1.0; 5]), Status::MaxIterations);
    }

    #[test]
    fn a_stall_whose_last_step_promised_only_rounding_is_stationary() {
        let mut history = KktHistory::new();
        for _ in 0..8 {
            history.record(2e-6);
        }
        let mut report = at_cap();
        mark_stall(&mut report, &history, true);
        assert_eq!(report.status, Status::Stationary);
        // Still decreasing: the cap, whatever the last step promised.
        let mut history = KktHistory::new();
        for k in 0..8 {
            history.record(0.5f64.powi(k));
        }
        let mut report = at_cap();
        mark_stall(&mut report, &history, true);
        assert_eq!(report.status, Status::MaxIterations);
    }

    /// The end of a step whose line search refused every trial, from merit
    /// `phi0` along `slope`, at KKT residual `kkt` (tolerance 1e-6).
    fn ended(kkt: f64, phi0: f64, slope: f64) -> Report {
        let settings = Settings::default();
        let mut report = Report {
            kkt_residual: kkt,
            ..initial_report(&settings)
        };
        end_without_step(&mut report, &settings, phi0, slope);
        report
    }

    #[test]
    fn a_failed_line_search_is_named_by_the_point_it_stands_on() {
        // Within tolerance: converged, whatever the line search did.
        let r = ended(9e-7, 62.0, -1e-3);
        assert_eq!((r.status, r.fallback), (Status::Converged, false));
        // Above it, on a step promising 1e-12 of a merit of 62: 62 * 2^-52
        // * 2^13 = 1.1e-10 is the merit's rounding; no line search can
        // resolve the step.
        let r = ended(1.2e-6, 62.0, -1e-12);
        assert_eq!((r.status, r.fallback), (Status::Stationary, false));
        assert!(!r.status.is_failure() && !r.status.is_converged());
        // A step that ascends by rounding alone promises nothing either.
        assert_eq!(ended(1.2e-6, 62.0, 1e-12).status, Status::Stationary);
        // A promise of 1e-9 is resolvable: the line search failed.
        let r = ended(1.2e-6, 62.0, -1e-9);
        assert_eq!((r.status, r.fallback), (Status::LineSearchFailed, true));
        assert!(r.status.is_failure());
        // Below a merit of 1 the rounding is that of 1: 1.8e-12.
        assert_eq!(ended(1.2e-6, 0.3, -1.7e-12).status, Status::Stationary);
        assert_eq!(
            ended(1.2e-6, 0.3, -1.9e-12).status,
            Status::LineSearchFailed
        );
    }

    #[test]
    fn only_the_iteration_cap_is_refined() {
        let mut history = KktHistory::new();
        for _ in 0..10 {
            history.record(1.0);
        }
        for status in [
            Status::MaxTime,
            Status::RealTimeIteration,
            Status::Converged,
        ] {
            let mut report = Report { status, ..at_cap() };
            mark_stall(&mut report, &history, true);
            assert_eq!(report.status, status);
        }
    }
}
