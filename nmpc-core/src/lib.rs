//! Nonlinear model predictive control with exact derivatives.
//!
//! Write the plant's dynamics once, generic over the number type
//! ([`Number`]: `f64` or a dual number), and the same function serves the
//! simulation and the solver's exact Jacobians and Hessians. An SQP solver
//! optimises the inputs over the horizon at every control step, in
//! condensed single shooting or in multiple shooting, to convergence or by
//! real-time iteration.
//!
// The example uses the derive (the default feature `derive`).
#![cfg_attr(feature = "derive", doc = "```")]
#![cfg_attr(not(feature = "derive"), doc = "```ignore")]
//! use nmpc_core::nalgebra::SVector;
//! use nmpc_core::{Bounds, Controller, Cost, Fixed, Model, Number, Settings, Stage};
//!
//! /// A pendulum driven by a torque; angle from hanging down.
//! #[derive(Clone, Copy, Model)]
//! #[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, substeps = 4, sample_time = 0.05)]
//! struct Pendulum {
//!     length: f64,
//! }
//!
//! impl Pendulum {
//!     fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
//!         SVector::from([x[1], -(x[0].sin() * (9.81 / self.length)) - x[1] * 0.1 + u[0]])
//!     }
//! }
//!
//! /// Drive the angle to a target; the weight on the torque is scheduled.
//! struct Target(f64);
//!
//! impl Cost<2, 1> for Target {
//!     type Weights = f64;
//!     fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, w: &f64) -> D {
//!         let e = s.x[0] - self.0;
//!         e * e + s.x[1] * s.x[1] * 0.01 + s.u[0] * s.u[0] * *w
//!     }
//! }
//!
//! let pendulum = Pendulum { length: 1.0 };
//! let mut controller = Controller::builder(pendulum, Target(0.5), Fixed(1e-3))
//!     .settings(Settings::with_horizons(20, 5))
//!     .input_bounds(Bounds::symmetric("input", SVector::from([3.0]))?)
//!     .build()?;
//! let mut x = SVector::from([0.0, 0.0]);
//! for k in 0..60 {
//!     let step = controller.step(k as f64 * 0.05, &x)?;
//!     assert!(step.input[0].abs() <= 3.0);
//!     x = pendulum.predict(&x, &step.input);
//! }
//! assert!((x[0] - 0.5).abs() < 1e-2, "angle {}", x[0]);
//! # Ok::<(), nmpc_core::Error>(())
//! ```
//!
//! The pieces:
//! - [`Model`]: the predictor `x(k+1) = F(x(k), u(k))` and its Jacobians,
//!   usually derived (`#[derive(Model)]`, feature `derive`, on by default), or
//!   [`Discretized`] from continuous [`Dynamics`] and an [`Integrator`]; a
//!   model may hand its continuous Jacobians ([`ContinuousLinearization`])
//!   to [`rk4_linearization`] or [`euler_linearization`] (the derive's
//!   `jacobian` key) when they are cheaper by hand than by dual numbers;
//!   [`sin_cos`] is a faster `sin_cos` for the inner loops of dynamics.
//! - [`Cost`]: stage and terminal costs with weights that a
//!   [`WeightScheduler`] chooses once per step ([`Fixed`] for constants).
//!   Each stage sees a [`Stage`]: its index and time, the predicted state,
//!   its input and the input before (so input-move penalties are ordinary
//!   terms). Capabilities of their own: a least-squares form for
//!   Gauss-Newton ([`LeastSquares`], enabled by
//!   [`ControllerBuilder::gauss_newton`]) and a max part for non-smooth
//!   terms ([`MaxTerms`], enabled by [`ControllerBuilder::max_terms`]).
//! - [`Constraint`]: nonlinear stage constraints on the same [`Stage`], hard
//!   or soft; simple [`Bounds`] on inputs and states, and bounds on the
//!   input moves ([`ControllerBuilder::input_rate_bounds`]).
//! - [`Controller`]: built by [`Controller::builder`], stepped by
//!   [`Controller::step`]; [`Settings`] choose horizons, Hessian, iteration
//!   mode and limits; every step returns a [`Report`] whose [`Status`] says
//!   how the solve ended (the table in [`Status`]'s docs gives each
//!   status's input). A failed solve is not an error: the input is then
//!   the last accepted iterate's, or the shifted last plan's, clamped to
//!   the bounds, and never one whose predicted next state is not finite
//!   while another is at hand ([`InputSource`]).
//! - [`simulate`]: plants, closed loops and their statistics.
//! - [`estimate`]: measurement models and an extended Kalman filter on the
//!   same [`Model`] ([`estimate::ExtendedKalmanFilter`]).
//!
//! # Constants in generic code
//!
//! Models, costs and constraints are generic over [`Number`]. Arithmetic
//! with an `f64` needs the `D` on the left: `x * 2.0` and `x + 1.0`
//! compile, `C0 - x` and `E / t` do not (Rust's orphan rules forbid
//! `impl Sub<D> for f64`). Write `D::from(C0) - x` and `t.recip() * E`; the
//! table in [`Number`]'s docs lists the usual cases.
//!
//! # The solver
//!
//! [`Settings::formulation`] chooses the transcription: condensed single
//! shooting ([`Formulation::SingleShooting`], the default: the decision
//! variables are the `Nc * nu` free inputs; its dense QPs go to an
//! active-set method, with Clarabel as the rescue) or multiple shooting
//! ([`Formulation::MultipleShooting`]: the states are variables too, and
//! its stage-structured QPs go to the Riccati interior point of
//! [`ocp_qp`], or to Clarabel, [`QpMethod`]). One SQP driver runs both,
//! globalised by a line search on an L1 merit function, with the Hessian
//! of [`HessianApproximation`]; [`IterationMode::RealTimeIteration`] takes
//! one iteration a step, split in multiple shooting into
//! [`Controller::prepare`] and the feedback of [`Controller::step`].
//! [`Controller::set_threads`] spreads multiple shooting's per-stage work
//! over helper threads.
//!
//! # Scaling
//!
//! The solver's tolerances and its regularisation are absolute, so it
//! works best when states and inputs are of order one. A plant in natural
//! units often is not: do-mpc's CSTR (the root package's
//! `examples/cstr.rs`) has concentrations in tenths of mol/l, temperatures
//! near 130 degrees C and a jacket heat flow `Q_dot` in [-8500, 0] kJ/h.
//! [`ControllerBuilder::scaling`] gives each state and input a factor; the
//! solver then works in `x / x_scale` and `u / u_scale`, and everything the
//! user writes and reads stays in user units:
//!
//! ```ignore
//! // do-mpc's factors: T_R and T_K by 100, F by 100 and Q_dot by 2000.
//! let controller = Controller::builder(Cstr::NOMINAL, CbTracking, Fixed(()))
//!     .scaling(SVector::from([1.0, 1.0, 100.0, 100.0]), SVector::from([100.0, 2000.0]))
//!     .build()?;
//! ```
//!
//! On that example without scaling, most steps end at the iteration cap
//! with [`Status::Stalled`] (the KKT residual no longer falls) and the loop
//! settles off its set point; with it nearly every step converges in a few
//! iterations. A step whose prediction goes NaN or infinite reports
//! [`Status::NonFiniteModel`] with the stage and component at fault
//! ([`NonFinite`]).
#![warn(missing_docs)]

