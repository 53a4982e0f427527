//! The receding-horizon controller: builder, step, warm start, fallback.

use std::time::{Duration, Instant};

use nalgebra::SVector;

use crate::problem::constraint::InputRate;
use crate::problem::cost::{Objective, Parted};
use crate::problem::probe;
use crate::problem::scaling::{ScaledConstraints, ScaledCost, ScaledModel, Scaling, scale_bounds};
use crate::problem::scheduler::SchedulerContext;
use crate::report::{InputSource, NonFinite, QpFailure, Report, StageInput, Status};
use crate::sqp::driver::{self, Plan};
use crate::sqp::{Problem, RowPrices};
use crate::team::Team;
use crate::transcription::Prediction;
use crate::transcription::multiple::{Job, MultipleShooting, Threads, run_threaded};
use crate::transcription::single::SingleShooting;
use crate::{
    Bounds, Constraint, Cost, CostParts, Error, Formulation, HessianApproximation, IterationMode,
    IterationRecord, LeastSquares, MaxTerms, Model, NoConstraints, Plain, ProblemSize, QpMethod,
    Settings, Softening, WeightScheduler, WithMaxTerms, WithResiduals, WithResidualsAndMaxTerms,
};

/// The formulation chosen in the settings.
enum Shooting<const NX: usize, const NU: usize> {
    Single(Box<SingleShooting<NX, NU>>),
    Multiple(Box<MultipleShooting<NX, NU>>),
}

impl<const NX: usize, const NU: usize> Shooting<NX, NU> {
    /// The transcription's plan between steps.
    fn plan(&self) -> &dyn Plan<NX, NU> {
        match self {
            Shooting::Single(s) => s.as_ref(),
            Shooting::Multiple(s) => s.as_ref(),
        }
    }

    fn plan_mut(&mut self) -> &mut dyn Plan<NX, NU> {
        match self {
            Shooting::Single(s) => s.as_mut(),
            Shooting::Multiple(s) => s.as_mut(),
        }
    }

    /// One step's SQP, by the driver over the transcription in use; `cold`:
    /// whether the step starts cold.
    fn solve<M: Model<NX, NU>, C: Objective<NX, NU>, G: Constraint<NX, NU>>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        start: Instant,
        cold: bool,
    ) -> Report {
        match self {
            Shooting::Single(s) => driver::solve(s.as_mut(), p, x0, start, cold),
            Shooting::Multiple(s) => driver::solve(s.as_mut(), p, x0, start, cold),
        }
    }
}

/// Assembles a [`Controller`]: the model, the cost and the weight scheduler
/// are required; settings, bounds and constraints are optional.
///
/// `P` records which of the cost's capabilities the solver uses ([`Plain`]
/// by default; see [`Self::gauss_newton`] and [`Self::max_terms`]).
#[must_use]
pub struct ControllerBuilder<
    const NX: usize,
    const NU: usize,
    M,
    C,
    S,
    G = NoConstraints,
    P = Plain,
> {
    model: M,
    cost: C,
    scheduler: S,
    constraints: G,
    settings: Settings,
    input_bounds: Bounds<NU>,
    state_bounds: Bounds<NX>,
    input_rate: Option<InputRateBound<NU>>,
    scaling: Option<(SVector<f64, NX>, SVector<f64, NU>)>,
    initial_input: SVector<f64, NU>,
    parts: core::marker::PhantomData<P>,
}

/// The bounds on the input moves and how they are enforced.
#[derive(Clone, Debug)]
struct InputRateBound<const NU: usize> {
    max_rate: SVector<f64, NU>,
    softening: Softening,
}

impl<const NX: usize, const NU: usize, M, C, S, G, P> ControllerBuilder<NX, NU, M, C, S, G, P> {
    /// The same builder with other capabilities in use.
    fn with_parts<P2>(self) -> ControllerBuilder<NX, NU, M, C, S, G, P2> {
        ControllerBuilder {
            model: self.model,
            cost: self.cost,
            scheduler: self.scheduler,
            constraints: self.constraints,
            settings: self.settings,
            input_bounds: self.input_bounds,
            state_bounds: self.state_bounds,
            input_rate: self.input_rate,
            scaling: self.scaling,
            initial_input: self.initial_input,
            parts: core::marker::PhantomData,
        }
    }
}

/// Gauss-Newton: the cost's [`LeastSquares`] residuals in use, for
/// [`HessianApproximation::GaussNewton`].
macro_rules! gauss_newton {
    ($from:ty => $to:ty, $($bound:tt)+) => {
        impl<const NX: usize, const NU: usize, M, C, S, G> ControllerBuilder<NX, NU, M, C, S, G, $from>
        where
            C: $($bound)+,
        {
            /// Uses the cost's [`LeastSquares`] residuals and selects
            /// [`HessianApproximation::GaussNewton`] in the settings
            /// (a later [`Self::settings`] replaces that choice; the
            /// residuals stay available).
            pub fn gauss_newton(mut self) -> ControllerBuilder<NX, NU, M, C, S, G, $to> {
                self.settings.hessian = HessianApproximation::GaussNewton;
                self.with_parts()
            }

            /// Makes the cost's [`LeastSquares`] residuals available without
            /// choosing the Hessian: they are used when
            /// [`Settings::hessian`] is [`HessianApproximation::GaussNewton`]
            /// (for code that picks the Hessian at run time).
            pub fn least_squares(self) -> ControllerBuilder<NX, NU, M, C, S, G, $to> {
                self.with_parts()
            }
        }
    };
}
gauss_newton!(Plain => WithResiduals, LeastSquares<NX, NU>);
gauss_newton!(WithMaxTerms => WithResidualsAndMaxTerms, LeastSquares<NX, NU> + MaxTerms<NX, NU>);

