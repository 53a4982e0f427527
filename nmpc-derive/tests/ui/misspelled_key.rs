use nmpc_core::Model;

#[derive(Model)]
#[model(state = 2, intputs = 1, dynamics = ode, integrator = rk4, dt = 0.1)]
struct Pendulum {
    length: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, colour = red)]
struct Cart {
    sample_time: f64,
}

fn main() {}
