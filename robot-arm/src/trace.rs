//! What a closed-loop run records: one [`TraceRow`] per control step, the
//! run as a whole ([`RunTrace`]) and its statistics ([`RunSummary`]).
//!
//! Units are SI throughout (rad, rad/s, V, m, s; solve times in µs).
//! The reports (the `report` module) read these types; they do not depend on
//! any output format.

use nalgebra::{SVector, Vector3};
use nmpc_core::stats;
use serde::{Deserialize, Serialize};

use crate::geometry::{Clearance, Obstacle, min_clearance};
use crate::kinematics::joint_positions;
use crate::params::ArmParams;

/// One control step of a closed-loop run, as recorded by the simulation.
///
/// All values are SI: angles in rad, angular velocities in rad/s, voltages in
/// V, positions and distances in m, times in s (solve time in µs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    /// Time of the sample, s.
    pub t: f64,
    /// Joint angles q1..q4 at the sample, rad.
    pub q: [f64; 4],
    /// Joint velocities q'1..q'4 at the sample, rad/s.
    pub qd: [f64; 4],
    /// Input voltages V1..V4 applied (zero-order hold) from this sample to
    /// the next, V.
    pub v: [f64; 4],
    /// End-effector position at the sample, m.
    pub ee: [f64; 3],
    /// Reference point of the path at the sample's time, m.
    pub reference: [f64; 3],
    /// Euclidean distance between end-effector and reference point, m.
    pub tracking_error: f64,
    /// Minimum distance between the links and the obstacles' surfaces, m
    /// (negative: penetration; `+inf` when there are no obstacles).
    pub clearance: f64,
    /// Tracking weight Q used at this step.
    pub weight_q: f64,
    /// Obstacle weight R used at this step.
    pub weight_r: f64,
    /// Optimal value of the NMPC objective at this step.
    pub objective: f64,
    /// Number of SQP iterations of this step's solve.
    pub sqp_iterations: usize,
    /// Interior-point iterations of this step's QPs.
    #[serde(default)]
    pub qp_iterations: usize,
    /// Merit evaluations of this step's line searches.
    #[serde(default)]
    pub line_search_trials: usize,
    /// The step length the step's last line search accepted (1: the QP's
    /// full step; 0: none accepted).
    #[serde(default)]
    pub step_length: f64,
    /// Wall-clock time of this step's solve, µs.
    pub solve_us: f64,
    /// Solver status of this step (free text, e.g. `"converged"`).
    pub status: String,
}

/// A spherical obstacle as drawn in the plots.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObstacleTrace {
    /// Centre at t = 0, m.
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
    /// Constant velocity of the centre, m/s (zero for a fixed obstacle).
    pub velocity: [f64; 3],
}

impl ObstacleTrace {
    /// Whether the obstacle moves (any velocity component is non-zero).
    pub fn is_moving(&self) -> bool {
        self.velocity.iter().any(|&v| v != 0.0)
    }

    /// Centre at time `t` (s), m: `center + velocity * t`.
    pub fn center_at(&self, t: f64) -> [f64; 3] {
        [
            self.center[0] + self.velocity[0] * t,
            self.center[1] + self.velocity[1] * t,
            self.center[2] + self.velocity[2] * t,
        ]
    }
}

/// Everything recorded about one closed-loop run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTrace {
    /// Scenario name (e.g. `"obstacle-on-path"`).
    pub scenario: String,
    /// Weight scheduler name (e.g. `"fixed"` or `"fuzzy"`).
    pub scheduler: String,
    /// Controller sampling time T, s.
    pub sample_time: f64,
    /// The reference path, densely sampled, for drawing (m).
    pub path: Vec<[f64; 3]>,
    /// The obstacles of the scenario.
    pub obstacles: Vec<ObstacleTrace>,
    /// One row per control step, in time order.
    pub rows: Vec<TraceRow>,
    /// Number of steps on which the controller fell back to a backup input
    /// (e.g. because the solver failed).
    pub fallbacks: usize,
    /// The simulated arm's parameters: its link lengths place the links of
    /// every row's pose (see [`RunTrace::joint_positions`]).
    #[serde(default)]
    pub arm: ArmParams,
}

/// Statistics of the solve times of a run, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SolveTimeSummary {
    /// Median: the middle value of the sorted times, or the mean of the two
    /// middle values for an even count.
    pub median: f64,
    /// 95th percentile by the nearest-rank method: the `ceil(0.95 n)`-th
    /// smallest value (1-based).
    pub p95: f64,
    /// Largest (worst) solve time.
    pub max: f64,
}

