//! Stage and terminal costs, and the capabilities a cost may add: a
//! least-squares form ([`LeastSquares`]) and a max part ([`MaxTerms`]).
//!
//! # Capabilities
//!
//! [`Cost`] holds what every cost has. A least-squares form and a max part
//! are capabilities of their own, one trait each, which the solver uses only
//! when the builder is told to:
//! [`crate::ControllerBuilder::gauss_newton`] exists only when the cost
//! implements [`LeastSquares`], and [`crate::ControllerBuilder::max_terms`]
//! only when it implements [`MaxTerms`]. The solver cannot ask at run time
//! whether a type implements a trait, so the builder's call records the
//! choice in the controller's type (its last parameter, one of [`Plain`],
//! [`WithResiduals`], [`WithMaxTerms`], [`WithResidualsAndMaxTerms`]).
//! Gauss-Newton without residuals thus does not compile through the builder;
//! settings that ask for [`crate::HessianApproximation::GaussNewton`]
//! without [`crate::ControllerBuilder::gauss_newton`] fail at
//! [`crate::ControllerBuilder::build`] with an error naming it. A max part
//! the builder was not told about is not part of the objective: the cost's
//! [`Cost::stage`] is then all the solver sees.

use std::marker::PhantomData;

use nalgebra::SVector;

use crate::{Number, Stage};

/// The objective `J = sum_{j=1..Np} l_j(stage_j) + l_f(t_Np, x_Np)`.
///
/// Stage `j` (from 1 to the prediction horizon) sees a [`Stage`]: the
/// predicted state `x_j` at time `t_j = t + j T`, the input `u_{j-1}` that
/// led to it and the input before, `u_{j-2}` (for `j = 1` the last applied
/// input), so an input-move penalty is an ordinary term. The measured state
/// `x_0` is fixed and carries no cost. Generic over the number type: the
/// solver takes exact gradients and Hessians with dual numbers (see
/// [`Number`] for writing constants: `D::from(c) - x`, not `c - x`).
///
/// `Weights` is what a [`crate::WeightScheduler`] produces once per control
/// step (for example the pair `(Q, R)` of the arm's cost).
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::{Cost, Number, Stage};
///
/// /// Track a set point, penalise input moves by the weight.
/// struct SetPoint(f64);
///
/// impl Cost<1, 1> for SetPoint {
///     type Weights = f64;
///     fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, rate_weight: &f64) -> D {
///         let e = s.x[0] - self.0;
///         let du = s.du()[0];
///         e * e + du * du * *rate_weight
///     }
/// }
///
/// let (x, u, u_prev) = (SVector::from([3.0]), SVector::from([1.0]), SVector::from([0.5]));
/// let l = SetPoint(1.0).stage(&Stage::new(1, 0.0, &x, &u, &u_prev), &2.0);
/// assert_eq!(l, 4.0 + 0.25 * 2.0);
/// ```
pub trait Cost<const NX: usize, const NU: usize> {
    /// The weights that parameterise the cost, chosen anew at each control step.
    type Weights: Clone + core::fmt::Debug;

    /// The cost of one stage.
    fn stage<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, weights: &Self::Weights) -> D;

    /// The terminal cost on the last predicted state `x` at the last stage's
    /// time `t`, added to the last stage's. Zero unless overridden.
    fn terminal<D: Number>(&self, _t: f64, _x: &SVector<D, NX>, _weights: &Self::Weights) -> D {
        D::from(0.0)
    }

    /// Whether the stage cost (and its residuals and max part, if any)
    /// depends on [`Stage::u_prev`]: `None` (the default) lets the
    /// controller find out at its first step, by probing the derivatives
    /// with respect to `u_prev` at points around the measured state and the
    /// initial input (exactly zero at every probe: it does not read it).
    /// `Some(..)` declares it and skips the probe; declare `Some(true)` for
    /// a cost that reads `u_prev` only in a region the probes may miss (a
    /// branch on the state, say). Where the cost does not read `u_prev`,
    /// the solver treats it as a constant: it takes no derivatives with
    /// respect to it, and multiple shooting's QP keeps the smaller pattern
    /// without the blocks that couple neighbouring inputs.
    fn uses_previous_input(&self) -> Option<bool> {
        None
    }
}

