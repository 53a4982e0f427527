use nmpc_core::Model;

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, sample_time = 0.1)]
enum Pendulum {
    Short,
    Long,
}

#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, sample_time = 0.1)]
union Bits {
    value: f64,
    raw: u64,
}

// The stub impls keep this from adding "trait not implemented" errors.
fn sample_time_of(model: &impl Model<2, 1>) -> f64 {
    model.sample_time()
}

fn main() {
    let _ = sample_time_of(&Pendulum::Short);
    let _ = sample_time_of(&Bits { raw: 0 });
}
