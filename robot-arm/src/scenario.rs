//! Scenario files (TOML): the task, the controller's configuration, the
//! simulation, and the robot's (and plant's) parameters.
//!
//! Every field is documented, with its default, in `scenarios/README.md`.
//! Loading validates everything and refuses a malformed or impossible
//! scenario with a message that names the file, the field and the problem.

use nalgebra::{SVector, Vector3};
use serde::Deserialize;

use crate::constraint::{ClearanceConstraint, input_bounds, state_bounds};
use crate::cost::{ArmCost, CostWeights, DistanceRanges};
use crate::dynamics::{ArmDynamics, prediction_model};
use crate::error::Error;
use crate::geometry::{Obstacle, sphere_clearance};
use crate::kinematics::{link_segments, start_pose};
use crate::params::{ArmParams, ParamOverrides};
use crate::path::{Circle, Path, Polyline};
use crate::stiffness;

/// The most control steps a scenario may simulate (`duration /
/// sample_time`): a week of the paper's 0.5 s samples.
pub const MAX_STEPS: usize = 1_200_000;

/// The longest scenario name, in characters: the name becomes part of the
/// report's file names, which file systems cap at 255 bytes.
pub const MAX_NAME_CHARS: usize = 100;

/// The largest cost weight `q` or `r`: the cost's terms are normalised to
/// about 1, so a larger ratio between weights leaves the smaller term below
/// the solver's tolerances, and larger weights overflow the objective's
/// curvature.
pub const MAX_WEIGHT: f64 = 1e6;

/// The memory a scenario's closed loop may take (the solver's workspace plus
/// the recorded trace), in bytes: 4 GiB.
pub const MAX_RUN_BYTES: f64 = (4u64 << 30) as f64;

/// The time a scenario's closed loop may be estimated to take on one core,
/// in seconds: one hour ([`Scenario::estimate`]).
pub const MAX_RUN_SECONDS: f64 = 3600.0;
use crate::weights::{FuzzySource, RuleBase};

/// Which weight scheduler a scenario asks for.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum SchedulerKind {
    /// Fixed weights `q`, `r` from the file.
    #[default]
    Fixed,
    /// A fuzzy rule base behind the 0.2 m gate (robot-arm/docs/model.md#fuzzy-weights).
    Fuzzy(FuzzySource),
}

impl SchedulerKind {
    /// The paper's fuzzy system.
    pub const FUZZY: SchedulerKind = SchedulerKind::Fuzzy(FuzzySource::Paper);

    /// The shipped tuned fuzzy system.
    pub const FUZZY_TUNED: SchedulerKind = SchedulerKind::Fuzzy(FuzzySource::Tuned);

    /// The kind named `fixed`, `fuzzy` or `fuzzy-tuned`.
    pub fn from_name(name: &str) -> Option<SchedulerKind> {
        match name {
            "fixed" => Some(SchedulerKind::Fixed),
            "fuzzy" => Some(SchedulerKind::FUZZY),
            "fuzzy-tuned" => Some(SchedulerKind::FUZZY_TUNED),
            _ => None,
        }
    }
}

impl std::fmt::Display for SchedulerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SchedulerKind::Fixed => "fixed",
            SchedulerKind::Fuzzy(source) => source.label(),
        })
    }
}

#[derive(Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum RawScheduler {
    Fixed,
    Fuzzy,
    FuzzyTuned,
}

/// The controller's part of a scenario (`[controller]`).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    /// The sampling time `T`, s (default 0.5).
    pub sample_time: f64,
    /// The prediction horizon `Np`, in samples (default 5, or the control
    /// horizon when that is set longer).
    pub prediction_horizon: usize,
    /// The control horizon `Nc <= Np`, in samples (default 1).
    pub control_horizon: usize,
    /// RK4 steps per sample in the prediction model (default 5).
    pub prediction_substeps: usize,
    /// The weight scheduler the file names (`scheduler = "fixed"`,
    /// `"fuzzy"` or `"fuzzy-tuned"`, and `fuzzy_system = "FILE.fcl"` for a
    /// rule base of one's own), or `None` when it names none: then the runner
    /// chooses (the arm example runs fixed, fuzzy and fuzzy-tuned side by
    /// side).
    pub scheduler: Option<SchedulerKind>,
    /// The fixed weights `Q`, `R` (default 10, 0.8); used when the scheduler
    /// is fixed.
    pub weights: CostWeights,
    /// The hard clearance constraint's minimum clearance, m, or `None` (the
    /// default, the paper's reproduction).
    pub clearance_constraint: Option<f64>,
    /// The cost's normalisation ranges (default [0, 2.4] and [0, 1.2] m).
    pub ranges: DistanceRanges,
    /// The smoothing length of the tracking distance, m (default 0.001).
    pub tracking_smoothing: f64,
    /// The SQP solver's settings (`hessian`, `iteration`, `max_iterations`,
    /// `kkt_tolerance`, `regularization`, `formulation`, `qp_method`,
    /// `defect_pricing`, `convexification`; defaults: damped BFGS in single
    /// shooting, full SQP, 20, 1e-6, 1e-6, single shooting, automatic,
    /// uniform, automatic).
    pub solver: SolverConfig,
}

