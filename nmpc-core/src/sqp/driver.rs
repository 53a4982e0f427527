//! The SQP iteration, written once for every transcription: the warm start,
//! then per iteration the linearisation and the QP, the KKT residual, the
//! merit's penalties and directional derivative, the Armijo backtracking
//! along the QP's step, and the termination tests. A transcription supplies
//! each of these roles ([`Transcription`]); the driver owns their order.

use std::time::{Duration, Instant};

use nalgebra::SVector;

use super::{KktHistory, Problem};
use crate::problem::cost::Objective;
use crate::report::{NonFinite, Report, Status};
use crate::transcription::Prediction;
use crate::{Constraint, IterationMode, Model, Settings};

/// The accessors a controller needs from its transcription between steps,
/// whichever transcription it is.
pub(crate) trait Plan<const NX: usize, const NU: usize> {
    /// The plan returned by the last step.
    fn prediction(&self) -> &Prediction<NX, NU>;
    /// The plan's first input.
    fn first_input(&self) -> SVector<f64, NU>;
    /// Forgets the warm start: `input` held over the horizon.
    fn reset(&mut self, input: SVector<f64, NU>);
    /// The structural non-zeros of the QP's Hessian and constraint matrix.
    fn qp_pattern_sizes(&self) -> (usize, usize);
}

/// The merit at the linearisation point and its directional derivative
/// along the QP's step, under penalties raised for this step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Direction {
    /// The merit at the current point.
    pub phi0: f64,
    /// The merit's directional derivative along the step.
    pub slope: f64,
    /// Whether a merit penalty was raised.
    pub raised: bool,
}

/// What a line search along the QP's step found.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LineSearch {
    /// The last step length tried (the accepted one, if any).
    pub alpha: f64,
    /// The merit at the current point.
    pub phi0: f64,
    /// The merit's directional derivative along the step.
    pub slope: f64,
    /// The merit at the accepted trial point.
    pub accepted: Option<f64>,
    /// Merit evaluations.
    pub trials: usize,
    /// Whether a merit penalty was raised.
    pub raised: bool,
    /// Trials refused because their prediction was not finite.
    pub non_finite: usize,
    /// Where the first of them went non-finite.
    pub first_non_finite: Option<NonFinite>,
}

impl LineSearch {
    /// The accepted step length, or 0 when every trial was refused.
    pub fn step_length(&self) -> f64 {
        if self.accepted.is_some() {
            self.alpha
        } else {
            0.0
        }
    }
}

/// One transcription of the optimal-control problem into QPs, in the roles
/// the driver calls in order.
pub(crate) trait Transcription<const NX: usize, const NU: usize>: Plan<NX, NU> {
    /// The warm start from the last plan and the merit at it; the status
    /// when its prediction is not finite.
    fn start<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> Result<(), Status>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>;

    /// Iteration `iter`'s linearisation at the current point and the QP
    /// built from it; the status when the linearisation is not finite.
    fn linearize_qp<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        iter: usize,
    ) -> Result<(), Status>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>;

    /// Solves the QP; its iterations, or [`Status::QpFailed`].
    fn solve_qp(&mut self) -> Result<usize, Status>;

    /// The KKT residual of the current point with the QP's multipliers.
    fn residual(&mut self) -> f64;

    /// Raises the hard rows' merit penalties above the QP's multipliers and
    /// returns the merit and its directional derivative along the step.
    fn direction(&mut self, settings: &Settings) -> Direction;

    /// Asks the following solves of this QP for full accuracy; true when the
    /// last one was solved to less (so that solving again may change the
    /// step). By default the QPs are always solved fully: false.
    fn tighten_qp(&mut self) -> bool {
        false
    }

    /// Asks every QP of this control step for full accuracy (`fully`), or
    /// lets the transcription solve them only as far as the SQP needs. A
    /// cold start asks for it: far from any earlier solution, steps from
    /// coarse QPs wander and its extra iterations stall. By default the QPs
    /// are always solved fully: nothing to do.
    fn solve_qps_fully(&mut self, _fully: bool) {}

    /// The merit at the trial point `alpha` along the step (kept as the
    /// candidate for [`Self::accept`]), or `None` (or a non-finite merit)
    /// when the trial's prediction is not finite; `successor`: whether
    /// another iteration may follow this one.
    fn trial<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        alpha: f64,
        successor: bool,
    ) -> Option<f64>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>;

    /// Where the last trial's prediction went non-finite (after
    /// [`Self::trial`] found it so).
    fn locate_trial<M, C, G>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> NonFinite
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>;

    /// Called after each line search with the iteration's KKT residual and
    /// times (linearisation with the QP's assembly, QP, line search), for a
    /// transcription that logs iterations or adapts to the step; by default
    /// nothing.
    fn searched(
        &mut self,
        settings: &Settings,
        iter: usize,
        search: &LineSearch,
        kkt: f64,
        times: [Duration; 3],
    ) {
        let _ = (settings, iter, search, kkt, times);
    }

    /// Makes the accepted trial the current point; true when the point
    /// meets the dynamics, so that a negligible decrease may end the step.
    fn accept<M, C, G>(&mut self, p: &Problem<'_, NX, NU, M, C, G>, search: &LineSearch) -> bool
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>;

    /// The prediction of the returned plan, and the report's objective and
    /// violation.
    fn finish<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        report: Report,
    ) -> Report
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>;
}

