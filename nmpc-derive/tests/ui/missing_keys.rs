use nmpc_core::Model;

#[derive(Model)]
#[model(states = 2, dynamics = ode)]
struct Pendulum {
    length: f64,
}

#[derive(Model)]
struct NoAttribute {
    sample_time: f64,
}

#[derive(Model)]
#[model(states)]
struct NoValue {
    sample_time: f64,
}

fn main() {}