/// The cost's [`MaxTerms`] part in use.
macro_rules! max_terms {
    ($from:ty => $to:ty, $($bound:tt)+) => {
        impl<const NX: usize, const NU: usize, M, C, S, G> ControllerBuilder<NX, NU, M, C, S, G, $from>
        where
            C: $($bound)+,
        {
            /// Adds the cost's [`MaxTerms`] part to the objective (lifted
            /// into epigraph variables); without this call the solver sees
            /// only [`Cost::stage`].
            pub fn max_terms(self) -> ControllerBuilder<NX, NU, M, C, S, G, $to> {
                self.with_parts()
            }
        }
    };
}
max_terms!(Plain => WithMaxTerms, MaxTerms<NX, NU>);
max_terms!(WithResiduals => WithResidualsAndMaxTerms, LeastSquares<NX, NU> + MaxTerms<NX, NU>);

impl<const NX: usize, const NU: usize, M, C, S, G, P> ControllerBuilder<NX, NU, M, C, S, G, P>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
    P: CostParts<NX, NU, C>,
{
    /// The solver's settings (horizons, Hessian, iteration limits, ...).
    pub fn settings(mut self, settings: Settings) -> Self {
        self.settings = settings;
        self
    }

    /// Bounds on every input of the horizon (hard: the QP never leaves them;
    /// [`ControllerBuilder::build`] refuses bounds with a soft side).
    pub fn input_bounds(mut self, bounds: Bounds<NU>) -> Self {
        self.input_bounds = bounds;
        self
    }

    /// Bounds on every predicted state `x_1..x_Np`, each side softened as it
    /// says ([`Bounds::soft`], [`Bounds::hard`]) or else as
    /// [`Settings::state_bound_softening`] says.
    pub fn state_bounds(mut self, bounds: Bounds<NX>) -> Self {
        self.state_bounds = bounds;
        self
    }

    /// Nonlinear stage constraints `g_j <= 0`.
    pub fn constraints<G2: Constraint<NX, NU>>(
        self,
        constraints: G2,
    ) -> ControllerBuilder<NX, NU, M, C, S, G2, P> {
        ControllerBuilder {
            model: self.model,
            cost: self.cost,
            scheduler: self.scheduler,
            constraints,
            settings: self.settings,
            input_bounds: self.input_bounds,
            state_bounds: self.state_bounds,
            input_rate: self.input_rate,
            scaling: self.scaling,
            initial_input: self.initial_input,
            parts: self.parts,
        }
    }

    /// Bounds on the input moves, `|u_{j-1,i} - u_{j-2,i}| <= max_rate_i`
    /// at every stage (per sample, not per second), the first stage's
    /// relative to the input the controller returned last (at the first
    /// step, the initial input). An infinite component is unbounded.
    ///
    /// The bounds are stage constraints after [`Self::constraints`]' rows,
    /// hard or soft as `softening` says (soft: an exact L1 penalty with its
    /// own price, as a constraint row's [`Constraint::softening`]).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a negative or NaN component, or a
    /// soft penalty that is not positive and finite.
    pub fn input_rate_bounds(
        mut self,
        max_rate: SVector<f64, NU>,
        softening: Softening,
    ) -> Result<Self, Error> {
        if let Some(i) = max_rate.iter().position(|v| v.is_nan() || *v < 0.0) {
            return Err(Error::InvalidSetting {
                name: "input_rate_bounds",
                value: format!("component {i}: {}", max_rate[i]),
                reason: "a bound on the input moves must be non-negative (infinite: unbounded)",
            });
        }
        if let Softening::Soft { penalty } = softening
            && !(penalty.is_finite() && penalty > 0.0)
        {
            return Err(Error::InvalidSetting {
                name: "input_rate_bounds",
                value: format!("penalty {penalty}"),
                reason: "a soft rate bound's penalty must be positive and finite",
            });
        }
        self.input_rate = Some(InputRateBound {
            max_rate,
            softening,
        });
        Ok(self)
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
    /// A soft state bound's penalty prices a violation in user units: each
    /// side's penalty in the solver is its own (or the settings' default)
    /// times its state's factor. Soft sides of one penalty share a slack per
    /// stage, so they need one factor ([`Self::build`] refuses otherwise,
    /// naming `scaling`); sides of different penalties may have any.
    ///
    /// Validated by [`Self::build`]: every factor positive and finite.
    pub fn scaling(mut self, x_scale: SVector<f64, NX>, u_scale: SVector<f64, NU>) -> Self {
        self.scaling = Some((x_scale, u_scale));
        self
    }

    /// The rows on the input moves (none without rate bounds).
    fn rate_rows(&self) -> InputRate<NU> {
        self.input_rate
            .as_ref()
            .map(|r| InputRate::new(&r.max_rate, r.softening))
            .unwrap_or_default()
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
            constraints: self.constraints.count() + Constraint::<NX, NU>::count(&self.rate_rows()),
            max_terms: P::max_term_count(&self.cost),
            residuals: P::residual_count(&self.cost),
            soft_classes: RowPrices::new(
                &self.settings,
                &self.state_bounds,
                &(&self.constraints, &self.rate_rows()),
            )
            .classes(),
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
    /// non-positive sampling time of the model, Gauss-Newton settings
    /// without [`Self::gauss_newton`] or [`Self::least_squares`], input
    /// bounds with a soft side, a constraint row whose own penalty is not
    /// positive and finite, a scale factor that is not positive and finite
    /// (named `x_scale` or `u_scale`), or soft state-bound sides of one
    /// penalty over differing scale factors (named `scaling`),
    /// [`Error::WorkspaceTooLarge`] when the
    /// workspace's estimate exceeds [`Settings::memory_limit`] (checked
    /// before anything is allocated), [`Error::NonFinite`] for a non-finite
    /// initial input.
    pub fn build(self) -> Result<Controller<NX, NU, M, C, S, G, P>, Error> {
        let rate = self.rate_rows();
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
        if self.settings.hessian == HessianApproximation::GaussNewton && !P::RESIDUALS {
            return Err(Error::InvalidSetting {
                name: "hessian",
                value: "GaussNewton".into(),
                reason: "Gauss-Newton needs the cost's least-squares residuals: implement \
                         LeastSquares and call ControllerBuilder::gauss_newton",
            });
        }
        if self.settings.hessian == HessianApproximation::GaussNewton
            && P::residual_count(&self.cost) == 0
        {
            return Err(Error::InvalidSetting {
                name: "hessian",
                value: "GaussNewton".into(),
                reason: "the cost has no least-squares residuals (LeastSquares::residual_count is 0)",
            });
        }
        if let Some(i) = self.initial_input.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "initial input",
                index: i,
                value: self.initial_input[i],
            });
        }
        if let Some((i, upper)) = self.input_bounds.first_soft_side() {
            return Err(Error::InvalidSetting {
                name: "input_bounds",
                value: format!(
                    "component {i}, {} side soft",
                    if upper { "upper" } else { "lower" }
                ),
                reason: "input bounds are always hard (the plan clamps inputs into them): \
                         soften state bounds or constraint rows instead",
            });
        }
        for row in 0..self.constraints.count() {
            if let Some(Softening::Soft { penalty }) = self.constraints.softening(row)
                && !(penalty.is_finite() && penalty > 0.0)
            {
                return Err(Error::InvalidSetting {
                    name: "constraint softening",
                    value: format!("row {row}: penalty {penalty}"),
                    reason: "the penalty must be positive and finite",
                });
            }
        }
        let scaling = match self.scaling {
            Some((x, u)) => Some(Scaling::new(x, u)?),
            None => None,
        };
        let (solver_input_bounds, solver_state_bounds) = match &scaling {
            Some(s) => (
                scale_bounds(&self.input_bounds, s.u(), None)?,
                scale_bounds(
                    &self.state_bounds,
                    s.x(),
                    Some(self.settings.state_bound_softening),
                )?,
            ),
            None => (self.input_bounds, self.state_bounds),
        };
        let prices = RowPrices::new(
            &self.settings,
            &solver_state_bounds,
            &(&self.constraints, &rate),
        );
        let u0 = self.input_bounds.clamp(&self.initial_input);
        let u0_solver = scaling.as_ref().map_or(u0, |s| s.u_to_solver(&u0));
        let user_len = if scaling.is_some() {
            self.settings.prediction_horizon
        } else {
            0
        };
        // Whether the cost and the constraint rows read the previous input:
        // as declared, or assumed until the first step finds out.
        let cost_declared = self.cost.uses_previous_input();
        let g_declared = if self.constraints.count() == 0 {
            Some(false)
        } else {
            self.constraints.uses_previous_input()
        };
        let previous = Previous {
            cost: cost_declared.unwrap_or(true),
            constraints: g_declared.unwrap_or(true),
            rate: Constraint::<NX, NU>::count(&rate) > 0,
            probe: cost_declared.is_none() || g_declared.is_none(),
        };
        let structure = crate::transcription::multiple::riccati_structure(
            self.settings.prediction_horizon,
            self.settings.control_horizon,
        );
        let riccati = match self.settings.qp_method {
            QpMethod::Clarabel => false,
            QpMethod::Auto => structure.is_ok(),
            QpMethod::Riccati => {
                structure.map_err(|reason| Error::InvalidSetting {
                    name: "qp_method",
                    value: "Riccati".into(),
                    reason,
                })?;
                true
            }
        };
        let shooting = make_shooting(
            &self.settings,
            (&solver_input_bounds, &solver_state_bounds),
            (P::residual_count(&self.cost), P::max_term_count(&self.cost)),
            u0_solver,
            prices,
            &previous,
            riccati,
        );
        let np = self.settings.prediction_horizon;
        Ok(Controller {
            model: self.model,
            cost: self.cost,
            scheduler: self.scheduler,
            constraints: self.constraints,
            rate,
            settings: self.settings,
            input_bounds: self.input_bounds,
            state_bounds: self.state_bounds,
            shooting,
            weights: None,
            step_count: 0,
            last_input: None,
            previous_input: u0,
            sample_time: dt,
            parts: core::marker::PhantomData,
            prepared_at: None,
            scaling,
            solver_input_bounds,
            solver_state_bounds,
            user_states: vec![SVector::repeat(f64::NAN); user_len],
            user_inputs: vec![SVector::repeat(f64::NAN); user_len],
            helpers: None,
            previous,
            riccati,
            cold: true,
            last_finite_inputs: vec![SVector::zeros(); np],
            last_finite_step: None,
        })
    }
}

