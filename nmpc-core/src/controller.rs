//! The receding-horizon controller: builder, step, warm start, fallback.

use std::time::{Duration, Instant};

use nalgebra::SVector;

use crate::multiple::MultipleShooting;
use crate::report::Report;
use crate::scheduler::SchedulerContext;
use crate::shooting::{Prediction, SingleShooting};
use crate::sqp::Problem;
use crate::{
    Bounds, Constraint, Cost, Error, Formulation, HessianApproximation, IterationMode,
    IterationRecord, Model, NoConstraints, ProblemSize, Settings, WeightScheduler,
};

/// The formulation chosen in the settings.
enum Shooting<const NX: usize, const NU: usize> {
    Single(Box<SingleShooting<NX, NU>>),
    Multiple(Box<MultipleShooting<NX, NU>>),
}

/// Calls the same method on whichever formulation is in use.
macro_rules! each {
    ($s:expr, $f:ident ( $($a:expr),* )) => {
        match $s {
            Shooting::Single(s) => s.$f($($a),*),
            Shooting::Multiple(s) => s.$f($($a),*),
        }
    };
}

impl<const NX: usize, const NU: usize> Shooting<NX, NU> {
    fn prediction(&self) -> &Prediction<NX, NU> {
        each!(self, prediction())
    }
    fn first_input(&self) -> SVector<f64, NU> {
        each!(self, first_input())
    }
    fn reset(&mut self, input: SVector<f64, NU>) {
        each!(self, reset(input))
    }
    fn qp_pattern_sizes(&self) -> (usize, usize) {
        each!(self, qp_pattern_sizes())
    }
    fn solve<M: Model<NX, NU>, C: Cost<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        start: Instant,
    ) -> Report {
        each!(self, solve(p, x0, start))
    }
}

/// Assembles a [`Controller`]: the model, the cost and the weight scheduler
/// are required; settings, bounds and constraints are optional.
#[must_use]
pub struct ControllerBuilder<const NX: usize, const NU: usize, M, C, S, G = NoConstraints> {
    model: M,
    cost: C,
    scheduler: S,
    constraints: G,
    settings: Settings,
    input_bounds: Bounds<NU>,
    state_bounds: Bounds<NX>,
    initial_input: SVector<f64, NU>,
}

impl<const NX: usize, const NU: usize, M, C, S, G> ControllerBuilder<NX, NU, M, C, S, G>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
{
    /// The solver's settings (horizons, Hessian, iteration limits, ...).
    pub fn settings(mut self, settings: Settings) -> Self {
        self.settings = settings;
        self
    }

    /// Bounds on every input of the horizon (hard: the QP never leaves them).
    pub fn input_bounds(mut self, bounds: Bounds<NU>) -> Self {
        self.input_bounds = bounds;
        self
    }

    /// Bounds on every predicted state `x_1..x_Np`, softened as
    /// [`Settings::state_bound_softening`] says.
    pub fn state_bounds(mut self, bounds: Bounds<NX>) -> Self {
        self.state_bounds = bounds;
        self
    }

    /// Nonlinear stage constraints `g_j <= 0`.
    pub fn constraints<G2: Constraint<NX, NU>>(
        self,
        constraints: G2,
    ) -> ControllerBuilder<NX, NU, M, C, S, G2> {
        ControllerBuilder {
            model: self.model,
            cost: self.cost,
            scheduler: self.scheduler,
            constraints,
            settings: self.settings,
            input_bounds: self.input_bounds,
            state_bounds: self.state_bounds,
            initial_input: self.initial_input,
        }
    }

    /// The input the first step's plan starts from (default zero, clamped to
    /// the input bounds).
    pub fn initial_input(mut self, input: SVector<f64, NU>) -> Self {
        self.initial_input = input;
        self
    }

    /// The sizes of this problem that decide the solver's workspace.
    pub fn problem_size(&self) -> ProblemSize {
        ProblemSize {
            states: NX,
            inputs: NU,
            input_bound_sides: self.input_bounds.finite_sides().len(),
            state_bound_sides: self.state_bounds.finite_sides().len(),
            constraints: self.constraints.count(),
            max_terms: self.cost.max_term_count(),
            residuals: self.cost.residual_count(),
        }
    }