/// A least-squares form of the stage cost, `l_j = 1/2 |r_j|^2`, for the
/// Gauss-Newton Hessian.
///
/// Used only when the builder is told so with
/// [`crate::ControllerBuilder::gauss_newton`] (which selects
/// [`crate::HessianApproximation::GaussNewton`]); the solver then takes
/// value, gradient and Hessian of the stages from the residuals alone (not
/// from [`Cost::stage`], which should be the same function), and the
/// terminal cost from [`Cost::terminal`].
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::{Bounds, Controller, Cost, Fixed, LeastSquares, Model, Number, Settings, Stage};
///
/// /// x(k+1) = x(k) + u(k).
/// struct Integrator;
/// impl Model<1, 1> for Integrator {
///     fn sample_time(&self) -> f64 { 0.1 }
///     fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
///         x + u
///     }
/// }
///
/// struct Regulate;
/// impl Cost<1, 1> for Regulate {
///     type Weights = ();
///     fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &()) -> D {
///         (s.x[0] * s.x[0] + s.u[0] * s.u[0]) * 0.5
///     }
/// }
/// impl LeastSquares<1, 1> for Regulate {
///     fn residual_count(&self) -> usize { 2 }
///     fn residuals<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &(), out: &mut [D]) {
///         out[0] = s.x[0];
///         out[1] = s.u[0];
///     }
/// }
///
/// let mut controller = Controller::builder(Integrator, Regulate, Fixed(()))
///     .settings(Settings::with_horizons(10, 10))
///     .gauss_newton()
///     .build()?;
/// let step = controller.step(0.0, &SVector::from([1.0]))?;
/// assert!(step.input[0] < 0.0);
/// # Ok::<(), nmpc_core::Error>(())
/// ```
pub trait LeastSquares<const NX: usize, const NU: usize>: Cost<NX, NU> {
    /// The number of residuals; constant for the cost's life.
    fn residual_count(&self) -> usize;

    /// Writes `r_j` into `out` (of length [`LeastSquares::residual_count`]).
    fn residuals<D: Number>(
        &self,
        stage: &Stage<'_, D, NX, NU>,
        weights: &Self::Weights,
        out: &mut [D],
    );
}

/// A non-smooth part of the stage cost, the largest of several smooth terms:
/// the stage's total cost is `stage(..) + max_k out[k]`.
///
/// A minimum distance over several bodies has a kink where two bodies are
/// equally close; written as a max of smooth terms (for a decreasing penalty
/// `phi`, `phi(min_i d_i) = max_i phi(d_i)`), the solver lifts it into an
/// epigraph variable with one linearised row per term, so every term is its
/// own piece of the QP instead of a kink in the gradient. The Hessian model
/// takes the curvature of the currently largest term.
///
/// Hand the max part in with [`crate::ControllerBuilder::max_terms`]; a
/// controller built without that call does not see it.
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::{Controller, Cost, Fixed, MaxTerms, Model, Number, Settings, Stage};
///
/// struct Integrator;
/// impl Model<1, 1> for Integrator {
///     fn sample_time(&self) -> f64 { 0.1 }
///     fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
///         x + u
///     }
/// }
///
/// /// `u^2 + max(x - 1, 1 - x)`: an absolute deviation from 1.
/// struct Deviation;
/// impl Cost<1, 1> for Deviation {
///     type Weights = ();
///     fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &()) -> D {
///         s.u[0] * s.u[0]
///     }
/// }
/// impl MaxTerms<1, 1> for Deviation {
///     fn max_term_count(&self) -> usize { 2 }
///     fn max_terms<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &(), out: &mut [D]) {
///         out[0] = s.x[0] - 1.0;
///         out[1] = D::from(1.0) - s.x[0];
///     }
/// }
///
/// let mut controller = Controller::builder(Integrator, Deviation, Fixed(()))
///     .settings(Settings::with_horizons(5, 5))
///     .max_terms()
///     .build()?;
/// let step = controller.step(0.0, &SVector::from([0.0]))?;
/// assert!(step.input[0] > 0.0);
/// # Ok::<(), nmpc_core::Error>(())
/// ```
pub trait MaxTerms<const NX: usize, const NU: usize>: Cost<NX, NU> {
    /// The number of terms of the stage's max part; constant for the cost's
    /// life (zero: no max part).
    fn max_term_count(&self) -> usize;