/// One control step's optimisation from the measured state `x0`, started at
/// `start` (the time budget counts from it); `cold`: whether the step starts
/// cold, so that it may iterate beyond the iteration cap, up to
/// [`super::cold_start_cap`], for as long as the KKT residual has not
/// stalled.
pub(crate) fn solve<const NX: usize, const NU: usize, T, M, C, G>(
    t: &mut T,
    p: &Problem<'_, NX, NU, M, C, G>,
    x0: &SVector<f64, NX>,
    start: Instant,
    cold: bool,
) -> Report
where
    T: Transcription<NX, NU>,
    M: Model<NX, NU>,
    C: Objective<NX, NU>,
    G: Constraint<NX, NU>,
{
    let settings = p.settings;
    let mut report = super::initial_report(settings);
    t.solve_qps_fully(cold);
    if let Err(status) = t.start(p, x0) {
        report.status = status;
        return t.finish(p, x0, report);
    }
    let normal_cap = super::iteration_cap(settings);
    let cap = if cold {
        super::cold_start_cap(settings)
    } else {
        normal_cap
    };
    let mut kkt = KktHistory::new();
    let mut last_within_rounding = false;
    for iter in 0..cap {
        if super::out_of_time(settings, iter, start) {
            report.status = Status::MaxTime;
            break;
        }
        if iter >= normal_cap && kkt.stalled() {
            // More iterations would not help the cold start either.
            break;
        }
        report.sqp_iterations += 1;
        let begin = Instant::now();
        if let Err(status) = t.linearize_qp(p, x0, iter) {
            report.status = status;
            break;
        }
        let linearized = Instant::now();
        match t.solve_qp() {
            Ok(iterations) => report.qp_iterations += iterations,
            Err(status) => {
                report.status = status;
                break;
            }
        }
        report.kkt_residual = t.residual();
        let solved = Instant::now();
        let search = match search_step(t, p, x0, iter + 1 < cap, &mut report) {
            Ok(search) => search,
            Err(status) => {
                report.status = status;
                break;
            }
        };
        kkt.record(report.kkt_residual);
        last_within_rounding = super::within_rounding(search.phi0, search.slope);
        let times = [linearized - begin, solved - linearized, solved.elapsed()];
        t.searched(settings, iter, &search, report.kkt_residual, times);
        let Some(phi) = search.accepted else {
            super::end_without_step(&mut report, settings, search.phi0, search.slope);
            break;
        };
        let settled = t.accept(p, &search);
        let negligible =
            settled && super::full_step_negligible(settings, search.alpha, search.phi0, phi);
        if super::after_step(&mut report, settings, negligible) {
            break;
        }
    }
    super::mark_stall(&mut report, &kkt, last_within_rounding);
    t.finish(p, x0, report)
}