/// Whether the cost and the constraints read the previous input (the
/// input-rate rows always do), and whether the first step is still to
/// find out what was not declared.
#[derive(Clone, Copy, Debug)]
struct Previous {
    cost: bool,
    constraints: bool,
    rate: bool,
    probe: bool,
}

impl Previous {
    /// Whether constraint rows read the previous input.
    fn rows(&self) -> bool {
        self.constraints || self.rate
    }
}

/// The transcription the settings choose, for the given bounds (in the
/// solver's units), residual and max-term counts, initial input and
/// prices.
fn make_shooting<const NX: usize, const NU: usize>(
    settings: &Settings,
    (input_bounds, state_bounds): (&Bounds<NU>, &Bounds<NX>),
    (residuals, max_terms): (usize, usize),
    u0: SVector<f64, NU>,
    prices: RowPrices,
    previous: &Previous,
    riccati: bool,
) -> Shooting<NX, NU> {
    match settings.formulation {
        Formulation::SingleShooting => Shooting::Single(Box::new(SingleShooting::new(
            settings,
            input_bounds,
            state_bounds,
            residuals,
            max_terms,
            u0,
            prices,
        ))),
        Formulation::MultipleShooting => Shooting::Multiple(Box::new(MultipleShooting::new(
            settings,
            input_bounds,
            state_bounds,
            max_terms,
            (previous.cost, previous.rows()),
            u0,
            prices,
            riccati,
        ))),
    }
}