mod ad;
mod controller;
mod diagnose;
mod error;
pub mod estimate;
mod iterations;
mod problem;
mod qp;
mod report;
mod settings;
pub mod simulate;
mod sqp;
pub mod stats;
mod team;
mod transcription;

pub use qp::ocp_qp;

pub use ad::number::{Number, sin_cos};
pub use controller::{Controller, ControllerBuilder, Step};
pub use error::Error;
pub use estimate::{EstimateError, ExtendedKalmanFilter, MeasurementModel, StateSelection};
pub use iterations::IterationRecord;
pub use problem::constraint::{Constraint, NoConstraints};
pub use problem::cost::{
    Cost, CostParts, LeastSquares, MaxTerms, Plain, WithMaxTerms, WithResiduals,
    WithResidualsAndMaxTerms,
};
pub use problem::integrator::{
    Discretized, Integrator, euler, euler_linearization, rk4, rk4_linearization,
};
pub use problem::model::{
    ContinuousLinearization, Dynamics, Linearization, Model, jacobian_rows, seed_vector,
    seed_vector_at,
};
pub use problem::scheduler::{Fixed, SchedulerContext, SchedulerError, WeightScheduler};
pub use problem::stage::Stage;
pub use report::{
    BoundViolation, InputSource, NonFinite, NonFiniteCause, QpFailure, Report, StageInput, Status,
};
pub use settings::{
    Bounds, Convexification, DEFAULT_MEMORY_LIMIT, DEFAULT_PREDICTION_HORIZON, DefectPricing,
    Formulation, HessianApproximation, IterationMode, MAX_ITERATIONS, MAX_PREDICTION_HORIZON,
    MAX_SUBSTEPS, ProblemSize, QpAccuracy, QpMethod, Settings, SettingsBuilder, Softening,
};

pub use nalgebra;
pub use num_dual;

#[cfg(feature = "derive")]
pub use nmpc_derive::Model;

/// The solver's own first-order dual number, for Jacobians written by hand
/// (`#[model(jacobian = ...)]`, [`rk4_linearization`]): [`dual::Fwd64`] over
/// `N` directions keeps its derivatives in a plain array (`x.eps.0[j]`),
/// which makes it faster than num-dual's `DualSVec64` on small dense
/// functions; [`dual::seed_at`] seeds a vector, [`dual::jacobian`] reads one.
///
/// ```
/// use nmpc_core::dual::{jacobian, seed_at};
/// use nmpc_core::num_dual::DualNum;
/// use nmpc_core::nalgebra::SVector;
///
/// let x = seed_at::<2, 2>(&SVector::from([3.0, 4.0]), 0);
/// let f = SVector::from([x[0] * x[1], x[0].sin()]);
/// let j = jacobian(&f);
/// assert_eq!((j[(0, 0)], j[(0, 1)]), (4.0, 3.0));
/// assert_eq!(j[(1, 0)], 3.0f64.cos());
/// ```
pub mod dual {
    pub use crate::ad::fwd::{Fwd, Fwd64, Grad, jacobian, seed_at};
}

#[doc(hidden)]
pub mod fuzzing;

/// Items the derive's expansion refers to. Not a public API: it may change in
/// any release.
#[doc(hidden)]
pub mod __private {
    pub use crate::ad::fwd::{jacobian, seed_at};
    pub use nalgebra::SVector;
}
