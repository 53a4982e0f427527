//! Closed-loop runs of a scenario: the controller of the paper on the
//! simulated arm, recorded step by step for reports and checks.

use nalgebra::{SVector, Vector3};
use nmpc_core::simulate::{IntegratedPlant, LoopLimits, run_closed_loop_fed};
use nmpc_core::{
    Constraint, Controller, Number, SchedulerContext, SchedulerError, Stage, Status,
    WeightScheduler, WithMaxTerms,
};

use crate::scenario::SchedulerKind;
use crate::trace::{ObstacleTrace, RunTrace, TraceRow};
use crate::{
    ArmParams, ClearanceConstraint, CostWeights, Error, Obstacle, ObstacleSensor, Scenario,
    clearance_rate, end_effector, min_clearance,
};

/// The weights of the paper's cost, chosen once per control step: fixed, or
/// by the fuzzy system of robot-arm/docs/model.md#fuzzy-weights from the
/// measured clearance and its exact rate (the clearance's gradient along the
/// joint velocities, plus the obstacles' own motion).
pub struct ArmScheduler {
    kind: SchedulerKind,
    fixed: CostWeights,
    fuzzy: Option<crate::weights::ArmWeights>,
    robot: ArmParams,
    obstacles: Vec<Obstacle>,
}

impl ArmScheduler {
    /// A scheduler of the given kind for the scenario's robot and obstacles.
    ///
    /// # Errors
    /// [`Error::Fuzzy`] when the fuzzy system cannot be built.
    pub fn new(scenario: &Scenario, kind: &SchedulerKind) -> Result<Self, Error> {
        let fuzzy = match kind {
            SchedulerKind::Fixed => None,
            SchedulerKind::Fuzzy(source) => Some(source.scheduler()?),
        };
        Ok(Self {
            kind: kind.clone(),
            fixed: scenario.controller.weights,
            fuzzy,
            robot: scenario.robot.clone(),
            obstacles: scenario.obstacles.clone(),
        })
    }

    /// The scheduler's kind.
    pub fn kind(&self) -> &SchedulerKind {
        &self.kind
    }

    /// Replaces the obstacles the fuzzy rules measure the clearance from
    /// (the controller's belief, when it measures them).
    ///
    /// # Errors
    /// [`Error::Invalid`] naming `obstacles` when the count differs.
    pub fn set_obstacles(&mut self, obstacles: &[Obstacle]) -> Result<(), Error> {
        crate::cost::same_count(self.obstacles.len(), obstacles.len())?;
        self.obstacles.copy_from_slice(obstacles);
        Ok(())
    }
}

impl WeightScheduler<8, 4> for ArmScheduler {
    type Weights = CostWeights;

    fn weights(&mut self, ctx: &SchedulerContext<'_, 8, 4>) -> Result<CostWeights, SchedulerError> {
        let Some(fuzzy) = self.fuzzy.as_mut() else {
            return Ok(self.fixed);
        };
        let q = ctx.state.fixed_rows::<4>(0).into_owned();
        let qd = ctx.state.fixed_rows::<4>(4).into_owned();
        // Without obstacles the arm is always outside every boundary region.
        let (distance, rate) = clearance_rate(&self.robot, &q, &qd, &self.obstacles, ctx.time)
            .map_or((f64::INFINITY, 0.0), |(c, rate)| (c.distance, rate));
        let (wq, wr) = fuzzy.weights(distance, rate)?;
        Ok(CostWeights { q: wq, r: wr })
    }
}

/// The scenario's optional hard clearance constraint as one constraint type.
#[derive(Clone, Debug)]
pub struct OptionalClearance(pub Option<ClearanceConstraint>);

impl Constraint<8, 4> for OptionalClearance {
    fn count(&self) -> usize {
        self.0.as_ref().map_or(0, |c| c.count())
    }

    fn softening(&self, row: usize) -> Option<nmpc_core::Softening> {
        self.0.as_ref().and_then(|c| c.softening(row))
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 8, 4>, out: &mut [D]) {
        if let Some(c) = &self.0 {
            c.evaluate(s, out);
        }
    }

    fn uses_previous_input(&self) -> Option<bool> {
        self.0
            .as_ref()
            .map_or(Some(false), |c| c.uses_previous_input())
    }
}

