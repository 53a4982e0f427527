//! The tunable form of the arm's rule base: the paper's 15 rules with their
//! membership functions and output sets as ten numbers, kept within the
//! paper's limits by construction, and the objective a tuner minimises.
//!
//! The parameters, each mapped from `[0, 1]` (values outside are clamped):
//! - three interior peaks of the distance terms `Near`, `Medium`, `Far` on
//!   `(0, 0.2)` m (`VeryNear` peaks at 0, `VeryFar` at 0.2; the five terms
//!   stay a partition of unity, so some rule always fires);
//! - the half width of the rate terms, `[0.02, 0.3]` m/s (`Negative` and
//!   `Positive` are shoulders at `-w` and `+w`, `Zero` a triangle on them);
//! - three interior peaks of the output sets of `Q` on `(5, 10)` and three
//!   of `R` on `(0, 5)` (the end sets are shoulders at the range's ends).
//!
//! Every output set has positive width within its range, so the centroid of
//! any firing lies strictly inside: `5 < Q < 10` and `0 < R < 5` inside the
//! 0.2 m region, where the gate of [`crate::weights::ArmWeights`] applies
//! the rules; outside it the gate gives exactly `Q = 10, R = 0`.
//!
//! ```
//! use robot_arm::tuning::{PARAMETERS, paper_parameters, rule_base};
//!
//! let base = rule_base("paper-again", &paper_parameters())?;
//! let mut a = base.scheduler()?;
//! let mut b = robot_arm::weights::ArmWeights::new()?;
//! assert_eq!(PARAMETERS, 10);
//! for (d, v) in [(0.0, -0.1), (0.07, -0.03), (0.19, 0.05)] {
//!     let (x, y) = (a.weights(d, v)?, b.weights(d, v)?);
//!     assert!((x.0 - y.0).abs() < 1e-9 && (x.1 - y.1).abs() < 1e-9);
//! }
//! # Ok::<(), fuzzy::Error>(())
//! ```

use fuzzy::{System, fcl};

use crate::sweep::RunRow;
use crate::weights::{PAPER_FCL, RuleBase};

/// The number of tuned parameters.
pub const PARAMETERS: usize = 10;

/// The smallest gap between neighbouring peaks, as a share of the range.
const MIN_GAP: f64 = 0.02;

/// The rate terms' half width range, m/s.
const RATE_WIDTH: (f64, f64) = (0.02, 0.3);

/// The paper's rule base in this form.
pub fn paper_parameters() -> [f64; PARAMETERS] {
    // Peaks at a quarter, a half and three quarters of each range; the rate
    // terms' half width 0.1 m/s.
    let w = (0.1 - RATE_WIDTH.0) / (RATE_WIDTH.1 - RATE_WIDTH.0);
    [0.25, 0.5, 0.75, w, 0.25, 0.5, 0.75, 0.25, 0.5, 0.75]
}

/// Three peaks inside `(lo, hi)` from three numbers in `[0, 1]`: sorted and
/// kept `MIN_GAP` of the range apart (and from the ends).
fn peaks(x: &[f64], lo: f64, hi: f64) -> [f64; 3] {
    let mut u = [x[0], x[1], x[2]].map(|v| {
        if v.is_finite() {
            v.clamp(MIN_GAP, 1.0 - MIN_GAP)
        } else {
            0.5
        }
    });
    u.sort_by(f64::total_cmp);
    // Push apart from the left, then pull back from the right.
    for i in 1..3 {
        u[i] = u[i].max(u[i - 1] + MIN_GAP);
    }
    u[2] = u[2].min(1.0 - MIN_GAP);
    for i in (0..2).rev() {
        u[i] = u[i].min(u[i + 1] - MIN_GAP);
    }
    u.map(|v| lo + (hi - lo) * v)
}

fn fmt(v: f64) -> String {
    // Shortest round-trip form keeps the FCL exact.
    format!("{v}")
}

/// Five terms on `[lo, hi]` with interior peaks `p`: shoulders at the ends,
/// triangles between.
fn terms(names: [&str; 5], lo: f64, p: [f64; 3], hi: f64) -> String {
    let c = [lo, p[0], p[1], p[2], hi];
    let mut out = String::new();
    for (k, name) in names.iter().enumerate() {
        let points = match k {
            0 => format!("({}, 1) ({}, 0)", fmt(c[0]), fmt(c[1])),
            4 => format!("({}, 0) ({}, 1)", fmt(c[3]), fmt(c[4])),
            _ => format!(
                "({}, 0) ({}, 1) ({}, 0)",
                fmt(c[k - 1]),
                fmt(c[k]),
                fmt(c[k + 1])
            ),
        };
        out.push_str(&format!("  TERM {name} := {points};\n"));
    }
    out
}