    /// Writes the terms into `out` (of length [`MaxTerms::max_term_count`]).
    fn max_terms<D: Number>(
        &self,
        stage: &Stage<'_, D, NX, NU>,
        weights: &Self::Weights,
        out: &mut [D],
    );

    /// Term `index` of the max part alone, the same number as
    /// `max_terms(..)[index]`. The Hessian model needs the curvature of only
    /// each stage's largest term, on second-order dual numbers; a cost that
    /// can compute one term on its own saves evaluating all the others
    /// there, and multiple shooting then differentiates that term in only
    /// the states it reads (found by a first-order pass). `None` (the
    /// default) makes the solver evaluate all terms over all states.
    fn max_term<D: Number>(
        &self,
        _stage: &Stage<'_, D, NX, NU>,
        _weights: &Self::Weights,
        _index: usize,
    ) -> Option<D> {
        None
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Plain {}
    impl Sealed for super::WithResiduals {}
    impl Sealed for super::WithMaxTerms {}
    impl Sealed for super::WithResidualsAndMaxTerms {}
}

/// Which of a cost's capabilities the solver uses: the last type parameter
/// of [`crate::Controller`], set by the builder's
/// [`crate::ControllerBuilder::gauss_newton`] and
/// [`crate::ControllerBuilder::max_terms`]. Implemented by [`Plain`],
/// [`WithResiduals`], [`WithMaxTerms`] and [`WithResidualsAndMaxTerms`]
/// only.
pub trait CostParts<const NX: usize, const NU: usize, C: Cost<NX, NU>>: sealed::Sealed {
    /// Whether the least-squares residuals are in use.
    const RESIDUALS: bool;

    /// The number of residuals in use (0 without them).
    fn residual_count(_cost: &C) -> usize {
        0
    }

    /// The residuals (nothing without them).
    fn residuals<D: Number>(
        _cost: &C,
        _stage: &Stage<'_, D, NX, NU>,
        _weights: &C::Weights,
        _out: &mut [D],
    ) {
    }

    /// The number of max terms in use (0 without a max part).
    fn max_term_count(_cost: &C) -> usize {
        0
    }

    /// The max terms (nothing without a max part).
    fn max_terms<D: Number>(
        _cost: &C,
        _stage: &Stage<'_, D, NX, NU>,
        _weights: &C::Weights,
        _out: &mut [D],
    ) {
    }

