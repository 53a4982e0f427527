//! Parsing and validation of `#[model(...)]`.
//!
//! Every mistake becomes a spanned [`syn::Error`]; they are collected in
//! [`Errors`] so that the user sees all of them at once. Whatever could be
//! parsed is kept in [`Partial`], so that the fallback impl can still be
//! emitted with the right dimensions.

use proc_macro2::TokenStream;
use quote::ToTokens;
use syn::parse::{Parse, ParseStream};
use syn::punctuated::Punctuated;
use syn::spanned::Spanned;
use syn::{Attribute, Data, DeriveInput, Expr, Fields, Ident, Lit, Token, UnOp};

/// The keys `#[model(...)]` accepts, in the order the docs list them.
const KEYS: &[&str] = &[
    "states",
    "inputs",
    "dynamics",
    "integrator",
    "substeps",
    "sample_time",
    "jacobian",
];

/// Names a user may reach for instead of one of [`KEYS`].
const ALIASES: &[(&str, &str)] = &[
    ("nx", "states"),
    ("n_states", "states"),
    ("num_states", "states"),
    ("state_dim", "states"),
    ("nu", "inputs"),
    ("n_inputs", "inputs"),
    ("num_inputs", "inputs"),
    ("controls", "inputs"),
    ("input_dim", "inputs"),
    ("ode", "dynamics"),
    ("f", "dynamics"),
    ("function", "dynamics"),
    ("method", "dynamics"),
    ("rhs", "dynamics"),
    ("scheme", "integrator"),
    ("discretization", "integrator"),
    ("discretisation", "integrator"),
    ("solver", "integrator"),
    ("steps", "substeps"),
    ("n_steps", "substeps"),
    ("dt", "sample_time"),
    ("ts", "sample_time"),
    ("period", "sample_time"),
    ("sampling_time", "sample_time"),
    ("sample_period", "sample_time"),
    ("step", "sample_time"),
    ("jac", "jacobian"),
    ("linearization", "jacobian"),
    ("linearisation", "jacobian"),
];

/// The integrators `integrator = ...` accepts.
const INTEGRATORS: &[&str] = &["euler", "rk4", "discrete"];

/// A combined list of errors.
#[derive(Default)]
pub(crate) struct Errors(Option<syn::Error>);

impl Errors {
    pub(crate) fn push(&mut self, error: syn::Error) {
        match &mut self.0 {
            Some(all) => all.combine(error),
            None => self.0 = Some(error),
        }
    }

    pub(crate) fn spanned(&mut self, tokens: impl ToTokens, message: impl std::fmt::Display) {
        self.push(syn::Error::new_spanned(tokens, message));
    }

    pub(crate) fn into_compile_errors(self) -> Option<TokenStream> {
        self.0.map(|e| e.to_compile_error())
    }
}

/// The discretisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum IntegratorKind {
    Euler,
    Rk4,
    Discrete,
}

/// The number of integrator steps per sampling period.
pub(crate) enum Substeps {
    /// A positive integer literal, checked by the macro.
    Literal(usize),
    /// Any other `usize` expression, evaluated in `predict` (e.g. `self.substeps`).
    Expr(Box<Expr>),
}

/// A fully validated `#[model(...)]`.
pub(crate) struct ModelSpec {
    pub(crate) states: usize,
    pub(crate) inputs: usize,
    pub(crate) dynamics: Ident,
    pub(crate) integrator: IntegratorKind,
    pub(crate) substeps: Substeps,
    pub(crate) sample_time: TokenStream,
    /// The method giving the continuous dynamics' value and Jacobians, when
    /// the user writes them by hand.
    pub(crate) jacobian: Option<Ident>,
}

/// What could be read, even when something else was wrong: enough for the
/// fallback impl.
#[derive(Default)]
pub(crate) struct Partial {
    pub(crate) states: Option<usize>,
    pub(crate) inputs: Option<usize>,
    pub(crate) integrator: Option<IntegratorKind>,
}