/// The FCL system of parameters `x` (see the module's docs), with the
/// paper's rules, operators and defaults.
///
/// # Errors
/// Only if the construction were wrong (a test builds many).
pub fn system(x: &[f64; PARAMETERS]) -> Result<System, fuzzy::Error> {
    let d = peaks(&x[0..3], 0.0, 0.2);
    let w = RATE_WIDTH.0 + (RATE_WIDTH.1 - RATE_WIDTH.0) * x[3].clamp(0.0, 1.0);
    let q = peaks(&x[4..7], 5.0, 10.0);
    let r = peaks(&x[7..10], 0.0, 5.0);
    let names = ["VeryNear", "Near", "Medium", "Far", "VeryFar"];
    let sizes = ["VerySmall", "Small", "Medium", "Big", "VeryBig"];
    let rules_start = PAPER_FCL
        .find("RULEBLOCK")
        .expect("the paper's FCL has a rule block");
    let text = format!(
        "FUNCTION_BLOCK arm_weights_tuned\n\n\
         VAR_INPUT\n  Do : REAL;\n  dDo : REAL;\nEND_VAR\n\n\
         VAR_OUTPUT\n  Q : REAL;\n  R : REAL;\nEND_VAR\n\n\
         FUZZIFY Do\n  RANGE := (0 .. 0.2);\n{}END_FUZZIFY\n\n\
         FUZZIFY dDo\n  RANGE := ({} .. {});\n  TERM Negative := ({}, 1) (0, 0);\n  \
         TERM Zero := ({}, 0) (0, 1) ({}, 0);\n  TERM Positive := (0, 0) ({}, 1);\nEND_FUZZIFY\n\n\
         DEFUZZIFY Q\n  RANGE := (5 .. 10);\n{}  METHOD : COG;\n  ACCU : MAX;\n  DEFAULT := 10;\nEND_DEFUZZIFY\n\n\
         DEFUZZIFY R\n  RANGE := (0 .. 5);\n{}  METHOD : COG;\n  ACCU : MAX;\n  DEFAULT := 0;\nEND_DEFUZZIFY\n\n{}",
        terms(names, 0.0, d, 0.2),
        fmt(-w),
        fmt(w),
        fmt(-w),
        fmt(-w),
        fmt(w),
        fmt(w),
        terms(sizes, 5.0, q, 10.0),
        terms(sizes, 0.0, r, 5.0),
        &PAPER_FCL[rules_start..],
    );
    fcl::load(&text)
}

/// The rule base of parameters `x`, named `label`.
///
/// # Errors
/// As [`system`].
pub fn rule_base(label: &str, x: &[f64; PARAMETERS]) -> Result<RuleBase, fuzzy::Error> {
    RuleBase::from_system(label, system(x)?)
}

/// What a tuner minimises over a sample's runs: the mean RMS tracking error
/// (m), plus 1 m for every run that fails or comes closer to an obstacle
/// than `margin` (m), plus ten times the shortfall; so any run within the
/// margin costs more than the whole tracking error of a typical sample.
pub fn objective(rows: &[RunRow], margin: f64) -> f64 {
    if rows.is_empty() {
        return f64::INFINITY;
    }
    let n = rows.len() as f64;
    rows.iter()
        .map(|r| {
            if !r.ok() || !r.rms_m.is_finite() {
                return 1.0 + 1.0 * n;
            }
            let mut j = r.rms_m;
            if r.min_clearance_m < margin {
                j += n * (1.0 + 10.0 * (margin - r.min_clearance_m));
            }
            j
        })
        .sum::<f64>()
        / n
}

/// Whether every run of a sample kept the margin (and finished).
pub fn feasible(rows: &[RunRow], margin: f64) -> bool {
    rows.iter().all(|r| r.ok() && r.min_clearance_m >= margin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peaks_stay_ordered_and_apart() {
        for x in [
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0],
            [0.9, 0.1, 0.5],
            [f64::NAN, 2.0, -3.0],
        ] {
            let p = peaks(&x, 0.0, 1.0);
            assert!(
                p[0] >= MIN_GAP - 1e-12 && p[2] <= 1.0 - MIN_GAP + 1e-12,
                "{p:?}"
            );
            assert!(
                p[1] - p[0] >= MIN_GAP - 1e-12 && p[2] - p[1] >= MIN_GAP - 1e-12,
                "{p:?}"
            );
        }
    }

    #[test]
    fn objective_penalises_runs_within_the_margin() {
        let row = |rms: f64, clear: f64| RunRow {
            family: "f".into(),
            sample: 0,
            scenario: "s".into(),
            scheduler: "x".into(),
            mismatch: 0.0,
            obstacles: 1,
            steps: 110,
            rms_m: rms,
            max_error_m: rms,
            min_clearance_m: clear,
            contact: clear <= 0.0,
            solve_median_us: 1.0,
            solve_max_us: 1.0,
            sqp_iterations_mean: 1.0,
            fallbacks: 0,
            error: String::new(),
        };
        let safe = [row(0.02, 0.05), row(0.04, 0.03)];
        assert!((objective(&safe, 0.0) - 0.03).abs() < 1e-15);
        assert!(feasible(&safe, 0.01) && !feasible(&safe, 0.04));
        // One touching run outweighs any tracking error of the other.
        let touching = [row(0.001, -0.001), row(0.001, 0.05)];
        assert!(objective(&touching, 0.0) > objective(&[row(0.5, 0.05), row(0.5, 0.05)], 0.0));
    }
}