/// The solver's part of `[controller]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverConfig {
    /// The Hessian model (`hessian = "bfgs" | "exact"`), or `None` for the
    /// formulation's default ([`SolverConfig::hessian`]).
    pub hessian: Option<nmpc_core::HessianApproximation>,
    /// Full SQP or one iteration per step (`iteration = "sqp" | "rti"`).
    pub mode: nmpc_core::IterationMode,
    /// The cap on SQP iterations per step.
    pub max_iterations: usize,
    /// The KKT tolerance.
    pub kkt_tolerance: f64,
    /// The relative promised decrease below which the SQP stops
    /// (`Settings::objective_tolerance`; 0 turns the test off).
    pub objective_tolerance: f64,
    /// The Hessian's eigenvalue floor.
    pub regularization: f64,
    /// Single or multiple shooting (`formulation = "single" | "multiple"`).
    pub formulation: nmpc_core::Formulation,
    /// Multiple shooting's QP solver (`qp_method = "auto" | "clarabel" |
    /// "riccati"`, default `"auto"`).
    pub qp_method: nmpc_core::QpMethod,
    /// How multiple shooting's merit prices the defects (`defect_pricing =
    /// "uniform" | "per-stage"`, default `"uniform"`).
    pub defect_pricing: nmpc_core::DefectPricing,
    /// How the Hessian model is made positive semi-definite
    /// (`convexification = "auto" | "clip" | "mirror"`, default `"auto"`:
    /// mirrored under real-time iteration in multiple shooting, clipped
    /// otherwise).
    pub convexification: nmpc_core::Convexification,
}

/// The default relative objective tolerance of the arm's SQP: a full step
/// that gains less than 1e-8 of the merit ends the iteration. Measured on
/// the four default closed loops: every RMS tracking error within 0.6 mm of
/// the KKT test's alone, with 18-23 % fewer iterations; 1e-6 saves more
/// (44 % on obstacles-near, fixed) but moves the fuzzy obstacle-on-path loop
/// from 55.3 to 62.2 mm.
const OBJECTIVE_TOLERANCE: f64 = 1e-8;

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            hessian: None,
            mode: nmpc_core::IterationMode::Sqp,
            max_iterations: 20,
            kkt_tolerance: 1e-6,
            // The arm is redundant: its objective is flat along the
            // self-motion, where the KKT test alone keeps iterating on
            // inputs that no longer change the objective (measured on the
            // obstacles-near loop: 10.2 iterations per step with the KKT
            // test alone, 7.8 with 1e-8; RMS tracking error 14.3 mm in both).
            objective_tolerance: OBJECTIVE_TOLERANCE,
            regularization: 1e-6,
            formulation: nmpc_core::Formulation::SingleShooting,
            qp_method: nmpc_core::QpMethod::Auto,
            defect_pricing: nmpc_core::DefectPricing::Uniform,
            convexification: nmpc_core::Convexification::Auto,
        }
    }
}

impl SolverConfig {
    /// The Hessian model to run: the one chosen, else the formulation's
    /// default. Single shooting defaults to damped BFGS (measured on the
    /// paper's scenarios: the same closed loops as the exact, generalised
    /// Gauss-Newton, Hessian, with fewer steps at the iteration cap);
    /// multiple shooting has only its own, exact one.
    pub fn hessian(&self) -> nmpc_core::HessianApproximation {
        self.hessian.unwrap_or(
            if self.formulation == nmpc_core::Formulation::MultipleShooting {
                nmpc_core::HessianApproximation::Exact
            } else {
                nmpc_core::HessianApproximation::DampedBfgs
            },
        )
    }
}

/// The closed-loop simulation's part of a scenario (`[simulation]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimulationConfig {
    /// The simulated time, s (default: the path's duration plus 5 s).
    pub duration: f64,
    /// RK4 steps per sample in the simulated plant (default 50).
    pub plant_substeps: usize,
    /// The run fails after this many consecutive control steps fell back to
    /// the last plan (default 10, at least 1).
    pub max_consecutive_fallbacks: usize,
}

/// What a scenario's closed loop is estimated to cost before it runs
/// ([`Scenario::estimate`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunEstimate {
    /// Control steps.
    pub steps: usize,
    /// Memory: the solver's workspace and the recorded trace, bytes (an upper
    /// estimate).
    pub bytes: f64,
    /// Time on one core of a small x86-64 machine, seconds, when every step
    /// takes the iteration cap (an upper estimate within a factor of a few).
    pub seconds: f64,
}

