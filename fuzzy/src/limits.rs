//! Limits on what a system may hold, so that broken or hostile input (an
//! FCL file, a rule, an expression, a system built in code) is refused with
//! an error naming the limit, before any work starts, instead of exhausting
//! the stack, the memory or the time.
//!
//! A file is bounded before it is read: [`crate::fcl::read_file`] and
//! [`crate::fcl::load_file`] refuse one above [`MAX_FCL_BYTES`].
//!
//! The readers check these as they go (the FCL reader names the line and
//! column, [`crate::Rule::parse`] the rule and column,
//! [`crate::Expression::parse`] the column); [`crate::Engine::new`] checks
//! them again for systems built in code.
//!
//! Evaluation is bounded too: the adaptive quadrature of curved Mamdani
//! sets stops after [`MAX_QUADRATURE_INTERVALS`] intervals per piece, and a
//! value that is not finite (a membership, a rule's degree, a term's value, an
//! output) is refused with [`crate::Error::NonFinite`], naming it.

/// The most rules a system may have, over all its rule blocks.
///
/// Evaluation's memory grows linearly with the number of rules; this bounds
/// it and the time of one evaluation.
pub const MAX_RULES: usize = 100_000;

/// The deepest a rule's condition may nest.
///
/// Two depths are checked: the depth of the condition's tree, at most this,
/// where each `AND` / `OR` operand of a chain is one level below the
/// previous one (`a AND b AND c` is `(a AND b) AND c`, of depth 3); and,
/// while a rule is read, the parentheses and `NOT`s open at once, at most
/// twice this (a printed condition opens up to one of each per level). Every function that
/// walks a condition (compiling, evaluating, printing, dropping) recurses
/// at most this deep.
pub const MAX_RULE_DEPTH: usize = 256;

/// The deepest an expression of a `Function` term may nest: parentheses,
/// function calls, unary signs and powers each count one level.
pub const MAX_EXPRESSION_DEPTH: usize = 64;

/// The longest a rule's text may be, in bytes: 64 KiB, checked before it
/// is split into tokens (which take some thirty times the text). A
/// condition within [`MAX_RULE_DEPTH`] needs far less: 256 chained clauses
/// of 100 bytes each are 25 KiB.
pub const MAX_RULE_BYTES: usize = 64 << 10;

/// The longest an expression of a `Function` term may be, in bytes: 64 KiB,
/// checked before it is split into tokens (some thirty times the text).
/// Its evaluation's time is linear in its length.
pub const MAX_EXPRESSION_BYTES: usize = 64 << 10;

/// The most values an expression's evaluation may hold at once (its stack
/// is a fixed array of this size, so evaluating allocates nothing).
pub const MAX_EXPRESSION_STACK: usize = 64;

/// The most intervals the adaptive quadrature of one piece of a curved
/// Mamdani set may use. Smooth sets converge in far fewer; past this the
/// estimates of the intervals not yet split are accepted as they are.
pub const MAX_QUADRATURE_INTERVALS: usize = 10_000;

/// The most variables (inputs and outputs together) a system may have.
pub const MAX_VARIABLES: usize = 1_000;

/// The most terms a variable may have.
pub const MAX_TERMS: usize = 1_000;

/// The most points a piecewise-linear shape (`Shape::Points`, FCL
/// `(x, y) ...` or `Discrete`) may have.
pub const MAX_POINTS: usize = 10_000;

/// The largest FCL file [`crate::fcl::read_file`] and
/// [`crate::fcl::load_file`] read: 64 MiB.
///
/// A file's length is checked before anything is read, and the read itself
/// stops one byte past the limit, so that a stream (a pipe, a device, a file
/// that grows) is bounded too. A system at the other limits (say
/// [`MAX_RULES`] rules of a few hundred bytes) fits; the arm's rule base is
/// under 2 KiB. Reading holds the text, and besides it little more than
/// the system read: the FCL lexer borrows the text, and a rule's or an
/// expression's tokens, some thirty times their text, exist one at a time
/// and within [`MAX_RULE_BYTES`] or [`MAX_EXPRESSION_BYTES`].
pub const MAX_FCL_BYTES: u64 = 64 << 20;