/// The user's model, cost and constraints (with the rate rows after them)
/// as the solver sees them: in the solver's units when the controller
/// scales, with the first stage's previous input in those units too.
struct SolverParts<'a, const NX: usize, const NU: usize, M, C, G, P> {
    model: ScaledModel<'a, M, NX, NU>,
    cost: ScaledCost<'a, Parted<'a, C, P>, NX, NU>,
    constraints: ScaledConstraints<'a, (&'a G, &'a InputRate<NU>), NX, NU>,
    previous_input: SVector<f64, NU>,
}

impl<'a, const NX: usize, const NU: usize, M, C, G, P> SolverParts<'a, NX, NU, M, C, G, P> {
    fn new(
        model: &'a M,
        cost: &'a C,
        constraints: (&'a G, &'a InputRate<NU>),
        scale: Option<&'a Scaling<NX, NU>>,
        previous_input: &SVector<f64, NU>,
        previous: &Previous,
    ) -> Self {
        Self {
            model: ScaledModel {
                inner: model,
                scale,
            },
            cost: ScaledCost {
                inner: Parted::new(cost, previous.cost),
                scale,
            },
            constraints: ScaledConstraints {
                inner: constraints,
                scale,
                previous: previous.rows(),
            },
            previous_input: scale.map_or(*previous_input, |s| s.u_to_solver(previous_input)),
        }
    }
}

/// The last prediction in user units, as the scheduler sees it: the
/// solver's own when unscaled, else its user-unit copy (nothing when the
/// plan has no finite prediction).
fn user_prediction<'a, const NX: usize, const NU: usize>(
    prediction: &'a Prediction<NX, NU>,
    scaled: bool,
    user_states: &'a [SVector<f64, NX>],
) -> &'a [SVector<f64, NX>] {
    match (scaled, prediction.valid) {
        (true, true) => user_states,
        (true, false) => &[],
        (false, _) => prediction.last(),
    }
}

/// Whether `model` predicts a finite next state from `x` under `u`.
fn next_state_finite<const NX: usize, const NU: usize, M: Model<NX, NU>>(
    model: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
) -> bool {
    model.predict(x, u).iter().all(|v| v.is_finite())
}

/// The input that replaces a plan's first input whose next state from `x`
/// is not finite ([`InputSource`]): the first of the input returned last
/// (`held`), the last finite plan's input for this sample and zero clamped
/// to the bounds whose next state is finite; `held` when none is.
fn replacement_input<const NX: usize, const NU: usize, M: Model<NX, NU>>(
    model: &M,
    x: &SVector<f64, NX>,
    held: SVector<f64, NU>,
    last_finite: Option<SVector<f64, NU>>,
    zero: SVector<f64, NU>,
) -> (InputSource, SVector<f64, NU>) {
    [
        (InputSource::HeldInput, Some(held)),
        (InputSource::LastFinitePlan, last_finite),
        (InputSource::Zero, Some(zero)),
    ]
    .into_iter()
    .find_map(|(source, u)| {
        u.filter(|u| next_state_finite(model, x, u))
            .map(|u| (source, u))
    })
    .unwrap_or((InputSource::NoFiniteCandidate, held))
}

/// The inputs a report names ([`NonFinite`]) in user units: the solver
/// locates non-finite values in its own.
fn user_units<const NX: usize, const NU: usize>(report: &mut Report, s: &Scaling<NX, NU>) {
    let to_user = |input: StageInput| input.map(|i, v| if i < NU { v * s.u()[i] } else { v });
    let map = |at: &mut NonFinite| match at {
        NonFinite::State { input, .. } | NonFinite::Jacobian { input, .. } => {
            *input = to_user(*input);
        }
        _ => {}
    };
    if let Status::NonFiniteModel(at) = &mut report.status {
        map(at);
    }
    if let Some(at) = &mut report.first_non_finite_trial {
        map(at);
    }
}