/// A validated scenario, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The scenario's name.
    pub name: String,
    /// Where it was loaded from (the file, or the name given to
    /// [`Scenario::from_str`]).
    pub source: String,
    /// The controller's configuration.
    pub controller: ControllerConfig,
    /// The reference path.
    pub path: Path,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The start pose, rad (given, or by [`start_pose`] onto the path's start);
    /// the arm starts at rest.
    pub start_q: SVector<f64, 4>,
    /// The simulation's configuration.
    pub simulation: SimulationConfig,
    /// How the controller sees the obstacles (`[obstacle_sensing]`):
    /// `None`, it knows their motion in advance; otherwise only through
    /// noisy, delayed measurements ([`crate::ObstacleSensor`]), while the
    /// plant's obstacles move as `obstacles` says.
    pub obstacle_sensing: Option<crate::ObstacleSensing>,
    /// The prediction model's parameters: the defaults with `[robot]` applied.
    pub robot: ArmParams,
    /// The simulated plant's parameters: `robot` with `[plant]` applied.
    pub plant: ArmParams,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    controller: RawController,
    path: RawPath,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    #[serde(default)]
    start: RawStart,
    #[serde(default)]
    simulation: RawSimulation,
    obstacle_sensing: Option<RawSensing>,
    #[serde(default)]
    robot: ParamOverrides,
    #[serde(default)]
    plant: ParamOverrides,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawClearance {
    Switch(bool),
    Minimum(f64),
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    sample_time: Option<f64>,
    prediction_horizon: Option<usize>,
    control_horizon: Option<usize>,
    prediction_substeps: Option<usize>,
    scheduler: Option<RawScheduler>,
    fuzzy_system: Option<String>,
    q: Option<f64>,
    r: Option<f64>,
    clearance_constraint: Option<RawClearance>,
    path_distance_range: Option<[f64; 2]>,
    obstacle_distance_range: Option<[f64; 2]>,
    tracking_smoothing: Option<f64>,
    hessian: Option<nmpc_core::HessianApproximation>,
    iteration: Option<nmpc_core::IterationMode>,
    max_iterations: Option<usize>,
    kkt_tolerance: Option<f64>,
    objective_tolerance: Option<f64>,
    regularization: Option<f64>,
    formulation: Option<nmpc_core::Formulation>,
    qp_method: Option<nmpc_core::QpMethod>,
    defect_pricing: Option<nmpc_core::DefectPricing>,
    convexification: Option<nmpc_core::Convexification>,
}

#[derive(Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum PathKind {
    Polyline,
    Circle,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPath {
    kind: PathKind,
    speed: f64,
    closed: Option<bool>,
    points: Option<Vec<[f64; 3]>>,
    #[serde(alias = "center")]
    centre: Option<[f64; 3]>,
    radius: Option<f64>,
    normal: Option<[f64; 3]>,
    start_angle_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    #[serde(alias = "centre")]
    center: [f64; 3],
    radius: f64,
    velocity: Option<[f64; 3]>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStart {
    q_deg: Option<[f64; 4]>,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSimulation {
    duration: Option<f64>,
    plant_substeps: Option<usize>,
    max_consecutive_fallbacks: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensing {
    position_noise: f64,
    delay_samples: usize,
    velocity_window: usize,
    seed: Option<u64>,
}

/// Builds scenario errors for one file.
struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn err(&self, field: impl Into<String>, problem: impl Into<String>) -> Error {
        Error::Scenario {
            file: self.file.to_string(),
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// Re-homes an [`Error::Invalid`] of a lower layer under a TOML prefix.
    fn rebase(&self, prefix: &str, e: Error) -> Error {
        match e {
            Error::Invalid {
                field,
                value,
                reason,
            } => {
                if field == "velocity_limit" {
                    let deg = value
                        .parse::<f64>()
                        .map(f64::to_degrees)
                        .unwrap_or(f64::NAN);
                    self.err(
                        format!("{prefix}velocity_limit_deg_s"),
                        format!("{deg}: {reason}"),
                    )
                } else {
                    self.err(format!("{prefix}{field}"), format!("{value}: {reason}"))
                }
            }
            Error::OutOfReach { .. } => self.err(prefix.trim_end_matches('.'), e.to_string()),
            other => self.err(prefix.trim_end_matches('.'), other.to_string()),
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<f64, Error> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("{}: must be positive and finite", num(v))))
        }
    }

    fn weight(&self, field: &str, v: f64) -> Result<f64, Error> {
        let v = self.non_negative(field, v)?;
        if v > MAX_WEIGHT {
            return Err(self.err(field, format!("{}: at most {MAX_WEIGHT:e}", num(v))));
        }
        Ok(v)
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<f64, Error> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(
                field,
                format!("{}: must be non-negative and finite", num(v)),
            ))
        }
    }

    fn finite3(&self, field: &str, v: [f64; 3]) -> Result<Vector3<f64>, Error> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(Vector3::from(v))
        } else {
            Err(self.err(field, format!("{v:?}: must be finite")))
        }
    }

    fn unused(&self, field: &str, given: bool, kind: &str) -> Result<(), Error> {
        if given {
            Err(self.err(
                field,
                format!("is not used by a path of kind \"{kind}\"; remove it"),
            ))
        } else {
            Ok(())
        }
    }
}

