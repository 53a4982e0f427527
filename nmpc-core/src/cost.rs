//! Stage and terminal costs.

use nalgebra::SVector;

use crate::Number;

/// The objective `J = sum_{j=1..Np} l_j(t_j, x_j, u_{j-1}) + l_f(t_Np, x_Np)`.
///
/// Stage `j` (from 1 to the prediction horizon) sees the predicted state
/// `x_j` at time `t_j = t + j T` and the input `u_{j-1}` that led to it; the
/// measured state `x_0` is fixed and carries no cost. Generic over the number
/// type: the solver takes exact gradients and Hessians with dual numbers.
///
/// `Weights` is what a [`crate::WeightScheduler`] produces once per control
/// step (for example the pair `(Q, R)` of the arm's cost).
pub trait Cost<const NX: usize, const NU: usize> {
    /// The weights that parameterise the cost, chosen anew at each control step.
    type Weights: Clone + core::fmt::Debug;

    /// The cost of stage `stage` (1-based), at time `t` (seconds).
    fn stage<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        weights: &Self::Weights,
    ) -> D;

    /// The terminal cost on the last predicted state, added to the last
    /// stage's. Zero unless overridden.
    fn terminal<D: Number>(&self, _t: f64, _x: &SVector<D, NX>, _weights: &Self::Weights) -> D {
        D::from(0.0)
    }

    /// The number of terms of the stage's max part (see [`Cost::max_terms`]);
    /// zero when the stage cost is smooth. Constant for the cost's life.
    fn max_term_count(&self) -> usize {
        0
    }

    /// A non-smooth part of the stage cost, the largest of several smooth
    /// terms: the stage's total cost is `stage(..) + max_k out[k]`.
    ///
    /// A minimum distance over several bodies has a kink where two bodies
    /// are equally close; written as a max of smooth terms (for a decreasing
    /// penalty `phi`, `phi(min_i d_i) = max_i phi(d_i)`), the solver lifts it
    /// into an epigraph variable with one linearised row per term, so every
    /// term is its own piece of the QP instead of a kink in the gradient. The
    /// Hessian model takes the curvature of the currently largest term.
    fn max_terms<D: Number>(
        &self,
        _stage: usize,
        _t: f64,
        _x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _weights: &Self::Weights,
        _out: &mut [D],
    ) {
    }

    /// Term `index` of the max part alone, the same number as
    /// `max_terms(..)[index]`. The Hessian model needs the curvature of only
    /// each stage's largest term, on second-order dual numbers; a cost that
    /// can compute one term on its own saves evaluating all the others
    /// there. `None` (the default) makes the solver evaluate all terms.
    fn max_term<D: Number>(
        &self,
        _stage: usize,
        _t: f64,
        _x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _weights: &Self::Weights,
        _index: usize,
    ) -> Option<D> {
        None
    }

    /// The number of residuals of the least-squares form (see
    /// [`Cost::residuals`]); zero when the cost has none.
    fn residual_count(&self) -> usize {
        0
    }

    /// A least-squares form of the stage cost, `l_j = 1/2 |r_j|^2`, for the
    /// Gauss-Newton Hessian: writes `r_j` into `out` (of length
    /// [`Cost::residual_count`]). Only called when the settings ask for
    /// [`crate::HessianApproximation::GaussNewton`], which then uses the
    /// residuals for value, gradient and Hessian alike; the terminal cost is
    /// still taken from [`Cost::terminal`].
    fn residuals<D: Number>(
        &self,
        _stage: usize,
        _t: f64,
        _x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _weights: &Self::Weights,
        _out: &mut [D],
    ) {
    }
}
