//! A user-written `WeightScheduler`: a planar robot (double integrator)
//! drives 4 m to a target with a short horizon (0.8 s); within 2.5 m of the
//! target the scheduler raises the weight on speed so the robot arrives
//! gently. With fixed weights the short horizon sees the target too late and
//! the robot overshoots; the printed table shows the difference.
//!
//! Run with `cargo run --release --example custom_scheduler`.

use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, run_closed_loop};
use nmpc_core::{
    Bounds, Controller, Cost, Fixed, Model, Number, SchedulerContext, SchedulerError, Settings,
    Stage, WeightScheduler,
};

/// A point mass in the plane with linear drag: state (x, y, vx, vy), input
/// acceleration (ax, ay).
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 4, inputs = 2, dynamics = ode, integrator = rk4, substeps = 2, sample_time = 0.1)]
struct PointMass {
    /// Drag per unit mass, 1/s.
    drag: f64,
}

impl PointMass {
    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 2>) -> SVector<D, 4> {
        SVector::from([x[2], x[3], u[0] - x[2] * self.drag, u[1] - x[3] * self.drag])
    }
}

/// The weights the cost reads: on position error, on speed, on acceleration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Weights {
    position: f64,
    speed: f64,
    effort: f64,
}

struct GoTo {
    target: [f64; 2],
}

impl Cost<4, 2> for GoTo {
    type Weights = Weights;

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 2>, w: &Weights) -> D {
        let (x, u) = (s.x, s.u);
        let ex = x[0] - self.target[0];
        let ey = x[1] - self.target[1];
        (ex * ex + ey * ey) * w.position
            + (x[2] * x[2] + x[3] * x[3]) * w.speed
            + (u[0] * u[0] + u[1] * u[1]) * w.effort
    }
}

/// Raises the speed weight smoothly as the robot comes within `radius` of
/// the target: far away it may hurry, close by it must brake.
struct SlowNearTarget {
    target: [f64; 2],
    radius: f64,
    far: Weights,
    near_speed: f64,
}

impl WeightScheduler<4, 2> for SlowNearTarget {
    type Weights = Weights;

    fn weights(&mut self, ctx: &SchedulerContext<'_, 4, 2>) -> Result<Weights, SchedulerError> {
        let d = ((ctx.state[0] - self.target[0]).powi(2) + (ctx.state[1] - self.target[1]).powi(2))
            .sqrt();
        let closeness = (1.0 - d / self.radius).clamp(0.0, 1.0);
        Ok(Weights {
            speed: self.far.speed + closeness * (self.near_speed - self.far.speed),
            ..self.far
        })
    }
}

const ROBOT: PointMass = PointMass { drag: 0.1 };

struct Outcome {
    arrival_speed: f64,
    overshoot: f64,
    time_to_10cm: Option<f64>,
    speed_weights: (f64, f64),
}

fn run<S: WeightScheduler<4, 2, Weights = Weights>>(
    scheduler: S,
) -> Result<Outcome, Box<dyn std::error::Error>> {
    let target = [4.0, 0.0];
    let mut controller = Controller::builder(ROBOT, GoTo { target }, scheduler)
        .settings(Settings::with_horizons(8, 2))
        .input_bounds(Bounds::symmetric("input", SVector::from([10.0, 10.0]))?)
        .build()?;
    let mut plant = IntegratedPlant::new(ROBOT, 10)?;
    let log = run_closed_loop(
        &mut controller,
        &mut plant,
        SVector::zeros(),
        0.0,
        80,
        |_| {},
    )?;
    let mut overshoot: f64 = 0.0;
    let mut time_to_10cm = None;
    let mut arrival_speed = 0.0;
    let mut w = (f64::INFINITY, f64::NEG_INFINITY);
    for r in &log.records {
        overshoot = overshoot.max(r.state[0] - target[0]);
        let d = ((r.state[0] - target[0]).powi(2) + r.state[1].powi(2)).sqrt();
        if time_to_10cm.is_none() && d < 0.1 {
            time_to_10cm = Some(r.time);
            arrival_speed = (r.state[2].powi(2) + r.state[3].powi(2)).sqrt();
        }
        w = (w.0.min(r.weights.speed), w.1.max(r.weights.speed));
    }
    Ok(Outcome {
        arrival_speed,
        overshoot,
        time_to_10cm,
        speed_weights: w,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let far = Weights {
        position: 1.0,
        speed: 0.01,
        effort: 0.01,
    };
    let fixed = run(Fixed(far))?;
    let scheduled = run(SlowNearTarget {
        target: [4.0, 0.0],
        radius: 2.5,
        far,
        near_speed: 2.0,
    })?;
    println!(
        "{:<22} {:>14} {:>14} {:>16} {:>20}",
        "weights", "overshoot (m)", "speed at 10 cm", "reached 10 cm at", "speed weight range"
    );
    for (name, o) in [("fixed", &fixed), ("slow near target", &scheduled)] {
        println!(
            "{:<22} {:>14.3} {:>12.3} m/s {:>14} {:>9.2} .. {:.2}",
            name,
            o.overshoot,
            o.arrival_speed,
            o.time_to_10cm
                .map_or("never".to_string(), |t| format!("{t:.1} s")),
            o.speed_weights.0,
            o.speed_weights.1,
        );
    }
    Ok(())
}