/// One `key = value` entry.
struct Entry {
    key: Ident,
    value: Expr,
}

impl Parse for Entry {
    fn parse(input: ParseStream<'_>) -> syn::Result<Self> {
        let key: Ident = input.call(syn::ext::IdentExt::parse_any)?;
        if !input.peek(Token![=]) {
            let hint = expected_value(&key.to_string());
            return Err(syn::Error::new(
                key.span(),
                format!("expected `{key} = ...` ({hint})"),
            ));
        }
        input.parse::<Token![=]>()?;
        let value: Expr = input.parse()?;
        Ok(Entry { key, value })
    }
}

/// A short description of the value a key expects, for messages.
fn expected_value(key: &str) -> &'static str {
    match key {
        "states" => "the number of states, e.g. `states = 4`",
        "inputs" => "the number of inputs, e.g. `inputs = 1`",
        "dynamics" => "the name of the dynamics method, e.g. `dynamics = ode`",
        "integrator" => "`euler`, `rk4` or `discrete`",
        "substeps" => "the integrator steps per sampling period, e.g. `substeps = 5`",
        "sample_time" => "a field or a constant in seconds, e.g. `sample_time = self.dt`",
        "jacobian" => {
            "the name of a method giving the dynamics and their Jacobians in `f64`, \
             e.g. `jacobian = ode_jacobian`"
        }
        _ => "a value",
    }
}

