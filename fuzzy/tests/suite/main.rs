//! The fuzzy crate's integration tests, one module per topic, built as one
//! test binary. `alloc.rs` stays a binary of its own: it installs a counting
//! global allocator.

mod fcl;
mod files;
mod fuzz_props;
mod golden;
mod inference;
mod props;
mod robustness;
