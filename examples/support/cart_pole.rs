//! The cart-pole shared by the examples: dynamics (derived predictor) and
//! the swing-up cost.

use nmpc_core::nalgebra::SVector;
use nmpc_core::{Cost, Model, Number};

/// Cart mass 1 kg, pole 0.3 kg on a 0.5 m massless rod; the angle is measured
/// from hanging down, the input is the horizontal force on the cart (N).
/// The derive makes the predictor (RK4, 2 steps per 50 ms sample) and its
/// exact Jacobians; the same struct is the simulated plant.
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

/// Upright (angle pi) at the origin, small force.
#[derive(Clone, Copy, Debug)]
pub struct SwingUpCost;

impl Cost<4, 1> for SwingUpCost {
    type Weights = ();

    fn stage<D: Number>(
        &self,
        _j: usize,
        _t: f64,
        x: &SVector<D, 4>,
        u: &SVector<D, 1>,
        _w: &(),
    ) -> D {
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

/// The parameters of the examples' cart-pole.
pub const CART_POLE: CartPole = CartPole {
    cart_mass: 1.0,
    pole_mass: 0.3,
    length: 0.5,
    gravity: 9.81,
};