/// The controller of a scenario, as [`build_controller`] makes it.
pub type ArmController = Controller<
    8,
    4,
    crate::ArmModel,
    crate::ArmCost,
    ArmScheduler,
    OptionalClearance,
    WithMaxTerms,
>;

/// The scenario's controller with the given scheduler.
///
/// # Errors
/// Whatever building the model, the cost, the bounds or the controller
/// refuses.
pub fn build_controller(scenario: &Scenario, kind: &SchedulerKind) -> Result<ArmController, Error> {
    let controller = Controller::builder(
        scenario.model()?,
        scenario.cost()?,
        ArmScheduler::new(scenario, kind)?,
    )
    .settings(scenario.settings())
    .input_bounds(scenario.input_bounds()?)
    .state_bounds(scenario.state_bounds()?)
    .constraints(OptionalClearance(scenario.clearance_constraint()?))
    .max_terms()
    .build()?;
    Ok(controller)
}

/// Runs the scenario's closed loop with the given scheduler: `steps()`
/// control steps on the simulated plant (its own parameters, exact sign
/// friction, RK4 with `plant_substeps` steps per sample). `progress` is called
/// after each step with (steps done, steps in all).
///
/// A run is a failure, not a result, when the solver gave up on it: after
/// `simulation.max_consecutive_fallbacks` consecutive fallbacks, when every
/// step fell back, or when an objective went NaN or infinite.
///
/// # Errors
/// [`Error::Core`] when the controller or the plant fails (NaN state, a
/// failing scheduler, too many consecutive fallbacks); [`Error::Run`] naming
/// the first step whose objective is not finite, or the first step of a run
/// in which every step fell back; and the errors of [`build_controller`].
pub fn run_scenario(
    scenario: &Scenario,
    kind: &SchedulerKind,
    mut progress: impl FnMut(usize, usize),
) -> Result<RunTrace, Error> {
    let mut controller = build_controller(scenario, kind)?;
    let mut plant = IntegratedPlant::new(
        scenario.plant_dynamics(),
        scenario.simulation.plant_substeps,
    )?;
    let steps = scenario.steps();
    let limits = LoopLimits {
        max_consecutive_fallbacks: Some(scenario.simulation.max_consecutive_fallbacks),
    };
    let run_error = |step: usize, time: f64, problem: String| Error::Run {
        scenario: scenario.name.clone(),
        scheduler: kind.to_string(),
        step,
        time,
        problem,
    };
    let mut sensor = scenario
        .obstacle_sensing
        .map(|sensing| {
            ObstacleSensor::new(
                sensing,
                &scenario.obstacles,
                scenario.controller.sample_time,
            )
        })
        .transpose()?;
    let mut feed_error = None;
    let log = run_closed_loop_fed(
        &mut controller,
        &mut plant,
        scenario.initial_state(),
        0.0,
        steps,
        &limits,
        |controller, _, t| {
            if let Some(sensor) = sensor.as_mut() {
                sensor.measure(t);
                if let Err(e) = believe(controller, sensor.belief()) {
                    feed_error.get_or_insert(e);
                }
            }
        },
        |record| progress(record.step + 1, steps),
    )
    .map_err(|e| match e {
        nmpc_core::Error::Fallbacks {
            first_step,
            first_time,
            count,
            status,
        } => run_error(
            first_step,
            first_time,
            format!(
                "{count} consecutive steps fell back to the last plan (the limit is \
                 simulation.max_consecutive_fallbacks = {}); the first: {status}",
                scenario.simulation.max_consecutive_fallbacks
            ),
        ),
        other => Error::Core(other),
    })?;
    if let Some(e) = feed_error {
        return Err(e);
    }
    if let Some(r) = log.records.iter().find(|r| !r.report.objective.is_finite()) {
        return Err(run_error(
            r.step,
            r.time,
            format!(
                "the objective is {} ({}): the prediction or the cost overflowed",
                r.report.objective, r.report.status
            ),
        ));
    }
    if let Some(first) = log.records.first()
        && log.records.iter().all(|r| r.report.fallback)
    {
        return Err(run_error(
            0,
            first.time,
            format!(
                "every step fell back to the last plan; the first: {}",
                first.report.status
            ),
        ));
    }
    let rows = log
        .records
        .iter()
        .map(|r| trace_row(scenario, r.time, &r.state, &r.input, &r.weights, &r.report))
        .collect();
    let fallbacks = log.records.iter().filter(|r| r.report.fallback).count();
    Ok(RunTrace {
        scenario: scenario.name.clone(),
        scheduler: kind.to_string(),
        sample_time: scenario.controller.sample_time,
        path: sample_path(scenario),
        obstacles: scenario
            .obstacles
            .iter()
            .map(|o| ObstacleTrace {
                center: o.center.into(),
                radius: o.radius,
                velocity: o.velocity.into(),
            })
            .collect(),
        rows,
        fallbacks,
        arm: scenario.plant.clone(),
    })
}

