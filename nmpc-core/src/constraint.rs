//! Nonlinear stage constraints.

use nalgebra::SVector;

use crate::Number;

/// Nonlinear stage constraints `g_j(t_j, x_j, u_{j-1}) <= 0`, for stages
/// `j = 1..=Np` (the same convention as [`crate::Cost::stage`]).
///
/// Simple bounds on inputs and states do not belong here: they are set on the
/// builder ([`crate::ControllerBuilder::input_bounds`],
/// [`crate::ControllerBuilder::state_bounds`]) and cost nothing to linearise.
/// Constraints are hard or softened with slacks and an exact penalty: each
/// row as [`Constraint::softening`] says, by default as the settings say
/// ([`crate::Settings::constraint_softening`]).
pub trait Constraint<const NX: usize, const NU: usize> {
    /// The number of constraints per stage; constant for the controller's life.
    fn count(&self) -> usize;

    /// Row `row`'s own softening (the same at every stage), or `None` (the
    /// default) for the settings' [`crate::Settings::constraint_softening`].
    ///
    /// At a stage, the soft rows with the same penalty share one slack: they
    /// cost `penalty * (their largest violation)`, an exact L1 penalty per
    /// stage and price (exact once the penalty exceeds the sum of their
    /// multipliers). Rows with different penalties are priced separately, so
    /// that the cheaper one gives way first. Read once, when the controller
    /// is built.
    ///
    /// ```
    /// use nmpc_core::{Constraint, Number, Softening, nalgebra::SVector};
    ///
    /// /// `x0 <= 1` at 10 per unit of violation, `x1 <= 1` hard.
    /// struct Limits;
    ///
    /// impl Constraint<2, 1> for Limits {
    ///     fn count(&self) -> usize {
    ///         2
    ///     }
    ///     fn softening(&self, row: usize) -> Option<Softening> {
    ///         Some(if row == 0 { Softening::Soft { penalty: 10.0 } } else { Softening::Hard })
    ///     }
    ///     fn evaluate<D: Number>(
    ///         &self,
    ///         _stage: usize,
    ///         _t: f64,
    ///         x: &SVector<D, 2>,
    ///         _u: &SVector<D, 1>,
    ///         out: &mut [D],
    ///     ) {
    ///         out[0] = x[0].clone() - 1.0;
    ///         out[1] = x[1].clone() - 1.0;
    ///     }
    /// }
    /// # assert_eq!(Constraint::<2, 1>::softening(&Limits, 1), Some(Softening::Hard));
    /// ```
    fn softening(&self, row: usize) -> Option<crate::Softening> {
        let _ = row;
        None
    }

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

    fn softening(&self, row: usize) -> Option<crate::Softening> {
        let first = self.0.count();
        if row < first {
            self.0.softening(row)
        } else {
            self.1.softening(row - first)
        }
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
