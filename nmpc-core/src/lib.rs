//! Nonlinear model predictive control with exact derivatives.
//!
//! PLACEHOLDER: crate docs are written with the controller.
#![warn(missing_docs)]

mod constraint;
mod controller;
mod cost;
mod dense;
mod error;
mod integrator;
mod model;
mod number;
mod qp;
mod report;
mod scheduler;
mod settings;
mod shooting;
pub mod simulate;

pub use constraint::{Constraint, NoConstraints};
pub use controller::{Controller, ControllerBuilder, Step};
pub use cost::Cost;
pub use error::Error;
pub use integrator::{Discretized, Integrator, euler, rk4};
pub use model::{Dynamics, Linearization, Model, jacobian_rows, seed_vector, seed_vector_at};
pub use number::Number;
pub use report::{QpFailure, Report, Status};
pub use scheduler::{Fixed, SchedulerContext, SchedulerError, WeightScheduler};
pub use settings::{Bounds, Formulation, HessianApproximation, IterationMode, Settings, Softening};

pub use nalgebra;
pub use num_dual;

#[cfg(feature = "derive")]
pub use nmpc_derive::Model;

/// Items the derive's expansion refers to. Not a public API: it may change in
/// any release.
#[doc(hidden)]
pub mod __private {
    pub use crate::model::{jacobian_rows, seed_vector_at};
    pub use nalgebra::{SMatrix, SVector};
    pub use num_dual::{DualNum, DualSVec64};
}
