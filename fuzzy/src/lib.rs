//! Fuzzy inference: Mamdani and Takagi-Sugeno systems, with exact centroids,
//! IEC 61131-7 FCL files, and (feature `nmpc`) a weight scheduler for nmpc-core.
//! The package is `nmpc-fuzzy`; the library is imported as `fuzzy`.
//!
//! ```
//! use fuzzy::{Engine, fcl};
//!
//! let system = fcl::load(r#"
//! FUNCTION_BLOCK tipper
//! VAR_INPUT  service : REAL; END_VAR
//! VAR_OUTPUT tip : REAL; END_VAR
//! FUZZIFY service
//!   RANGE := (0 .. 10);
//!   TERM poor := (0, 1) (5, 0);
//!   TERM good := (5, 0) (10, 1);
//! END_FUZZIFY
//! DEFUZZIFY tip
//!   RANGE := (0 .. 30);
//!   TERM cheap := trian 0 5 10;
//!   TERM generous := trian 20 25 30;
//!   METHOD : COG;
//!   DEFAULT := 15;
//! END_DEFUZZIFY
//! RULEBLOCK rules
//!   AND : MIN; ACT : MIN; ACCU : MAX;
//!   RULE 1 : IF service IS poor THEN tip IS cheap;
//!   RULE 2 : IF service IS good THEN tip IS generous;
//! END_RULEBLOCK
//! END_FUNCTION_BLOCK
//! "#)?;
//! let mut engine = Engine::new(system)?;
//! // service 0: only `cheap` fires, fully: the centroid of the triangle (0, 5, 10) is 5.
//! assert!((engine.evaluate(&[0.0])?[0] - 5.0).abs() < 1e-12);
//! // service 5: no rule fires, so the output takes its DEFAULT.
//! assert_eq!(engine.evaluate(&[5.0])?[0], 15.0);
//! // which rules fired, and how strongly
//! engine.evaluate(&[2.5])?;
//! assert_eq!(engine.fired_rules().collect::<Vec<_>>(), vec![(0, 0.5)]);
//! # Ok::<(), fuzzy::Error>(())
//! ```
//!
//! # Overview
//!
//! - [`Shape`] and [`Term`]: membership functions (triangle, trapezoid,
//!   Gaussian, two-sided Gaussian, bell, sigmoid and its difference and
//!   product, S/Z/Pi, ramp, rectangle, cosine, concave, spike, points) and
//!   Takagi-Sugeno terms (constant, linear, function), validated when built.
//! - [`InputVariable`], [`OutputVariable`] (defuzzifier, aggregation,
//!   [`NoFire`] policy), [`RuleBlock`] (AND, OR, implication), [`System`].
//! - Rules as text ([`rule`]), with hedges ([`Hedge`]), AND / OR / NOT and parentheses.
//! - [`Engine`]: evaluation without allocation; reports rule strengths.
//!   [`Integration::Exact`] (default) computes centroids and bisectors of
//!   piecewise-linear sets in closed form and of curved ones by adaptive
//!   quadrature; [`Integration::Sampled`] reproduces fuzzylite.
//! - [`fcl`]: read and write FCL.
//! - `scheduler` (feature `nmpc`): `FuzzyScheduler`, an nmpc-core `WeightScheduler`.
//!
//! # Bad input
//!
//! Reading, building and evaluating never panic, overflow the stack or
//! hang on bad input: they end in an [`Error`] that names the line and
//! column, the rule, the term or the variable, and the limit broken (see
//! [`limits`]: rules, nesting of conditions and expressions, quadrature,
//! and the size of an FCL file, checked before it is read by
//! [`fcl::read_file`] and [`fcl::load_file`]).
//!
//! - Inputs must be finite: NaN is refused ([`Error::NanInput`]) and so is
//!   an infinity ([`Error::InfiniteInput`]), rather than clamped to the
//!   range. Finite inputs outside a variable's range are used as given.
//! - A value that comes out not finite during evaluation (a membership, a
//!   rule's degree, a Takagi-Sugeno term's value such as `sin(x)/x` at 0,
//!   an aggregated fuzzy set, an output) is refused with
//!   [`Error::NonFinite`] naming it. Outputs are then finite, except an
//!   explicit `NoFire::Default(f64::NAN)` (fuzzylite's `DEFAULT := nan`).
//! - `Function` terms that read their own output, or outputs that read each
//!   other, are refused by [`Engine::new`]; an output is computed after
//!   the outputs its `Function` terms read.

#![warn(missing_docs)]

mod defuzz;
mod engine;
mod error;
pub mod expr;
pub mod fcl;
#[doc(hidden)]
pub mod fuzz;
pub mod limits;
pub mod norm;
pub mod rule;
#[cfg(feature = "nmpc")]
pub mod scheduler;
mod system;
mod term;
mod variable;

pub use engine::{ConsequentHedges, Engine, Integration};
pub use error::{Error, Result};
pub use expr::Expression;
pub use norm::{Hedge, SNorm, TNorm};
pub use rule::{Antecedent, Conclusion, Rule};
#[cfg(feature = "nmpc")]
pub use scheduler::FuzzyScheduler;
pub use system::{RuleBlock, System};
pub use term::{Shape, Term};
pub use variable::{Defuzzifier, InputVariable, NoFire, OutputVariable};
