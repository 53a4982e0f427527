//! A cart-pole swung up from hanging down to upright with a bounded force,
//! written against nmpc-core alone.
//!
//! Run with `cargo run --release --example cart_pole`.

use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, run_closed_loop};
use nmpc_core::{Bounds, Controller, Fixed, Settings};

#[path = "../nmpc-core/tests/common/cart_pole.rs"]
mod cart_pole;
use cart_pole::{CART_POLE, SwingUpCost};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let plant = CART_POLE;
    let settings = Settings::builder()
        .prediction_horizon(30)
        .control_horizon(30)
        .max_iterations(30)
        .build()?;
    let mut controller = Controller::builder(plant, SwingUpCost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([20.0]))?)
        // Hanging at rest is a stationary point of the cost: start the first
        // plan from a push so the gradient is not zero.
        .initial_input(SVector::from([5.0]))
        .build()?;
    let mut sim = IntegratedPlant::new(plant, 20)?;
    let x0 = SVector::zeros();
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
    let upright_error =
        (log.final_state[1] - std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    let upright_error = upright_error.min(std::f64::consts::TAU - upright_error);
    println!(
        "after {:.1} s: {} from upright, cart at {:+.3} m",
        log.final_time,
        format_args!("{:.3} deg", upright_error.to_degrees()),
        log.final_state[0]
    );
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