/// The merit's penalties and directional derivative along the QP's step
/// (after [`Transcription::residual`]), then the line search along it. A QP
/// solved to reduced accuracy may return a step that does not descend the
/// merit, or one the line search refuses: that QP is then solved again to
/// full accuracy (its iterations and KKT residual go into `report`) and
/// searched along once more.
pub(crate) fn search_step<const NX: usize, const NU: usize, T, M, C, G>(
    t: &mut T,
    p: &Problem<'_, NX, NU, M, C, G>,
    x0: &SVector<f64, NX>,
    successor: bool,
    report: &mut Report,
) -> Result<LineSearch, Status>
where
    T: Transcription<NX, NU>,
    M: Model<NX, NU>,
    C: Objective<NX, NU>,
    G: Constraint<NX, NU>,
{
    loop {
        let direction = t.direction(p.settings);
        if !(direction.slope >= 0.0 && t.tighten_qp()) {
            let search = line_search(t, p, x0, &direction, successor);
            report.line_search_trials += search.trials;
            report.non_finite_trials += search.non_finite;
            if report.first_non_finite_trial.is_none() {
                report.first_non_finite_trial = search.first_non_finite;
            }
            report.step_length = search.step_length();
            if search.accepted.is_some() || !t.tighten_qp() {
                return Ok(search);
            }
        }
        report.qp_iterations += t.solve_qp()?;
        report.kkt_residual = t.residual();
    }
}

/// Backtracks along the QP's step from the current point until the merit
/// decreases enough ([`accepts`]), down to the settings' smallest step;
/// `successor` as for [`Transcription::trial`].
fn line_search<const NX: usize, const NU: usize, T, M, C, G>(
    t: &mut T,
    p: &Problem<'_, NX, NU, M, C, G>,
    x0: &SVector<f64, NX>,
    direction: &Direction,
    successor: bool,
) -> LineSearch
where
    T: Transcription<NX, NU>,
    M: Model<NX, NU>,
    C: Objective<NX, NU>,
    G: Constraint<NX, NU>,
{
    let settings = p.settings;
    let Direction {
        phi0,
        slope,
        raised,
    } = *direction;
    let mut alpha = 1.0;
    let mut accepted = None;
    let mut trials = 0;
    let mut non_finite = 0;
    let mut first_non_finite = None;
    while alpha >= settings.min_step {
        trials += 1;
        alpha = match t.trial(p, x0, alpha, successor) {
            Some(phi) if phi.is_finite() => {
                if accepts(settings, phi, phi0, alpha, slope) {
                    accepted = Some(phi);
                    break;
                }
                next_step(settings, alpha, phi0, phi, slope)
            }
            // Not even a finite prediction: refused, and the step halved.
            _ => {
                non_finite += 1;
                if first_non_finite.is_none() {
                    first_non_finite = Some(t.locate_trial(p, x0));
                }
                0.5 * alpha
            }
        };
    }
    LineSearch {
        alpha,
        phi0,
        slope,
        accepted,
        trials,
        raised,
        non_finite,
        first_non_finite,
    }
}

/// The Armijo test on the merit function, with a rounding allowance (near a
/// solution the promised decrease falls below the merit's own rounding); in
/// real-time iteration any step that does not increase the merit is taken.
fn accepts(settings: &Settings, phi: f64, phi0: f64, alpha: f64, slope: f64) -> bool {
    let rounding = 8.0 * f64::EPSILON * phi0.abs().max(1.0);
    phi.is_finite()
        && (phi <= phi0 + settings.armijo * alpha * slope.min(0.0) + rounding
            || settings.mode == IterationMode::RealTimeIteration && phi <= phi0)
}

/// The next line-search step after `alpha` was refused with merit `phi`.
/// SQP halves (robust on the kinks of the L1 merit, where an interpolant
/// shrinks the steps too far: with it, the soft disc-projection test of
/// `tests/suite/box_bounds.rs` stops at its 50-iteration cap). Real-time iteration takes only one step per
/// sample, so it picks the minimiser of the quadratic through `phi0`, the
/// slope and `phi` (Nocedal & Wright, section 3.5), kept within
/// `[0.1, 0.5] * alpha`: measured on the arm's eight shipped loops, the RMS
/// tracking error falls in six (obstacles-near, fixed weights: 17.3 mm
/// against 19.4 mm with halving) and rises by a few per cent in two.
fn next_step(settings: &Settings, alpha: f64, phi0: f64, phi: f64, slope: f64) -> f64 {
    let half = 0.5 * alpha;
    if settings.mode != IterationMode::RealTimeIteration || !phi.is_finite() {
        return half;
    }
    let curvature = phi - phi0 - slope * alpha;
    if !(curvature > 0.0 && slope < 0.0) {
        return half;
    }
    let t = -slope * alpha * alpha / (2.0 * curvature);
    if t.is_finite() {
        t.clamp(0.1 * alpha, half)
    } else {
        half
    }
}