/// Reads and checks the derive input. On success returns the `ModelSpec`; on failure
/// the errors and whatever could be read.
pub(crate) fn parse(input: &DeriveInput) -> Result<ModelSpec, (Errors, Partial)> {
    let mut errors = Errors::default();
    let field_names = check_shape(input, &mut errors);

    let attrs: Vec<&Attribute> = input
        .attrs
        .iter()
        .filter(|a| a.path().is_ident("model"))
        .collect();
    if attrs.is_empty() {
        errors.spanned(
            &input.ident,
            format!(
                "`#[derive(Model)]` needs a `#[model(...)]` attribute on `{}`, \
                 e.g. `#[model(states = 4, inputs = 1, dynamics = ode, integrator = rk4, sample_time = self.dt)]`",
                input.ident
            ),
        );
        return Err((errors, Partial::default()));
    }

    let mut seen: Vec<String> = Vec::new();
    let mut states = None;
    let mut inputs = None;
    let mut dynamics = None;
    let mut integrator = None;
    let mut substeps: Option<(Substeps, TokenStream)> = None;
    let mut sample_time = None;
    let mut jacobian: Option<(Ident, TokenStream)> = None;

    for attr in &attrs {
        let entries = match attr.parse_args_with(Punctuated::<Entry, Token![,]>::parse_terminated) {
            Ok(entries) => entries,
            Err(e) => {
                errors.push(e);
                continue;
            }
        };
        for Entry { key, value } in entries {
            let name = key.to_string();
            if !KEYS.contains(&name.as_str()) {
                errors.spanned(&key, unknown_key_message(&name));
                continue;
            }
            if seen.contains(&name) {
                errors.spanned(
                    &key,
                    format!("duplicate key `{name}`: each key may appear only once"),
                );
                continue;
            }
            seen.push(name.clone());
            let whole = quote::quote!(#key = #value);
            match name.as_str() {
                "states" => states = dimension(&name, &value, &mut errors),
                "inputs" => inputs = dimension(&name, &value, &mut errors),
                "dynamics" => dynamics = method_name("dynamics", &value, &mut errors),
                "jacobian" => {
                    jacobian = method_name("jacobian", &value, &mut errors).map(|m| (m, whole));
                }
                "integrator" => integrator = integrator_kind(&value, &mut errors),
                "substeps" => substeps = substeps_value(&value, &mut errors).map(|s| (s, whole)),
                "sample_time" => {
                    sample_time = sample_time_value(&value, &field_names, &mut errors);
                }
                _ => unreachable!("every key in KEYS is handled"),
            }
        }
    }

    let was_given = |key: &str| seen.iter().any(|n| n == key);
    let last_attr = attrs[attrs.len() - 1];

    // Defaults and missing keys.
    if sample_time.is_none()
        && !was_given("sample_time")
        && field_names.iter().any(|f| f == "sample_time")
    {
        sample_time = Some(quote::quote!(self.sample_time));
    }
    let mut missing = Vec::new();
    for key in ["states", "inputs", "dynamics", "integrator", "sample_time"] {
        if !was_given(key) && (key != "sample_time" || sample_time.is_none()) {
            missing.push(format!("`{key}` ({})", expected_value(key)));
        }
    }
    if !missing.is_empty() {
        let mut message = format!("`#[model(...)]` is missing {}", missing.join(", "));
        if !was_given("sample_time") && sample_time.is_none() {
            let named = matches!(
                &input.data,
                Data::Struct(data) if matches!(data.fields, Fields::Named(_))
            );
            message.push_str(if named {
                "; `sample_time` may be left out only when the struct has a field `sample_time: f64`"
            } else {
                "; `sample_time` may be left out only when the struct has a field `sample_time: \
                 f64`, and this one has no named fields: give a constant (`sample_time = 0.1`) \
                 or a positional field (`sample_time = self.1`)"
            });
        }
        errors.spanned(last_attr, message);
    }

    if integrator == Some(IntegratorKind::Discrete)
        && let Some((_, whole)) = &substeps
    {
        errors.spanned(
            whole,
            "`substeps` has no meaning with `integrator = discrete`: the dynamics method \
             already is the one-step predictor x(k+1) = F(x(k), u(k)); remove `substeps`",
        );
    }
    if integrator == Some(IntegratorKind::Discrete)
        && let Some((_, whole)) = &jacobian
    {
        errors.spanned(
            whole,
            "`jacobian` gives the continuous dynamics' Jacobians for the integrator to carry \
             through its steps, and `integrator = discrete` has none; remove `jacobian` (a \
             discrete model may write `Model::linearize` by hand instead of deriving)",
        );
    }
    if let (Some(nx), Some(nu)) = (states, inputs)
        && nx.checked_add(nu).is_none()
    {
        errors.spanned(last_attr, "`states + inputs` overflows `usize`");
    }

    let partial = Partial {
        states,
        inputs,
        integrator,
    };
    if let Some(errors) = errors.0 {
        return Err((Errors(Some(errors)), partial));
    }
    match (states, inputs, dynamics, integrator, sample_time) {
        (Some(states), Some(inputs), Some(dynamics), Some(integrator), Some(sample_time)) => {
            Ok(ModelSpec {
                states,
                inputs,
                dynamics,
                integrator,
                substeps: substeps.map_or(Substeps::Literal(1), |(s, _)| s),
                sample_time,
                jacobian: jacobian.map(|(m, _)| m),
            })
        }
        _ => {
            // Unreachable in practice: every `None` above pushed an error.
            let mut errors = Errors::default();
            errors.spanned(last_attr, "invalid `#[model(...)]`");
            Err((errors, partial))
        }
    }
}

/// Checks that the input is a struct and returns the names of its named
/// fields (none for a tuple or a unit struct: a plant without parameters, or
/// with positional ones, is as good a model).
fn check_shape(input: &DeriveInput, errors: &mut Errors) -> Vec<String> {
    const HINT: &str = "`#[derive(Model)]` needs a struct holding the plant's parameters: with \
                        named fields (`struct Pendulum { length: f64, sample_time: f64 }`), a \
                        tuple struct (`struct Pendulum(f64);`) or a unit struct (`struct \
                        Pendulum;`)";
    let ident = &input.ident;
    match &input.data {
        Data::Struct(data) => match &data.fields {
            Fields::Named(fields) => fields
                .named
                .iter()
                .filter_map(|f| f.ident.as_ref().map(Ident::to_string))
                .collect(),
            Fields::Unnamed(_) | Fields::Unit => Vec::new(),
        },
        Data::Enum(data) => {
            let token = data.enum_token;
            errors.spanned(
                quote::quote!(#token #ident),
                format!("`{ident}` is an enum; {HINT}"),
            );
            Vec::new()
        }
        Data::Union(data) => {
            let token = data.union_token;
            errors.spanned(
                quote::quote!(#token #ident),
                format!("`{ident}` is a union; {HINT}"),
            );
            Vec::new()
        }
    }
}

fn unknown_key_message(name: &str) -> String {
    let known = KEYS
        .iter()
        .map(|k| format!("`{k}`"))
        .collect::<Vec<_>>()
        .join(", ");
    match closest(name, KEYS, ALIASES) {
        Some(suggestion) => {
            format!("unknown key `{name}` in `#[model(...)]`; did you mean `{suggestion}`?")
        }
        None => format!("unknown key `{name}` in `#[model(...)]`; the keys are {known}"),
    }
}

/// The candidate closest to `name`, by alias or by edit distance (ignoring case).
fn closest<'a>(name: &str, candidates: &[&'a str], aliases: &[(&str, &'a str)]) -> Option<&'a str> {
    let lower = name.to_lowercase();
    if let Some(exact) = candidates.iter().find(|c| **c == lower) {
        return Some(exact);
    }
    if let Some((_, target)) = aliases.iter().find(|(alias, _)| *alias == lower) {
        return Some(target);
    }
    candidates
        .iter()
        .map(|c| (edit_distance(&lower, c), *c))
        .filter(|(d, c)| *d <= (c.len() / 3).max(1))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Levenshtein distance, counting an adjacent transposition as one edit.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d: Vec<Vec<usize>> = (0..=a.len())
        .map(|i| (0..=b.len()).map(|j| if i == 0 { j } else { i }).collect())
        .collect();
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            d[i][j] = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                d[i][j] = d[i][j].min(d[i - 2][j - 2] + 1);
            }
        }
    }
    d[a.len()][b.len()]
}

/// Strips invisible groups and parentheses (from `macro_rules!` fragments).
fn peel(expr: &Expr) -> &Expr {
    match expr {
        Expr::Group(g) => peel(&g.expr),
        Expr::Paren(p) => peel(&p.expr),
        other => other,
    }
}

fn dimension(key: &str, value: &Expr, errors: &mut Errors) -> Option<usize> {
    let what = if key == "states" {
        "the number of states"
    } else {
        "the number of inputs"
    };
    let shown = value.to_token_stream().to_string().replace(' ', "");
    let message = match peel(value) {
        Expr::Lit(lit) => match &lit.lit {
            Lit::Int(int) => match int.base10_parse::<usize>() {
                Ok(0) => format!("`{key}` is {what} and must be at least 1, found `0`"),
                Ok(n) => return Some(n),
                Err(e) => format!("`{key}` must be a positive integer: {e}"),
            },
            Lit::Float(_) => {
                format!("`{key}` is {what} and must be a positive integer, found `{shown}`")
            }
            Lit::Str(s) if s.value().trim().parse::<usize>().is_ok() => format!(
                "`{key}` must be an integer literal without quotes: write `{key} = {}`",
                s.value().trim()
            ),
            _ => format!("`{key}` is {what} and must be a positive integer, found `{shown}`"),
        },
        Expr::Unary(u) if matches!(u.op, UnOp::Neg(_)) => {
            format!("`{key}` is {what} and must be a positive integer, found `{shown}`")
        }
        _ => format!(
            "`{key}` must be an integer literal, found `{shown}`: the derive writes the \
             dimensions (and their sum, for the dual numbers) as numbers, so it cannot \
             evaluate a constant or an expression"
        ),
    };
    errors.spanned(value, message);
    None
}

/// The method a `dynamics = ...` or `jacobian = ...` value names.
fn method_name(key: &str, value: &Expr, errors: &mut Errors) -> Option<Ident> {
    let expected = if key == "dynamics" {
        "`dynamics` must name a method of this struct, e.g. `dynamics = ode` \
         for `fn ode<D: nmpc_core::Number>(&self, x: &SVector<D, NX>, \
         u: &SVector<D, NU>) -> SVector<D, NX>`"
    } else {
        "`jacobian` must name a method of this struct, e.g. `jacobian = ode_jacobian` \
         for `fn ode_jacobian(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> \
         nmpc_core::ContinuousLinearization<NX, NU>`"
    };
    match peel(value) {
        Expr::Path(p) if p.qself.is_none() && p.attrs.is_empty() => {
            let segments = &p.path.segments;
            let plain = segments.iter().all(|s| s.arguments.is_none());
            let method = match segments.len() {
                1 => Some(&segments[0].ident),
                2 if segments[0].ident == "Self" => Some(&segments[1].ident),
                _ => None,
            };
            if let Some(method) = method.filter(|_| plain && p.path.leading_colon.is_none()) {
                let name = method.to_string();
                let example = if key == "dynamics" {
                    "ode"
                } else {
                    "ode_jacobian"
                };
                if let Some(owner) = reserved_method(&name) {
                    errors.spanned(
                        value,
                        format!(
                            "the {key} method cannot be called `{name}`: the derive implements \
                             `{owner}::{name}` for this struct, and the two would be confused \
                             (`Self::{name}` may even call the trait's method back); rename it, \
                             e.g. `{example}`"
                        ),
                    );
                    return None;
                }
                return Some(method.clone());
            }
            errors.spanned(value, expected);
            None
        }
        Expr::Lit(lit) => {
            if let Lit::Str(s) = &lit.lit
                && let Ok(ident) = s.parse::<Ident>()
            {
                errors.spanned(
                    value,
                    format!("write the method's name without quotes: `{key} = {ident}`"),
                );
            } else {
                errors.spanned(value, expected);
            }
            None
        }
        _ => {
            errors.spanned(value, expected);
            None
        }
    }
}

/// The trait that owns `name`, when the derive generates a method of that name.
fn reserved_method(name: &str) -> Option<&'static str> {
    match name {
        "sample_time" | "predict" | "linearize" => Some("nmpc_core::Model"),
        "derivative" => Some("nmpc_core::Dynamics"),
        _ => None,
    }
}

