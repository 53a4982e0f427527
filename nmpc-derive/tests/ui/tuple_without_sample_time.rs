use nmpc_core::Model;
use nmpc_core::nalgebra::SVector;
use nmpc_core::Number;

// A tuple struct has no field `sample_time` for the derive to default to.
#[derive(Model)]
#[model(states = 1, inputs = 1, dynamics = ode, integrator = euler)]
struct Lag(f64, f64);

impl Lag {
    fn ode<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([(u[0] - x[0]) / self.0])
    }
}

fn main() {}
