//! The crate's error type.

/// Everything that can go wrong when building, loading or evaluating a fuzzy system.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A membership function's parameters do not describe a valid shape
    /// (for example a triangle with `a > b`).
    #[error("invalid membership function `{shape}`: {reason}")]
    InvalidShape {
        /// The shape's name, as in FCL (`Triangle`, `Gaussian`, ...).
        shape: &'static str,
        /// What is wrong with its parameters.
        reason: String,
    },
    /// A variable's range, a term or an operator setting is invalid.
    #[error("invalid variable `{variable}`: {reason}")]
    InvalidVariable {
        /// The variable's name.
        variable: String,
        /// What is wrong.
        reason: String,
    },
    /// A rule's text could not be parsed, or it names something unknown.
    #[error("rule {rule}, column {column}: {message}")]
    Rule {
        /// The rule's number (1-based, counted over all rule blocks in order).
        rule: usize,
        /// The column (1-based, in characters) of the offending word within the rule's text.
        column: usize,
        /// What was expected and what was found; names the unknown word.
        message: String,
    },
    /// A `Function` term's expression could not be parsed.
    #[error("expression `{expression}`, column {column}: {message}")]
    Expression {
        /// The expression's text.
        expression: String,
        /// The column (1-based) of the offending token.
        column: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// An FCL file could not be read.
    #[error("FCL line {line}, column {column}: {message}")]
    Fcl {
        /// 1-based line.
        line: usize,
        /// 1-based column (in characters).
        column: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// A system is inconsistent as a whole (for example a Mamdani defuzzifier
    /// on an output with Takagi-Sugeno terms).
    #[error("invalid system: {0}")]
    InvalidSystem(String),
    /// The number of input values given to [`crate::Engine::evaluate`] is wrong.
    #[error("expected {expected} input values, got {got}")]
    InputCount {
        /// The number of input variables.
        expected: usize,
        /// The number of values given.
        got: usize,
    },
    /// An input value is NaN.
    #[error("input `{variable}` is NaN")]
    NanInput {
        /// The input variable's name.
        variable: String,
    },
    /// An input value is infinite. Inputs must be finite numbers (finite
    /// values outside a variable's range are used as given).
    #[error("input `{variable}` is {value}: inputs must be finite")]
    InfiniteInput {
        /// The input variable's name.
        variable: String,
        /// The value given (`inf` or `-inf`).
        value: f64,
    },
    /// Evaluation met a value that is not a finite number: a term's
    /// membership, a rule's degree, a Takagi-Sugeno term's value, an
    /// aggregated fuzzy set or an output (an overflow, a division by zero,
    /// a function outside its domain such as `sqrt` of a degree above 1
    /// made negative by `NOT`).
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// What it is, naming the variable and the term or the rule
        /// (for example "the value of term `fx` of output `trueFx` at inputX = 0").
        what: String,
        /// The value (NaN or an infinity).
        value: f64,
    },
    /// No rule fired for an output whose policy is [`crate::NoFire::Error`].
    #[error("no rule fired for output `{output}`")]
    NoRuleFired {
        /// The output variable's name.
        output: String,
    },
    /// A file could not be read: it does not exist, cannot be opened, or is
    /// not UTF-8 text.
    #[error("{file}: cannot read it: {message}")]
    Read {
        /// The file.
        file: String,
        /// What the operating system (or the UTF-8 check) said.
        message: String,
    },
    /// A file is larger than the limit on what is read
    /// ([`crate::limits::MAX_FCL_BYTES`]); refused before its text is read.
    #[error(
        "{file}: {}the limit of {limit} bytes on an FCL file (fuzzy::limits::MAX_FCL_BYTES)",
        size.map_or_else(|| "read past ".to_string(), |n| format!("{n} bytes, above "))
    )]
    TooLarge {
        /// The file.
        file: String,
        /// Its length, or `None` for a stream (a pipe, a device) that went on
        /// past the limit as it was read.
        size: Option<u64>,
        /// The limit, in bytes.
        limit: u64,
    },
    /// A name (variable, term) was not found.
    #[error("unknown {kind} `{name}`")]
    Unknown {
        /// What kind of thing was looked up (`input variable`, `output variable`, `term`).
        kind: &'static str,
        /// The name that was looked up.
        name: String,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = core::result::Result<T, E>;