/// Summary of one run: one entry of `summary.json`'s `"runs"` array.
///
/// Serialises to exactly these JSON fields: `scenario`, `scheduler`,
/// `steps`, `rms_tracking_error_m`, `max_tracking_error_m`,
/// `min_clearance_m`, `contact`, `solve_time_us` (`median`, `p95`, `max`),
/// `sqp_iterations_mean`, `fallbacks`. Non-finite numbers (e.g. the
/// statistics of an empty run, or the clearance without obstacles) are
/// written as JSON `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Weight scheduler name.
    pub scheduler: String,
    /// Number of control steps (trace rows).
    pub steps: usize,
    /// Root mean square of the tracking error over all rows,
    /// `sqrt(sum(e_k^2) / n)`, m.
    pub rms_tracking_error_m: f64,
    /// Largest tracking error over all rows, m.
    pub max_tracking_error_m: f64,
    /// Smallest clearance over all rows, m (negative: penetration).
    pub min_clearance_m: f64,
    /// Whether the arm touched an obstacle: `min_clearance_m <= 0`.
    pub contact: bool,
    /// Solve time statistics, µs.
    pub solve_time_us: SolveTimeSummary,
    /// Mean number of SQP iterations per step.
    pub sqp_iterations_mean: f64,
    /// Number of fallback steps (copied from [`RunTrace::fallbacks`]).
    pub fallbacks: usize,
}

impl RunSummary {
    /// Computes the summary of a run.
    ///
    /// Definitions (n = number of rows):
    /// - RMS tracking error: `sqrt(sum(e_k^2) / n)` over all rows;
    /// - max tracking error, min clearance, max solve time: over all rows;
    /// - `contact`: `min_clearance_m <= 0`;
    /// - median solve time: the middle value of the sorted times (n odd), or
    ///   the mean of the two middle values (n even);
    /// - p95 solve time: nearest rank, the `ceil(0.95 n)`-th smallest value;
    /// - SQP iterations mean: `sum(iterations) / n`.
    ///
    /// For an empty trace every statistic is NaN and `contact` is false.
    pub fn from_trace(trace: &RunTrace) -> RunSummary {
        let rows = &trace.rows;
        let n = rows.len();
        let (rms, max_err, min_clear, iters_mean) = if n == 0 {
            (f64::NAN, f64::NAN, f64::NAN, f64::NAN)
        } else {
            let sum_sq: f64 = rows
                .iter()
                .map(|r| r.tracking_error * r.tracking_error)
                .sum();
            let max_err = rows
                .iter()
                .map(|r| r.tracking_error)
                .fold(f64::NEG_INFINITY, f64::max);
            let min_clear = rows
                .iter()
                .map(|r| r.clearance)
                .fold(f64::INFINITY, f64::min);
            let iters: usize = rows.iter().map(|r| r.sqp_iterations).sum();
            (
                (sum_sq / n as f64).sqrt(),
                max_err,
                min_clear,
                iters as f64 / n as f64,
            )
        };
        let mut times: Vec<f64> = rows.iter().map(|r| r.solve_us).collect();
        times.sort_by(f64::total_cmp);
        RunSummary {
            scenario: trace.scenario.clone(),
            scheduler: trace.scheduler.clone(),
            steps: n,
            rms_tracking_error_m: rms,
            max_tracking_error_m: max_err,
            min_clearance_m: min_clear,
            contact: min_clear <= 0.0,
            solve_time_us: SolveTimeSummary {
                median: stats::median(&times).unwrap_or(f64::NAN),
                p95: stats::nearest_rank(&times, 95).unwrap_or(f64::NAN),
                max: times.last().copied().unwrap_or(f64::NAN),
            },
            sqp_iterations_mean: iters_mean,
            fallbacks: trace.fallbacks,
        }
    }
}

impl ObstacleTrace {
    /// The obstacle as the geometry's [`Obstacle`] (no validation: a trace
    /// records obstacles that were valid when the run was made).
    pub fn to_obstacle(&self) -> Obstacle {
        Obstacle {
            center: Vector3::from(self.center),
            radius: self.radius,
            velocity: Vector3::from(self.velocity),
        }
    }
}

/// The moment of a run at which the arm came closest to an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeastClearance {
    /// Index of the row (control step).
    pub row: usize,
    /// Time of that row, s.
    pub t: f64,
    /// The clearance there, with the closest link (1..=4, 1 the column) and
    /// the obstacle's index in [`RunTrace::obstacles`].
    pub clearance: Clearance<f64>,
}

impl RunTrace {
    /// The joint positions `P0..P4` (foot of the column, shoulder, elbow,
    /// wrist, tip; m) of the arm in `row`, from the forward kinematics with
    /// the run's [`RunTrace::arm`].
    pub fn joint_positions(&self, row: &TraceRow) -> [[f64; 3]; 5] {
        joint_positions(&self.arm, &SVector::from(row.q)).map(Into::into)
    }

    /// The run's obstacles as the geometry's [`Obstacle`]s.
    pub fn geometry_obstacles(&self) -> Vec<Obstacle> {
        self.obstacles
            .iter()
            .map(ObstacleTrace::to_obstacle)
            .collect()
    }

