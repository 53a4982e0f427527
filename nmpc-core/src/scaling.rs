//! Per-variable scaling: the solver works in `x_s = x / s_x`, `u_s = u / s_u`
//! while the user's model, cost, constraints and bounds stay in user units.
//!
//! Adapters wrap the user's pieces for the solver: the model predicts
//! `x_s+ = F(S_x x_s, S_u u_s) / s_x` (Jacobians `S_x^-1 A S_x` and
//! `S_x^-1 B S_u`), the cost and the constraints are evaluated at the
//! unscaled arguments (so their values, and the penalties on constraint
//! violations, keep their units), and the bounds are divided by the factors.
//! Without scaling each adapter passes straight through.

use nalgebra::SVector;

use crate::{Bounds, Constraint, Cost, Error, Linearization, Model, Number};

/// The scale factors of states and inputs, validated positive and finite,
/// with their reciprocals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Scaling<const NX: usize, const NU: usize> {
    x: SVector<f64, NX>,
    u: SVector<f64, NU>,
    x_inv: SVector<f64, NX>,
    u_inv: SVector<f64, NU>,
}

fn check<const N: usize>(name: &'static str, s: &SVector<f64, N>) -> Result<(), Error> {
    match s.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
        Some(i) => Err(Error::InvalidSetting {
            name,
            value: format!("{} at index {i}", s[i]),
            reason: "a scale factor must be positive and finite",
        }),
        None => Ok(()),
    }
}

impl<const NX: usize, const NU: usize> Scaling<NX, NU> {
    /// Validates the factors.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`x_scale` or `u_scale`) naming the first
    /// factor that is not positive and finite.
    pub fn new(x: SVector<f64, NX>, u: SVector<f64, NU>) -> Result<Self, Error> {
        check("x_scale", &x)?;
        check("u_scale", &u)?;
        Ok(Self {
            x,
            u,
            x_inv: x.map(f64::recip),
            u_inv: u.map(f64::recip),
        })
    }

    /// The state factors.
    pub fn x(&self) -> &SVector<f64, NX> {
        &self.x
    }

    /// The input factors.
    pub fn u(&self) -> &SVector<f64, NU> {
        &self.u
    }

    pub fn x_to_solver(&self, x: &SVector<f64, NX>) -> SVector<f64, NX> {
        x.component_mul(&self.x_inv)
    }

    pub fn x_to_user(&self, x: &SVector<f64, NX>) -> SVector<f64, NX> {
        x.component_mul(&self.x)
    }

    pub fn u_to_solver(&self, u: &SVector<f64, NU>) -> SVector<f64, NU> {
        u.component_mul(&self.u_inv)
    }

    pub fn u_to_user(&self, u: &SVector<f64, NU>) -> SVector<f64, NU> {
        u.component_mul(&self.u)
    }

    fn x_user<D: Number>(&self, x: &SVector<D, NX>) -> SVector<D, NX> {
        SVector::from_fn(|i, _| x[i] * self.x[i])
    }

    fn u_user<D: Number>(&self, u: &SVector<D, NU>) -> SVector<D, NU> {
        SVector::from_fn(|i, _| u[i] * self.u[i])
    }
}

/// Bounds divided by positive factors (infinite sides stay infinite).
pub(crate) fn scale_bounds<const N: usize>(
    bounds: &Bounds<N>,
    factors: &SVector<f64, N>,
) -> Result<Bounds<N>, Error> {
    let kind = "scaled";
    Bounds::new(
        kind,
        bounds.lower().component_div(factors),
        bounds.upper().component_div(factors),
    )
}

/// The user's model seen in the solver's variables.
pub(crate) struct ScaledModel<'a, M, const NX: usize, const NU: usize> {
    pub inner: &'a M,
    pub scale: Option<&'a Scaling<NX, NU>>,
}

impl<M: Model<NX, NU>, const NX: usize, const NU: usize> Model<NX, NU>
    for ScaledModel<'_, M, NX, NU>
{
    fn sample_time(&self) -> f64 {
        self.inner.sample_time()
    }

    fn predict<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, NU>) -> SVector<D, NX> {
        let Some(s) = self.scale else {
            return self.inner.predict(x, u);
        };
        let next = self.inner.predict(&s.x_user(x), &s.u_user(u));
        SVector::from_fn(|i, _| next[i] * s.x_inv[i])
    }

    fn linearize(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> Linearization<NX, NU> {
        let Some(s) = self.scale else {
            return self.inner.linearize(x, u);
        };
        let lin = self.inner.linearize(&s.x_to_user(x), &s.u_to_user(u));
        Linearization {
            next: lin.next.component_mul(&s.x_inv),
            a: lin.a.map_with_location(|i, j, v| v * s.x_inv[i] * s.x[j]),
            b: lin.b.map_with_location(|i, j, v| v * s.x_inv[i] * s.u[j]),
        }
    }
}

/// The user's cost at the unscaled arguments.
pub(crate) struct ScaledCost<'a, C, const NX: usize, const NU: usize> {
    pub inner: &'a C,
    pub scale: Option<&'a Scaling<NX, NU>>,
}

impl<C, const NX: usize, const NU: usize> ScaledCost<'_, C, NX, NU> {
    fn user<D: Number>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
    ) -> (SVector<D, NX>, SVector<D, NU>) {
        match self.scale {
            Some(s) => (s.x_user(x), s.u_user(u)),
            None => (*x, *u),
        }
    }
}

impl<C: Cost<NX, NU>, const NX: usize, const NU: usize> Cost<NX, NU> for ScaledCost<'_, C, NX, NU> {
    type Weights = C::Weights;

    fn stage<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        w: &C::Weights,
    ) -> D {
        let (x, u) = self.user(x, u);
        self.inner.stage(stage, t, &x, &u, w)
    }

    fn terminal<D: Number>(&self, t: f64, x: &SVector<D, NX>, w: &C::Weights) -> D {
        match self.scale {
            Some(s) => self.inner.terminal(t, &s.x_user(x), w),
            None => self.inner.terminal(t, x, w),
        }
    }

    fn max_term_count(&self) -> usize {
        self.inner.max_term_count()
    }

    fn max_terms<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        w: &C::Weights,
        out: &mut [D],
    ) {
        let (x, u) = self.user(x, u);
        self.inner.max_terms(stage, t, &x, &u, w, out);
    }

    fn max_term<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        w: &C::Weights,
        index: usize,
    ) -> Option<D> {
        let (x, u) = self.user(x, u);
        self.inner.max_term(stage, t, &x, &u, w, index)
    }

    fn residual_count(&self) -> usize {
        self.inner.residual_count()
    }

    fn residuals<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        w: &C::Weights,
        out: &mut [D],
    ) {
        let (x, u) = self.user(x, u);
        self.inner.residuals(stage, t, &x, &u, w, out);
    }
}

/// The user's constraints at the unscaled arguments.
pub(crate) struct ScaledConstraints<'a, G, const NX: usize, const NU: usize> {
    pub inner: &'a G,
    pub scale: Option<&'a Scaling<NX, NU>>,
}

impl<G: Constraint<NX, NU>, const NX: usize, const NU: usize> Constraint<NX, NU>
    for ScaledConstraints<'_, G, NX, NU>
{
    fn count(&self) -> usize {
        self.inner.count()
    }

    fn evaluate<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        out: &mut [D],
    ) {
        match self.scale {
            Some(s) => self
                .inner
                .evaluate(stage, t, &s.x_user(x), &s.u_user(u), out),
            None => self.inner.evaluate(stage, t, x, u, out),
        }
    }
}
