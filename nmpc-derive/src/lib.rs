#![doc = include_str!("docs.md")]
#![warn(missing_docs)]
//!
//! # Layout
//!
//! A thin crate: `attr` parses and validates `#[model(...)]` into spanned
//! errors, `expand` writes the impls with absolute paths into nmpc-core (its
//! hidden `__private` module for the helpers), and `fallback` writes the stub
//! that accompanies errors.

mod attr;
mod expand;
mod fallback;

use proc_macro::TokenStream;
use syn::{DeriveInput, parse_macro_input};

/// Derives `nmpc_core::Model` (and `nmpc_core::Dynamics` for continuous
/// dynamics) from a dynamics method named in `#[model(...)]`.
///
#[doc = include_str!("docs.md")]
#[proc_macro_derive(Model, attributes(model))]
pub fn derive_model(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    expand::derive(&input).into()
}
