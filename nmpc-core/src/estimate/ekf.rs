//! The extended Kalman filter.

use std::time::{Duration, Instant};

use nalgebra::{Cholesky, SMatrix, SVector};

use super::check::{self, finite_vector, model_matrix, model_vector, symmetrise};
use super::{EstimateError, MeasurementModel};
use crate::Model;

/// An extended Kalman filter on a [`Model`] and a [`MeasurementModel`].
///
/// The prediction is the model's own discrete step, [`Model::linearize`]:
/// the controller's predictor, with its integrator and substeps, and its
/// exact state Jacobian `A`, so that
/// `x- = F(x, u)` and `P- = A P A' + Q`. The correction linearises the
/// measurement at the prediction (`C = dh/dx`, by dual numbers unless the
/// measurement model writes it out) and updates the covariance in Joseph
/// form, `P = (I - K C) P- (I - K C)' + K R K'` with the gain
/// `K = P- C' S^-1` and `S = C P- C' + R`, which is symmetric positive
/// semi-definite for any gain; both covariances are symmetrised after each
/// step against rounding.
///
/// What it requires, and why:
/// - the measurement noise `R` positive definite: then `S` is positive
///   definite for every positive semi-definite `P-` (even `P- = 0`), so the
///   gain and the normalised innovation always exist;
/// - the process noise `Q` and the initial covariance positive
///   semi-definite: noise that drives only some directions (a double
///   integrator's acceleration, a rank-one `Q = G G' s^2`) and exactly known
///   initial components are ordinary, and the Joseph form keeps `P` positive
///   semi-definite from such a start.
///
/// A call that fails (non-finite input, non-finite values from the model)
/// returns an [`EstimateError`] and leaves the estimate as it was.
///
/// See the [module documentation](super) for an example.
#[derive(Clone, Debug)]
pub struct ExtendedKalmanFilter<const NX: usize, const NU: usize, const NY: usize, M, H> {
    model: M,
    measurement: H,
    process_noise: SMatrix<f64, NX, NX>,
    measurement_noise: SMatrix<f64, NY, NY>,
    state: SVector<f64, NX>,
    covariance: SMatrix<f64, NX, NX>,
}

/// Builds an [`ExtendedKalmanFilter`]; every field is required.
#[derive(Clone, Debug)]
pub struct ExtendedKalmanFilterBuilder<const NX: usize, const NU: usize, const NY: usize, M, H> {
    model: M,
    measurement: H,
    initial_state: Option<SVector<f64, NX>>,
    initial_covariance: Option<SMatrix<f64, NX, NX>>,
    process_noise: Option<SMatrix<f64, NX, NX>>,
    measurement_noise: Option<SMatrix<f64, NY, NY>>,
}

impl<const NX: usize, const NU: usize, const NY: usize, M, H>
    ExtendedKalmanFilterBuilder<NX, NU, NY, M, H>
where
    M: Model<NX, NU>,
    H: MeasurementModel<NX, NU, NY>,
{
    /// The estimate before the first measurement.
    pub fn initial_state(mut self, x: SVector<f64, NX>) -> Self {
        self.initial_state = Some(x);
        self
    }

    /// The covariance of the initial estimate's error (positive
    /// semi-definite).
    pub fn initial_covariance(mut self, p: SMatrix<f64, NX, NX>) -> Self {
        self.initial_covariance = Some(p);
        self
    }

    /// `Q`, the covariance of the noise added to the state over one sample
    /// (positive semi-definite).
    pub fn process_noise(mut self, q: SMatrix<f64, NX, NX>) -> Self {
        self.process_noise = Some(q);
        self
    }

    /// `R`, the covariance of the measurement noise (positive definite).
    pub fn measurement_noise(mut self, r: SMatrix<f64, NY, NY>) -> Self {
        self.measurement_noise = Some(r);
        self
    }

    /// The filter.
    ///
    /// # Errors
    /// [`EstimateError::Missing`] for a field not set;
    /// [`EstimateError::NonFinite`] for a NaN or infinite entry;
    /// [`EstimateError::NotSymmetric`] and [`EstimateError::Covariance`] for
    /// a covariance that is not symmetric or not (semi-)definite as
    /// required ([`ExtendedKalmanFilter`]'s docs say why).
    pub fn build(self) -> Result<ExtendedKalmanFilter<NX, NU, NY, M, H>, EstimateError> {
        let missing = |name| EstimateError::Missing { name };
        let state = self.initial_state.ok_or(missing("initial_state"))?;
        let covariance = self
            .initial_covariance
            .ok_or(missing("initial_covariance"))?;
        let q = self.process_noise.ok_or(missing("process_noise"))?;
        let r = self.measurement_noise.ok_or(missing("measurement_noise"))?;
        let mut filter = ExtendedKalmanFilter {
            model: self.model,
            measurement: self.measurement,
            process_noise: SMatrix::zeros(),
            measurement_noise: SMatrix::zeros(),
            state: SVector::zeros(),
            covariance: SMatrix::zeros(),
        };
        filter.reset(state, covariance)?;
        filter.set_process_noise(q)?;
        filter.set_measurement_noise(r)?;
        Ok(filter)
    }
}

