use nmpc_core::nalgebra::SVector;
use nmpc_core::{Model, Number};

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = odee, integrator = rk4, substeps = 2)]
struct Pendulum {
    length: f64,
    sample_time: f64,
}

impl Pendulum {
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0] - x[0].sin() * (9.81 / self.length)])
    }
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = "ode", integrator = rk4, sample_time = 0.1)]
struct Quoted {
    length: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = crate::ode, integrator = rk4, sample_time = 0.1)]
struct FreeFunction {
    length: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = derivative, integrator = rk4, sample_time = 0.1)]
struct Reserved {
    length: f64,
}

fn main() {}
