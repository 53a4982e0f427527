//! Weights chosen online, once per control step.

use nalgebra::SVector;

/// What is known when a control step begins, handed to a [`WeightScheduler`].
#[derive(Clone, Copy, Debug)]
pub struct SchedulerContext<'a, const NX: usize, const NU: usize> {
    /// The number of the control step, from 0.
    pub step: usize,
    /// The time of the measurement, in seconds.
    pub time: f64,
    /// The measured state.
    pub state: &'a SVector<f64, NX>,
    /// The input applied at the previous step, if any.
    pub last_input: Option<&'a SVector<f64, NU>>,
    /// The previous step's predicted states `x_1..x_Np` (empty at the first step).
    pub last_prediction: &'a [SVector<f64, NX>],
}

/// The error type a scheduler reports; it reaches the caller of
/// [`crate::Controller::step`] as [`crate::Error::Scheduler`].
pub type SchedulerError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Chooses the cost's weights for one control step.
///
/// Called exactly once per [`crate::Controller::step`], before the
/// optimisation; the weights it returns hold for the whole prediction.
/// [`Fixed`] gives constant weights, and any closure of the context is a
/// scheduler; a type of its own suits a scheduler with state or failures.
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::{SchedulerContext, SchedulerError, WeightScheduler};
///
/// /// A larger weight while far from the origin; refuses a huge state.
/// struct Distance;
///
/// impl WeightScheduler<2, 1> for Distance {
///     type Weights = f64;
///     fn weights(&mut self, c: &SchedulerContext<'_, 2, 1>) -> Result<f64, SchedulerError> {
///         let d = c.state.norm();
///         if d > 1e3 {
///             return Err(format!("state norm {d} out of the scheduler's range").into());
///         }
///         Ok(if d > 1.0 { 10.0 } else { 1.0 })
///     }
/// }
///
/// let x = SVector::from([3.0, 4.0]);
/// let context = SchedulerContext {
///     step: 0,
///     time: 0.0,
///     state: &x,
///     last_input: None,
///     last_prediction: &[],
/// };
/// assert_eq!(Distance.weights(&context)?, 10.0);
/// # Ok::<(), nmpc_core::SchedulerError>(())
/// ```
pub trait WeightScheduler<const NX: usize, const NU: usize> {
    /// The weights, the same type as the cost's [`crate::Cost::Weights`].
    type Weights: Clone + core::fmt::Debug;

    /// The weights for the step described by `context`.
    ///
    /// # Errors
    /// Whatever stops the scheduler from choosing weights (for example a fuzzy
    /// system configured to fail when no rule fires).
    fn weights(
        &mut self,
        context: &SchedulerContext<'_, NX, NU>,
    ) -> Result<Self::Weights, SchedulerError>;
}

/// Constant weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed<W>(pub W);

impl<W: Clone + core::fmt::Debug, const NX: usize, const NU: usize> WeightScheduler<NX, NU>
    for Fixed<W>
{
    type Weights = W;

    fn weights(&mut self, _context: &SchedulerContext<'_, NX, NU>) -> Result<W, SchedulerError> {
        Ok(self.0.clone())
    }
}

/// Any closure of the context is a scheduler.
impl<W, F, const NX: usize, const NU: usize> WeightScheduler<NX, NU> for F
where
    W: Clone + core::fmt::Debug,
    F: FnMut(&SchedulerContext<'_, NX, NU>) -> W,
{
    type Weights = W;

    fn weights(&mut self, context: &SchedulerContext<'_, NX, NU>) -> Result<W, SchedulerError> {
        Ok(self(context))
    }
}
