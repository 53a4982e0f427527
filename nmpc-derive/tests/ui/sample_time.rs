use nmpc_core::nalgebra::SVector;
use nmpc_core::{Model, Number};

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4)]
struct Missing {
    length: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, sample_time = dt)]
struct BareField {
    dt: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, sample_time = -0.1)]
struct Negative {
    length: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, sample_time = self.dt)]
struct WrongType {
    dt: f32,
}

impl WrongType {
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0] - x[0].sin()])
    }
}

fn main() {}
