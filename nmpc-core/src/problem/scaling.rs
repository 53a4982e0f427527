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

use crate::problem::cost::Objective;
use crate::{Bounds, Constraint, Error, Linearization, Model, Number, Softening, Stage};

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
    default_softening: Option<Softening>,
) -> Result<Bounds<N>, Error> {
    let mut scaled = Bounds::new(
        "scaled",
        bounds.lower().component_div(factors),
        bounds.upper().component_div(factors),
    )?;
    // A soft side's price is per user unit: per solver unit it is the
    // factor times as much.
    let Some(default) = default_softening else {
        return Ok(scaled);
    };
    // Soft sides of one price share a slack per stage (their largest
    // violation is charged): in the solver's units they must keep one price,
    // so their states need one factor.
    let mut classes: Vec<(f64, f64, usize)> = Vec::new();
    for i in 0..N {
        for (bound, side) in [
            (bounds.lower()[i], bounds.lower_softening(i)),
            (bounds.upper()[i], bounds.upper_softening(i)),
        ] {
            let Softening::Soft { penalty } = side.unwrap_or(default) else {
                continue;
            };
            if !bound.is_finite() {
                continue;
            }
            match classes.iter().find(|c| c.0 == penalty) {
                Some(&(_, factor, j)) if factor != factors[i] => {
                    return Err(Error::InvalidSetting {
                        name: "scaling",
                        value: format!(
                            "states {j} and {i}: one soft-bound penalty {penalty}, factors {factor} and {}",
                            factors[i]
                        ),
                        reason: "soft state-bound sides of one penalty share a slack and need one \
                                 scale factor: give them one factor, or different penalties",
                    });
                }
                Some(_) => {}
                None => classes.push((penalty, factors[i], i)),
            }
        }
    }
    for i in 0..N {
        let scale = |s: Softening| match s {
            Softening::Soft { penalty } => Softening::Soft {
                penalty: penalty * factors[i],
            },
            hard => hard,
        };
        let lower = scale(bounds.lower_softening(i).unwrap_or(default));
        let upper = scale(bounds.upper_softening(i).unwrap_or(default));
        scaled = scaled.with_softening(i, true, false, lower)?;
        scaled = scaled.with_softening(i, false, true, upper)?;
    }
    Ok(scaled)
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

    fn continuous_dynamics(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Option<SVector<f64, NX>> {
        let Some(s) = self.scale else {
            return self.inner.continuous_dynamics(x, u);
        };
        let f = self
            .inner
            .continuous_dynamics(&s.x_to_user(x), &s.u_to_user(u))?;
        Some(f.component_mul(&s.x_inv))
    }
}

/// The user's objective at the unscaled arguments.
pub(crate) struct ScaledCost<'a, O, const NX: usize, const NU: usize> {
    pub inner: O,
    pub scale: Option<&'a Scaling<NX, NU>>,
}

/// Calls `f` with the stage in user units.
fn in_user_units<D: Number, R, const NX: usize, const NU: usize>(
    scale: Option<&Scaling<NX, NU>>,
    stage: &Stage<'_, D, NX, NU>,
    f: impl FnOnce(&Stage<'_, D, NX, NU>) -> R,
) -> R {
    match scale {
        None => f(stage),
        Some(s) => {
            let (x, u, u_prev) = (s.x_user(stage.x), s.u_user(stage.u), s.u_user(stage.u_prev));
            f(&Stage::new(stage.index, stage.t, &x, &u, &u_prev))
        }
    }
}

impl<O: Objective<NX, NU>, const NX: usize, const NU: usize> Objective<NX, NU>
    for ScaledCost<'_, O, NX, NU>
{
    type Weights = O::Weights;

    fn stage<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &O::Weights) -> D {
        in_user_units(self.scale, stage, |s| self.inner.stage(s, w))
    }

    fn terminal<D: Number>(&self, t: f64, x: &SVector<D, NX>, w: &O::Weights) -> D {
        match self.scale {
            Some(s) => self.inner.terminal(t, &s.x_user(x), w),
            None => self.inner.terminal(t, x, w),
        }
    }

    fn uses_previous_input(&self) -> bool {
        self.inner.uses_previous_input()
    }

    fn residuals<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &O::Weights, out: &mut [D]) {
        in_user_units(self.scale, stage, |s| self.inner.residuals(s, w, out));
    }

    fn max_terms<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &O::Weights, out: &mut [D]) {
        in_user_units(self.scale, stage, |s| self.inner.max_terms(s, w, out));
    }

    fn max_term<D: Number>(
        &self,
        stage: &Stage<'_, D, NX, NU>,
        w: &O::Weights,
        index: usize,
    ) -> Option<D> {
        in_user_units(self.scale, stage, |s| self.inner.max_term(s, w, index))
    }
}

/// The user's constraints at the unscaled arguments, with whether they
/// read the previous input (declared or found out).
pub(crate) struct ScaledConstraints<'a, G, const NX: usize, const NU: usize> {
    pub inner: G,
    pub scale: Option<&'a Scaling<NX, NU>>,
    pub previous: bool,
}

impl<G: Constraint<NX, NU>, const NX: usize, const NU: usize> Constraint<NX, NU>
    for ScaledConstraints<'_, G, NX, NU>
{
    fn count(&self) -> usize {
        self.inner.count()
    }

    fn softening(&self, row: usize) -> Option<Softening> {
        self.inner.softening(row)
    }

    fn evaluate<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, out: &mut [D]) {
        in_user_units(self.scale, stage, |s| self.inner.evaluate(s, out));
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(self.previous)
    }
}
