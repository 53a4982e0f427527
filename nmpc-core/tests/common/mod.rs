//! Plants and costs shared by the integration tests (and the benchmark).
//!
//! The test suite (`tests/suite/`) and the benchmark each use a different
//! subset of these items.
#![allow(dead_code)]

use nmpc_core::nalgebra::{SMatrix, SVector};
use nmpc_core::{Discretized, Dynamics, Integrator, Model, Number};

mod cart_pole;
pub use cart_pole::{CartPole, SwingUpCost};

/// A unicycle with its speed as a state: position `(x, y)`, heading and
/// speed; the inputs are the acceleration and the turn rate, and `drag`
/// slows the speed (a parameter: an estimated rolling resistance).
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 4, inputs = 2, dynamics = ode, integrator = rk4, substeps = 1, sample_time = 0.1)]
pub struct Unicycle {
    pub drag: f64,
}

impl Unicycle {
    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 2>) -> SVector<D, 4> {
        let (cos, sin) = (x[2].cos(), x[2].sin());
        SVector::from([x[3] * cos, x[3] * sin, u[1], u[0] - x[3] * self.drag])
    }
}

/// A damped pendulum driven by a torque: `theta'' = -(g/l) sin(theta) - b
/// theta' + u`, with `g/l = 9.81 / 0.8` and `b = 0.3`.
#[derive(Clone, Copy, Debug)]
pub struct Pendulum;

impl Dynamics<2, 1> for Pendulum {
    fn derivative<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], -(x[0].sin() * (9.81 / 0.8)) - x[1] * 0.3 + u[0]])
    }
}

/// The pendulum sampled at `dt` by RK4 with two substeps.
pub fn pendulum(dt: f64) -> Discretized<Pendulum> {
    Discretized::new(Pendulum, Integrator::Rk4 { substeps: 2 }, dt).expect("model")
}

/// The largest entry of the central-difference gradient (step `h`) of
/// `objective` at `plan`.
pub fn fd_gradient_norm(objective: impl Fn(&[f64]) -> f64, plan: &[f64], h: f64) -> f64 {
    (0..plan.len())
        .map(|k| {
            let (mut plus, mut minus) = (plan.to_vec(), plan.to_vec());
            plus[k] += h;
            minus[k] -= h;
            ((objective(&plus) - objective(&minus)) / (2.0 * h)).abs()
        })
        .fold(0.0, f64::max)
}

/// A linear discrete-time predictor `x+ = A x + B u`, written by hand.
#[derive(Clone, Copy, Debug)]
pub struct Linear<const NX: usize, const NU: usize> {
    pub a: SMatrix<f64, NX, NX>,
    pub b: SMatrix<f64, NX, NU>,
    pub sample_time: f64,
}

impl<const NX: usize, const NU: usize> Model<NX, NU> for Linear<NX, NU> {
    fn sample_time(&self) -> f64 {
        self.sample_time
    }

    fn predict<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, NU>) -> SVector<D, NX> {
        SVector::from_fn(|r, _| {
            let mut v = D::from(0.0);
            for k in 0..NX {
                v += x[k] * self.a[(r, k)];
            }
            for k in 0..NU {
                v += u[k] * self.b[(r, k)];
            }
            v
        })
    }
}

/// `v' M v` for a constant matrix `M` and a vector of any number type.
pub fn quadratic_form<D: Number, const N: usize>(m: &SMatrix<f64, N, N>, v: &SVector<D, N>) -> D {
    let mut s = D::from(0.0);
    for r in 0..N {
        for c in 0..N {
            s += v[r] * v[c] * m[(r, c)];
        }
    }
    s
}

/// `L' v` for a constant matrix `L`, with a vector of any number type.
pub fn transpose_times<D: Number, const N: usize>(
    l: &SMatrix<f64, N, N>,
    v: &SVector<D, N>,
) -> SVector<D, N> {
    SVector::from_fn(|r, _| {
        let mut s = D::from(0.0);
        for k in 0..N {
            s += v[k] * l[(k, r)];
        }
        s
    })
}