/// A nonlinear model predictive controller.
///
/// Built by [`Controller::builder`]; each [`Controller::step`] measures, asks
/// the scheduler for weights, optimises the plan over the horizon by SQP
/// (warm-started from the last plan, shifted by one sample), and returns the
/// first input.
pub struct Controller<const NX: usize, const NU: usize, M, C, S, G = NoConstraints, P = Plain>
where
    C: Cost<NX, NU>,
{
    model: M,
    cost: C,
    scheduler: S,
    constraints: G,
    /// The rows on the input moves, after the user's constraints.
    rate: InputRate<NU>,
    settings: Settings,
    input_bounds: Bounds<NU>,
    state_bounds: Bounds<NX>,
    shooting: Shooting<NX, NU>,
    weights: Option<C::Weights>,
    step_count: usize,
    last_input: Option<SVector<f64, NU>>,
    /// The first stage's `u_prev`: the input returned last, or the initial
    /// (reset) input before the first step.
    previous_input: SVector<f64, NU>,
    sample_time: f64,
    parts: core::marker::PhantomData<P>,
    /// The time of the step whose preparation phase has run.
    prepared_at: Option<f64>,
    /// The scale factors, when the solver works scaled.
    scaling: Option<Scaling<NX, NU>>,
    /// The bounds in the solver's units (the user's own when unscaled).
    solver_input_bounds: Bounds<NU>,
    solver_state_bounds: Bounds<NX>,
    /// The last predictions in user units when scaled (empty otherwise).
    user_states: Vec<SVector<f64, NX>>,
    user_inputs: Vec<SVector<f64, NU>>,
    /// Multiple shooting's helper threads, when [`Controller::set_threads`]
    /// asked for more than one thread.
    helpers: Option<Helpers<NX, NU, M, C, G, P>>,
    /// Whether the cost and constraints read the previous input.
    previous: Previous,
    /// Whether multiple shooting solves its QPs by the Riccati interior
    /// point.
    riccati: bool,
    /// Whether the next step starts cold: its plan an input held over the
    /// horizon (after the build, a reset, or a replaced input).
    cold: bool,
    /// The inputs (user units) of the last plan whose prediction was
    /// finite, and the step that made it.
    last_finite_inputs: Vec<SVector<f64, NU>>,
    last_finite_step: Option<usize>,
}

/// The threaded per-stage work for the solver's view of a controller's
/// model, cost and constraints, whatever the lifetimes of a step's borrows.
type ScaledRun<const NX: usize, const NU: usize, M, C, G, P> = for<'x, 'y> fn(
    &Team,
    &ScaledProblem<'x, 'y, NX, NU, M, C, G, P>,
    &mut MultipleShooting<NX, NU>,
    Job,
) -> bool;

/// The problem a step hands the solver: the user's parts in the solver's
/// view ([`SolverParts`]), borrowed for `'y`.
type ScaledProblem<'x, 'y, const NX: usize, const NU: usize, M, C, G, P> = Problem<
    'x,
    NX,
    NU,
    ScaledModel<'y, M, NX, NU>,
    ScaledCost<'y, Parted<'y, C, P>, NX, NU>,
    ScaledConstraints<'y, (&'y G, &'y InputRate<NU>), NX, NU>,
>;

/// Helper threads for multiple shooting's per-stage work.
struct Helpers<const NX: usize, const NU: usize, M, C, G, P> {
    team: Team,
    run: ScaledRun<NX, NU, M, C, G, P>,
}

/// [`run_threaded`] for the solver's view of the user's parts, with the
/// step's lifetimes left free so that one function pointer serves every step.
fn run_scaled<'x, 'y, const NX: usize, const NU: usize, M, C, G, P>(
    team: &Team,
    p: &ScaledProblem<'x, 'y, NX, NU, M, C, G, P>,
    ms: &mut MultipleShooting<NX, NU>,
    job: Job,
) -> bool
where
    M: Model<NX, NU> + Sync,
    C: Cost<NX, NU> + Sync,
    C::Weights: Sync,
    G: Constraint<NX, NU> + Sync,
    P: CostParts<NX, NU, C> + Sync,
{
    run_threaded(team, p, ms, job)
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
            input_rate: None,
            scaling: None,
            initial_input: SVector::zeros(),
            parts: core::marker::PhantomData,
        }
    }
}

