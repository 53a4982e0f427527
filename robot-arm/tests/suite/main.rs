//! The arm's integration tests, one module per topic, built as one test
//! binary (each binary links its own copy of the controller and of
//! Clarabel).

mod family;
mod fuzz_props;
mod rti;
mod sensing;
mod sizes;
mod sweep_claims;
mod weights;
