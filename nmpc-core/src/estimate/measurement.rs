//! Measurement models `y = h(x, u)`.

use nalgebra::{SMatrix, SVector};

use super::EstimateError;
use crate::Number;
use crate::ad::fwd::{self, Fwd64};

/// A measurement model `y = h(x, u)`: what the sensors read, `NY` outputs,
/// as a function of the state and the input.
///
/// Written once, generic over the number type as [`crate::Model::predict`]
/// is, so that the same function gives the predicted measurement (`f64`)
/// and its exact Jacobian (dual numbers, through the provided
/// [`MeasurementModel::linearize`]).
///
/// ```
/// use nmpc_core::estimate::MeasurementModel;
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::Number;
///
/// /// The range to a point mass in the plane, from the origin.
/// struct Range;
///
/// impl MeasurementModel<4, 2, 1> for Range {
///     fn measure<D: Number>(&self, x: &SVector<D, 4>, _u: &SVector<D, 2>) -> SVector<D, 1> {
///         SVector::from([(x[0] * x[0] + x[1] * x[1]).sqrt()])
///     }
/// }
///
/// let lin = Range.linearize(&SVector::from([3.0, 4.0, 0.0, 0.0]), &SVector::zeros());
/// assert_eq!(lin.value[0], 5.0);
/// assert!((lin.c[(0, 0)] - 0.6).abs() < 1e-15 && (lin.c[(0, 1)] - 0.8).abs() < 1e-15);
/// assert_eq!((lin.c[(0, 2)], lin.c[(0, 3)]), (0.0, 0.0));
/// ```
pub trait MeasurementModel<const NX: usize, const NU: usize, const NY: usize> {
    /// The measurement the sensors would read at state `x` under input `u`.
    fn measure<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, NU>) -> SVector<D, NY>;

    /// The predicted measurement and its Jacobian `C = dh/dx` at `(x, u)`.
    ///
    /// The provided implementation evaluates [`MeasurementModel::measure`]
    /// once with the solver's dual numbers seeded over the `NX` state
    /// directions.
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> MeasurementLinearization<NX, NY> {
        let y = self.measure(&fwd::seed_at::<NX, NX>(x, 0), &u.map(Fwd64::<NX>::from));
        MeasurementLinearization {
            value: y.map(|v| v.re),
            c: fwd::jacobian(&y),
        }
    }
}

/// The value and the state Jacobian of a measurement model at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasurementLinearization<const NX: usize, const NY: usize> {
    /// `h(x, u)`.
    pub value: SVector<f64, NY>,
    /// `dh/dx`, `NY x NX`.
    pub c: SMatrix<f64, NY, NX>,
}

/// The measurement of selected state components: output `i` is state
/// `indices[i]` (joint angles read by encoders, temperatures by
/// thermocouples). Its Jacobian is written out, a row of the identity per
/// output.
///
/// ```
/// use nmpc_core::estimate::{MeasurementModel, StateSelection};
/// use nmpc_core::nalgebra::SVector;
///
/// // The first and third of three states.
/// let sensor = StateSelection::<3, 2>::new([0, 2])?;
/// let x = SVector::from([1.0, 2.0, 3.0]);
/// let y = MeasurementModel::<3, 0, 2>::measure(&sensor, &x, &SVector::zeros());
/// assert_eq!(y, SVector::from([1.0, 3.0]));
/// assert!(StateSelection::<3, 1>::new([3]).is_err());
/// # Ok::<(), nmpc_core::estimate::EstimateError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateSelection<const NX: usize, const NY: usize> {
    indices: [usize; NY],
}

impl<const NX: usize, const NY: usize> StateSelection<NX, NY> {
    /// Measures state `indices[i]` as output `i`. An index may repeat (two
    /// sensors on the same quantity).
    ///
    /// # Errors
    /// [`EstimateError::StateIndex`] for an index of `NX` or above.
    pub fn new(indices: [usize; NY]) -> Result<Self, EstimateError> {
        if let Some((output, &state)) = indices.iter().enumerate().find(|(_, s)| **s >= NX) {
            return Err(EstimateError::StateIndex {
                output,
                state,
                states: NX,
            });
        }
        Ok(Self { indices })
    }

    /// The first `NY` states, in order (`NY` at most `NX`).
    ///
    /// # Errors
    /// [`EstimateError::StateIndex`] when `NY > NX`.
    pub fn leading() -> Result<Self, EstimateError> {
        Self::new(std::array::from_fn(|i| i))
    }

    /// The state measured by each output.
    pub fn indices(&self) -> &[usize; NY] {
        &self.indices
    }
}

impl<const NX: usize, const NU: usize, const NY: usize> MeasurementModel<NX, NU, NY>
    for StateSelection<NX, NY>
{
    fn measure<D: Number>(&self, x: &SVector<D, NX>, _u: &SVector<D, NU>) -> SVector<D, NY> {
        SVector::from_fn(|i, _| x[self.indices[i]])
    }

    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        _u: &SVector<f64, NU>,
    ) -> MeasurementLinearization<NX, NY> {
        MeasurementLinearization {
            value: SVector::from_fn(|i, _| x[self.indices[i]]),
            c: SMatrix::from_fn(|i, j| if self.indices[i] == j { 1.0 } else { 0.0 }),
        }
    }
}
