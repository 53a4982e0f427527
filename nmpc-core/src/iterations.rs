//! What each SQP iteration of the last control step did, for studying how a
//! problem converges (recorded by multiple shooting).

use std::time::Duration;

/// One SQP iteration of a control step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct IterationRecord {
    /// The KKT residual at the iteration's linearisation point, with the
    /// QP's multipliers (as [`crate::Report::kkt_residual`]).
    pub kkt_residual: f64,
    /// The objective at the linearisation point.
    pub objective: f64,
    /// The L1 norm of the dynamics' defects at the linearisation point.
    pub defect: f64,
    /// The merit function at the linearisation point, with this iteration's
    /// penalties.
    pub merit: f64,
    /// The merit's directional derivative along the QP's step.
    pub slope: f64,
    /// The accepted step length, or 0 when the line search refused every
    /// trial.
    pub step_length: f64,
    /// The line search's trials (merit evaluations).
    pub trials: usize,
    /// The penalty on the defects (raised above the QP's multipliers); with
    /// [`crate::DefectPricing::PerStage`] the largest of the stages'.
    pub defect_penalty: f64,
    /// Whether this iteration raised a merit penalty.
    pub penalty_raised: bool,
    /// Interior-point iterations of the QP.
    pub qp_iterations: u32,
    /// Stages whose largest cost max-term differs from the last iteration's
    /// (0 in the first iteration).
    pub max_term_switches: usize,
    /// Inequality rows of the QP whose activity (a multiplier above 1e-8)
    /// differs from the last iteration's (0 in the first iteration).
    pub active_set_changes: usize,
    /// Wall time of the linearisation and the QP's assembly.
    pub linearization_time: Duration,
    /// Wall time of the QP solve.
    pub qp_time: Duration,
    /// Wall time of the line search (with the merit's refresh at the
    /// accepted point).
    pub line_search_time: Duration,
}