    /// One max term (none without a max part).
    fn max_term<D: Number>(
        _cost: &C,
        _stage: &Stage<'_, D, NX, NU>,
        _weights: &C::Weights,
        _index: usize,
    ) -> Option<D> {
        None
    }
}

/// The cost's [`Cost::stage`] and [`Cost::terminal`] only (the builder's default).
#[derive(Clone, Copy, Debug, Default)]
pub struct Plain;

/// The cost and its [`LeastSquares`] residuals.
#[derive(Clone, Copy, Debug, Default)]
pub struct WithResiduals;

/// The cost and its [`MaxTerms`] part.
#[derive(Clone, Copy, Debug, Default)]
pub struct WithMaxTerms;

/// The cost, its [`LeastSquares`] residuals and its [`MaxTerms`] part.
#[derive(Clone, Copy, Debug, Default)]
pub struct WithResidualsAndMaxTerms;

impl<const NX: usize, const NU: usize, C: Cost<NX, NU>> CostParts<NX, NU, C> for Plain {
    const RESIDUALS: bool = false;
}

impl<const NX: usize, const NU: usize, C: LeastSquares<NX, NU>> CostParts<NX, NU, C>
    for WithResiduals
{
    const RESIDUALS: bool = true;
    fn residual_count(cost: &C) -> usize {
        cost.residual_count()
    }
    fn residuals<D: Number>(
        cost: &C,
        stage: &Stage<'_, D, NX, NU>,
        weights: &C::Weights,
        out: &mut [D],
    ) {
        cost.residuals(stage, weights, out);
    }
}

impl<const NX: usize, const NU: usize, C: MaxTerms<NX, NU>> CostParts<NX, NU, C> for WithMaxTerms {
    const RESIDUALS: bool = false;
    fn max_term_count(cost: &C) -> usize {
        cost.max_term_count()
    }
    fn max_terms<D: Number>(
        cost: &C,
        stage: &Stage<'_, D, NX, NU>,
        weights: &C::Weights,
        out: &mut [D],
    ) {
        cost.max_terms(stage, weights, out);
    }
    fn max_term<D: Number>(
        cost: &C,
        stage: &Stage<'_, D, NX, NU>,
        weights: &C::Weights,
        index: usize,
    ) -> Option<D> {
        cost.max_term(stage, weights, index)
    }
}

impl<const NX: usize, const NU: usize, C> CostParts<NX, NU, C> for WithResidualsAndMaxTerms
where
    C: LeastSquares<NX, NU> + MaxTerms<NX, NU>,
{
    const RESIDUALS: bool = true;
    fn residual_count(cost: &C) -> usize {
        cost.residual_count()
    }
    fn residuals<D: Number>(
        cost: &C,
        stage: &Stage<'_, D, NX, NU>,
        weights: &C::Weights,
        out: &mut [D],
    ) {
        cost.residuals(stage, weights, out);
    }
    fn max_term_count(cost: &C) -> usize {
        cost.max_term_count()
    }
    fn max_terms<D: Number>(
        cost: &C,
        stage: &Stage<'_, D, NX, NU>,
        weights: &C::Weights,
        out: &mut [D],
    ) {
        cost.max_terms(stage, weights, out);
    }
    fn max_term<D: Number>(
        cost: &C,
        stage: &Stage<'_, D, NX, NU>,
        weights: &C::Weights,
        index: usize,
    ) -> Option<D> {
        cost.max_term(stage, weights, index)
    }
}

/// Everything the solver evaluates of an objective: a cost with the parts
/// the builder enabled.
pub(crate) trait Objective<const NX: usize, const NU: usize> {
    type Weights;
    fn stage<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, weights: &Self::Weights) -> D;
    fn terminal<D: Number>(&self, t: f64, x: &SVector<D, NX>, weights: &Self::Weights) -> D;
    fn uses_previous_input(&self) -> bool;
    fn residuals<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &Self::Weights, out: &mut [D]);
    fn max_terms<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &Self::Weights, out: &mut [D]);
    fn max_term<D: Number>(
        &self,
        stage: &Stage<'_, D, NX, NU>,
        w: &Self::Weights,
        index: usize,
    ) -> Option<D>;
}

/// A cost seen through the parts `P` that the builder enabled, with
/// whether it reads the previous input (declared or found out).
pub(crate) struct Parted<'a, C, P> {
    cost: &'a C,
    parts: PhantomData<P>,
    previous: bool,
}

impl<'a, C, P> Parted<'a, C, P> {
    pub fn new(cost: &'a C, previous: bool) -> Self {
        Self {
            cost,
            parts: PhantomData,
            previous,
        }
    }
}

impl<const NX: usize, const NU: usize, C, P> Objective<NX, NU> for Parted<'_, C, P>
where
    C: Cost<NX, NU>,
    P: CostParts<NX, NU, C>,
{
    type Weights = C::Weights;
    #[inline]
    fn stage<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, weights: &C::Weights) -> D {
        self.cost.stage(stage, weights)
    }
    #[inline]
    fn terminal<D: Number>(&self, t: f64, x: &SVector<D, NX>, weights: &C::Weights) -> D {
        self.cost.terminal(t, x, weights)
    }
    #[inline]
    fn uses_previous_input(&self) -> bool {
        self.previous
    }
    #[inline]
    fn residuals<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &C::Weights, out: &mut [D]) {
        P::residuals(self.cost, stage, w, out);
    }
    #[inline]
    fn max_terms<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, w: &C::Weights, out: &mut [D]) {
        P::max_terms(self.cost, stage, w, out);
    }
    #[inline]
    fn max_term<D: Number>(
        &self,
        stage: &Stage<'_, D, NX, NU>,
        w: &C::Weights,
        index: usize,
    ) -> Option<D> {
        P::max_term(self.cost, stage, w, index)
    }
}
