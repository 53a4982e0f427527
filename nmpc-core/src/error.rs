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
    /// A lower bound is `+inf` or an upper bound `-inf`: no finite value
    /// satisfies it.
    #[error(
        "invalid {kind} bounds at index {index}: [{lower}, {upper}] admits no finite value \
         (a lower bound of +inf or an upper bound of -inf)"
    )]
    InfiniteBound {
        /// `"input"` or `"state"`.
        kind: &'static str,
        /// The component.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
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
    /// The solver's workspace would not fit the memory limit
    /// ([`crate::Settings::memory_limit`]); refused before anything is
    /// allocated.
    #[error(
        "the solver's workspace would take about {} MiB, above `memory_limit` = {} MiB \
         (prediction_horizon = {prediction_horizon}, control_horizon = {control_horizon}): \
         shorten the horizons or raise the limit",
        mib(*estimate_bytes), mib(*limit_bytes as f64)
    )]
    WorkspaceTooLarge {
        /// The estimate, in bytes ([`crate::Settings::workspace_estimate`]).
        estimate_bytes: f64,
        /// The limit, in bytes.
        limit_bytes: usize,
        /// The prediction horizon asked for.
        prediction_horizon: usize,
        /// The control horizon asked for.
        control_horizon: usize,
    },
    /// A closed loop stopped after too many consecutive control steps fell
    /// back to the shifted last plan ([`crate::simulate::LoopLimits`]).
    #[error(
        "{count} consecutive control steps fell back to the last plan, from step {first_step} \
         (t = {first_time} s): {status}"
    )]
    Fallbacks {
        /// The first step of the run of fallbacks (from 0).
        first_step: usize,
        /// The time of that step.
        first_time: f64,
        /// How many consecutive steps fell back.
        count: usize,
        /// That first step's status: why its solve failed.
        status: crate::Status,
    },
    /// The weight scheduler failed.
    #[error("weight scheduler failed: {0}")]
    Scheduler(#[source] crate::SchedulerError),
}

/// Bytes as whole mebibytes, rounded up, for messages.
fn mib(bytes: f64) -> String {
    format!("{:.0}", (bytes / (1u64 << 20) as f64).ceil())
}
