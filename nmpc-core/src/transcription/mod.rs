//! The transcriptions of the optimal-control problem into a sequence of
//! QPs: condensed single shooting (the inputs are the variables) and
//! multiple shooting (states and inputs, the dynamics as equality rows).

use nalgebra::SVector;

use crate::Bounds;

pub(crate) mod multiple;
pub(crate) mod single;

/// The plan a formulation returns: the predicted states `x_1..x_Np` and
/// inputs `u_0..u_{Np-1}`, and whether they are finite.
pub(crate) struct Prediction<const NX: usize, const NU: usize> {
    pub states: Vec<SVector<f64, NX>>,
    pub inputs: Vec<SVector<f64, NU>>,
    pub valid: bool,
}

impl<const NX: usize, const NU: usize> Prediction<NX, NU> {
    pub fn new(np: usize) -> Self {
        Self {
            states: vec![SVector::zeros(); np],
            inputs: vec![SVector::zeros(); np],
            valid: false,
        }
    }

    /// The predicted states, or nothing when there is no valid prediction.
    pub fn last(&self) -> &[SVector<f64, NX>] {
        if self.valid { &self.states } else { &[] }
    }
}

/// The input box's rows over all free input blocks: `(column, is_upper)`.
pub(crate) fn input_rows<const NU: usize>(bounds: &Bounds<NU>, nc: usize) -> Vec<(usize, bool)> {
    let sides = bounds.finite_sides();
    (0..nc)
        .flat_map(|blk| sides.iter().map(move |&(i, upper)| (blk * NU + i, upper)))
        .collect()
}
