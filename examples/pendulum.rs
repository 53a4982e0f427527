//! A plant of one's own in full: a pendulum swung up from hanging down by a
//! bounded torque. README.md and nmpc-core's README show this file from its
//! first `use` on (a test checks that they match it, and runs it).
//!
//! Run with `cargo run --release --example pendulum`.

use nmpc_core::nalgebra::SVector;
use nmpc_core::{Bounds, Controller, Cost, Error, Fixed, Model, Number, Settings, Stage};

#[derive(Clone, Copy, Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, substeps = 4, sample_time = 0.05)]
struct Pendulum {
    length: f64,
}

impl Pendulum {
    /// Angle from hanging down and its rate; the input is an angular acceleration.
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], -(x[0].sin() * (9.81 / self.length)) + u[0]])
    }
}

/// Zero upright (angle pi), 20 hanging; the weight on the input is scheduled.
struct Upright;
impl Cost<2, 1> for Upright {
    type Weights = f64;
    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, w: &f64) -> D {
        (s.x[0].cos() + 1.0) * 10.0 + s.x[1] * s.x[1] * 0.1 + s.u[0] * s.u[0] * *w
    }
}

/// `steps` closed-loop steps from near hanging; the plant is the model
/// (public for the test that runs it).
pub fn swing_up(steps: usize) -> Result<SVector<f64, 2>, Error> {
    let pendulum = Pendulum { length: 1.0 };
    let mut controller = Controller::builder(pendulum, Upright, Fixed(1e-3))
        .settings(Settings::with_horizons(30, 10))
        .input_bounds(Bounds::symmetric("input", SVector::from([5.0]))?)
        .build()?;
    let mut x = SVector::from([0.1, 0.0]);
    for k in 0..steps {
        let step = controller.step(k as f64 * 0.05, &x)?;
        x = pendulum.predict(&x, &step.input);
    }
    Ok(x)
}

/// Prints the state after five seconds.
pub fn main() -> Result<(), Error> {
    let x = swing_up(100)?;
    println!(
        "after 5 s: angle {:.4} rad (upright: pi), rate {:.4} rad/s",
        x[0], x[1]
    );
    Ok(())
}
