//! Discrete-time predictors and continuous-time dynamics.

use nalgebra::{SMatrix, SVector};
use num_dual::{Derivative, DualSVec64};

use crate::Number;
use crate::ad::fwd::{self, Fwd64};

/// A discrete-time predictor `x(k+1) = F(x(k), u(k))` over one sampling period.
///
/// `NX` is the number of states and `NU` the number of inputs. Most users
/// derive this trait (`#[derive(Model)]`) from a continuous dynamics function;
/// writing it by hand takes two methods, [`Model::sample_time`] and
/// [`Model::predict`], and the Jacobians then come from dual numbers through
/// the provided [`Model::linearize`].
///
/// ```
/// use nmpc_core::nalgebra::{Matrix2x1, SVector};
/// use nmpc_core::{Model, Number};
///
/// /// A cart on a frictionless rail, exact discretisation over 0.1 s.
/// struct Cart;
///
/// impl Model<2, 1> for Cart {
///     fn sample_time(&self) -> f64 {
///         0.1
///     }
///     fn predict<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
///         SVector::from([x[0] + x[1] * 0.1 + u[0] * 0.005, x[1] + u[0] * 0.1])
///     }
/// }
///
/// let lin = Cart.linearize(&SVector::from([0.0, 1.0]), &SVector::from([2.0]));
/// assert!((lin.next[0] - 0.11).abs() < 1e-15);
/// assert_eq!(lin.b, Matrix2x1::new(0.005, 0.1));
/// ```
pub trait Model<const NX: usize, const NU: usize> {
    /// The sampling time `T` in seconds: the period over which [`Model::predict`]
    /// holds the input constant (zero-order hold).
    fn sample_time(&self) -> f64;

    /// One step of the predictor, generic over the number type so that the
    /// same function gives values (`f64`) and exact derivatives (dual numbers).
    fn predict<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, NU>) -> SVector<D, NX>;

    /// The next state and the Jacobians `A = dF/dx`, `B = dF/du` at `(x, u)`.
    ///
    /// The provided implementation evaluates [`Model::predict`] twice, with
    /// dual numbers seeded over the `NX` state directions and then over the
    /// `NU` input directions. The derive overrides it with a single pass over
    /// all `NX + NU` directions.
    fn linearize(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> Linearization<NX, NU> {
        let fx = self.predict(&fwd::seed_at::<NX, NX>(x, 0), &u.map(Fwd64::<NX>::from));
        let fu = self.predict(&x.map(Fwd64::<NU>::from), &fwd::seed_at::<NU, NU>(u, 0));
        Linearization {
            next: fx.map(|v| v.re),
            a: fwd::jacobian(&fx),
            b: fwd::jacobian(&fu),
        }
    }

    /// The continuous dynamics `f(x, u)` that [`Model::predict`] integrates,
    /// for a predictor that integrates some: the derive (with
    /// `integrator = euler` or `rk4`) and [`crate::Discretized`] (but for
    /// [`crate::Integrator::Discrete`]) give them; a predictor written in
    /// discrete time has none, the default `None`.
    ///
    /// Read only once a prediction went non-finite, to tell a state or
    /// input outside the model's domain (the dynamics themselves not finite
    /// there) from an integrated step that is not finite although the
    /// dynamics are where it starts ([`crate::NonFiniteCause`]).
    fn continuous_dynamics(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Option<SVector<f64, NX>> {
        let _ = (x, u);
        None
    }
}

/// The value and first derivatives of a predictor at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearization<const NX: usize, const NU: usize> {
    /// `F(x, u)`.
    pub next: SVector<f64, NX>,
    /// `dF/dx`, `NX x NX`.
    pub a: SMatrix<f64, NX, NX>,
    /// `dF/du`, `NX x NU`.
    pub b: SMatrix<f64, NX, NU>,
}

/// The value and first derivatives of continuous dynamics `x' = f(x, u)` at
/// one point: what a model with structure its dual numbers cannot see
/// supplies by hand (`#[model(jacobian = ...)]`), for [`crate::rk4_linearization`]
/// and [`crate::euler_linearization`] to carry through the integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContinuousLinearization<const NX: usize, const NU: usize> {
    /// `f(x, u)`.
    pub derivative: SVector<f64, NX>,
    /// `df/dx`, `NX x NX`.
    pub a: SMatrix<f64, NX, NX>,
    /// `df/du`, `NX x NU`.
    pub b: SMatrix<f64, NX, NU>,
}

/// Continuous-time dynamics `x' = f(x, u)`, generic over the number type.
///
/// Used by [`crate::Discretized`] to build a [`Model`] with an integrator and by
/// [`crate::simulate::IntegratedPlant`] to simulate the real system with finer steps.
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::{Discretized, Dynamics, Integrator, Model, Number};
///
/// /// Exponential decay driven by the input: `x' = -x / tau + u`.
/// struct Decay {
///     tau: f64,
/// }
///
/// impl Dynamics<1, 1> for Decay {
///     fn derivative<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
///         // `-x / tau` with the constant on the right (see `Number`).
///         SVector::from([-x[0] * (1.0 / self.tau) + u[0]])
///     }
/// }
///
/// let model = Discretized::new(Decay { tau: 2.0 }, Integrator::Rk4 { substeps: 4 }, 0.5)?;
/// let next = model.predict(&SVector::from([1.0]), &SVector::from([0.0]));
/// assert!((next[0] - (-0.25f64).exp()).abs() < 1e-7);
/// # Ok::<(), nmpc_core::Error>(())
/// ```
pub trait Dynamics<const NX: usize, const NU: usize> {
    /// The time derivative of the state.
    fn derivative<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, NU>) -> SVector<D, NX>;
}

/// A vector of dual numbers whose component `i` is seeded in direction `i`.
pub fn seed_vector<const N: usize>(x: &SVector<f64, N>) -> SVector<DualSVec64<N>, N> {
    SVector::from_fn(|i, _| DualSVec64::<N>::from(x[i]).derivative(i))
}

/// A vector of dual numbers over `N` directions, seeded from `offset`: component
/// `i` is seeded in direction `offset + i` (for seeding states and inputs
/// together).
pub fn seed_vector_at<const M: usize, const N: usize>(
    x: &SVector<f64, M>,
    offset: usize,
) -> SVector<DualSVec64<N>, M> {
    SVector::from_fn(|i, _| DualSVec64::<N>::from(x[i]).derivative(offset + i))
}

/// The derivative of each component of `f` (rows) in each of the `N` seeded
/// directions (columns).
pub fn jacobian_rows<const M: usize, const N: usize>(
    f: &SVector<DualSVec64<N>, M>,
) -> SMatrix<f64, M, N> {
    let mut jac = SMatrix::<f64, M, N>::zeros();
    for (i, fi) in f.iter().enumerate() {
        if let Derivative(Some(eps)) = &fi.eps {
            for j in 0..N {
                jac[(i, j)] = eps[j];
            }
        }
    }
    jac
}