fn integrator_kind(value: &Expr, errors: &mut Errors) -> Option<IntegratorKind> {
    if let Expr::Call(call) = peel(value)
        && let Expr::Path(p) = &*call.func
        && let Some(name) = p.path.get_ident().map(Ident::to_string)
        && INTEGRATORS.contains(&name.as_str())
    {
        let arguments = call.args.to_token_stream().to_string();
        errors.spanned(
            value,
            format!(
                "the integrator takes no arguments: write `integrator = {name}` and give the \
                 other settings as keys of their own (`{arguments}`)"
            ),
        );
        return None;
    }
    let name = match peel(value) {
        Expr::Path(p) if p.qself.is_none() => p.path.get_ident().map(Ident::to_string),
        Expr::Lit(lit) => match &lit.lit {
            Lit::Str(s) if INTEGRATORS.contains(&s.value().as_str()) => {
                errors.spanned(
                    value,
                    format!(
                        "write the integrator without quotes: `integrator = {}`",
                        s.value()
                    ),
                );
                return None;
            }
            _ => None,
        },
        _ => None,
    };
    match name.as_deref() {
        Some("euler") => Some(IntegratorKind::Euler),
        Some("rk4") => Some(IntegratorKind::Rk4),
        Some("discrete") => Some(IntegratorKind::Discrete),
        _ => {
            let shown = value.to_token_stream().to_string().replace(' ', "");
            let aliases = [
                ("explicit_euler", "euler"),
                ("forward_euler", "euler"),
                ("runge_kutta", "rk4"),
                ("rk", "rk4"),
                ("rk45", "rk4"),
                ("runge_kutta_4", "rk4"),
                ("none", "discrete"),
                ("exact", "discrete"),
            ];
            let hint = match closest(&shown, INTEGRATORS, &aliases) {
                Some(s) => format!("; did you mean `{s}`?"),
                None => String::new(),
            };
            errors.spanned(
                value,
                format!(
                    "unknown integrator `{shown}`: expected `euler` (explicit Euler), `rk4` \
                     (classical Runge-Kutta) or `discrete` (the dynamics method already is the \
                     one-step predictor){hint}"
                ),
            );
            None
        }
    }
}

