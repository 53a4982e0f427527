//! The 4-DOF redundant servo arm of Jasour & Farrokhi ("Path Tracking and
//! Obstacle Avoidance for Redundant Robotic Arms Using Fuzzy NMPC"), as the
//! first instance of the `nmpc-core` framework.
//!
//! SI units inside (m, kg, s, rad, V); degrees only at the edges (scenario
//! files), and always labelled.
//!
//! The model is written out, with its equations, default parameters, fuzzy
//! rule base and the choices made where the paper is unreadable, in
//! `robot-arm/docs/model.md` (in the repository).
//!
//! ```
//! use nmpc_core::{Cost, Model};
//! use robot_arm::{CostWeights, Scenario, end_effector, min_clearance};
//!
//! let scenario = Scenario::from_str(
//!     r#"
//!     name = "demo"
//!     [controller]
//!     q = 10.0
//!     r = 0.8
//!     [path]
//!     kind = "polyline"
//!     closed = true
//!     points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2], [0.6, 0.3, 0.6], [0.6, -0.3, 0.6]]
//!     speed = 0.04
//!     [[obstacles]]
//!     center = [0.45, 0.0, 0.1]
//!     radius = 0.05
//!     "#,
//!     "demo.toml",
//! )?;
//!
//! // The start pose puts the end-effector on the path's first corner.
//! let x0 = scenario.initial_state();
//! let q0 = x0.fixed_rows::<4>(0).into_owned();
//! let tip = end_effector(&scenario.robot, &q0);
//! assert!((tip - scenario.path.start()).norm() < 1e-9);
//!
//! // Predict one sample with 24 V on every motor, and evaluate the paper's
//! // cost and the clearance there.
//! let model = scenario.model()?;
//! let x1 = model.predict(&x0, &nalgebra::SVector::<f64, 4>::repeat(24.0));
//! let cost = scenario.cost()?;
//! let u = nalgebra::SVector::zeros();
//! let j = cost.stage(&nmpc_core::Stage::new(1, 0.5, &x1, &u, &u), &CostWeights { q: 10.0, r: 0.8 });
//! let q1 = x1.fixed_rows::<4>(0).into_owned();
//! let clearance = min_clearance(&scenario.robot, &q1, &scenario.obstacles, 0.5).unwrap();
//! assert!(j > 0.0 && clearance.distance > 0.0);
//! # Ok::<(), robot_arm::Error>(())
//! ```
//!
//! The pieces:
//! - [`ArmParams`]: every physical parameter, defaults, validation.
//! - [`kinematics`]: joint positions, end-effector (Eq. 1), link segments,
//!   the start pose's inverse kinematics ([`start_pose`]).
//! - [`dynamics`]: `M(q)`, its exact partials, `C`, `G`, friction, the motors,
//!   [`ArmDynamics`] (an [`nmpc_core::Dynamics`]) and [`prediction_model`].
//! - [`geometry`]: exact link-sphere distances, the clearance, its gradient and
//!   rate.
//! - [`path`]: polylines and circles with their time law.
//! - [`ArmCost`]: the paper's normalised cost, an [`nmpc_core::Cost`].
//! - [`ClearanceConstraint`], [`input_bounds`], [`state_bounds`].
//! - [`Scenario`]: TOML scenario files (see `scenarios/README.md`).
//! - [`run_scenario`]: a closed-loop run, recorded as a [`RunTrace`].
//! - `report` (feature `report`, on by default): CSV, JSON, SVG plots, the
//!   HTML page with a 3-D view of each run, the terminal table.
//! - [`family`]: scenario families and their reproducible generator;
//!   `sweep` (feature `report`): many closed loops in parallel, their rows,
//!   statistics and page; `tuning` (feature `report`): the rule base's
//!   tunable form and the tuner's objective.
//! - [`stiffness`]: the dynamics' fastest mode against RK4's stability
//!   region, for scenario validation.
//! - [`input`]: the size limits on the files read, and the bounded reader.
//! - [`weights`]: the fuzzy weight schedulers (the paper's rule base, the
//!   tuned one, any FCL file with the arm's variables).
#![warn(missing_docs)]

pub mod constraint;
pub mod cost;
pub mod dynamics;
mod error;
pub mod family;
pub mod geometry;
pub mod input;
pub mod kinematics;
pub mod params;
pub mod path;
#[cfg(feature = "report")]
pub mod report;
pub mod run;
pub mod scenario;
pub mod sensing;
pub mod stiffness;

#[doc(hidden)]
pub mod fuzzing;
#[cfg(feature = "report")]
pub mod sweep;
pub mod trace;
#[cfg(feature = "report")]
pub mod tuning;
pub mod weights;

#[cfg(test)]
mod test_util;

pub use constraint::{ClearanceConstraint, input_bounds, state_bounds};
/// The prediction model of the arm: its dynamics discretised over one sample.
pub type ArmModel = ServoArm;

pub use cost::{ArmCost, CostWeights, DistanceRanges, ObstacleTerm};
pub use dynamics::{ArmDynamics, FrictionLaw, ServoArm, prediction_model};
pub use error::Error;
pub use geometry::{Clearance, Obstacle, clearance_gradient, clearance_rate, min_clearance};
pub use kinematics::{Segment, end_effector, joint_positions, link_segments, start_pose};
pub use params::{ArmParams, ParamOverrides};
pub use path::{Circle, Path, Polyline};
pub use run::{ArmController, ArmScheduler, OptionalClearance, build_controller, run_scenario};
pub use scenario::{
    ControllerConfig, RunEstimate, Scenario, SchedulerKind, SimulationConfig, SolverConfig,
};
pub use sensing::{ObstacleSensing, ObstacleSensor};
pub use trace::{LeastClearance, ObstacleTrace, RunSummary, RunTrace, SolveTimeSummary, TraceRow};
pub use weights::{ArmWeights, FuzzySource, RuleBase};