    /// The row with the smallest clearance (the first of equal ones), with
    /// its closest link and obstacle recomputed by the geometry; `None` for a
    /// run without rows or without obstacles.
    pub fn least_clearance(&self) -> Option<LeastClearance> {
        let obstacles = self.geometry_obstacles();
        let mut best: Option<LeastClearance> = None;
        for (i, row) in self.rows.iter().enumerate() {
            let c = min_clearance(&self.arm, &SVector::from(row.q), &obstacles, row.t)?;
            if best.is_none_or(|b| c.distance < b.clearance.distance) {
                best = Some(LeastClearance {
                    row: i,
                    t: row.t,
                    clearance: c,
                });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::hand_trace;

    #[test]
    fn summary_statistics_match_hand_computed_values() {
        let s = RunSummary::from_trace(&hand_trace());
        assert_eq!(s.steps, 4);
        assert!((s.rms_tracking_error_m - 2.5).abs() < 1e-12);
        assert_eq!(s.max_tracking_error_m, 4.0);
        assert_eq!(s.min_clearance_m, 0.1);
        assert!(!s.contact);
        assert_eq!(s.solve_time_us.median, 25.0);
        assert_eq!(s.solve_time_us.p95, 40.0);
        assert_eq!(s.solve_time_us.max, 40.0);
        assert_eq!(s.sqp_iterations_mean, 3.0);
        assert_eq!(s.fallbacks, 2);
    }

    #[test]
    fn contact_flag_includes_zero_clearance() {
        let mut t = hand_trace();
        t.rows[2].clearance = 0.0;
        assert!(RunSummary::from_trace(&t).contact);
        t.rows[2].clearance = -0.01;
        let s = RunSummary::from_trace(&t);
        assert!(s.contact);
        assert_eq!(s.min_clearance_m, -0.01);
    }

    #[test]
    fn odd_count_takes_the_middle_solve_time() {
        // 3 rows: times 40, 10, 30 -> sorted 10 30 40: median 30; p95 rank
        // ceil(2.85) = 3 -> 40.
        let mut t = hand_trace();
        t.rows.pop();
        let s = RunSummary::from_trace(&t);
        assert_eq!(s.solve_time_us.median, 30.0);
        assert_eq!(s.solve_time_us.p95, 40.0);
    }

    #[test]
    fn empty_trace_gives_nan_statistics() {
        let s = RunSummary::from_trace(&RunTrace::default());
        assert_eq!(s.steps, 0);
        assert!(s.rms_tracking_error_m.is_nan());
        assert!(s.solve_time_us.median.is_nan());
        assert!(!s.contact);
    }

    #[test]
    fn joint_positions_follow_the_link_lengths() {
        // Default links 0.3, 0.5, 0.4, 0.3: stretched along x at q = 0,
        // along y after q1 = 90 deg, the column below the shoulder.
        let trace = RunTrace::default();
        let straight = trace.joint_positions(&TraceRow::default());
        let want = [
            [0.0, 0.0, -0.3],
            [0.0, 0.0, 0.0],
            [0.5, 0.0, 0.0],
            [0.9, 0.0, 0.0],
            [1.2, 0.0, 0.0],
        ];
        for (p, w) in straight.iter().zip(want) {
            for k in 0..3 {
                assert!((p[k] - w[k]).abs() < 1e-12, "{straight:?}");
            }
        }
        let turned = trace.joint_positions(&TraceRow {
            q: [std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
            ..TraceRow::default()
        });
        assert!((turned[4][0]).abs() < 1e-12 && (turned[4][1] - 1.2).abs() < 1e-12);
    }

    #[test]
    fn least_clearance_finds_the_row_link_and_obstacle() {
        // The arm stretched along x (links 2..4 cover x in [0, 0.5],
        // [0.5, 0.9], [0.9, 1.2]); a sphere of radius 0.05 above x = 0.6
        // sinks at 0.1 m/s from z = 0.2: link 3 is closest, its clearance
        // 0.2 - 0.05 = 0.15 m at t = 0 and 0.1 - 0.05 = 0.05 m at t = 1.
        let trace = RunTrace {
            rows: vec![
                TraceRow::default(),
                TraceRow {
                    t: 1.0,
                    ..TraceRow::default()
                },
            ],
            obstacles: vec![
                ObstacleTrace {
                    center: [0.0, 2.0, 0.0],
                    radius: 0.1,
                    velocity: [0.0; 3],
                },
                ObstacleTrace {
                    center: [0.6, 0.0, 0.2],
                    radius: 0.05,
                    velocity: [0.0, 0.0, -0.1],
                },
            ],
            ..RunTrace::default()
        };
        let least = trace.least_clearance().unwrap();
        assert_eq!((least.row, least.t), (1, 1.0));
        assert_eq!((least.clearance.link, least.clearance.obstacle), (3, 1));
        assert!((least.clearance.distance - 0.05).abs() < 1e-12);
        let without = RunTrace {
            obstacles: Vec::new(),
            ..trace
        };
        assert_eq!(without.least_clearance(), None);
    }
}
