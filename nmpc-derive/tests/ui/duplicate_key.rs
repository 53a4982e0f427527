use nmpc_core::Model;

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4)]
#[model(states = 3, sample_time = 0.1)]
struct Pendulum {
    length: f64,
}

fn main() {}
