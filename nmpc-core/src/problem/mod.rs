//! The problem a controller solves: the model and its integrators, the cost
//! and its parts, the constraints, the weight scheduler, the stage a cost
//! or constraint sees, and the scaling into the solver's units.

use nalgebra::SVector;

use crate::transcription::multiple::Threads;
use crate::{Bounds, Settings};
use cost::Objective;

pub(crate) mod constraint;
pub(crate) mod cost;
pub(crate) mod integrator;
pub(crate) mod model;
pub(crate) mod probe;
pub(crate) mod scaling;
pub(crate) mod scheduler;
pub(crate) mod stage;

/// What every part of a control step's solve reads: the model, the cost
/// with this step's weights, the constraints, the settings, the bounds and
/// the time grid (`t0` the step's time, `dt` the sampling period), the
/// last applied input (the first stage's `u_prev`), and the thread pool
/// multiple shooting's per-stage work may run on.
pub(crate) struct Problem<'a, const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G> {
    pub model: &'a M,
    pub cost: &'a C,
    pub constraints: &'a G,
    pub w: &'a C::Weights,
    pub settings: &'a Settings,
    pub input_bounds: &'a Bounds<NU>,
    pub state_bounds: &'a Bounds<NX>,
    pub t0: f64,
    pub dt: f64,
    pub last_input: &'a SVector<f64, NU>,
    pub threads: Option<Threads<'a, NX, NU, M, C, G>>,
}

// By hand: a derive would ask `M`, `C` and `G` to be `Copy`; the fields are
// references.
impl<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G> Clone
    for Problem<'_, NX, NU, M, C, G>
{
    fn clone(&self) -> Self {
        *self
    }
}

impl<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G> Copy
    for Problem<'_, NX, NU, M, C, G>
{
}
