//! The cart-pole swing-up, written once for nmpc-core's tests and benchmark
//! and the workspace's examples (`examples/cart_pole.rs`, `examples/bench.rs`).
//!
//! Shared by inclusion (`#[path = "..."] mod cart_pole;`), not as a crate or
//! a public module: a helper crate depending on nmpc-core would, as a
//! dev-dependency of nmpc-core, bring a second copy of nmpc-core's types
//! into nmpc-core's own tests (its `Cost` would not be the tests' `Cost`),
//! and a public module would put a demonstration plant into the library's
//! API. Uses the derive (nmpc-core's default feature `derive`).
// Each includer uses a different subset.
#![allow(dead_code)]

use nmpc_core::nalgebra::SVector;
use nmpc_core::{Cost, Model, Number, Stage};

/// Cart mass 1 kg, pole 0.3 kg on a 0.5 m massless rod; the angle is
/// measured from hanging down, the input is the horizontal force on the cart
/// (N). State `(cart position, angle, cart velocity, angular velocity)`.
///
/// The derive makes the predictor (RK4, 2 steps per 50 ms sample) with its
/// exact Jacobians, and the [`nmpc_core::Dynamics`] impl, so the same struct
/// is the simulated plant and can be discretised otherwise
/// ([`nmpc_core::Discretized`]).
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 4, inputs = 1, dynamics = ode, integrator = rk4, substeps = 2, sample_time = 0.05)]
pub struct CartPole {
    /// Cart mass, kg.
    pub cart_mass: f64,
    /// Pole mass, kg.
    pub pole_mass: f64,
    /// Pole length, m.
    pub length: f64,
    /// Gravity, m/s^2.
    pub gravity: f64,
}

impl CartPole {
    /// The parameters of the examples and tests.
    pub const EXAMPLE: CartPole = CartPole {
        cart_mass: 1.0,
        pole_mass: 0.3,
        length: 0.5,
        gravity: 9.81,
    };

    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 1>) -> SVector<D, 4> {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, self.gravity);
        let (s, c) = x[1].sin_cos();
        let w = x[3];
        let den = s * s * mp + mc;
        let xdd = (u[0] + s * mp * (w * w * l + c * g)) / den;
        let thdd = (-(u[0] * c) - c * s * w * w * (mp * l) - s * ((mc + mp) * g)) / (den * l);
        SVector::from([x[2], w, xdd, thdd])
    }
}

/// The examples' cart-pole, [`CartPole::EXAMPLE`].
pub const CART_POLE: CartPole = CartPole::EXAMPLE;

/// Upright (angle pi) at the origin, small force.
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

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}