/// An estimate after a measurement, with its report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate<const NX: usize, const NY: usize> {
    /// The state estimate.
    pub state: SVector<f64, NX>,
    /// The covariance of its error.
    pub covariance: SMatrix<f64, NX, NX>,
    /// How the measurement was taken in.
    pub report: UpdateReport<NY>,
}

/// What one measurement update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateReport<const NY: usize> {
    /// The innovation `y - h(x-, u)`: the measurement less its prediction.
    pub innovation: SVector<f64, NY>,
    /// The normalised innovation squared `v' S^-1 v`, with `S = C P- C' + R`
    /// the innovation's covariance: chi-square with `NY` degrees of
    /// freedom, mean `NY`, when the filter's noise model is right; values
    /// far above it flag an outlier or a model that no longer fits.
    pub nis: f64,
    /// The wall-clock time of the call (prediction included for
    /// [`ExtendedKalmanFilter::step`]).
    pub elapsed: Duration,
}

impl<const NX: usize, const NU: usize, const NY: usize, M, H> ExtendedKalmanFilter<NX, NU, NY, M, H>
where
    M: Model<NX, NU>,
    H: MeasurementModel<NX, NU, NY>,
{
    /// A builder on the prediction model and the measurement model; set
    /// the initial state and covariance and both noise covariances.
    pub fn builder(model: M, measurement: H) -> ExtendedKalmanFilterBuilder<NX, NU, NY, M, H> {
        ExtendedKalmanFilterBuilder {
            model,
            measurement,
            initial_state: None,
            initial_covariance: None,
            process_noise: None,
            measurement_noise: None,
        }
    }

    /// The current state estimate.
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.state
    }

    /// The covariance of the current estimate's error.
    pub fn covariance(&self) -> &SMatrix<f64, NX, NX> {
        &self.covariance
    }

    /// `Q`, symmetrised.
    pub fn process_noise(&self) -> &SMatrix<f64, NX, NX> {
        &self.process_noise
    }

    /// `R`, symmetrised.
    pub fn measurement_noise(&self) -> &SMatrix<f64, NY, NY> {
        &self.measurement_noise
    }

    /// The prediction model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The measurement model.
    pub fn measurement(&self) -> &H {
        &self.measurement
    }

    /// Restarts from the estimate `x` with error covariance `p` (positive
    /// semi-definite).
    ///
    /// # Errors
    /// As [`ExtendedKalmanFilterBuilder::build`] for `initial_state` and
    /// `initial_covariance`; the estimate is then kept.
    pub fn reset(
        &mut self,
        x: SVector<f64, NX>,
        p: SMatrix<f64, NX, NX>,
    ) -> Result<(), EstimateError> {
        finite_vector("initial_state", &x)?;
        let p = check::covariance("initial_covariance", &p, false)?;
        self.state = x;
        self.covariance = p;
        Ok(())
    }

    /// Replaces `Q` (positive semi-definite).
    ///
    /// # Errors
    /// As [`ExtendedKalmanFilterBuilder::build`] for `process_noise`.
    pub fn set_process_noise(&mut self, q: SMatrix<f64, NX, NX>) -> Result<(), EstimateError> {
        self.process_noise = check::covariance("process_noise", &q, false)?;
        Ok(())
    }

    /// Replaces `R` (positive definite).
    ///
    /// # Errors
    /// As [`ExtendedKalmanFilterBuilder::build`] for `measurement_noise`.
    pub fn set_measurement_noise(&mut self, r: SMatrix<f64, NY, NY>) -> Result<(), EstimateError> {
        self.measurement_noise = check::covariance("measurement_noise", &r, true)?;
        Ok(())
    }

    /// The time update over one sample with `u` held: `x- = F(x, u)`,
    /// `P- = A P A' + Q`.
    ///
    /// # Errors
    /// [`EstimateError::NonFinite`] naming `input` for a non-finite
    /// component of `u`; [`EstimateError::NonFiniteModel`] when the
    /// predicted state, the state Jacobian or the predicted covariance is
    /// not finite.
    pub fn predict(&mut self, u: &SVector<f64, NU>) -> Result<(), EstimateError> {
        finite_vector("input", u)?;
        let (x, p) = self.predicted(u)?;
        self.state = x;
        self.covariance = p;
        Ok(())
    }

    /// The measurement update with `y`, read under input `u` (the input in
    /// effect when `y` was taken: with a zero-order hold, the one applied
    /// over the sample that ends there).
    ///
    /// # Errors
    /// [`EstimateError::NonFinite`] naming `input` or `measurement`;
    /// [`EstimateError::NonFiniteModel`] when the predicted measurement, its
    /// Jacobian or the updated estimate is not finite;
    /// [`EstimateError::InnovationCovariance`] when `C P C' + R` cannot be
    /// factorised.
    pub fn update(
        &mut self,
        u: &SVector<f64, NU>,
        y: &SVector<f64, NY>,
    ) -> Result<Estimate<NX, NY>, EstimateError> {
        let start = Instant::now();
        finite_vector("input", u)?;
        finite_vector("measurement", y)?;
        let (x, p) = (self.state, self.covariance);
        self.commit(self.corrected(&x, &p, u, y)?, start)
    }

    /// One sample of the filter: [`ExtendedKalmanFilter::predict`] with `u`
    /// held over the sample, then [`ExtendedKalmanFilter::update`] with the
    /// measurement `y` taken at its end, under the same `u`.
    ///
    /// # Errors
    /// Those of [`ExtendedKalmanFilter::predict`] and
    /// [`ExtendedKalmanFilter::update`]; after an error the estimate is the
    /// one before the call (neither half is applied).
    pub fn step(
        &mut self,
        u: &SVector<f64, NU>,
        y: &SVector<f64, NY>,
    ) -> Result<Estimate<NX, NY>, EstimateError> {
        let start = Instant::now();
        finite_vector("input", u)?;
        finite_vector("measurement", y)?;
        let (x, p) = self.predicted(u)?;
        self.commit(self.corrected(&x, &p, u, y)?, start)
    }

    /// [`ExtendedKalmanFilter::step`] on slices.
    ///
    /// # Errors
    /// [`EstimateError::Dimension`] naming `input` or `measurement` for a
    /// slice of the wrong length, then those of
    /// [`ExtendedKalmanFilter::step`].
    pub fn step_slice(&mut self, u: &[f64], y: &[f64]) -> Result<Estimate<NX, NY>, EstimateError> {
        let dimension = |name, expected, actual| EstimateError::Dimension {
            name,
            expected,
            actual,
        };
        if u.len() != NU {
            return Err(dimension("input", NU, u.len()));
        }
        if y.len() != NY {
            return Err(dimension("measurement", NY, y.len()));
        }
        self.step(
            &SVector::from_column_slice(u),
            &SVector::from_column_slice(y),
        )
    }

    /// The prediction from the current estimate, not applied.
    fn predicted(
        &self,
        u: &SVector<f64, NU>,
    ) -> Result<(SVector<f64, NX>, SMatrix<f64, NX, NX>), EstimateError> {
        let lin = self.model.linearize(&self.state, u);
        model_vector("predicted state", &lin.next)?;
        model_matrix("state Jacobian", &lin.a)?;
        let p = symmetrise(&(lin.a * self.covariance * lin.a.transpose() + self.process_noise));
        model_matrix("predicted covariance", &p)?;
        Ok((lin.next, p))
    }

    /// The correction of the prediction `(x, p)` by `y`, not applied.
    fn corrected(
        &self,
        x: &SVector<f64, NX>,
        p: &SMatrix<f64, NX, NX>,
        u: &SVector<f64, NU>,
        y: &SVector<f64, NY>,
    ) -> Result<Correction<NX, NY>, EstimateError> {
        let lin = self.measurement.linearize(x, u);
        model_vector("predicted measurement", &lin.value)?;
        model_matrix("measurement Jacobian", &lin.c)?;
        let innovation = y - lin.value;
        let pct = p * lin.c.transpose();
        let s = symmetrise(&(lin.c * pct + self.measurement_noise));
        let Some(chol) = Cholesky::new(s) else {
            return Err(EstimateError::InnovationCovariance {
                smallest_eigenvalue: check::eigenvalue_range(&s).0,
            });
        };
        // S K' = C P-, S being symmetric.
        let gain = chol.solve(&pct.transpose()).transpose();
        let state = x + gain * innovation;
        let i_kc = SMatrix::<f64, NX, NX>::identity() - gain * lin.c;
        let covariance = symmetrise(
            &(i_kc * p * i_kc.transpose() + gain * self.measurement_noise * gain.transpose()),
        );
        model_vector("updated state", &state)?;
        model_matrix("updated covariance", &covariance)?;
        let nis = innovation.dot(&chol.solve(&innovation));
        Ok(Correction {
            state,
            covariance,
            innovation,
            nis,
        })
    }

    /// Applies a correction and reports it.
    fn commit(
        &mut self,
        c: Correction<NX, NY>,
        start: Instant,
    ) -> Result<Estimate<NX, NY>, EstimateError> {
        self.state = c.state;
        self.covariance = c.covariance;
        Ok(Estimate {
            state: c.state,
            covariance: c.covariance,
            report: UpdateReport {
                innovation: c.innovation,
                nis: c.nis,
                elapsed: start.elapsed(),
            },
        })
    }
}

/// A corrected estimate before it is applied.
struct Correction<const NX: usize, const NY: usize> {
    state: SVector<f64, NX>,
    covariance: SMatrix<f64, NX, NX>,
    innovation: SVector<f64, NY>,
    nis: f64,
}
