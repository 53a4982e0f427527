//! Nonlinear stage constraints.

use nalgebra::SVector;

use crate::{Number, Stage};

/// Nonlinear stage constraints `g_j(stage_j) <= 0`, for stages `j = 1..=Np`
/// (the same [`Stage`] view as [`crate::Cost::stage`]).
///
/// Simple bounds on inputs and states do not belong here: they are set on the
/// builder ([`crate::ControllerBuilder::input_bounds`],
/// [`crate::ControllerBuilder::state_bounds`]) and cost nothing to linearise;
/// so are bounds on the input moves
/// ([`crate::ControllerBuilder::input_rate_bounds`]). Constraints are hard or
/// softened with slacks and an exact penalty: each row as
/// [`Constraint::softening`] says, by default as the settings say
/// ([`crate::Settings::constraint_softening`]).
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::{Constraint, Number, Stage};
///
/// /// Keep the state inside the unit disc.
/// struct Disc;
///
/// impl Constraint<2, 1> for Disc {
///     fn count(&self) -> usize {
///         1
///     }
///     fn evaluate<D: Number>(&self, s: &Stage<'_, D, 2, 1>, out: &mut [D]) {
///         out[0] = s.x[0] * s.x[0] + s.x[1] * s.x[1] - 1.0;
///     }
///     fn uses_previous_input(&self) -> Option<bool> {
///         Some(false)
///     }
/// }
///
/// let (x, u) = (SVector::<f64, 2>::from([0.6, 0.8]), SVector::<f64, 1>::from([0.0]));
/// let mut g = [0.0f64];
/// Disc.evaluate(&Stage::new(1, 0.0, &x, &u, &u), &mut g);
/// assert!(g[0].abs() < 1e-12);
/// ```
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
    /// use nmpc_core::{Constraint, Number, Softening, Stage};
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
    ///     fn evaluate<D: Number>(&self, s: &Stage<'_, D, 2, 1>, out: &mut [D]) {
    ///         out[0] = s.x[0] - 1.0;
    ///         out[1] = s.x[1] - 1.0;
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
    fn evaluate<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, out: &mut [D]);

    /// Whether the constraints depend on [`Stage::u_prev`]: `None` (the
    /// default) lets the controller find out at its first step by probing
    /// the rows' derivatives, `Some(..)` declares it, as
    /// [`crate::Cost::uses_previous_input`] describes. Where they do not
    /// read it, the solver treats `u_prev` as a constant (no derivatives
    /// with respect to it).
    fn uses_previous_input(&self) -> Option<bool> {
        None
    }
}

/// No nonlinear constraints: the default of the builder.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoConstraints;

impl<const NX: usize, const NU: usize> Constraint<NX, NU> for NoConstraints {
    fn count(&self) -> usize {
        0
    }

    fn evaluate<D: Number>(&self, _stage: &Stage<'_, D, NX, NU>, _out: &mut [D]) {}

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

impl<G: Constraint<NX, NU>, const NX: usize, const NU: usize> Constraint<NX, NU> for &G {
    fn count(&self) -> usize {
        (**self).count()
    }

    fn evaluate<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, out: &mut [D]) {
        (**self).evaluate(stage, out);
    }

    fn softening(&self, row: usize) -> Option<crate::Softening> {
        (**self).softening(row)
    }

    fn uses_previous_input(&self) -> Option<bool> {
        (**self).uses_previous_input()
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

    fn evaluate<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, out: &mut [D]) {
        let (first, second) = out.split_at_mut(self.0.count());
        self.0.evaluate(stage, first);
        self.1.evaluate(stage, second);
    }

    /// Declared when both are, or when either declares it reads it.
    fn uses_previous_input(&self) -> Option<bool> {
        match (self.0.uses_previous_input(), self.1.uses_previous_input()) {
            (Some(true), _) | (_, Some(true)) => Some(true),
            (Some(false), Some(false)) => Some(false),
            _ => None,
        }
    }
}

/// Bounds on the input moves, `|u_{j-1,i} - u_{j-2,i}| <= du_max_i`, as
/// stage constraints: for each component with a finite bound the rows
/// `du - du_max <= 0` and `-du - du_max <= 0`, after the user's rows, each
/// softened as the builder was told.
#[derive(Clone, Debug, Default)]
pub(crate) struct InputRate<const NU: usize> {
    /// The bounded components and their bounds.
    bounded: Vec<(usize, f64)>,
    /// How every row is enforced.
    softening: Option<crate::Softening>,
}

impl<const NU: usize> InputRate<NU> {
    pub fn new(max_rate: &SVector<f64, NU>, softening: crate::Softening) -> Self {
        Self {
            softening: Some(softening),
            bounded: max_rate
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(i, v)| (i, *v))
                .collect(),
        }
    }
}

impl<const NX: usize, const NU: usize> Constraint<NX, NU> for InputRate<NU> {
    fn count(&self) -> usize {
        2 * self.bounded.len()
    }

    fn softening(&self, _row: usize) -> Option<crate::Softening> {
        self.softening
    }

    fn evaluate<D: Number>(&self, stage: &Stage<'_, D, NX, NU>, out: &mut [D]) {
        for (k, &(i, max)) in self.bounded.iter().enumerate() {
            let du = stage.u[i] - stage.u_prev[i];
            out[2 * k] = du - max;
            out[2 * k + 1] = -du - max;
        }
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(!self.bounded.is_empty())
    }
}
