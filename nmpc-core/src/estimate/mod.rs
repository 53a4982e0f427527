//! State estimation on the controller's models: a [`MeasurementModel`]
//! `y = h(x, u)` written once over [`crate::Number`] as the dynamics are,
//! and an [`ExtendedKalmanFilter`] that predicts with the model's own
//! discrete step and its exact Jacobians.
//!
//! A plant measured by some of its states (a pendulum by its angle): the
//! filter recovers the velocity nobody measures, from a wrong start. The
//! guide's page `docs/guide/estimation.md` walks through the same example.
//!
// The example uses the derive (the default feature `derive`).
#![cfg_attr(feature = "derive", doc = "```")]
#![cfg_attr(not(feature = "derive"), doc = "```ignore")]
//! use nmpc_core::estimate::{ExtendedKalmanFilter, StateSelection};
//! use nmpc_core::nalgebra::{Matrix1, Matrix2, SVector};
//! use nmpc_core::{Model, Number};
//!
//! /// A damped pendulum driven by a torque; angle from hanging down.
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
//! let pendulum = Pendulum { length: 1.0 };
//! // The angle alone (state 0) is measured.
//! let encoder = StateSelection::<2, 1>::new([0])?;
//! let mut filter = ExtendedKalmanFilter::builder(pendulum, encoder)
//!     .initial_state(SVector::from([0.0, 0.0]))
//!     .initial_covariance(Matrix2::new(1.0, 0.0, 0.0, 4.0))
//!     .process_noise(Matrix2::new(1e-8, 0.0, 0.0, 1e-6))
//!     .measurement_noise(Matrix1::new(1e-6))
//!     .build()?;
//!
//! // The true pendulum starts at 0.8 rad and swings freely.
//! let u = SVector::from([0.0]);
//! let mut x = SVector::from([0.8, 0.0]);
//! for _ in 0..40 {
//!     x = pendulum.predict(&x, &u);
//!     let y = SVector::from([x[0]]);
//!     let estimate = filter.step(&u, &y)?;
//!     assert!(estimate.report.nis.is_finite());
//! }
//! let error = filter.state() - x;
//! assert!(error.norm() < 1e-2, "estimation error {error}");
//! Ok::<(), nmpc_core::estimate::EstimateError>(())
//! ```

mod check;
mod ekf;
mod error;
mod measurement;

pub use ekf::{Estimate, ExtendedKalmanFilter, ExtendedKalmanFilterBuilder, UpdateReport};
pub use error::{EstimateError, Position};
pub use measurement::{MeasurementLinearization, MeasurementModel, StateSelection};
