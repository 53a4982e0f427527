use nmpc_core::Model;

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk45)]
struct Pendulum {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = "euler")]
struct Quoted {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = leapfrog)]
struct Unknown {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4(substeps = 5))]
struct WithArguments {
    sample_time: f64,
}

fn main() {}
