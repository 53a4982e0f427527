//! The data of the page's 3-D view of one run: every sample's joint
//! positions from the arm's forward kinematics, the obstacles' centres at
//! each sample, the reference path and the moment of least clearance. The
//! page's script only draws what this holds.

use serde::Serialize;

use crate::trace::RunTrace;

/// Positions are rounded to 1 / this many metres (10 µm): far below a
/// pixel, and it keeps the page small.
const STEPS_PER_METRE: f64 = 1e5;

/// Rounds to the nearest 10 µm; dividing (not multiplying by 1e-5) gives
/// the decimal's nearest double, which JSON writes short.
fn round(x: f64) -> f64 {
    (x * STEPS_PER_METRE).round() / STEPS_PER_METRE
}

fn round3(p: [f64; 3]) -> [f64; 3] {
    p.map(round)
}

/// One obstacle of the view.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneObstacle {
    /// Radius, m.
    pub radius: f64,
    /// Centre at each frame, m (one entry for every frame of the scene,
    /// equal for a fixed obstacle).
    pub centers: Vec<[f64; 3]>,
    /// Whether the obstacle moves.
    pub moving: bool,
}

/// The closest approach of the arm to an obstacle, as the view marks it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SceneLeast {
    /// The frame (index into [`Scene::t`]).
    pub frame: usize,
    /// Its time, s.
    pub t: f64,
    /// The clearance, m.
    pub clearance: f64,
    /// The closest link, 1..=4 (1 the column): frame's joints `link - 1` to
    /// `link`.
    pub link: usize,
    /// The closest obstacle's index in [`Scene::obstacles`].
    pub obstacle: usize,
}

/// Everything the 3-D view of one run draws.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scene {
    /// Caption: scenario and scheduler.
    pub title: String,
    /// Time of each frame, s (one frame per control step).
    pub t: Vec<f64>,
    /// Joint positions `P0..P4` of each frame, m; `P4` is the end-effector.
    pub joints: Vec<[[f64; 3]; 5]>,
    /// Clearance of each frame, m (`null` in JSON without obstacles).
    pub clearance: Vec<f64>,
    /// Tracking error of each frame, m.
    pub error: Vec<f64>,
    /// The reference path, m.
    pub path: Vec<[f64; 3]>,
    /// The obstacles.
    pub obstacles: Vec<SceneObstacle>,
    /// The moment of least clearance (`None` without obstacles or rows).
    pub least: Option<SceneLeast>,
}

impl Scene {
    /// The view of a run. The joints come from [`RunTrace::joint_positions`]
    /// (the forward kinematics with the run's arm), the least clearance from
    /// [`RunTrace::least_clearance`].
    pub fn from_trace(trace: &RunTrace) -> Scene {
        let t: Vec<f64> = trace.rows.iter().map(|r| r.t).collect();
        Scene {
            title: format!("{} ({})", trace.scenario, trace.scheduler),
            joints: trace
                .rows
                .iter()
                .map(|r| trace.joint_positions(r).map(round3))
                .collect(),
            clearance: trace.rows.iter().map(|r| round(r.clearance)).collect(),
            error: trace.rows.iter().map(|r| round(r.tracking_error)).collect(),
            path: trace.path.iter().copied().map(round3).collect(),
            obstacles: trace
                .obstacles
                .iter()
                .map(|o| SceneObstacle {
                    radius: o.radius,
                    centers: t.iter().map(|&t| round3(o.center_at(t))).collect(),
                    moving: o.is_moving(),
                })
                .collect(),
            least: trace.least_clearance().map(|l| SceneLeast {
                frame: l.row,
                t: l.t,
                clearance: l.clearance.distance,
                link: l.clearance.link,
                obstacle: l.clearance.obstacle,
            }),
            t,
        }
    }
}