    /// The estimated size, in bytes, of the workspace that [`Self::build`]
    /// would allocate ([`Settings::workspace_estimate`]).
    pub fn workspace_estimate(&self) -> f64 {
        self.settings.workspace_estimate(&self.problem_size())
    }

    /// Validates everything and allocates the solver's workspace.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a setting out of its domain (including a
    /// non-positive sampling time of the model, or Gauss-Newton with a cost
    /// that has no residuals), [`Error::WorkspaceTooLarge`] when the
    /// workspace's estimate exceeds [`Settings::memory_limit`] (checked
    /// before anything is allocated), [`Error::NonFinite`] for a non-finite
    /// initial input.
    pub fn build(self) -> Result<Controller<NX, NU, M, C, S, G>, Error> {
        self.settings.validate()?;
        let estimate = self.workspace_estimate();
        if estimate > self.settings.memory_limit as f64 {
            return Err(Error::WorkspaceTooLarge {
                estimate_bytes: estimate,
                limit_bytes: self.settings.memory_limit,
                prediction_horizon: self.settings.prediction_horizon,
                control_horizon: self.settings.control_horizon,
            });
        }
        let dt = self.model.sample_time();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::InvalidSetting {
                name: "sample_time",
                value: dt.to_string(),
                reason: "the model's sampling time must be positive and finite",
            });
        }
        if self.settings.hessian == HessianApproximation::GaussNewton
            && self.cost.residual_count() == 0
        {
            return Err(Error::InvalidSetting {
                name: "hessian",
                value: "GaussNewton".into(),
                reason: "the cost has no least-squares residuals (Cost::residual_count is 0)",
            });
        }
        if let Some(i) = self.initial_input.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "initial input",
                index: i,
                value: self.initial_input[i],
            });
        }
        let u0 = self.input_bounds.clamp(&self.initial_input);
        let shooting = match self.settings.formulation {
            Formulation::SingleShooting => Shooting::Single(Box::new(SingleShooting::new(
                &self.settings,
                &self.input_bounds,
                &self.state_bounds,
                self.constraints.count(),
                self.cost.residual_count(),
                self.cost.max_term_count(),
                u0,
            ))),
            Formulation::MultipleShooting => Shooting::Multiple(Box::new(MultipleShooting::new(
                &self.settings,
                &self.input_bounds,
                &self.state_bounds,
                self.constraints.count(),
                self.cost.max_term_count(),
                u0,
            ))),
        };
        Ok(Controller {
            model: self.model,
            cost: self.cost,
            scheduler: self.scheduler,
            constraints: self.constraints,
            settings: self.settings,
            input_bounds: self.input_bounds,
            state_bounds: self.state_bounds,
            shooting,
            weights: None,
            step_count: 0,
            last_input: None,
            sample_time: dt,
            prepared_at: None,
        })
    }
}

/// A nonlinear model predictive controller.
///
/// Built by [`Controller::builder`]; each [`Controller::step`] measures, asks
/// the scheduler for weights, optimises the plan over the horizon by SQP
/// (warm-started from the last plan, shifted by one sample), and returns the
/// first input.
pub struct Controller<const NX: usize, const NU: usize, M, C, S, G = NoConstraints>
where
    C: Cost<NX, NU>,
{
    model: M,
    cost: C,
    scheduler: S,
    constraints: G,
    settings: Settings,
    input_bounds: Bounds<NU>,
    state_bounds: Bounds<NX>,
    shooting: Shooting<NX, NU>,
    weights: Option<C::Weights>,
    step_count: usize,
    last_input: Option<SVector<f64, NU>>,
    sample_time: f64,
    /// The time of the step whose preparation phase has run.
    prepared_at: Option<f64>,
}

