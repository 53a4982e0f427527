//! What stops an estimator from producing an estimate.

use std::fmt;

/// Where in a vector or matrix a value sits, for messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Position {
    /// Component `i` of a vector.
    Index(usize),
    /// Entry `(row, column)` of a matrix.
    Entry(usize, usize),
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Position::Index(i) => write!(f, "index {i}"),
            Position::Entry(r, c) => write!(f, "entry ({r}, {c})"),
        }
    }
}

/// Bad input to an estimator, or a model that gave non-finite values.
///
/// Every variant names the field at fault as the API spells it
/// (`"measurement"`, `"process_noise"`, ...). An estimator that returns an
/// error keeps the estimate it had before the call.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EstimateError {
    /// An input, a measurement or an entry of a given vector or matrix is
    /// NaN or infinite.
    #[error("non-finite `{name}` at {position}: {value}")]
    NonFinite {
        /// The field: `"measurement"`, `"input"`, `"initial_state"`,
        /// `"initial_covariance"`, `"process_noise"` or `"measurement_noise"`.
        name: &'static str,
        /// The component or entry.
        position: Position,
        /// The offending value.
        value: f64,
    },
    /// A covariance matrix differs from its transpose by more than
    /// rounding: `|a_ij - a_ji| > 1e-10 max(|a_ij|, |a_ji|, sqrt(|a_ii a_jj|))`.
    #[error(
        "`{name}` is not symmetric: entry ({row}, {column}) = {upper} but \
         entry ({column}, {row}) = {lower}"
    )]
    NotSymmetric {
        /// The field.
        name: &'static str,
        /// The row of the upper-triangle entry.
        row: usize,
        /// Its column.
        column: usize,
        /// The entry `(row, column)`.
        upper: f64,
        /// The entry `(column, row)`.
        lower: f64,
    },
    /// A covariance matrix is not positive definite (the measurement noise)
    /// or not positive semi-definite (the process noise and the initial
    /// covariance).
    #[error(
        "`{name}` must be {requirement}: its smallest eigenvalue is {smallest_eigenvalue:e} \
         (largest {largest_eigenvalue:e})"
    )]
    Covariance {
        /// The field.
        name: &'static str,
        /// `"positive definite"` or `"positive semi-definite"`.
        requirement: &'static str,
        /// The smallest eigenvalue of the matrix's symmetric part.
        smallest_eigenvalue: f64,
        /// The largest, for scale.
        largest_eigenvalue: f64,
    },
    /// The model (the predictor or the measurement function) or the
    /// filter's arithmetic on its values gave a NaN or an infinity.
    #[error("the {what} is not finite at {position}: {value} (the estimate is kept as it was)")]
    NonFiniteModel {
        /// `"predicted state"`, `"state Jacobian"`, `"predicted covariance"`,
        /// `"predicted measurement"`, `"measurement Jacobian"`,
        /// `"updated state"` or `"updated covariance"`.
        what: &'static str,
        /// The component or entry.
        position: Position,
        /// The offending value.
        value: f64,
    },
    /// The innovation covariance `C P C' + R` could not be factorised
    /// (with a positive definite `R` this takes a covariance grown to the
    /// limits of floating point).
    #[error(
        "the innovation covariance is not numerically positive definite \
         (smallest eigenvalue {smallest_eigenvalue:e}); the estimate is kept as it was"
    )]
    InnovationCovariance {
        /// The smallest eigenvalue of `C P C' + R`.
        smallest_eigenvalue: f64,
    },
    /// A required field of a builder was not set.
    #[error("`{name}` is not set: call the builder's `{name}` before `build`")]
    Missing {
        /// The field.
        name: &'static str,
    },
    /// A [`crate::estimate::StateSelection`] names a state the model does
    /// not have.
    #[error(
        "state selection: output {output} selects state {state}, but the model has {states} \
         states (indices 0 to {})",
        states.saturating_sub(1)
    )]
    StateIndex {
        /// The output.
        output: usize,
        /// The state index given.
        state: usize,
        /// The number of states.
        states: usize,
    },
    /// A slice has the wrong length.
    #[error("wrong dimension of `{name}`: expected {expected}, got {actual}")]
    Dimension {
        /// The field.
        name: &'static str,
        /// The length expected.
        expected: usize,
        /// The length given.
        actual: usize,
    },
}
