//! The crate's error type.

/// What stops the controller from producing an input at all.
///
/// A solver that does not converge is not an error: it returns an input and a
/// [`crate::Status`] that says so.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting is out of its domain.
    #[error("invalid setting `{name}` = {value}: {reason}")]
    InvalidSetting {
        /// The setting's name.
        name: &'static str,
        /// The value given, as text.
        value: String,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A lower bound lies above its upper bound.
    #[error("invalid {kind} bounds at index {index}: lower {lower} > upper {upper}")]
    InvalidBounds {
        /// `"input"` or `"state"`.
        kind: &'static str,
        /// The component.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// A bound is NaN.
    #[error("invalid {kind} bounds at index {index}: bound is NaN")]
    NanBound {
        /// `"input"` or `"state"`.
        kind: &'static str,
        /// The component.
        index: usize,
    },
    /// A measurement or time is NaN or infinite.
    #[error("non-finite {what} at index {index}: {value}")]
    NonFinite {
        /// What was measured (`"state"`, `"time"`, ...).
        what: &'static str,
        /// The component.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A slice has the wrong length.
    #[error("wrong dimension of {what}: expected {expected}, got {actual}")]
    Dimension {
        /// What has the wrong length.
        what: &'static str,
        /// The length expected.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// The weight scheduler failed.
    #[error("weight scheduler failed: {0}")]
    Scheduler(#[source] crate::SchedulerError),
}
