//! Plants and costs shared by the integration tests (and the benchmark).
//!
//! Each test crate uses a different subset of these items.
#![allow(dead_code)]

use nmpc_core::nalgebra::{SMatrix, SVector};
use nmpc_core::{Cost, Dynamics, Model, Number, Stage};

/// The cart-pole of `examples/dev_cart_pole.rs`: cart 1 kg, pole 0.3 kg on a
/// 0.5 m massless rod, angle measured from hanging down. State
/// `(cart position, angle, cart velocity, angular velocity)`, input the force.
#[derive(Clone, Copy, Debug)]
pub struct CartPole {
    pub cart_mass: f64,
    pub pole_mass: f64,
    pub length: f64,
    pub gravity: f64,
}

impl CartPole {
    pub const EXAMPLE: CartPole = CartPole {
        cart_mass: 1.0,
        pole_mass: 0.3,
        length: 0.5,
        gravity: 9.81,
    };
}

impl Dynamics<4, 1> for CartPole {
    fn derivative<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 1>) -> SVector<D, 4> {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, self.gravity);
        let (s, c) = x[1].sin_cos();
        let w = x[3];
        let den = s * s * mp + mc;
        let xdd = (u[0] + s * mp * (w * w * l + c * g)) / den;
        let thdd = (-(u[0] * c) - c * s * w * w * (mp * l) - s * ((mc + mp) * g)) / (den * l);
        SVector::from([x[2], w, xdd, thdd])
    }
}

/// The swing-up cost of `examples/dev_cart_pole.rs`: upright (angle pi) at
/// the origin, small force.
#[derive(Clone, Copy, Debug)]
pub struct SwingUpCost;

impl Cost<4, 1> for SwingUpCost {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 1>, _w: &()) -> D {
        let (x, u) = (s.x, s.u);
        let upright = x[1].cos() + 1.0; // 0 when upright, 2 hanging down
        x[0] * x[0] * 1.0
            + upright * upright * 10.0
            + x[2] * x[2] * 0.1
            + x[3] * x[3] * 0.1
            + u[0] * u[0] * 1e-3
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 4>, _w: &()) -> D {
        let upright = x[1].cos() + 1.0;
        (x[0] * x[0] + upright * upright * 10.0 + x[2] * x[2] + x[3] * x[3]) * 10.0
    }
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
