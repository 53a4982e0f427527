//! A cart-pole swung up from hanging down to upright with a bounded force,
//! written against nmpc-core alone.
//!
//! Run with `cargo run --release --example cart_pole`.

use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, run_closed_loop};
use nmpc_core::{
    Bounds, Controller, Cost, Discretized, Dynamics, Fixed, Integrator, Number, Settings,
};

/// Cart mass 1 kg, pole 0.3 kg on a 0.5 m massless rod; angle from hanging down.
#[derive(Clone, Copy, Debug)]
struct CartPole {
    cart_mass: f64,
    pole_mass: f64,
    length: f64,
    gravity: f64,
}

impl Dynamics<4, 1> for CartPole {
    fn derivative<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 1>) -> SVector<D, 4> {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, self.gravity);
        let (s, c) = x[1].sin_cos();
        let w = x[3];
        let den = s * s * mp + mc;
        let xdd = (u[0] + s * mp * (w * w * l + c * g)) / den;
        let thdd = (-(u[0] * c) - c * s * w * w * (mp * l) - s * ((mc + mp) * g)) / (den * l);
        SVector::from([x[2], w, xdd, thdd])
    }
}

/// Upright (angle pi) at the origin, small force.
#[derive(Clone, Copy, Debug)]
struct SwingUpCost;

impl Cost<4, 1> for SwingUpCost {
    type Weights = ();

    fn stage<D: Number>(
        &self,
        _j: usize,
        _t: f64,
        x: &SVector<D, 4>,
        u: &SVector<D, 1>,
        _w: &(),
    ) -> D {
        let upright = x[1].cos() + 1.0; // 0 when upright, 2 hanging down
        x[0] * x[0] * 1.0
            + upright * upright * 10.0
            + x[2] * x[2] * 0.1
            + x[3] * x[3] * 0.1
            + u[0] * u[0] * 1e-3
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 4>, _w: &()) -> D {
        let upright = x[1].cos() + 1.0;
        (x[0] * x[0] + upright * upright * 10.0 + x[2] * x[2] + x[3] * x[3]) * 10.0
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let plant = CartPole {
        cart_mass: 1.0,
        pole_mass: 0.3,
        length: 0.5,
        gravity: 9.81,
    };
    let dt = 0.05;
    let model = Discretized::new(plant, Integrator::Rk4 { substeps: 2 }, dt)?;
    let settings = Settings {
        max_iterations: 30,
        ..Settings::with_horizons(30, 30)
    };
    let mut controller = Controller::builder(model, SwingUpCost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([20.0]))?)
        // Hanging at rest is a stationary point of the cost: start the first
        // plan from a push so the gradient is not zero.
        .initial_input(SVector::from([5.0]))
        .build()?;
    let mut sim = IntegratedPlant::new(plant, 20)?;
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0]);
    let log = run_closed_loop(&mut controller, &mut sim, x0, 0.0, 120, |r| {
        if r.step % 10 == 0 {
            println!(
                "t = {:5.2} s  cart {:+.3} m  angle {:7.2} deg  force {:+7.2} N  {} ({} it)",
                r.time,
                r.state[0],
                r.state[1].to_degrees(),
                r.input[0],
                r.report.status,
                r.report.sqp_iterations
            );
        }
    })?;
    let s = log.summary();
    println!("final angle {:.2} deg", log.final_state[1].to_degrees());
    println!(
        "solve time median {:?} p95 {:?} max {:?}, mean SQP iterations {:.1}, converged {}/{}",
        s.solve_time_median,
        s.solve_time_p95,
        s.solve_time_max,
        s.sqp_iterations_mean,
        s.converged,
        s.steps
    );
    Ok(())
}