/// Hands the controller's cost, clearance rows and scheduler the obstacles
/// as it believes them to be.
fn believe(controller: &mut ArmController, obstacles: &[Obstacle]) -> Result<(), Error> {
    controller.cost_mut().set_obstacles(obstacles)?;
    if let Some(c) = controller.constraints_mut().0.as_mut() {
        c.set_obstacles(obstacles)?;
    }
    controller.scheduler_mut().set_obstacles(obstacles)
}

fn trace_row(
    scenario: &Scenario,
    t: f64,
    x: &SVector<f64, 8>,
    v: &SVector<f64, 4>,
    w: &CostWeights,
    report: &nmpc_core::Report,
) -> TraceRow {
    let q = x.fixed_rows::<4>(0).into_owned();
    let ee = end_effector(&scenario.plant, &q);
    let reference = scenario.path.reference(t);
    let clearance = min_clearance(&scenario.plant, &q, &scenario.obstacles, t)
        .map_or(f64::INFINITY, |c| c.distance);
    TraceRow {
        t,
        q: q.into(),
        qd: x.fixed_rows::<4>(4).into_owned().into(),
        v: (*v).into(),
        ee: ee.into(),
        reference: reference.into(),
        tracking_error: (ee - reference).norm(),
        clearance,
        weight_q: w.q,
        weight_r: w.r,
        objective: report.objective,
        sqp_iterations: report.sqp_iterations,
        qp_iterations: report.qp_iterations,
        line_search_trials: report.line_search_trials,
        step_length: report.step_length,
        solve_us: report.solve_time.as_secs_f64() * 1e6,
        status: status_name(&report.status).to_string(),
    }
}

fn status_name(status: &Status) -> &'static str {
    status.as_str()
}

/// The path sampled densely enough to draw (every 5 mm of arc, at least 200
/// points).
fn sample_path(scenario: &Scenario) -> Vec<[f64; 3]> {
    let path = &scenario.path;
    let n = ((path.length() / 0.005).ceil() as usize).max(200);
    let duration = path.duration();
    (0..=n)
        .map(|i| {
            let p: Vector3<f64> = path.reference(duration * i as f64 / n as f64);
            p.into()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINE: &str = r#"
name = "line"
[path]
kind = "polyline"
points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2]]
speed = 0.04
[simulation]
duration = 10.0
max_consecutive_fallbacks = 3
"#;

    #[test]
    fn a_loop_whose_solver_gives_up_is_a_failure_naming_its_first_step() {
        let mut s = Scenario::from_str(LINE, "line.toml").unwrap();
        // Past validation: a model without joint 4's rotor, whose fastest
        // mode (about 400 /s) RK4 steps of 0.1 s cannot follow, so every
        // prediction overflows and every step falls back.
        s.robot.motor_inertia[3] = 0.0;
        let err = run_scenario(&s, &SchedulerKind::Fixed, |_, _| {}).unwrap_err();
        match &err {
            Error::Run { step, problem, .. } => {
                assert_eq!(*step, 0, "{err}");
                assert!(problem.contains("3 consecutive steps fell back"), "{err}");
                assert!(
                    problem.contains("simulation.max_consecutive_fallbacks = 3"),
                    "{err}"
                );
            }
            other => panic!("expected a run failure, got {other:?}"),
        }
        assert!(
            err.to_string()
                .starts_with("line / fixed: step 0 (t = 0 s)"),
            "{err}"
        );
    }

    #[test]
    fn a_healthy_loop_runs_to_the_end() {
        let s = Scenario::from_str(LINE, "line.toml").unwrap();
        let trace = run_scenario(&s, &SchedulerKind::Fixed, |_, _| {}).unwrap();
        assert_eq!(trace.rows.len(), s.steps());
        assert!(trace.rows.iter().all(|r| r.objective.is_finite()));
        assert_eq!(trace.fallbacks, 0);
    }
}
