//! Nonlinear stage constraints.

use nalgebra::SVector;

use crate::Number;

/// Nonlinear stage constraints `g_j(t_j, x_j, u_{j-1}) <= 0`, for stages
/// `j = 1..=Np` (the same convention as [`crate::Cost::stage`]).
///
/// Simple bounds on inputs and states do not belong here: they are set on the
/// builder ([`crate::ControllerBuilder::input_bounds`],
/// [`crate::ControllerBuilder::state_bounds`]) and cost nothing to linearise.
/// Constraints are hard or softened with slacks and an exact penalty, as the
/// settings say ([`crate::Settings::constraint_softening`]).
pub trait Constraint<const NX: usize, const NU: usize> {
    /// The number of constraints per stage; constant for the controller's life.
    fn count(&self) -> usize;

    /// Writes `g_j` into `out` (of length [`Constraint::count`]); a value
    /// `<= 0` is satisfied.
    fn evaluate<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        out: &mut [D],
    );
}

/// No nonlinear constraints: the default of the builder.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoConstraints;

impl<const NX: usize, const NU: usize> Constraint<NX, NU> for NoConstraints {
    fn count(&self) -> usize {
        0
    }

    fn evaluate<D: Number>(
        &self,
        _stage: usize,
        _t: f64,
        _x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _out: &mut [D],
    ) {
    }
}

/// Two sets of constraints, stacked: the first's rows, then the second's.
impl<A, B, const NX: usize, const NU: usize> Constraint<NX, NU> for (A, B)
where
    A: Constraint<NX, NU>,
    B: Constraint<NX, NU>,
{
    fn count(&self) -> usize {
        self.0.count() + self.1.count()
    }

    fn evaluate<D: Number>(
        &self,
        stage: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        out: &mut [D],
    ) {
        let (first, second) = out.split_at_mut(self.0.count());
        self.0.evaluate(stage, t, x, u, first);
        self.1.evaluate(stage, t, x, u, second);
    }
}