#[cfg(test)]
mod tests {
    //! The driver over a scalar transcription whose merit is `u^2` and whose
    //! "QP step" is `-k u`: the iteration's order, the backtracking and the
    //! termination follow from hand-computed merits.
    use super::*;
    use crate::problem::cost::Parted;
    use crate::{Bounds, Cost, NoConstraints, Number, Plain, Stage};

    struct Still;

    impl Model<1, 1> for Still {
        fn sample_time(&self) -> f64 {
            0.1
        }
        fn predict<D: Number>(&self, x: &SVector<D, 1>, _u: &SVector<D, 1>) -> SVector<D, 1> {
            *x
        }
    }

    struct Nothing;

    impl Cost<1, 1> for Nothing {
        type Weights = ();
        fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _w: &()) -> D {
            s.u[0] * 0.0
        }
    }

    /// Merit `u^2`, step `-overshoot * u`; `refuse`: every trial's merit is
    /// above the current one; the first `coarse` QPs are solved coarsely,
    /// to the step `+overshoot * u`, until [`Transcription::tighten_qp`].
    struct Scalar {
        u: f64,
        d: f64,
        trial_u: f64,
        overshoot: f64,
        refuse: bool,
        /// Trial points below this have no finite prediction.
        finite_above: f64,
        coarse: usize,
        last_coarse: bool,
        pred: Prediction<1, 1>,
        trials: Vec<usize>,
        alphas: Vec<f64>,
    }

    impl Scalar {
        fn new(u: f64, overshoot: f64, refuse: bool) -> Self {
            Self {
                u,
                d: f64::NAN,
                trial_u: f64::NAN,
                overshoot,
                refuse,
                finite_above: f64::NEG_INFINITY,
                coarse: 0,
                last_coarse: false,
                pred: Prediction::new(1),
                trials: Vec::new(),
                alphas: Vec::new(),
            }
        }
    }

    impl Plan<1, 1> for Scalar {
        fn prediction(&self) -> &Prediction<1, 1> {
            &self.pred
        }
        fn first_input(&self) -> SVector<f64, 1> {
            SVector::from([self.u])
        }
        fn reset(&mut self, input: SVector<f64, 1>) {
            self.u = input[0];
        }
        fn qp_pattern_sizes(&self) -> (usize, usize) {
            (1, 0)
        }
    }

    impl Transcription<1, 1> for Scalar {
        fn start<M, C, G>(
            &mut self,
            _: &Problem<'_, 1, 1, M, C, G>,
            _: &SVector<f64, 1>,
        ) -> Result<(), Status>
        where
            M: Model<1, 1>,
            C: Objective<1, 1>,
            G: Constraint<1, 1>,
        {
            Ok(())
        }
        fn linearize_qp<M, C, G>(
            &mut self,
            _: &Problem<'_, 1, 1, M, C, G>,
            _: &SVector<f64, 1>,
            _: usize,
        ) -> Result<(), Status>
        where
            M: Model<1, 1>,
            C: Objective<1, 1>,
            G: Constraint<1, 1>,
        {
            Ok(())
        }
        fn solve_qp(&mut self) -> Result<usize, Status> {
            self.last_coarse = self.coarse > 0;
            self.coarse = self.coarse.saturating_sub(1);
            let sign = if self.last_coarse { 1.0 } else { -1.0 };
            self.d = sign * self.overshoot * self.u;
            Ok(1)
        }
        fn tighten_qp(&mut self) -> bool {
            self.coarse = 0;
            std::mem::take(&mut self.last_coarse)
        }
        fn residual(&mut self) -> f64 {
            (2.0 * self.u).abs()
        }
        fn direction(&mut self, _: &Settings) -> Direction {
            Direction {
                phi0: self.u * self.u,
                slope: 2.0 * self.u * self.d,
                raised: false,
            }
        }
        fn trial<M, C, G>(
            &mut self,
            _: &Problem<'_, 1, 1, M, C, G>,
            _: &SVector<f64, 1>,
            alpha: f64,
            _: bool,
        ) -> Option<f64>
        where
            M: Model<1, 1>,
            C: Objective<1, 1>,
            G: Constraint<1, 1>,
        {
            self.trial_u = self.u + alpha * self.d;
            if self.trial_u < self.finite_above {
                return None;
            }
            Some(if self.refuse {
                self.u * self.u + 1.0
            } else {
                self.trial_u * self.trial_u
            })
        }
        fn locate_trial<M, C, G>(
            &self,
            _: &Problem<'_, 1, 1, M, C, G>,
            _: &SVector<f64, 1>,
        ) -> NonFinite
        where
            M: Model<1, 1>,
            C: Objective<1, 1>,
            G: Constraint<1, 1>,
        {
            NonFinite::Unlocated
        }
        fn searched(
            &mut self,
            _: &Settings,
            _: usize,
            search: &LineSearch,
            _: f64,
            _: [Duration; 3],
        ) {
            self.trials.push(search.trials);
            self.alphas.push(search.alpha);
        }
        fn accept<M, C, G>(&mut self, _: &Problem<'_, 1, 1, M, C, G>, _: &LineSearch) -> bool
        where
            M: Model<1, 1>,
            C: Objective<1, 1>,
            G: Constraint<1, 1>,
        {
            self.u = self.trial_u;
            true
        }
        fn finish<M, C, G>(
            &mut self,
            _: &Problem<'_, 1, 1, M, C, G>,
            _: &SVector<f64, 1>,
            mut report: Report,
        ) -> Report
        where
            M: Model<1, 1>,
            C: Objective<1, 1>,
            G: Constraint<1, 1>,
        {
            report.objective = self.u * self.u;
            report
        }
    }

    fn run(t: &mut Scalar, settings: &Settings) -> Report {
        run_from(t, settings, false)
    }

    fn run_from(t: &mut Scalar, settings: &Settings, cold: bool) -> Report {
        let bounds = Bounds::<1>::unbounded();
        let problem = Problem {
            model: &Still,
            cost: &Parted::<_, Plain>::new(&Nothing, true),
            constraints: &NoConstraints,
            w: &(),
            settings,
            input_bounds: &bounds,
            state_bounds: &bounds,
            t0: 0.0,
            dt: 0.1,
            last_input: &SVector::zeros(),
            threads: None,
        };
        solve(t, &problem, &SVector::zeros(), Instant::now(), cold)
    }

    #[test]
    fn backtracks_to_the_armijo_step_then_converges() {
        let settings = Settings::with_horizons(1, 1);
        let mut t = Scalar::new(1.0, 4.0, false);
        let report = run(&mut t, &settings);
        // From u = 1 along d = -4 (slope -8): alpha 1 gives u = -3 (merit 9),
        // alpha 1/2 gives u = -1 (merit 1, not below 1 - 1e-4 * 4), alpha
        // 1/4 gives u = 0. The second iteration sits at the solution: its
        // zero step is accepted and the zero residual ends the step.
        assert_eq!(t.trials, [3, 1]);
        assert_eq!(t.alphas, [0.25, 1.0]);
        assert_eq!((report.line_search_trials, report.step_length), (4, 1.0));
        assert_eq!(report.status, Status::Converged);
        assert_eq!((report.sqp_iterations, report.qp_iterations), (2, 2));
        assert!(!report.fallback);
        assert_eq!(report.objective, 0.0);
    }

    #[test]
    fn non_finite_trials_are_refused_counted_and_located() {
        let settings = Settings::with_horizons(1, 1);
        let mut t = Scalar::new(1.0, 4.0, false);
        // The trials of the backtracking test above at -3 and -1 have no
        // prediction now: the same halvings, to the same point.
        t.finite_above = -0.5;
        let report = run(&mut t, &settings);
        assert_eq!(t.trials, [3, 1]);
        assert_eq!(t.alphas, [0.25, 1.0]);
        assert_eq!(report.status, Status::Converged);
        assert_eq!(report.non_finite_trials, 2);
        assert_eq!(report.first_non_finite_trial, Some(NonFinite::Unlocated));
        assert_eq!(report.objective, 0.0);
    }

    #[test]
    fn a_merit_that_never_decreases_fails_the_line_search() {
        let settings = Settings::with_horizons(1, 1);
        let mut t = Scalar::new(1.0, 1.0, true);
        let report = run(&mut t, &settings);
        // Halving from 1 down to the smallest step 1e-3: 1, 1/2, ..., 1/512.
        let tries = (1.0 / settings.min_step).log2().floor() as usize + 1;
        assert_eq!(t.trials, [tries]);
        assert_eq!(
            (report.line_search_trials, report.step_length),
            (tries, 0.0)
        );
        assert_eq!(report.status, Status::LineSearchFailed);
        assert_eq!(report.sqp_iterations, 1);
        assert!(report.fallback);
        assert_eq!(t.u, 1.0);
    }

    #[test]
    fn a_coarse_step_that_does_not_descend_is_solved_again() {
        let settings = Settings::with_horizons(1, 1);
        let mut t = Scalar::new(1.0, 4.0, false);
        t.coarse = 1;
        let report = run(&mut t, &settings);
        // The coarse step +4 has slope +8: no line search along it; solved
        // again, the iteration is the one of the backtracking test above.
        assert_eq!(t.trials, [3, 1]);
        assert_eq!(report.line_search_trials, 4);
        assert_eq!(report.status, Status::Converged);
        assert_eq!((report.sqp_iterations, report.qp_iterations), (2, 3));
        assert_eq!(report.objective, 0.0);
    }

    #[test]
    fn a_step_that_does_not_descend_is_no_convergence() {
        // With the objective test on, a step that ascends (u = 1 along +1,
        // slope +2) fails the line search; it promised no decrease at all,
        // which is no sign of a solution.
        let mut settings = Settings::with_horizons(1, 1);
        settings.objective_tolerance = 1e-8;
        let mut t = Scalar::new(1.0, -1.0, false);
        let report = run(&mut t, &settings);
        assert_eq!(report.status, Status::LineSearchFailed);
        assert!(report.fallback);
        assert_eq!(t.u, 1.0);
    }

    #[test]
    fn a_cold_start_iterates_on_while_the_residual_falls() {
        let settings = Settings::with_horizons(1, 1);
        // Full steps halve u, and the residual 2|u| with it: from u = 1 it
        // meets 1e-6 at the 22nd iteration's point, 2 * 2^-21 = 9.5e-7,
        // whose step is taken too.
        let mut t = Scalar::new(1.0, 0.5, false);
        let report = run(&mut t, &settings);
        assert_eq!(
            (report.status, report.sqp_iterations),
            (Status::MaxIterations, 20)
        );
        let mut t = Scalar::new(1.0, 0.5, false);
        let report = run_from(&mut t, &settings, true);
        assert_eq!(
            (report.status, report.sqp_iterations),
            (Status::Converged, 22)
        );
        assert_eq!(t.u, 0.5f64.powi(22));
        // Shrinking by 0.9 an iteration is a stall (0.9^5 > 0.5): the cold
        // start stops at the cap like any step.
        let mut t = Scalar::new(1.0, 0.1, false);
        let report = run_from(&mut t, &settings, true);
        assert_eq!(
            (report.status, report.sqp_iterations),
            (Status::Stalled, 20)
        );
        // Without the extra iterations: the cap alone.
        let mut capped = settings.clone();
        capped.cold_start_max_iterations = 1;
        let mut t = Scalar::new(1.0, 0.5, false);
        let report = run_from(&mut t, &capped, true);
        assert_eq!(report.sqp_iterations, 20);
    }

    #[test]
    fn a_spent_budget_stops_after_the_first_iteration() {
        let mut settings = Settings::with_horizons(1, 1);
        settings.time_budget = Some(Duration::ZERO);
        let mut t = Scalar::new(1.0, 4.0, false);
        let report = run(&mut t, &settings);
        assert_eq!(report.status, Status::MaxTime);
        assert_eq!(report.sqp_iterations, 1);
        assert_eq!(t.u, 0.0);
    }
}
