//! `#[derive(Model)]` for nmpc-core (written in its own issue).
use proc_macro::TokenStream;

/// Derives `nmpc_core::Model` (not implemented yet).
#[proc_macro_derive(Model, attributes(model))]
pub fn derive_model(_input: TokenStream) -> TokenStream {
    TokenStream::new()
}
