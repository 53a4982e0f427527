use nmpc_core::nalgebra::SVector;
use nmpc_core::{Model, Number};

// Only for f64: no dual numbers, so no Jacobians.
#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4)]
struct NotGeneric {
    sample_time: f64,
}

impl NotGeneric {
    fn ode(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>) -> SVector<f64, 2> {
        SVector::from([x[1], u[0] - x[0].sin()])
    }
}

// Three states in the attribute, two in the method.
#[derive(Model)]
#[model(states = 3, inputs = 1, dynamics = ode, integrator = euler)]
struct WrongDimension {
    sample_time: f64,
}

impl WrongDimension {
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0] - x[0].sin()])
    }
}

// Takes the state by value.
#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = step, integrator = discrete)]
struct ByValue {
    sample_time: f64,
}

impl ByValue {
    fn step<D: Number>(&self, x: SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0] - x[0].sin()])
    }
}

fn main() {}
