//! The crate's error type.

/// Everything that can go wrong in this crate: invalid parameters, unreachable
/// points, malformed scenario files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter, path or obstacle value is out of its domain.
    #[error("invalid `{field}` = {value}: {reason}")]
    Invalid {
        /// The field's name (with an index where it is an array, `gear_ratio[2]`).
        field: String,
        /// The value given, as text.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// A point the end-effector cannot reach (inverse kinematics, paths).
    #[error(
        "point ({:.4}, {:.4}, {:.4}) m is out of reach: it is {distance:.4} m from the shoulder, \
         the pose family reaches [{min_reach:.4}, {max_reach:.4}] m",
        point[0], point[1], point[2]
    )]
    OutOfReach {
        /// The point, in metres.
        point: [f64; 3],
        /// Its distance from the shoulder (the axis of joint 2), in metres.
        distance: f64,
        /// The smallest reachable distance, in metres.
        min_reach: f64,
        /// The largest reachable distance, in metres.
        max_reach: f64,
    },
    /// A file (a scenario, a family, a rule base, a sweep's rows) could not
    /// be opened or read, or is not UTF-8 text.
    #[error("{file}: cannot read it: {source}")]
    Io {
        /// The file.
        file: String,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A file is larger than the limit on what is read of its kind (see
    /// [`crate::input`]); refused before its text is read.
    #[error(
        "{file}: {}the limit of {limit} bytes on a {what} file",
        size.map_or_else(|| "read past ".to_string(), |n| format!("{n} bytes, above "))
    )]
    TooLarge {
        /// The file.
        file: String,
        /// What the file is: `scenario`, `rule base`, `rows`.
        what: &'static str,
        /// Its length, or `None` for a stream (a pipe, a device) that went on
        /// past the limit as it was read.
        size: Option<u64>,
        /// The limit, in bytes (one of [`crate::input`]'s constants).
        limit: u64,
    },
    /// A scenario file is not valid TOML or does not fit the scenario's schema
    /// (unknown key, wrong type, missing field). The message has the line and
    /// column.
    #[error("{file}: {source}")]
    Parse {
        /// The file (or the name given to [`crate::Scenario::from_str`]).
        file: String,
        /// The TOML error, with its location.
        #[source]
        source: toml::de::Error,
    },
    /// A scenario file parses but describes something impossible or
    /// meaningless.
    #[error("{file}: `{field}`: {problem}")]
    Scenario {
        /// The file (or the name given to [`crate::Scenario::from_str`]).
        file: String,
        /// The field, as a TOML path (`obstacles[1].radius`).
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A closed loop ran but its result is not one: the solver gave up on
    /// it, or its numbers went non-finite.
    #[error("{scenario} / {scheduler}: step {step} (t = {time} s): {problem}")]
    Run {
        /// The scenario's name.
        scenario: String,
        /// The scheduler's name.
        scheduler: String,
        /// The first step concerned (from 0).
        step: usize,
        /// Its time, s.
        time: f64,
        /// What went wrong.
        problem: String,
    },
    /// A fuzzy system file could not be read, is not valid FCL, or lacks the
    /// arm's variables.
    #[error("{file}: {problem}")]
    RuleBase {
        /// The FCL file.
        file: String,
        /// What is wrong.
        problem: String,
    },
    /// A scenario family file is malformed, or no valid scenario could be
    /// drawn from it.
    #[error("{file}: `{field}`: {problem}")]
    Family {
        /// The family file.
        file: String,
        /// The field, as a TOML path.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A sweep's rows file is malformed, or merged files overlap.
    #[error("{file}: {problem}")]
    Rows {
        /// The rows file.
        file: String,
        /// What is wrong.
        problem: String,
    },
    /// An error from nmpc-core (for example invalid bounds or settings).
    #[error(transparent)]
    Core(#[from] nmpc_core::Error),
    /// The fuzzy weight scheduler could not be built.
    #[error("fuzzy scheduler: {0}")]
    Fuzzy(#[from] fuzzy::Error),
    /// Writing the report failed.
    #[error("writing the report: {0}")]
    Report(#[from] std::io::Error),
}

pub(crate) fn invalid(
    field: impl Into<String>,
    value: impl ToString,
    reason: impl Into<String>,
) -> Error {
    Error::Invalid {
        field: field.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}
