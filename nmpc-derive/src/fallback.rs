//! The stub emitted next to the errors (as thiserror's `fallback.rs` does):
//! the trait impls still exist, so that code using the model does not fail
//! with a cascade of "trait not implemented" errors. The bodies can never run,
//! since the crate does not compile.

use proc_macro2::{Ident, Literal, TokenStream};
use quote::quote;
use syn::DeriveInput;

use crate::attr::{IntegratorKind, Partial};

/// The `Model` stub (and the `Dynamics` stub unless the integrator is known to
/// be `discrete`), or nothing when the dimensions are unknown.
pub(crate) fn stub(input: &DeriveInput, partial: &Partial, d: &Ident) -> TokenStream {
    let (Some(nx), Some(nu)) = (partial.states, partial.inputs) else {
        return TokenStream::new();
    };
    let ident = &input.ident;
    let (impl_generics, ty_generics, where_clause) = input.generics.split_for_impl();
    let nx = Literal::usize_unsuffixed(nx);
    let nu = Literal::usize_unsuffixed(nu);
    let private = quote!(::nmpc_core::__private);
    let x_ty = quote!(#private::SVector<#d, #nx>);
    let u_ty = quote!(#private::SVector<#d, #nu>);

    let dynamics = if partial.integrator == Some(IntegratorKind::Discrete) {
        TokenStream::new()
    } else {
        quote! {
            #[automatically_derived]
            impl #impl_generics ::nmpc_core::Dynamics<#nx, #nu> for #ident #ty_generics #where_clause {
                fn derivative<#d: ::nmpc_core::Number>(&self, _: &#x_ty, _: &#u_ty) -> #x_ty {
                    ::core::unreachable!()
                }
            }
        }
    };

    quote! {
        #[automatically_derived]
        impl #impl_generics ::nmpc_core::Model<#nx, #nu> for #ident #ty_generics #where_clause {
            fn sample_time(&self) -> f64 {
                ::core::unreachable!()
            }

            fn predict<#d: ::nmpc_core::Number>(&self, _: &#x_ty, _: &#u_ty) -> #x_ty {
                ::core::unreachable!()
            }
        }

        #dynamics
    }
}