/// Refuses an obstacle whose motion over the run passes through the arm's
/// fixed column (link 1), which no pose can avoid.
fn check_base_crossing(
    ck: &Checker<'_>,
    k: usize,
    o: &Obstacle,
    robot: &ArmParams,
    duration: f64,
) -> Result<(), Error> {
    if o.velocity == Vector3::zeros() {
        return Ok(());
    }
    let column = link_segments(robot, &SVector::<f64, 4>::zeros())[0];
    let gap = |t: f64| crate::geometry::point_segment_distance(&column, &o.center_at(t)) - o.radius;
    // The distance from a point moving on a line to a segment is convex in
    // time: golden-section search finds its minimum over the run.
    let (mut a, mut b) = (0.0, duration);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if gap(c) < gap(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let t = (a + b) / 2.0;
    if gap(t) <= 0.0 {
        return Err(ck.err(
            format!("obstacles[{k}].velocity"),
            format!(
                "the obstacle's motion runs it into the arm's fixed column (link 1) at t = {t:.3} s \
                 (centre {}, radius {} m), which no pose can avoid",
                fmt3(&o.center_at(t)),
                o.radius
            ),
        ));
    }
    Ok(())
}

/// The text of a scenario or family file (at most
/// [`crate::input::MAX_SCENARIO_BYTES`]) and its name for messages; `what`
/// names the kind of file in them.
pub(crate) fn read_text(
    path: &std::path::Path,
    what: &'static str,
) -> Result<(String, String), Error> {
    let text = crate::input::read_text(path, crate::input::MAX_SCENARIO_BYTES, what)?;
    Ok((text, path.display().to_string()))
}

/// A number for messages: plain where it reads well, in exponent form where
/// it would run to hundreds of digits.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-4..1e9).contains(&v.abs()) || !v.is_finite() {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

fn fmt3(p: &Vector3<f64>) -> String {
    format!("({:.4}, {:.4}, {:.4})", p.x, p.y, p.z)
}

impl Scenario {
    /// Loads and validates a scenario file.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read, [`Error::TooLarge`] above
    /// [`crate::input::MAX_SCENARIO_BYTES`] (checked before reading); otherwise as
    /// [`Scenario::from_str`], with the file's path in the message.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, Error> {
        let (text, file) = read_text(path.as_ref(), "scenario")?;
        Self::from_str(&text, &file)
    }

    /// Parses and validates a scenario from TOML text; `file` names it in
    /// messages.
    ///
    /// # Errors
    /// [`Error::Parse`] for invalid TOML, an unknown key, a wrong type or a
    /// missing field (with line and column); [`Error::Scenario`] naming the
    /// field for a value out of its domain: a non-positive sampling time,
    /// radius, speed or duration, horizons that are zero or with `Nc > Np`,
    /// an invalid robot or plant parameter, a path point out of the arm's
    /// reach, a start pose that cannot be computed, an obstacle that
    /// intersects the arm at the start pose or whose motion runs into the
    /// column, a run beyond the limits ([`MAX_STEPS`], the horizon and
    /// substep limits, [`MAX_RUN_BYTES`], [`MAX_RUN_SECONDS`]), or a model or
    /// plant too stiff for its RK4 substeps.
    pub fn from_str(text: &str, file: &str) -> Result<Self, Error> {
        let raw: RawScenario = toml::from_str(text).map_err(|source| Error::Parse {
            file: file.to_string(),
            source,
        })?;
        let ck = Checker { file };
        if raw.name.trim().is_empty() {
            return Err(ck.err("name", "must not be empty"));
        }
        let name_chars = raw.name.chars().count();
        if name_chars > MAX_NAME_CHARS {
            return Err(ck.err(
                "name",
                format!(
                    "{name_chars} characters: at most {MAX_NAME_CHARS} (the name becomes part of \
                     the report's file names)"
                ),
            ));
        }
        let controller = Self::controller(&ck, &raw.controller)?;
        let robot = raw.robot.apply(&ArmParams::default());
        robot.validate().map_err(|e| ck.rebase("robot.", e))?;
        let plant = raw.plant.apply(&robot);
        plant.validate().map_err(|e| ck.rebase("plant.", e))?;
        let path = Self::path(&ck, &raw.path, &robot)?;
        let obstacles = raw
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let field = format!("obstacles[{i}]");
                let center = ck.finite3(&format!("{field}.center"), o.center)?;
                if o.radius < 0.0 {
                    return Err(ck.err(
                        format!("{field}.radius"),
                        format!("{}: negative radius", o.radius),
                    ));
                }
                ck.positive(&format!("{field}.radius"), o.radius)?;
                let velocity =
                    ck.finite3(&format!("{field}.velocity"), o.velocity.unwrap_or([0.0; 3]))?;
                Obstacle::moving(center, o.radius, velocity)
                    .map_err(|e| ck.rebase(&format!("{field}."), e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let start_q = match raw.start.q_deg {
            Some(q) => {
                if !q.iter().all(|v| v.is_finite()) {
                    return Err(ck.err("start.q_deg", format!("{q:?}: must be finite")));
                }
                SVector::<f64, 4>::from(q).map(f64::to_radians)
            }
            None => {
                let field = match raw.path.kind {
                    PathKind::Polyline => "path.points[0]",
                    PathKind::Circle => "path",
                };
                start_pose(&robot, &path.start()).map_err(|e| {
                    ck.err(field, format!("no start pose (elbow up, q3 = q4) puts the end-effector on the path's start: {e}"))
                })?
            }
        };
        let segments = link_segments(&robot, &start_q);
        for (k, o) in obstacles.iter().enumerate() {
            for (i, s) in segments.iter().enumerate() {
                let d = sphere_clearance(s, &o.center, o.radius);
                if d <= 0.0 {
                    return Err(ck.err(
                        format!("obstacles[{k}]"),
                        format!(
                            "the obstacle at {} (radius {} m) intersects link {} of the arm at the start pose \
                             (clearance {d:.4} m)",
                            fmt3(&o.center),
                            o.radius,
                            i + 1
                        ),
                    ));
                }
            }
        }
        let simulation = SimulationConfig {
            duration: match raw.simulation.duration {
                Some(d) => ck.positive("simulation.duration", d)?,
                None => path.duration() + 5.0,
            },
            plant_substeps: match raw.simulation.plant_substeps {
                Some(0) => {
                    return Err(ck.err(
                        "simulation.plant_substeps",
                        "0: at least one step per sample",
                    ));
                }
                Some(n) if n > nmpc_core::MAX_SUBSTEPS => {
                    return Err(ck.err(
                        "simulation.plant_substeps",
                        format!("{n}: at most {} steps per sample", nmpc_core::MAX_SUBSTEPS),
                    ));
                }
                Some(n) => n,
                None => 50,
            },
            max_consecutive_fallbacks: match raw.simulation.max_consecutive_fallbacks {
                Some(0) => {
                    return Err(ck.err("simulation.max_consecutive_fallbacks", "0: at least 1"));
                }
                Some(n) => n,
                None => 10,
            },
        };
        let obstacle_sensing = match &raw.obstacle_sensing {
            None => None,
            Some(r) => {
                let sensing = crate::ObstacleSensing {
                    position_noise: r.position_noise,
                    delay_samples: r.delay_samples,
                    velocity_window: r.velocity_window,
                    seed: r.seed.unwrap_or(1),
                };
                sensing.validate().map_err(|e| ck.rebase("", e))?;
                if obstacles.is_empty() {
                    return Err(ck.err(
                        "obstacle_sensing",
                        "the scenario has no obstacles to measure",
                    ));
                }
                Some(sensing)
            }
        };
        let steps = simulation.duration / controller.sample_time;
        if steps > MAX_STEPS as f64 {
            return Err(ck.err(
                "simulation.duration",
                format!(
                    "{} s: {steps:.3e} control steps of controller.sample_time = {} s, \
                     at most {MAX_STEPS}",
                    num(simulation.duration),
                    num(controller.sample_time)
                ),
            ));
        }
        if simulation.duration < controller.sample_time {
            return Err(ck.err(
                "simulation.duration",
                format!(
                    "{} s: shorter than one sample (controller.sample_time = {} s)",
                    simulation.duration, controller.sample_time
                ),
            ));
        }
        for (k, o) in obstacles.iter().enumerate() {
            check_base_crossing(&ck, k, o, &robot, simulation.duration)?;
        }
        let scenario = Self {
            name: raw.name,
            source: file.to_string(),
            controller,
            path,
            obstacles,
            start_q,
            simulation,
            obstacle_sensing,
            robot,
            plant,
        };
        scenario.check_stiffness(&ck)?;
        scenario.check_resources(&ck)?;
        Ok(scenario)
    }

    /// Refuses a model or plant whose fastest mode the RK4 steps cannot
    /// follow, and a plant whose Coulomb friction would chatter.
    fn check_stiffness(&self, ck: &Checker<'_>) -> Result<(), Error> {
        let start: [f64; 4] = self.start_q.into();
        let dt = self.controller.sample_time;
        for (table, dynamics, substeps, field) in [
            (
                "robot",
                ArmDynamics::model(self.robot.clone()),
                self.controller.prediction_substeps,
                "controller.prediction_substeps",
            ),
            (
                "plant",
                ArmDynamics::plant(self.plant.clone()),
                self.simulation.plant_substeps,
                "simulation.plant_substeps",
            ),
        ] {
            let Some(mode) = stiffness::fastest_mode(&dynamics, &start) else {
                return Err(ck.err(
                    table,
                    "the parameters overflow the dynamics (a mode of the linearised dynamics is \
                     not finite): check gravity, the friction and the motor constants",
                ));
            };
            let h = dt / substeps as f64;
            if !stiffness::rk4_stable(mode.eigenvalue, h) {
                let culprit = stiffness::culprit(&dynamics, &start, &mode);
                let need = match stiffness::min_substeps(&mode, dt, nmpc_core::MAX_SUBSTEPS) {
                    Some(n) => format!("{field} >= {n}"),
                    None => format!("more than {} substeps", nmpc_core::MAX_SUBSTEPS),
                };
                return Err(ck.err(
                    format!("{table}.{culprit}"),
                    format!(
                        "makes the dynamics too stiff for RK4 with {field} = {substeps}: the \
                         fastest mode ({:.4e} /s at q = {:?} rad) times the step ({h:.3e} s) is \
                         outside RK4's stability region; it would take {need}",
                        mode.eigenvalue.norm(),
                        mode.q
                    ),
                ));
            }
            if table == "plant" {
                let inertia = stiffness::smallest_joint_inertia(&dynamics, &start);
                let p = &dynamics.params;
                if let Some(j) =
                    (0..4).find(|&j| p.coulomb_friction * h / inertia[j] > p.velocity_limit)
                {
                    return Err(ck.err(
                        "plant.coulomb_friction",
                        format!(
                            "{} N m: within one plant substep ({h:.3e} s) it would stop joint {} \
                             (inertia {:.4e} kg m^2) from the velocity limit, so the exact-sign \
                             friction would chatter; raise {field} or lower the friction",
                            p.coulomb_friction,
                            j + 1,
                            inertia[j]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Refuses a run whose estimate exceeds [`MAX_RUN_BYTES`] or
    /// [`MAX_RUN_SECONDS`].
    fn check_resources(&self, ck: &Checker<'_>) -> Result<(), Error> {
        let e = self.estimate().map_err(|e| ck.rebase("controller.", e))?;
        let drivers = format!(
            "controller.prediction_horizon = {}, controller.control_horizon = {}, \
             controller.prediction_substeps = {}, simulation.plant_substeps = {}, {} steps",
            self.controller.prediction_horizon,
            self.controller.control_horizon,
            self.controller.prediction_substeps,
            self.simulation.plant_substeps,
            e.steps
        );
        if e.bytes > MAX_RUN_BYTES {
            return Err(ck.err(
                "controller.prediction_horizon",
                format!(
                    "the run would take about {:.1} GiB of memory, above the limit of {:.0} GiB \
                     ({drivers})",
                    e.bytes / (1u64 << 30) as f64,
                    MAX_RUN_BYTES / (1u64 << 30) as f64
                ),
            ));
        }
        if e.seconds > MAX_RUN_SECONDS {
            return Err(ck.err(
                "simulation.duration",
                format!(
                    "the run could take about {:.0} s on one core, above the limit of {MAX_RUN_SECONDS:.0} s \
                     ({drivers})",
                    e.seconds
                ),
            ));
        }
        Ok(())
    }

    /// Estimates the closed loop's memory and time before it runs.
    ///
    /// Memory is the solver's workspace
    /// ([`nmpc_core::Settings::workspace_estimate`]) plus the recorded trace;
    /// time counts the plant's RK4 steps, the prediction's dual-number RK4
    /// steps and the QPs when every step takes the iteration cap, at rates of
    /// a small x86-64 core. Both err on the large side.
    ///
    /// # Errors
    /// [`Error::Core`] when the settings are invalid, and the errors of
    /// building the cost and the bounds.
    pub fn estimate(&self) -> Result<RunEstimate, Error> {
        let settings = self.settings();
        settings.validate()?;
        let builder = nmpc_core::Controller::builder(
            self.model()?,
            self.cost()?,
            nmpc_core::Fixed(self.controller.weights),
        )
        .settings(settings.clone())
        .input_bounds(self.input_bounds()?)
        .state_bounds(self.state_bounds()?)
        .constraints(crate::run::OptionalClearance(self.clearance_constraint()?))
        .max_terms();
        let size = builder.problem_size();
        let steps = self.steps();
        let np = settings.prediction_horizon as f64;
        // A trace row, and a step record with its predicted states.
        let per_step = 400.0 + np * 8.0 * 8.0;
        let bytes = builder.workspace_estimate() + steps as f64 * per_step;
        // Seconds per RK4 step of the arm: in f64 for the plant, with the
        // 8 + 4 dual directions of a linearisation for the prediction.
        const PLANT_STEP: f64 = 0.5e-6;
        const DUAL_STEP: f64 = 2.0e-6;
        // A QP: about 20 interior-point iterations, each a sparse
        // factorisation whose work is one pass of the free inputs' dense
        // columns over every row and variable (single shooting), or of the
        // stage bands (multiple shooting), at ENTRY seconds per entry (which
        // includes Clarabel's equilibration and refinement).
        const ENTRY: f64 = 1e-7;
        let nuf = (settings.control_horizon * size.inputs) as f64;
        let stage_rows = (size.state_bound_sides + size.constraints + size.max_terms) as f64;
        let rows = (size.input_bound_sides * settings.control_horizon) as f64 + np * stage_rows;
        let work = match settings.formulation {
            // Rows and variables (inputs and up to three slacks per stage).
            nmpc_core::Formulation::SingleShooting => (rows + nuf + 3.0 * np) * (nuf + 2.0),
            // Multiple shooting's banded QP.
            _ => np * (2.0 * size.states as f64 + size.inputs as f64 + stage_rows).powi(2),
        };
        let qp = 20.0 * ENTRY * work;
        let iteration = np * self.controller.prediction_substeps as f64 * DUAL_STEP * 2.0 + qp;
        let per_sample = self.simulation.plant_substeps as f64 * PLANT_STEP
            + settings.max_iterations as f64 * iteration;
        Ok(RunEstimate {
            steps,
            bytes,
            seconds: steps as f64 * per_sample,
        })
    }

    fn controller(ck: &Checker<'_>, c: &RawController) -> Result<ControllerConfig, Error> {
        let sample_time = ck.positive("controller.sample_time", c.sample_time.unwrap_or(0.5))?;
        // An unset prediction horizon is at least the control horizon, so
        // that setting one horizon alone is never an error.
        let control_horizon = c.control_horizon.unwrap_or(1);
        let prediction_horizon = c.prediction_horizon.unwrap_or(control_horizon.max(5));
        if prediction_horizon == 0 {
            return Err(ck.err("controller.prediction_horizon", "0: must be at least 1"));
        }
        if control_horizon == 0 {
            return Err(ck.err("controller.control_horizon", "0: must be at least 1"));
        }
        if prediction_horizon > nmpc_core::MAX_PREDICTION_HORIZON {
            return Err(ck.err(
                "controller.prediction_horizon",
                format!(
                    "{prediction_horizon}: at most {}",
                    nmpc_core::MAX_PREDICTION_HORIZON
                ),
            ));
        }
        if control_horizon > prediction_horizon {
            return Err(ck.err(
                "controller.control_horizon",
                format!(
                    "{control_horizon}: cannot exceed the prediction horizon \
                     (controller.prediction_horizon = {prediction_horizon})"
                ),
            ));
        }
        let prediction_substeps = c.prediction_substeps.unwrap_or(5);
        if prediction_substeps == 0 {
            return Err(ck.err(
                "controller.prediction_substeps",
                "0: at least one step per sample",
            ));
        }
        if prediction_substeps > nmpc_core::MAX_SUBSTEPS {
            return Err(ck.err(
                "controller.prediction_substeps",
                format!(
                    "{prediction_substeps}: at most {} steps per sample",
                    nmpc_core::MAX_SUBSTEPS
                ),
            ));
        }
        let q = ck.weight("controller.q", c.q.unwrap_or(10.0))?;
        let r = ck.weight("controller.r", c.r.unwrap_or(0.8))?;
        let clearance_constraint = match c.clearance_constraint {
            None | Some(RawClearance::Switch(false)) => None,
            Some(RawClearance::Switch(true)) => {
                return Err(ck.err(
                    "controller.clearance_constraint",
                    "true: give the minimum clearance in m (for example 0.01), or false",
                ));
            }
            Some(RawClearance::Minimum(d)) => {
                Some(ck.non_negative("controller.clearance_constraint", d)?)
            }
        };
        let defaults = DistanceRanges::default();
        let ranges = DistanceRanges {
            path: c.path_distance_range.unwrap_or(defaults.path),
            obstacle: c.obstacle_distance_range.unwrap_or(defaults.obstacle),
        };
        ranges.validate().map_err(|e| ck.rebase("controller.", e))?;
        let tracking_smoothing = ck.non_negative(
            "controller.tracking_smoothing",
            c.tracking_smoothing.unwrap_or(1e-3),
        )?;
        let width = ranges.path[1] - ranges.path[0];
        if tracking_smoothing > width {
            return Err(ck.err(
                "controller.tracking_smoothing",
                format!(
                    "{} m: longer than the path distance range ({width} m), it would smooth the \
                     whole tracking term away",
                    num(tracking_smoothing)
                ),
            ));
        }
        let d = SolverConfig::default();
        let max_iterations = c.max_iterations.unwrap_or(d.max_iterations);
        if max_iterations == 0 {
            return Err(ck.err("controller.max_iterations", "0: at least one SQP iteration"));
        }
        let kkt_tolerance = ck.positive(
            "controller.kkt_tolerance",
            c.kkt_tolerance.unwrap_or(d.kkt_tolerance),
        )?;
        let objective_tolerance = ck.non_negative(
            "controller.objective_tolerance",
            c.objective_tolerance.unwrap_or(d.objective_tolerance),
        )?;
        let regularization = ck.positive(
            "controller.regularization",
            c.regularization.unwrap_or(d.regularization),
        )?;
        let formulation = c.formulation.unwrap_or(d.formulation);
        if c.defect_pricing == Some(nmpc_core::DefectPricing::PerStage)
            && formulation != nmpc_core::Formulation::MultipleShooting
        {
            return Err(ck.err(
                "controller.defect_pricing",
                "\"per-stage\": single shooting has no defects to price; give \
                 controller.formulation = \"multiple\" or leave defect_pricing out",
            ));
        }
        match c.hessian {
            Some(nmpc_core::HessianApproximation::GaussNewton) => {
                return Err(ck.err(
                    "controller.hessian",
                    "\"gauss-newton\": the arm's cost has no least-squares residuals; give \
                     \"bfgs\" or \"exact\"",
                ));
            }
            Some(h)
                if formulation == nmpc_core::Formulation::MultipleShooting
                    && h != nmpc_core::HessianApproximation::Exact =>
            {
                let name =
                    toml::Value::try_from(h).map_or_else(|_| format!("{h:?}"), |v| v.to_string());
                return Err(ck.err(
                    "controller.hessian",
                    format!(
                        "{name}: multiple shooting (controller.formulation = \"multiple\") uses \
                         its own, exact Hessian; give \"exact\" or leave the Hessian out"
                    ),
                ));
            }
            _ => {}
        }
        let solver = SolverConfig {
            hessian: c.hessian,
            mode: c.iteration.unwrap_or(d.mode),
            max_iterations,
            kkt_tolerance,
            objective_tolerance,
            regularization,
            formulation,
            qp_method: c.qp_method.unwrap_or(d.qp_method),
            defect_pricing: c.defect_pricing.unwrap_or(d.defect_pricing),
            convexification: c.convexification.unwrap_or(d.convexification),
        };
        Ok(ControllerConfig {
            solver,
            sample_time,
            prediction_horizon,
            control_horizon,
            prediction_substeps,
            scheduler: Self::scheduler(ck, c)?,
            weights: CostWeights { q, r },
            clearance_constraint,
            ranges,
            tracking_smoothing,
        })
    }

    /// The scheduler named by `scheduler` and `fuzzy_system` (a path relative
    /// to the scenario file's directory).
    fn scheduler(ck: &Checker<'_>, c: &RawController) -> Result<Option<SchedulerKind>, Error> {
        let kind = match (c.scheduler, &c.fuzzy_system) {
            (None, None) => return Ok(None),
            (Some(RawScheduler::Fixed), None) => Ok(SchedulerKind::Fixed),
            (Some(RawScheduler::Fuzzy), None) => Ok(SchedulerKind::FUZZY),
            (Some(RawScheduler::FuzzyTuned), None) => Ok(SchedulerKind::FUZZY_TUNED),
            (None | Some(RawScheduler::Fuzzy), Some(file)) => {
                let dir = std::path::Path::new(ck.file)
                    .parent()
                    .unwrap_or(std::path::Path::new(""));
                let base = RuleBase::load(dir.join(file))
                    .map_err(|e| ck.err("controller.fuzzy_system", e.to_string()))?;
                Ok(SchedulerKind::Fuzzy(FuzzySource::Custom(std::sync::Arc::new(
                    base,
                ))))
            }
            (Some(other), Some(file)) => Err(ck.err(
                "controller.fuzzy_system",
                format!(
                    "\"{file}\" is given, but the scheduler is \"{}\": a fuzzy system file needs scheduler = \"fuzzy\"",
                    match other {
                        RawScheduler::Fixed => "fixed",
                        RawScheduler::Fuzzy => "fuzzy",
                        RawScheduler::FuzzyTuned => "fuzzy-tuned",
                    }
                ),
            )),
        };
        kind.map(Some)
    }

    fn path(ck: &Checker<'_>, p: &RawPath, robot: &ArmParams) -> Result<Path, Error> {
        ck.positive("path.speed", p.speed)?;
        let reach = robot.reach();
        let [_, l2, l3, l4] = robot.link_lengths;
        // The closest any pose brings the tip to the shoulder.
        let inner = (2.0 * l2.max(l3).max(l4) - reach).max(0.0);
        let shoulder = Vector3::zeros();
        match p.kind {
            PathKind::Polyline => {
                ck.unused("path.centre", p.centre.is_some(), "polyline")?;
                ck.unused("path.radius", p.radius.is_some(), "polyline")?;
                ck.unused("path.normal", p.normal.is_some(), "polyline")?;
                ck.unused(
                    "path.start_angle_deg",
                    p.start_angle_deg.is_some(),
                    "polyline",
                )?;
                let raw = p
                    .points
                    .as_ref()
                    .ok_or_else(|| ck.err("path.points", "missing: a polyline needs its points"))?;
                let points = raw
                    .iter()
                    .enumerate()
                    .map(|(i, v)| ck.finite3(&format!("path.points[{i}]"), *v))
                    .collect::<Result<Vec<_>, _>>()?;
                for (i, pt) in points.iter().enumerate() {
                    let d = pt.norm();
                    if d > reach {
                        return Err(ck.err(
                            format!("path.points[{i}]"),
                            format!("{} is out of reach: {d:.4} m from the shoulder, the arm reaches {reach:.4} m", fmt3(pt)),
                        ));
                    }
                }
                let closed = p.closed.unwrap_or(false);
                let n = points.len();
                if inner > 0.0 && n >= 2 {
                    let edges = if closed { n } else { n - 1 };
                    for i in 0..edges {
                        let seg = crate::kinematics::Segment {
                            start: points[i],
                            end: points[(i + 1) % n],
                        };
                        let d = crate::geometry::point_segment_distance(&seg, &shoulder);
                        if d < inner {
                            return Err(ck.err(
                                format!("path.points[{i}]"),
                                format!(
                                    "the edge from this point passes {d:.4} m from the shoulder, closer than \
                                     the arm can fold ({inner:.4} m)"
                                ),
                            ));
                        }
                    }
                }
                Polyline::new(points, closed, p.speed)
                    .map(Path::Polyline)
                    .map_err(|e| ck.rebase("path.", e))
            }
            PathKind::Circle => {
                ck.unused("path.points", p.points.is_some(), "circle")?;
                ck.unused("path.closed", p.closed.is_some(), "circle")?;
                let centre = ck.finite3(
                    "path.centre",
                    p.centre.ok_or_else(|| {
                        ck.err("path.centre", "missing: a circle needs its centre")
                    })?,
                )?;
                let radius = p
                    .radius
                    .ok_or_else(|| ck.err("path.radius", "missing: a circle needs its radius"))?;
                if radius < 0.0 {
                    return Err(ck.err("path.radius", format!("{radius}: negative radius")));
                }
                let normal = ck.finite3(
                    "path.normal",
                    p.normal.ok_or_else(|| {
                        ck.err(
                            "path.normal",
                            "missing: a circle needs the normal of its plane",
                        )
                    })?,
                )?;
                let angle = p.start_angle_deg.unwrap_or(0.0).to_radians();
                let circle = Circle::new(centre, radius, normal, angle, p.speed)
                    .map_err(|e| ck.rebase("path.", e))?;
                let (near, far) = circle.distance_range_from(&shoulder);
                if far > reach {
                    return Err(ck.err(
                        "path",
                        format!(
                            "the circle is out of reach: its farthest point is {far:.4} m from the shoulder, \
                             the arm reaches {reach:.4} m"
                        ),
                    ));
                }
                if near < inner {
                    return Err(ck.err(
                        "path",
                        format!("the circle passes {near:.4} m from the shoulder, closer than the arm can fold ({inner:.4} m)"),
                    ));
                }
                Ok(Path::Circle(circle))
            }
        }
    }

    /// The cost of this scenario for the prediction model's arm.
    ///
    /// # Errors
    /// [`Error::Invalid`] when the ranges or the smoothing length were changed
    /// to invalid values after loading.
    pub fn cost(&self) -> Result<ArmCost, Error> {
        ArmCost::new(
            self.robot.clone(),
            self.path.clone(),
            self.obstacles.clone(),
        )
        .with_ranges(self.controller.ranges)?
        .with_tracking_smoothing(self.controller.tracking_smoothing)
    }

    /// The prediction model: the robot's dynamics with smooth friction,
    /// discretised by RK4 with `prediction_substeps` steps per sample.
    ///
    /// # Errors
    /// [`Error::Core`] (cannot happen for a validated scenario).
    pub fn model(&self) -> Result<crate::dynamics::ServoArm, Error> {
        Ok(prediction_model(
            self.robot.clone(),
            self.controller.sample_time,
            self.controller.prediction_substeps,
        )?)
    }

    /// The simulated plant's continuous dynamics: the plant's parameters with
    /// exact sign friction (integrate with `simulation.plant_substeps` RK4
    /// steps per sample).
    pub fn plant_dynamics(&self) -> ArmDynamics {
        ArmDynamics::plant(self.plant.clone())
    }

    /// The hard clearance constraint, when the scenario asks for one.
    ///
    /// # Errors
    /// [`Error::Invalid`] when the minimum clearance was changed to a negative
    /// value after loading.
    pub fn clearance_constraint(&self) -> Result<Option<ClearanceConstraint>, Error> {
        self.controller
            .clearance_constraint
            .map(|d| ClearanceConstraint::new(self.robot.clone(), self.obstacles.clone(), d))
            .transpose()
    }

    /// The voltage bounds of the model's motors.
    ///
    /// # Errors
    /// As [`input_bounds`] (cannot happen for a validated scenario).
    pub fn input_bounds(&self) -> Result<nmpc_core::Bounds<4>, Error> {
        input_bounds(&self.robot)
    }

    /// The joint-velocity bounds of the model.
    ///
    /// # Errors
    /// As [`state_bounds`] (cannot happen for a validated scenario).
    pub fn state_bounds(&self) -> Result<nmpc_core::Bounds<8>, Error> {
        state_bounds(&self.robot)
    }

    /// The controller settings with this scenario's horizons (other settings
    /// at their defaults, but for the first step's cap: the scenario's
    /// `max_iterations` caps every step, the first one included, so that
    /// `cold_start_max_iterations` adds no iterations to it).
    pub fn settings(&self) -> nmpc_core::Settings {
        let mut s = nmpc_core::Settings::with_horizons(
            self.controller.prediction_horizon,
            self.controller.control_horizon,
        );
        s.hessian = self.controller.solver.hessian();
        s.mode = self.controller.solver.mode;
        s.max_iterations = self.controller.solver.max_iterations;
        s.cold_start_max_iterations = s.max_iterations;
        s.kkt_tolerance = self.controller.solver.kkt_tolerance;
        s.objective_tolerance = self.controller.solver.objective_tolerance;
        s.regularization = self.controller.solver.regularization;
        s.formulation = self.controller.solver.formulation;
        s.qp_method = self.controller.solver.qp_method;
        s.defect_pricing = self.controller.solver.defect_pricing;
        s.convexification = self.controller.solver.convexification;
        s
    }

    /// The initial state: the start pose at rest.
    pub fn initial_state(&self) -> SVector<f64, 8> {
        SVector::from_fn(|i, _| if i < 4 { self.start_q[i] } else { 0.0 })
    }

    /// The schedulers to run this scenario with: `chosen` when it is not
    /// empty (a command line's choice overrides the file), else the one the
    /// file names (`[controller] scheduler`), else `unnamed` (the runner's
    /// default for a file that names none).
    pub fn schedulers_to_run(
        &self,
        chosen: &[SchedulerKind],
        unnamed: &[SchedulerKind],
    ) -> Vec<SchedulerKind> {
        if !chosen.is_empty() {
            chosen.to_vec()
        } else if let Some(kind) = &self.controller.scheduler {
            vec![kind.clone()]
        } else {
            unnamed.to_vec()
        }
    }

    /// The number of control steps: `duration / sample_time`, rounded up
    /// (110 for the paper scenarios' 55 s at 0.5 s).
    pub fn steps(&self) -> usize {
        let n = self.simulation.duration / self.controller.sample_time;
        (n - 1e-9).ceil().max(1.0) as usize
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod limit_tests;
