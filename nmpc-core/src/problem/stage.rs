//! What one stage of the horizon sees.

use nalgebra::SVector;

use crate::Number;

/// What one stage of the horizon sees: its index and time, the predicted
/// state, the input that led to it, and the input before that.
///
/// Stage `j` (1-based, `1..=Np`) is at time `t_j = t + j T` and sees the
/// predicted state `x_j`, the input `u_{j-1}` that led to it, and the input
/// before, `u_{j-2}`. For the first stage `u_prev` is the input the
/// controller returned last (at the first step, the builder's initial input;
/// after [`crate::Controller::reset`], the reset input), a constant; for the
/// later stages it is a decision variable, so a cost or constraint on
/// [`Stage::du`] (an input-move penalty, a rate limit) is differentiated
/// through both inputs. Inputs after the control horizon are held: there
/// `u_prev == u` and the move is zero.
///
/// ```
/// use nmpc_core::Stage;
/// use nmpc_core::nalgebra::SVector;
///
/// let x = SVector::<f64, 2>::from([1.0, 2.0]);
/// let (u, u_prev) = (SVector::<f64, 1>::from([0.5]), SVector::<f64, 1>::from([0.2]));
/// let stage = Stage::new(1, 0.1, &x, &u, &u_prev);
/// assert!((stage.du()[0] - 0.3).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug)]
pub struct Stage<'a, D, const NX: usize, const NU: usize> {
    /// The stage `j`, 1-based (`1..=Np`).
    pub index: usize,
    /// The stage's time `t_j = t + j T`, seconds.
    pub t: f64,
    /// The predicted state `x_j`.
    pub x: &'a SVector<D, NX>,
    /// The input `u_{j-1}` that led to `x_j`.
    pub u: &'a SVector<D, NU>,
    /// The input before, `u_{j-2}`; for `j = 1` the last applied input.
    pub u_prev: &'a SVector<D, NU>,
}

impl<'a, D: Number, const NX: usize, const NU: usize> Stage<'a, D, NX, NU> {
    /// A stage view, for calling a cost or constraint outside the solver
    /// (in a test, a plot).
    pub fn new(
        index: usize,
        t: f64,
        x: &'a SVector<D, NX>,
        u: &'a SVector<D, NU>,
        u_prev: &'a SVector<D, NU>,
    ) -> Self {
        Self {
            index,
            t,
            x,
            u,
            u_prev,
        }
    }

    /// The input move `u_{j-1} - u_{j-2}`.
    pub fn du(&self) -> SVector<D, NU> {
        self.u - self.u_prev
    }
}
