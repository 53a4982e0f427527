//! nmpc-core's integration tests, one module per topic, built as one test
//! binary (each binary links its own copy of the solver and of Clarabel).
//! `ocp_qp_no_allocation.rs` stays a binary of its own: it installs a
//! counting global allocator.

// Plants, costs and random QPs shared with the benchmarks (and, for the
// cart-pole and the QPs, with the examples and the root package's tests).
#[path = "../common/mod.rs"]
mod common;
#[path = "../ocp_qp_support/mod.rs"]
mod ocp_qp_support;

mod bounds;
mod box_bounds;
mod cart_pole;
mod convexification;
mod derivatives;
mod diagnostics;
mod errors;
mod estimate;
mod formulations;
mod fuzz_props;
mod limits;
mod lqr;
mod modes;
mod ocp_qp;
mod parameters;
mod previous_input;
mod qp_method;
mod scaling;
// The settings' Serialize and Deserialize are behind nmpc-core's `serde`
// feature.
#[cfg(feature = "serde")]
mod settings_serde;
mod softening;
mod stage;
mod statuses;
mod threads;
