//! One controller step of the cart-pole swing-up at Np = Nc = 20, warm-started
//! as in closed loop (the shifted plan of the previous step, the state the
//! plant actually reached).
//!
//! - `mid_swing_up`: the steps from 0.4 s to 0.8 s of the swing-up, when the
//!   pole is swinging through the horizontal; each batch rebuilds the
//!   controller and replays the loop up to 0.4 s untimed.
//! - `upright`: steps of the loop after 5 s, balancing upright; the loop
//!   simply keeps running.
//!
//! Run with `cargo bench -p nmpc-core --bench cart_pole_step`.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use common::{CartPole, SwingUpCost};
use criterion::{Criterion, criterion_group, criterion_main};
use nmpc_core::nalgebra::{SVector, Vector1, Vector4};
use nmpc_core::simulate::{IntegratedPlant, Plant};
use nmpc_core::{Bounds, Controller, Discretized, Fixed, Integrator, Settings};

const DT: f64 = 0.05;

type CartPoleController = Controller<4, 1, Discretized<CartPole>, SwingUpCost, Fixed<()>>;

fn controller() -> CartPoleController {
    let model =
        Discretized::new(CartPole::EXAMPLE, Integrator::Rk4 { substeps: 2 }, DT).expect("model");
    let settings = Settings::builder()
        .prediction_horizon(20)
        .control_horizon(20)
        .max_iterations(15)
        .build()
        .expect("valid settings");
    Controller::builder(model, SwingUpCost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", Vector1::new(20.0)).expect("bounds"))
        .initial_input(Vector1::new(5.0))
        .build()
        .expect("build")
}

/// A closed loop from hanging down, advanced to step `k0` untimed.
struct Loop {
    controller: CartPoleController,
    plant: IntegratedPlant<CartPole>,
    state: Vector4<f64>,
    step: usize,
}

impl Loop {
    fn new(k0: usize) -> Self {
        let mut l = Loop {
            controller: controller(),
            plant: IntegratedPlant::new(CartPole::EXAMPLE, 20).expect("plant"),
            state: SVector::zeros(),
            step: 0,
        };
        for _ in 0..k0 {
            l.advance();
        }
        l
    }

    /// One closed-loop step; returns the time the controller took.
    fn advance(&mut self) -> Duration {
        let t = self.step as f64 * DT;
        let start = Instant::now();
        let u = black_box(self.controller.step(t, &self.state).expect("step")).input;
        let elapsed = start.elapsed();
        self.state = self.plant.advance(t, &self.state, &u, DT);
        self.step += 1;
        elapsed
    }
}

fn cart_pole_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("cart_pole_step_np20");
    group.bench_function("mid_swing_up", |b| {
        const K0: usize = 8;
        const WINDOW: u64 = 8;
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut done = 0;
            while done < iters {
                let mut l = Loop::new(K0);
                for _ in 0..WINDOW.min(iters - done) {
                    total += l.advance();
                    done += 1;
                }
            }
            total
        });
    });
    let mut upright = Loop::new(100);
    group.bench_function("upright", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| upright.advance()).sum());
    });
    group.finish();
    let x = upright.state;
    assert!(
        (x[1].cos() + 1.0).abs() < 1e-2,
        "still upright after the benchmark: {x:?}"
    );
}

criterion_group!(benches, cart_pole_step);
criterion_main!(benches);
