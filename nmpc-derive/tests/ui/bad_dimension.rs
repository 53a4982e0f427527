use nmpc_core::Model;

const N: usize = 2;

#[derive(Model)]
#[model(states = 0, inputs = -1, dynamics = ode, integrator = rk4)]
struct Zero {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = 2.5, inputs = N, dynamics = ode, integrator = rk4)]
struct Fractional {
    sample_time: f64,
}

#[derive(Model)]
#[model(states = "2", inputs = 1, dynamics = ode, integrator = rk4)]
struct Quoted {
    sample_time: f64,
}

fn main() {
    let _ = N;
}
