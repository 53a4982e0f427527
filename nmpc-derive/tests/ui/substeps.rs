use nmpc_core::Model;

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = step, integrator = discrete, substeps = 5)]
struct Discrete {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = euler, substeps = 0)]
struct NoSteps {
    sample_time: f64,
}

fn main() {}