/// The result of one control step. Borrowed from the controller, so that a
/// step allocates nothing.
#[derive(Debug)]
pub struct Step<'a, const NX: usize, const NU: usize, W> {
    /// The input to apply now, always within the input bounds.
    pub input: SVector<f64, NU>,
    /// The predicted states `x_1..x_Np` under the returned plan.
    pub predicted_states: &'a [SVector<f64, NX>],
    /// The planned inputs `u_0..u_{Np-1}` (held after the control horizon).
    pub predicted_inputs: &'a [SVector<f64, NU>],
    /// The weights the scheduler chose for this step.
    pub weights: &'a W,
    /// How the solve went.
    pub report: Report,
}

impl<const NX: usize, const NU: usize, M, C, S> Controller<NX, NU, M, C, S, NoConstraints>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
{
    /// Starts building a controller for `model` minimising `cost` with
    /// weights from `scheduler` (use [`crate::Fixed`] for constant weights).
    pub fn builder(
        model: M,
        cost: C,
        scheduler: S,
    ) -> ControllerBuilder<NX, NU, M, C, S, NoConstraints> {
        ControllerBuilder {
            model,
            cost,
            scheduler,
            constraints: NoConstraints,
            settings: Settings::default(),
            input_bounds: Bounds::unbounded(),
            state_bounds: Bounds::unbounded(),
            initial_input: SVector::zeros(),
        }
    }
}

