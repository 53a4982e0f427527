//! Code generation: the `Model` impl (and the `Dynamics` impl for continuous
//! dynamics) from a validated [`ModelSpec`].

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote, quote_spanned};
use syn::{DeriveInput, GenericParam, Ident};

use crate::attr::{self, IntegratorKind, ModelSpec, Substeps};
use crate::fallback;

/// The whole derive: parse, validate, expand; on error the errors and a stub.
pub(crate) fn derive(input: &DeriveInput) -> TokenStream {
    match attr::parse(input) {
        Ok(spec) => expand(input, &spec),
        Err((errors, partial)) => {
            let stub = fallback::stub(input, &partial, &number_type(input));
            let errors = errors.into_compile_errors();
            quote! { #errors #stub }
        }
    }
}

/// The name of the number-type parameter of the generated methods: `D`,
/// unless the struct already has a generic parameter of that name.
pub(crate) fn number_type(input: &DeriveInput) -> Ident {
    let taken = |name: &str| {
        input.generics.params.iter().any(|p| match p {
            GenericParam::Type(t) => t.ident == name,
            GenericParam::Const(c) => c.ident == name,
            GenericParam::Lifetime(_) => false,
        })
    };
    ["D", "Dual", "NmpcNumber"]
        .into_iter()
        .find(|n| !taken(n))
        .map_or_else(|| format_ident!("NmpcNumberType"), |n| format_ident!("{n}"))
}

fn expand(input: &DeriveInput, spec: &ModelSpec) -> TokenStream {
    let ident = &input.ident;
    let (impl_generics, ty_generics, where_clause) = input.generics.split_for_impl();
    let d = number_type(input);
    let nx = Literal::usize_unsuffixed(spec.states);
    let nu = Literal::usize_unsuffixed(spec.inputs);
    // Checked in `attr::parse`: no overflow.
    let nz = Literal::usize_unsuffixed(spec.states + spec.inputs);
    let sample_time = &spec.sample_time;

    let private = quote!(::nmpc_core::__private);
    let vector = |n: &Literal, t: &TokenStream| quote!(#private::SVector<#t, #n>);
    let d_tokens = quote!(#d);
    let x_ty = vector(&nx, &d_tokens);
    let u_ty = vector(&nu, &d_tokens);

    // The user's method, coerced to the expected signature. The path carries
    // the span of the `dynamics = ...` value, so that a missing method or a
    // wrong signature is reported there.
    let method = &spec.dynamics;
    let method_path = quote_spanned!(method.span()=> Self::#method);
    let checked_call = quote! {
        let dynamics: fn(&Self, &#x_ty, &#u_ty) -> #x_ty = #method_path;
        dynamics(self, x, u)
    };

    let model_trait = quote!(::nmpc_core::Model<#nx, #nu>);
    let dynamics_trait = quote!(::nmpc_core::Dynamics<#nx, #nu>);

    let substeps = match &spec.substeps {
        Substeps::Literal(n) => {
            let n = Literal::usize_unsuffixed(*n);
            quote!(#n)
        }
        Substeps::Expr(expr) => {
            let span = syn::spanned::Spanned::span(&**expr);
            quote_spanned!(span=> { let substeps: usize = #expr; substeps })
        }
    };

    let (predict_body, dynamics_impl, continuous) = match spec.integrator {
        IntegratorKind::Discrete => (checked_call, TokenStream::new(), TokenStream::new()),
        kind @ (IntegratorKind::Euler | IntegratorKind::Rk4) => {
            let integrate = if kind == IntegratorKind::Euler {
                quote!(::nmpc_core::euler)
            } else {
                quote!(::nmpc_core::rk4)
            };
            let body = quote! {
                #integrate(
                    |x, u| <Self as #dynamics_trait>::derivative(self, x, u),
                    x,
                    u,
                    <Self as #model_trait>::sample_time(self),
                    #substeps,
                )
            };
            let dynamics_impl = quote! {
                #[automatically_derived]
                impl #impl_generics #dynamics_trait for #ident #ty_generics #where_clause {
                    #[inline]
                    fn derivative<#d: ::nmpc_core::Number>(
                        &self,
                        x: &#x_ty,
                        u: &#u_ty,
                    ) -> #x_ty {
                        #checked_call
                    }
                }
            };
            let x_f64 = vector(&nx, &quote!(f64));
            let u_f64 = vector(&nu, &quote!(f64));
            // For the diagnosis of a non-finite prediction (domain or
            // integrator).
            let continuous = quote! {
                #[inline]
                fn continuous_dynamics(&self, x: &#x_f64, u: &#u_f64) -> ::core::option::Option<#x_f64> {
                    ::core::option::Option::Some(<Self as #dynamics_trait>::derivative(self, x, u))
                }
            };
            (body, dynamics_impl, continuous)
        }
    };

    let f64_tokens = quote!(f64);
    let x_f64 = vector(&nx, &f64_tokens);
    let u_f64 = vector(&nu, &f64_tokens);

    let linearize = match (&spec.jacobian, spec.integrator) {
        (Some(jacobian), kind @ (IntegratorKind::Euler | IntegratorKind::Rk4)) => {
            let through = if kind == IntegratorKind::Euler {
                quote!(::nmpc_core::euler_linearization)
            } else {
                quote!(::nmpc_core::rk4_linearization)
            };
            let jacobian_path = quote_spanned!(jacobian.span()=> Self::#jacobian);
            quote! {
                /// The hand-written continuous Jacobians carried through the
                /// integrator's steps.
                fn linearize(&self, x: &#x_f64, u: &#u_f64) -> ::nmpc_core::Linearization<#nx, #nu> {
                    let jacobian: fn(&Self, &#x_f64, &#u_f64)
                        -> ::nmpc_core::ContinuousLinearization<#nx, #nu> = #jacobian_path;
                    #through(
                        |x, u| jacobian(self, x, u),
                        x,
                        u,
                        <Self as #model_trait>::sample_time(self),
                        #substeps,
                    )
                }
            }
        }
        _ => quote! {
            /// One pass of dual numbers seeded over all `NX + NU` directions.
            fn linearize(&self, x: &#x_f64, u: &#u_f64) -> ::nmpc_core::Linearization<#nx, #nu> {
                let x = #private::seed_at::<#nx, #nz>(x, 0);
                let u = #private::seed_at::<#nu, #nz>(u, #nx);
                let next = <Self as #model_trait>::predict(self, &x, &u);
                let jacobian = #private::jacobian::<#nx, #nz>(&next);
                ::nmpc_core::Linearization {
                    next: next.map(|component| component.re),
                    a: jacobian.fixed_view::<#nx, #nx>(0, 0).into_owned(),
                    b: jacobian.fixed_view::<#nx, #nu>(0, #nx).into_owned(),
                }
            }
        },
    };

    quote! {
        #[automatically_derived]
        impl #impl_generics #model_trait for #ident #ty_generics #where_clause {
            #[inline]
            fn sample_time(&self) -> f64 {
                #sample_time
            }

            #[inline]
            fn predict<#d: ::nmpc_core::Number>(&self, x: &#x_ty, u: &#u_ty) -> #x_ty {
                #predict_body
            }

            #linearize

            #continuous
        }

        #dynamics_impl
    }
}

#[cfg(test)]
mod tests {
    fn expansion(input: syn::DeriveInput) -> String {
        super::derive(&input).to_string().replace(' ', "")
    }

    #[test]
    fn writes_nx_plus_nu_as_a_literal() {
        let code = expansion(syn::parse_quote! {
            #[model(states = 8, inputs = 4, dynamics = ode, integrator = rk4, substeps = 5)]
            struct ServoArm { sample_time: f64 }
        });
        assert!(code.contains("seed_at::<8,12>(x,0)"), "{code}");
        assert!(code.contains("seed_at::<4,12>(u,8)"), "{code}");
        assert!(
            code.contains("impl::nmpc_core::Dynamics<8,4>forServoArm"),
            "{code}"
        );
        assert!(!code.contains("compile_error"), "{code}");
    }

    #[test]
    fn discrete_has_no_dynamics_impl() {
        let code = expansion(syn::parse_quote! {
            #[model(states = 2, inputs = 1, dynamics = step, integrator = discrete, sample_time = 0.1)]
            struct Map { gain: f64 }
        });
        assert!(code.contains("impl::nmpc_core::Model<2,1>forMap"), "{code}");
        assert!(!code.contains("Dynamics"), "{code}");
    }

    #[test]
    fn errors_come_with_a_stub() {
        let code = expansion(syn::parse_quote! {
            #[model(states = 2, inputs = 1, dynamics = ode, integrator = rk45, sample_time = 0.1)]
            struct Pendulum { length: f64 }
        });
        assert!(code.contains("compile_error"), "{code}");
        assert!(
            code.contains("impl::nmpc_core::Model<2,1>forPendulum"),
            "{code}"
        );
        assert!(code.contains("unreachable"), "{code}");
    }

    #[test]
    fn renames_the_number_type_when_taken() {
        let code = expansion(syn::parse_quote! {
            #[model(states = 1, inputs = 1, dynamics = ode, integrator = euler, sample_time = 0.1)]
            struct Generic<D> { d: D }
        });
        assert!(code.contains("fnpredict<Dual:"), "{code}");
    }
}