impl<const NX: usize, const NU: usize, M, C, S, G, P> Controller<NX, NU, M, C, S, G, P>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
    P: CostParts<NX, NU, C>,
{
    /// One control step at time `t` (seconds) from the measured state `x`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] when `t` or a component of `x` is NaN or
    /// infinite; [`Error::Scheduler`] when the scheduler fails;
    /// [`Error::InvalidSetting`] when the model's sample time changed
    /// ([`Controller::model_mut`]). A solver that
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
        self.check_sample_time()?;
        let prepared = self.prepared_at.take() == Some(t);
        let scheduled = if prepared { self.weights.take() } else { None };
        let weights = match scheduled {
            Some(weights) => weights,
            None => {
                let last_prediction = user_prediction(
                    self.shooting.plan().prediction(),
                    self.scaling.is_some(),
                    &self.user_states,
                );
                let context = SchedulerContext {
                    step: self.step_count,
                    time: t,
                    state: x,
                    last_input: self.last_input.as_ref(),
                    last_prediction,
                };
                self.scheduler.weights(&context).map_err(Error::Scheduler)?
            }
        };
        self.find_previous_input(t, x, &weights);
        let weights = self.weights.insert(weights);
        let scale = self.scaling.as_ref();
        let parts = SolverParts::<NX, NU, M, C, G, P>::new(
            &self.model,
            &self.cost,
            (&self.constraints, &self.rate),
            scale,
            &self.previous_input,
            &self.previous,
        );
        let cold = self.cold;
        let problem = Problem {
            model: &parts.model,
            cost: &parts.cost,
            constraints: &parts.constraints,
            w: weights,
            settings: &self.settings,
            input_bounds: &self.solver_input_bounds,
            state_bounds: &self.solver_state_bounds,
            t0: t,
            dt: self.sample_time,
            last_input: &parts.previous_input,
            threads: self.helpers.as_ref().map(|t| Threads {
                team: &t.team,
                run: t.run,
            }),
        };
        // The helpers spin until the solve is over.
        let _active = self.helpers.as_ref().map(|t| t.team.active());
        let x_user = *x;
        let x = &scale.map_or(*x, |s| s.x_to_solver(x));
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
            shooting => shooting.solve(&problem, x, start, cold),
        };
        report.cold_start = cold;
        self.cold = false;
        if let Some(s) = scale {
            user_units(&mut report, s);
        }
        let first = self.shooting.plan().first_input();
        let mut input = self
            .input_bounds
            .clamp(&scale.map_or(first, |s| s.u_to_user(&first)));
        if !self.shooting.plan().prediction().valid
            && !next_state_finite(&self.model, &x_user, &input)
        {
            let last_finite = self.last_finite_step.map(|made| {
                let k = (self.step_count - made).min(self.last_finite_inputs.len() - 1);
                self.last_finite_inputs[k]
            });
            let (source, replacement) = replacement_input(
                &self.model,
                &x_user,
                self.previous_input,
                last_finite,
                self.input_bounds.clamp(&SVector::zeros()),
            );
            report.input_source = source;
            input = replacement;
            if source != InputSource::NoFiniteCandidate {
                // The next step starts from the replacement, not from a
                // plan that is not finite.
                self.shooting
                    .plan_mut()
                    .reset(scale.map_or(input, |s| s.u_to_solver(&input)));
                self.cold = true;
            }
        }
        let prediction = self.shooting.plan().prediction();
        if prediction.valid {
            self.last_finite_step = Some(self.step_count);
            match scale {
                Some(s) => {
                    for (keep, solver) in self.last_finite_inputs.iter_mut().zip(&prediction.inputs)
                    {
                        *keep = s.u_to_user(solver);
                    }
                }
                None => self.last_finite_inputs.copy_from_slice(&prediction.inputs),
            }
        }
        self.step_count += 1;
        self.last_input = Some(input);
        self.previous_input = input;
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
        // Which hard state bound made the step infeasible: read off the
        // prediction returned, in user units.
        if report.status == Status::QpFailed(QpFailure::Infeasible)
            && prediction.valid
            && let Some(bound) = crate::diagnose::hard_bound_violation(
                predicted_states,
                &self.state_bounds,
                self.settings.state_bound_softening,
            )
        {
            report.status = Status::Infeasible(bound);
        }
        report.solve_time = start.elapsed();
        report.feedback_time = report.solve_time.saturating_sub(preparation);
        Ok(Step {
            input,
            predicted_states,
            predicted_inputs,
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
        self.check_sample_time()?;
        if self.settings.mode != IterationMode::RealTimeIteration {
            return Ok(());
        }
        let Shooting::Multiple(ms) = &mut self.shooting else {
            return Ok(());
        };
        let Some(predicted) = ms.predicted_next_state() else {
            return Ok(());
        };
        let predicted_user = self
            .scaling
            .as_ref()
            .map_or(predicted, |s| s.x_to_user(&predicted));
        let last_prediction =
            user_prediction(ms.prediction(), self.scaling.is_some(), &self.user_states);
        let context = SchedulerContext {
            step: self.step_count,
            time: t,
            state: &predicted_user,
            last_input: self.last_input.as_ref(),
            last_prediction,
        };
        let weights = self.scheduler.weights(&context).map_err(Error::Scheduler)?;
        let weights = self.weights.insert(weights);
        let scale = self.scaling.as_ref();
        let parts = SolverParts::<NX, NU, M, C, G, P>::new(
            &self.model,
            &self.cost,
            (&self.constraints, &self.rate),
            scale,
            &self.previous_input,
            &self.previous,
        );
        let problem = Problem {
            model: &parts.model,
            cost: &parts.cost,
            constraints: &parts.constraints,
            w: weights,
            settings: &self.settings,
            input_bounds: &self.solver_input_bounds,
            state_bounds: &self.solver_state_bounds,
            t0: t,
            dt: self.sample_time,
            last_input: &parts.previous_input,
            threads: self.helpers.as_ref().map(|t| Threads {
                team: &t.team,
                run: t.run,
            }),
        };
        // The helpers spin until the solve is over.
        let _active = self.helpers.as_ref().map(|t| t.team.active());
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
        let input = self.input_bounds.clamp(&input);
        self.shooting.plan_mut().reset(
            self.scaling
                .as_ref()
                .map_or(input, |s| s.u_to_solver(&input)),
        );
        self.previous_input = input;
        self.last_input = None;
        self.step_count = 0;
        self.prepared_at = None;
        self.cold = true;
        self.last_finite_step = None;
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

    /// The model, to change its parameters between steps (an estimated
    /// payload, a friction identified online): the next step predicts with
    /// the changed model. Parameters are the model's own fields; the
    /// dynamics read them as `f64` constants, so the derivatives never
    /// carry them as directions. A change discards a preparation
    /// ([`Controller::prepare`]) made with the old model: the step then
    /// linearises every stage afresh, from the measurement. The sample time
    /// is fixed when the controller is built: a model whose sample time
    /// changed makes the next step fail with [`Error::InvalidSetting`].
    ///
    /// ```
    /// use nmpc_core::nalgebra::{SVector, Vector1};
    /// use nmpc_core::{Controller, Cost, Fixed, Model, Number, Stage};
    ///
    /// /// A first-order lag whose gain is estimated online.
    /// struct Lag { gain: f64 }
    ///
    /// impl Model<1, 1> for Lag {
    ///     fn sample_time(&self) -> f64 { 0.1 }
    ///     fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
    ///         SVector::from([x[0] * 0.9 + u[0] * self.gain])
    ///     }
    /// }
    ///
    /// struct ToOne;
    ///
    /// impl Cost<1, 1> for ToOne {
    ///     type Weights = ();
    ///     fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &()) -> D {
    ///         (s.x[0] - 1.0) * (s.x[0] - 1.0) + s.u[0] * s.u[0] * 0.01
    ///     }
    /// }
    ///
    /// let mut ctrl = Controller::builder(Lag { gain: 0.1 }, ToOne, Fixed(())).build()?;
    /// let weak = ctrl.step(0.0, &Vector1::new(0.0))?.input[0];
    /// ctrl.model_mut().gain = 0.2;
    /// let strong = ctrl.step(0.1, &Vector1::new(0.0))?.input[0];
    /// // A stronger actuator needs less input for the same setpoint.
    /// assert!(strong < weak);
    /// # Ok::<(), nmpc_core::Error>(())
    /// ```
    pub fn model_mut(&mut self) -> &mut M {
        self.prepared_at = None;
        &mut self.model
    }

    /// The cost, to change its parameters between steps (a reference from
    /// a planner, a setpoint): the next step optimises the changed cost.
    /// Parameters per stage are the cost's own fields, read by the stage
    /// index ([`crate::Stage::index`]) or time ([`crate::Stage::t`]). A change discards a
    /// preparation made with the old cost, as [`Controller::model_mut`].
    pub fn cost_mut(&mut self) -> &mut C {
        self.prepared_at = None;
        &mut self.cost
    }

    /// The constraints, to change their parameters between steps (an
    /// obstacle's measured position): the next step keeps the changed
    /// constraints. A change discards a preparation made with the old
    /// constraints, as [`Controller::model_mut`].
    pub fn constraints_mut(&mut self) -> &mut G {
        self.prepared_at = None;
        &mut self.constraints
    }

    /// The scheduler, to change its settings between steps.
    pub fn scheduler_mut(&mut self) -> &mut S {
        &mut self.scheduler
    }

    /// Refuses a model whose sample time is no longer the one the
    /// controller was built with ([`Controller::model_mut`]).
    fn check_sample_time(&self) -> Result<(), Error> {
        let dt = self.model.sample_time();
        if dt == self.sample_time {
            return Ok(());
        }
        Err(Error::InvalidSetting {
            name: "sample_time",
            value: dt.to_string(),
            reason: "the model's sample time changed after the controller was built; \
                     build a new controller for another sample time",
        })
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
    /// most `min(max(max_iterations, cold_start_max_iterations), 1000)`
    /// iterations.
    pub fn iteration_log(&self) -> &[IterationRecord] {
        match &self.shooting {
            Shooting::Multiple(ms) => ms.iteration_log(),
            Shooting::Single(_) => &[],
        }
    }

    /// The number of structural non-zeros of the QP's Hessian and constraint
    /// matrices: fixed from the first step on, whatever the steps do (the
    /// first step finds out whether the cost and the constraints read the
    /// previous input, unless they declare it, and sizes the QP for that).
    pub fn qp_pattern_sizes(&self) -> (usize, usize) {
        self.shooting.plan().qp_pattern_sizes()
    }

    /// The threads multiple shooting's per-stage work runs on (1 unless
    /// [`Controller::set_threads`] asked for more).
    pub fn threads(&self) -> usize {
        self.helpers.as_ref().map_or(1, |t| t.team.threads())
    }

    /// At the first step, finds out whether the cost and the constraints
    /// read the previous input where they did not declare it (probing the
    /// derivatives at the measured state `x`, with this step's weights),
    /// and rebuilds the transcription for what it found.
    fn find_previous_input(&mut self, t: f64, x: &SVector<f64, NX>, w: &C::Weights) {
        if !std::mem::take(&mut self.previous.probe) {
            return;
        }
        let points = probe::points(
            x,
            &self.previous_input,
            (t, self.sample_time, self.settings.prediction_horizon),
        );
        let before = self.previous;
        if self.cost.uses_previous_input().is_none() {
            self.previous.cost = probe::cost_reads(
                &Parted::<C, P>::new(&self.cost, true),
                w,
                (P::residual_count(&self.cost), P::max_term_count(&self.cost)),
                &points,
            );
        }
        if self.constraints.count() > 0 && self.constraints.uses_previous_input().is_none() {
            self.previous.constraints = probe::constraints_read(&self.constraints, &points);
        }
        if (self.previous.cost, self.previous.rows()) == (before.cost, before.rows()) {
            return;
        }
        let prices = RowPrices::new(
            &self.settings,
            &self.solver_state_bounds,
            &(&self.constraints, &self.rate),
        );
        let u0 = self
            .scaling
            .as_ref()
            .map_or(self.previous_input, |s| s.u_to_solver(&self.previous_input));
        self.shooting = make_shooting(
            &self.settings,
            (&self.solver_input_bounds, &self.solver_state_bounds),
            (P::residual_count(&self.cost), P::max_term_count(&self.cost)),
            u0,
            prices,
            &self.previous,
            self.riccati,
        );
        let threads = self.threads();
        if let Shooting::Multiple(ms) = &mut self.shooting {
            ms.set_pieces(threads);
        }
    }
}

impl<const NX: usize, const NU: usize, M, C, S, G, P> Controller<NX, NU, M, C, S, G, P>
where
    M: Model<NX, NU> + Sync,
    C: Cost<NX, NU> + Sync,
    C::Weights: Sync,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU> + Sync,
    P: CostParts<NX, NU, C> + Sync,
{
    /// Spreads multiple shooting's per-stage work over `threads` threads:
    /// the calling thread and `threads - 1` helper threads the controller
    /// owns. The work that splits by stages is the dynamics' Jacobians, the
    /// stage-wise cost models and constraint rows, and the merit's terms
    /// (the defects' predictions, costs and violations, in the line search
    /// and the real-time feedback); each thread takes one contiguous range
    /// of stages. The results are those of one thread bit for bit: each
    /// stage's work reads that stage's point alone, and the sums over
    /// stages stay sequential, in stage order. The QP (its Riccati
    /// recursion runs stage after stage) and the simulation of the returned
    /// plan stay on the calling thread.
    ///
    /// The helpers spin while a step (or a real-time preparation) is under
    /// way, so that handing them a range takes about a microsecond rather
    /// than a thread's wake-up; between calls they sleep. The calling
    /// thread runs every range no helper has started, so a late helper
    /// delays no range's start. It pays where a stage's work outweighs
    /// handing it over, and only with cores to spare: the helpers keep
    /// their cores busy during a step, and a core busy with other work
    /// makes a step slower, not faster. The workspace's performance notes
    /// (`docs/performance.md`, "Threads") give the arm's figures (`bench
    /// --threads 2`).
    ///
    /// It needs the model, the cost (with its weights) and the constraints
    /// to be `Sync`, which is why it is a method here rather than a
    /// [`Settings`] field. One thread (the default) runs everything on the
    /// calling thread and allocates nothing in a step; with more, each
    /// split allocates its table of ranges.
    ///
    /// ```
    /// use nmpc_core::nalgebra::{SVector, Vector2};
    /// use nmpc_core::{Controller, Cost, Fixed, Formulation, Model, Number, Settings, Stage};
    ///
    /// #[derive(Clone, Copy, Model)]
    /// #[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, substeps = 2, sample_time = 0.1)]
    /// struct Cart {
    ///     mass: f64,
    /// }
    /// impl Cart {
    ///     fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
    ///         SVector::from([x[1], u[0] * (1.0 / self.mass)])
    ///     }
    /// }
    ///
    /// struct Park;
    /// impl Cost<2, 1> for Park {
    ///     type Weights = f64;
    ///     fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, w: &f64) -> D {
    ///         s.x[0] * s.x[0] + s.x[1] * s.x[1] * 0.1 + s.u[0] * s.u[0] * *w
    ///     }
    /// }
    ///
    /// let settings = Settings::builder()
    ///     .prediction_horizon(20)
    ///     .control_horizon(20)
    ///     .formulation(Formulation::MultipleShooting)
    ///     .build()?;
    /// let mut controller = Controller::builder(Cart { mass: 2.0 }, Park, Fixed(0.01)).settings(settings).build()?;
    /// controller.set_threads(2)?;
    /// assert_eq!(controller.threads(), 2);
    /// let step = controller.step(0.0, &Vector2::new(1.0, 0.0))?;
    /// assert!(step.input[0] < 0.0);
    /// # Ok::<(), nmpc_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] named `threads` for zero threads, for more
    /// than one under single shooting (its horizon is one sequential
    /// simulation), or when the helper threads cannot be started.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), Error> {
        let refuse = |reason| Error::InvalidSetting {
            name: "threads",
            value: threads.to_string(),
            reason,
        };
        if threads == 0 {
            return Err(refuse("at least one thread is needed"));
        }
        let Shooting::Multiple(ms) = &mut self.shooting else {
            return if threads == 1 {
                Ok(())
            } else {
                Err(refuse(
                    "single shooting simulates its horizon in one sequence: threads apply to multiple shooting",
                ))
            };
        };
        if threads == 1 {
            self.helpers = None;
            ms.set_pieces(1);
            return Ok(());
        }
        // The calling thread works on the ranges of stages itself.
        let team = Team::new(threads - 1)
            .map_err(|_| refuse("the helper threads could not be started"))?;
        ms.set_pieces(threads);
        self.helpers = Some(Helpers {
            team,
            run: run_scaled::<NX, NU, M, C, G, P>,
        });
        Ok(())
    }
}