fn substeps_value(value: &Expr, errors: &mut Errors) -> Option<Substeps> {
    let shown = value.to_token_stream().to_string().replace(' ', "");
    let bad = |errors: &mut Errors| {
        errors.spanned(
            value,
            format!(
                "`substeps` is the number of integrator steps per sampling period and must \
                 be a positive integer, found `{shown}`"
            ),
        );
    };
    match peel(value) {
        Expr::Lit(lit) => match &lit.lit {
            Lit::Int(int) => match int.base10_parse::<usize>() {
                Ok(n) if n > 0 => Some(Substeps::Literal(n)),
                _ => {
                    bad(errors);
                    None
                }
            },
            _ => {
                bad(errors);
                None
            }
        },
        Expr::Unary(u) if matches!(u.op, UnOp::Neg(_)) => {
            bad(errors);
            None
        }
        _ => Some(Substeps::Expr(Box::new(value.clone()))),
    }
}

fn sample_time_value(
    value: &Expr,
    field_names: &[String],
    errors: &mut Errors,
) -> Option<TokenStream> {
    let shown = value.to_token_stream().to_string().replace(' ', "");
    match peel(value) {
        Expr::Path(p) if p.qself.is_none() => {
            if let Some(ident) = p.path.get_ident()
                && field_names.iter().any(|f| ident == f)
            {
                errors.spanned(
                    value,
                    format!("`{ident}` is a field: write `sample_time = self.{ident}`"),
                );
                return None;
            }
        }
        Expr::Lit(lit) => match &lit.lit {
            Lit::Float(f)
                if f.base10_parse::<f64>()
                    .is_ok_and(|t| t <= 0.0 || !t.is_finite()) =>
            {
                errors.spanned(
                    value,
                    format!("`sample_time` must be positive, found `{shown}`"),
                );
                return None;
            }
            Lit::Int(_) => {
                errors.spanned(
                    value,
                    format!(
                        "`sample_time` is an `f64` in seconds: write `sample_time = {shown}.0`"
                    ),
                );
                return None;
            }
            _ => {}
        },
        Expr::Unary(u) if matches!(u.op, UnOp::Neg(_)) => {
            errors.spanned(
                value,
                format!("`sample_time` must be positive, found `{shown}`"),
            );
            return None;
        }
        _ => {}
    }
    // Type-checked as f64 at the user's span by the generated `sample_time`.
    let span = value.span();
    Some(quote::quote_spanned!(span=> #value))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions() {
        assert_eq!(closest("state", KEYS, ALIASES), Some("states"));
        assert_eq!(closest("intputs", KEYS, ALIASES), Some("inputs"));
        assert_eq!(closest("dt", KEYS, ALIASES), Some("sample_time"));
        assert_eq!(closest("sampletime", KEYS, ALIASES), Some("sample_time"));
        assert_eq!(closest("Dynamics", KEYS, ALIASES), Some("dynamics"));
        assert_eq!(closest("colour", KEYS, ALIASES), None);
        assert_eq!(closest("rk45", INTEGRATORS, &[]), Some("rk4"));
        assert_eq!(closest("eulr", INTEGRATORS, &[]), Some("euler"));
    }

    #[test]
    fn edit_distances() {
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("ab", "ba"), 1);
        assert_eq!(edit_distance("rk4", "rk4"), 0);
    }
}
