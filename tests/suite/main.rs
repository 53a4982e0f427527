//! The workspace's cross-crate tests, one module per topic, built as one test
//! binary (each binary links its own copy of the controller and of
//! Clarabel). `no_allocation.rs` stays a binary of its own: it installs a
//! counting global allocator.

mod browser;
mod chain;
mod cluster;
mod cstr;
mod doc_links;
mod ocp_qp_arm;
mod paper_claims;
mod pendulum;
mod real_time;
