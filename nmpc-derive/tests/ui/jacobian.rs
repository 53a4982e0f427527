use nmpc_core::Model;

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = step, integrator = discrete, sample_time = 1.0, jacobian = step_jacobian)]
struct Discrete {
    scale: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, jacobian = "ode_jacobian")]
struct Quoted {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, jacobian = linearize)]
struct Reserved {
    sample_time: f64,
}

fn main() {}