impl<const NX: usize, const NU: usize, M, C, S, G> Controller<NX, NU, M, C, S, G>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
{
    /// One control step at time `t` (seconds) from the measured state `x`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] when `t` or a component of `x` is NaN or
    /// infinite; [`Error::Scheduler`] when the scheduler fails. A solver that
    /// does not converge is not an error: see [`Report::status`].
    pub fn step(
        &mut self,
        t: f64,
        x: &SVector<f64, NX>,
    ) -> Result<Step<'_, NX, NU, C::Weights>, Error> {
        let start = Instant::now();
        if !t.is_finite() {
            return Err(Error::NonFinite {
                what: "time",
                index: 0,
                value: t,
            });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "state",
                index: i,
                value: x[i],
            });
        }
        let prepared = self.prepared_at.take() == Some(t);
        let scheduled = if prepared { self.weights.take() } else { None };
        let weights = match scheduled {
            Some(weights) => weights,
            None => {
                let context = SchedulerContext {
                    step: self.step_count,
                    time: t,
                    state: x,
                    last_input: self.last_input.as_ref(),
                    last_prediction: self.shooting.prediction().last(),
                };
                self.scheduler.weights(&context).map_err(Error::Scheduler)?
            }
        };
        let weights = self.weights.insert(weights);
        let problem = Problem {
            model: &self.model,
            cost: &self.cost,
            constraints: &self.constraints,
            w: weights,
            settings: &self.settings,
            input_bounds: &self.input_bounds,
            state_bounds: &self.state_bounds,
            t0: t,
            dt: self.sample_time,
        };
        let split = self.settings.mode == IterationMode::RealTimeIteration;
        let mut preparation = Duration::ZERO;
        let mut report = match &mut self.shooting {
            Shooting::Multiple(ms) if split => {
                if !(prepared && ms.is_prepared()) {
                    let begin = Instant::now();
                    ms.discard_preparation();
                    ms.prepare(&problem, x);
                    preparation = begin.elapsed();
                }
                ms.feedback(&problem, x)
            }
            shooting => shooting.solve(&problem, x, start),
        };
        let input = self.input_bounds.clamp(&self.shooting.first_input());
        self.step_count += 1;
        self.last_input = Some(input);
        report.solve_time = start.elapsed();
        report.feedback_time = report.solve_time.saturating_sub(preparation);
        Ok(Step {
            input,
            predicted_states: &self.shooting.prediction().states,
            predicted_inputs: &self.shooting.prediction().inputs,
            weights,
            report,
        })
    }

    /// The preparation phase of the step at time `t` (seconds), for
    /// real-time iteration with multiple shooting: call it once the last
    /// step's input is applied, and [`Controller::step`] at `t` then does
    /// only the feedback phase (the QP from the measured state and what
    /// follows it). The preparation shifts the plan, linearises around it
    /// from the state the last plan predicts for `t`, and builds the QP; the
    /// scheduler is asked for the step's weights at that predicted state.
    /// Without a call, or when the step comes at another time, the step
    /// prepares itself from the measurement. A no-op for full SQP, for
    /// single shooting (the measurement enters its whole condensed QP) and
    /// before the first step.
    ///
    /// # Errors
    /// [`Error::NonFinite`] when `t` is NaN or infinite; [`Error::Scheduler`]
    /// when the scheduler fails.
    pub fn prepare(&mut self, t: f64) -> Result<(), Error> {
        if !t.is_finite() {
            return Err(Error::NonFinite {
                what: "time",
                index: 0,
                value: t,
            });
        }
        self.prepared_at = None;
        if self.settings.mode != IterationMode::RealTimeIteration {
            return Ok(());
        }
        let Shooting::Multiple(ms) = &mut self.shooting else {
            return Ok(());
        };
        let Some(predicted) = ms.predicted_next_state() else {
            return Ok(());
        };
        let context = SchedulerContext {
            step: self.step_count,
            time: t,
            state: &predicted,
            last_input: self.last_input.as_ref(),
            last_prediction: ms.prediction().last(),
        };
        let weights = self.scheduler.weights(&context).map_err(Error::Scheduler)?;
        let weights = self.weights.insert(weights);
        let problem = Problem {
            model: &self.model,
            cost: &self.cost,
            constraints: &self.constraints,
            w: weights,
            settings: &self.settings,
            input_bounds: &self.input_bounds,
            state_bounds: &self.state_bounds,
            t0: t,
            dt: self.sample_time,
        };
        // A second call replaces the first one's preparation without
        // shifting the plan again.
        ms.discard_preparation();
        ms.prepare(&problem, &predicted);
        self.prepared_at = Some(t);
        Ok(())
    }

    /// [`Controller::step`] with the state as a slice, for callers whose
    /// measurements are not statically sized.
    ///
    /// # Errors
    /// [`Error::Dimension`] when `x.len() != NX`, then as [`Controller::step`].
    pub fn step_slice(&mut self, t: f64, x: &[f64]) -> Result<Step<'_, NX, NU, C::Weights>, Error> {
        if x.len() != NX {
            return Err(Error::Dimension {
                what: "state",
                expected: NX,
                actual: x.len(),
            });
        }
        let x = SVector::<f64, NX>::from_column_slice(x);
        self.step(t, &x)
    }

    /// Forgets the warm start: the next step starts from `input` held over
    /// the horizon (clamped to the bounds).
    pub fn reset(&mut self, input: SVector<f64, NU>) {
        self.shooting.reset(self.input_bounds.clamp(&input));
        self.last_input = None;
        self.step_count = 0;
        self.prepared_at = None;
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The cost.
    pub fn cost(&self) -> &C {
        &self.cost
    }

    /// The scheduler.
    pub fn scheduler(&self) -> &S {
        &self.scheduler
    }

    /// The constraints.
    pub fn constraints(&self) -> &G {
        &self.constraints
    }

    /// The input bounds.
    pub fn input_bounds(&self) -> &Bounds<NU> {
        &self.input_bounds
    }

    /// The state bounds.
    pub fn state_bounds(&self) -> &Bounds<NX> {
        &self.state_bounds
    }

    /// What each SQP iteration of the last step did, for studying how the
    /// problem converges. Recorded by multiple shooting's SQP (empty for
    /// single shooting and for real-time iteration's feedback phase); at
    /// most `min(max_iterations, 1000)` iterations.
    pub fn iteration_log(&self) -> &[IterationRecord] {
        match &self.shooting {
            Shooting::Multiple(ms) => ms.iteration_log(),
            Shooting::Single(_) => &[],
        }
    }

    /// The number of structural non-zeros of the QP's Hessian and constraint
    /// matrices: fixed when the controller is built, whatever the steps do.
    pub fn qp_pattern_sizes(&self) -> (usize, usize) {
        self.shooting.qp_pattern_sizes()
    }
}
