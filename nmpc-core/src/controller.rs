//! The receding-horizon controller: builder, step, warm start, fallback.

use std::time::Instant;

use nalgebra::SVector;

use crate::multiple::MultipleShooting;
use crate::report::Report;
use crate::scaling::{ScaledConstraints, ScaledCost, ScaledModel, Scaling, scale_bounds};
use crate::scheduler::SchedulerContext;
use crate::shooting::{Prediction, SingleShooting};
use crate::sqp::Problem;
use crate::{
    Bounds, Constraint, Cost, Error, Formulation, HessianApproximation, Model, NoConstraints,
    ProblemSize, Settings, WeightScheduler,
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
        p: &SolverProblem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        start: Instant,
    ) -> Report {
        each!(self, solve(p, x0, start))
    }
}

/// The problem the solver sees: the user's pieces behind the scaling
/// adapters.
type SolverProblem<'a, const NX: usize, const NU: usize, M, C, G> = Problem<
    'a,
    NX,
    NU,
    ScaledModel<'a, M, NX, NU>,
    ScaledCost<'a, C, NX, NU>,
    ScaledConstraints<'a, G, NX, NU>,
>;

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
    scaling: Option<(SVector<f64, NX>, SVector<f64, NU>)>,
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
            scaling: self.scaling,
        }
    }

    /// Per-variable scaling: the solver works in `x / x_scale` and
    /// `u / u_scale` (component-wise), so that variables of very different
    /// magnitudes (a heat flow in thousands next to concentrations in
    /// tenths) reach it near one. Everything the user sees stays in user
    /// units: the measurement, the returned input and predictions, the
    /// bounds, the arguments of the model, the cost and the constraints,
    /// and the objective. [`Report::kkt_residual`] is the scaled problem's
    /// (its gradient is taken with respect to the scaled variables, which is
    /// what the tolerance then means), and so is the state-bound part of
    /// [`Report::constraint_violation`]. Choose each factor near the
    /// variable's typical magnitude or range.
    ///
    /// A soft state bound's penalty prices a violation in user units: the
    /// solver's penalty is the setting times the bounded states' scale,
    /// which is exact when all states with a finite bound share one factor
    /// (the build refuses softened state bounds over differing factors).
    ///
    /// Validated by [`Self::build`]: every factor positive and finite.
    pub fn scaling(mut self, x_scale: SVector<f64, NX>, u_scale: SVector<f64, NU>) -> Self {
        self.scaling = Some((x_scale, u_scale));
        self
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
    /// initial input, [`Error::InvalidSetting`] named `x_scale` or `u_scale`
    /// for a scale factor that is not positive and finite
    /// ([`Self::scaling`]), named `scaling` for softened state bounds over
    /// differing factors.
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
        let scaling = match self.scaling {
            Some((x, u)) => Some(Scaling::new(x, u)?),
            None => None,
        };
        let mut solver_settings = self.settings.clone();
        let (solver_input_bounds, solver_state_bounds) = match &scaling {
            Some(s) => {
                let refuse = |e: Error| Error::InvalidSetting {
                    name: "scaling",
                    value: e.to_string(),
                    reason: "the scaled bounds are not valid bounds",
                };
                solver_settings.state_bound_softening =
                    soft_bound_penalty(&self.settings, &self.state_bounds, s)?;
                (
                    scale_bounds(&self.input_bounds, s.u()).map_err(refuse)?,
                    scale_bounds(&self.state_bounds, s.x()).map_err(refuse)?,
                )
            }
            None => (self.input_bounds, self.state_bounds),
        };
        let u0 = self.input_bounds.clamp(&self.initial_input);
        let u0 = scaling.as_ref().map_or(u0, |s| s.u_to_solver(&u0));
        let np = self.settings.prediction_horizon;
        // The predictions in user units, filled from the solver's when scaled.
        let user_len = if scaling.is_some() { np } else { 0 };
        let shooting = match self.settings.formulation {
            Formulation::SingleShooting => Shooting::Single(Box::new(SingleShooting::new(
                &solver_settings,
                &solver_input_bounds,
                &solver_state_bounds,
                self.constraints.count(),
                self.cost.residual_count(),
                self.cost.max_term_count(),
                u0,
            ))),
            Formulation::MultipleShooting => Shooting::Multiple(Box::new(MultipleShooting::new(
                &solver_settings,
                &solver_input_bounds,
                &solver_state_bounds,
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
            scaling,
            solver_settings,
            solver_input_bounds,
            solver_state_bounds,
            user_states: vec![SVector::repeat(f64::NAN); user_len],
            user_inputs: vec![SVector::repeat(f64::NAN); user_len],
        })
    }
}

/// The state-bound softening the solver uses under `scaling`: a soft
/// penalty times the bounded states' common factor, so that it keeps
/// pricing a violation in user units.
fn soft_bound_penalty<const NX: usize, const NU: usize>(
    settings: &Settings,
    bounds: &Bounds<NX>,
    scaling: &Scaling<NX, NU>,
) -> Result<crate::Softening, Error> {
    let crate::Softening::Soft { penalty } = settings.state_bound_softening else {
        return Ok(settings.state_bound_softening);
    };
    let mut factors = bounds
        .finite_sides()
        .into_iter()
        .map(|(i, _)| scaling.x()[i]);
    let Some(first) = factors.next() else {
        return Ok(settings.state_bound_softening);
    };
    if factors.any(|f| f != first) {
        return Err(Error::InvalidSetting {
            name: "scaling",
            value: format!("x_scale {:?}", scaling.x().as_slice()),
            reason: "softened state bounds need one scale factor over all bounded states \
                     (one penalty prices them all): make the bounds hard, or give the \
                     bounded states one factor",
        });
    }
    Ok(crate::Softening::Soft {
        penalty: penalty * first,
    })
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
    /// The scale factors, when the solver works scaled.
    scaling: Option<Scaling<NX, NU>>,
    /// The settings and bounds in the solver's units (the user's own when
    /// unscaled).
    solver_settings: Settings,
    solver_input_bounds: Bounds<NU>,
    solver_state_bounds: Bounds<NX>,
    /// The last predictions in user units when scaled (empty otherwise).
    user_states: Vec<SVector<f64, NX>>,
    user_inputs: Vec<SVector<f64, NU>>,
}

/// The result of one control step. Borrowed from the controller, so that a
/// step allocates nothing.
#[derive(Debug)]
pub struct Step<'a, const NX: usize, const NU: usize, W> {
    /// The input to apply now, always within the input bounds.
    pub input: SVector<f64, NU>,
    /// The predicted states `x_1..x_Np` under the returned plan; all NaN
    /// when that plan has no finite prediction (after
    /// [`crate::Status::NonFiniteModel`]).
    pub predicted_states: &'a [SVector<f64, NX>],
    /// The planned inputs `u_0..u_{Np-1}` (held after the control horizon),
    /// finite even when the prediction is not: the plan is what the
    /// controller applies.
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
            scaling: None,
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
        let last_prediction = match self.scaling {
            Some(_) if self.shooting.prediction().valid => &self.user_states[..],
            Some(_) => &[],
            None => self.shooting.prediction().last(),
        };
        let context = SchedulerContext {
            step: self.step_count,
            time: t,
            state: x,
            last_input: self.last_input.as_ref(),
            last_prediction,
        };
        let weights = self.scheduler.weights(&context).map_err(Error::Scheduler)?;
        let weights = self.weights.insert(weights);
        let scale = self.scaling.as_ref();
        let problem = Problem {
            model: &ScaledModel {
                inner: &self.model,
                scale,
            },
            cost: &ScaledCost {
                inner: &self.cost,
                scale,
            },
            constraints: &ScaledConstraints {
                inner: &self.constraints,
                scale,
            },
            w: weights,
            settings: &self.solver_settings,
            input_bounds: &self.solver_input_bounds,
            state_bounds: &self.solver_state_bounds,
            t0: t,
            dt: self.sample_time,
        };
        let x_solver = scale.map_or(*x, |s| s.x_to_solver(x));
        let mut report = self.shooting.solve(&problem, &x_solver, start);
        let first = self.shooting.first_input();
        let input = self
            .input_bounds
            .clamp(&scale.map_or(first, |s| s.u_to_user(&first)));
        self.step_count += 1;
        self.last_input = Some(input);
        let prediction = self.shooting.prediction();
        let (predicted_states, predicted_inputs) = match scale {
            Some(s) => {
                for (user, solver) in self.user_states.iter_mut().zip(&prediction.states) {
                    *user = s.x_to_user(solver);
                }
                for (user, solver) in self.user_inputs.iter_mut().zip(&prediction.inputs) {
                    *user = s.u_to_user(solver);
                }
                (&self.user_states[..], &self.user_inputs[..])
            }
            None => (&prediction.states[..], &prediction.inputs[..]),
        };
        report.solve_time = start.elapsed();
        Ok(Step {
            input,
            predicted_states,
            predicted_inputs,
            weights,
            report,
        })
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
        let input = self.input_bounds.clamp(&input);
        let input = self
            .scaling
            .as_ref()
            .map_or(input, |s| s.u_to_solver(&input));
        self.shooting.reset(input);
        self.last_input = None;
        self.step_count = 0;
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

    /// The number of structural non-zeros of the QP's Hessian and constraint
    /// matrices: fixed when the controller is built, whatever the steps do.
    pub fn qp_pattern_sizes(&self) -> (usize, usize) {
        self.shooting.qp_pattern_sizes()
    }
}
