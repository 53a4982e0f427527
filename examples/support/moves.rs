//! A small plant written as a new user would, with what the guide
//! recommends for smooth inputs: a point mass with drag (4 states, 2
//! inputs, RK4) tracking a circle, input-move penalties on both inputs, a
//! rate bound on the first and a soft round obstacle; Np = Nc = 30.

use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, run_closed_loop};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Fixed, Formulation, IterationMode, Model, Number,
    QpMethod, Report, Settings, Softening, Stage,
};

/// The horizon of the bench rows.
pub const HORIZON: usize = 30;
/// Closed-loop steps of the bench rows.
pub const STEPS: usize = 60;

/// A point mass in the plane pushed by two forces, with linear drag.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 4, inputs = 2, dynamics = ode, integrator = rk4, substeps = 1, sample_time = 0.1)]
pub struct PointMass {
    /// Drag per unit of speed, 1/s.
    pub drag: f64,
}

impl PointMass {
    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 2>) -> SVector<D, 4> {
        SVector::from([x[2], x[3], u[0] - x[2] * self.drag, u[1] - x[3] * self.drag])
    }
}

/// Track the unit circle at 0.5 rad/s; penalise speed, effort and moves.
#[derive(Clone, Copy, Debug)]
pub struct Circle;

impl Circle {
    fn error<D: Number>(t: f64, x: &SVector<D, 4>) -> (D, D) {
        let (s, c) = (0.5 * t).sin_cos();
        (x[0] - c, x[1] - s)
    }
}

impl Cost<4, 2> for Circle {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 2>, _: &()) -> D {
        let (ex, ey) = Self::error(s.t, s.x);
        let du = s.du();
        (ex * ex + ey * ey) * 10.0
            + (s.x[2] * s.x[2] + s.x[3] * s.x[3]) * 0.1
            + (s.u[0] * s.u[0] + s.u[1] * s.u[1]) * 0.01
            + (du[0] * du[0] + du[1] * du[1]) * 1.0
    }

    fn terminal<D: Number>(&self, t: f64, x: &SVector<D, 4>, _: &()) -> D {
        let (ex, ey) = Self::error(t, x);
        (ex * ex + ey * ey) * 100.0
    }
}

/// Keep out of a disc of radius 0.3 at (0.7, 0.7), at a price of 100.
#[derive(Clone, Copy, Debug)]
pub struct Disc;

impl Constraint<4, 2> for Disc {
    fn count(&self) -> usize {
        1
    }

    fn softening(&self, _row: usize) -> Option<Softening> {
        Some(Softening::Soft { penalty: 100.0 })
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 2>, out: &mut [D]) {
        let (dx, dy) = (s.x[0] - 0.7, s.x[1] - 0.7);
        out[0] = D::from(0.09) - dx * dx - dy * dy;
    }
}

/// The closed loop's reports, from rest at the origin.
///
/// # Errors
/// Invalid settings or a failing step.
pub fn run(
    formulation: Formulation,
    mode: IterationMode,
    qp_method: QpMethod,
) -> Result<Vec<Report>, Box<dyn std::error::Error>> {
    let settings = Settings::builder()
        .prediction_horizon(HORIZON)
        .control_horizon(HORIZON)
        .formulation(formulation)
        .mode(mode)
        .qp_method(qp_method)
        .build()?;
    let model = PointMass { drag: 0.2 };
    let mut controller = Controller::builder(model, Circle, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([2.0, 2.0]))?)
        .input_rate_bounds(SVector::from([0.5, f64::INFINITY]), Softening::Hard)?
        .constraints(Disc)
        .build()?;
    let mut plant = IntegratedPlant::new(model, 10)?;
    let log = run_closed_loop(
        &mut controller,
        &mut plant,
        SVector::zeros(),
        0.0,
        STEPS,
        |_| {},
    )?;
    Ok(log.records.iter().map(|r| r.report).collect())
}
