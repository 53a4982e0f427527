//! Helpers shared by the unit tests.

use nalgebra::{SMatrix, SVector};

/// A uniform number in [0, 1) from a 64-bit xorshift generator.
pub fn uniform(seed: &mut u64) -> f64 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 7;
    *seed ^= *seed << 17;
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

/// Joint angles uniform in [-pi, pi).
pub fn random_q(seed: &mut u64) -> SVector<f64, 4> {
    SVector::from_fn(|_, _| (uniform(seed) - 0.5) * 2.0 * std::f64::consts::PI)
}

/// The Jacobian of `f` at `x` by central differences with step `h`.
pub fn central_jacobian<const M: usize, const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
    h: f64,
) -> SMatrix<f64, M, N> {
    let mut jac = SMatrix::<f64, M, N>::zeros();
    for j in 0..N {
        let mut xp = *x;
        xp[j] += h;
        let mut xm = *x;
        xm[j] -= h;
        jac.set_column(j, &((f(&xp) - f(&xm)) / (2.0 * h)));
    }
    jac
}

/// A trace row with the fields the statistics read.
pub fn trace_row(t: f64, err: f64, clearance: f64, solve_us: f64, iters: usize) -> crate::TraceRow {
    crate::TraceRow {
        t,
        tracking_error: err,
        clearance,
        solve_us,
        sqp_iterations: iters,
        weight_q: 10.0,
        status: "converged".into(),
        ..crate::TraceRow::default()
    }
}

/// Four rows whose statistics are computed by hand in the comment.
pub fn hand_trace() -> crate::RunTrace {
    // Errors 3, 4, 0, 0 -> RMS = sqrt(25 / 4) = 2.5; max 4.
    // Clearances 0.5, 0.2, 0.1, 0.3 -> min 0.1, no contact.
    // Solve times 40, 10, 30, 20 -> sorted 10 20 30 40: median 25,
    // p95 rank ceil(3.8) = 4 -> 40, max 40. Iterations 1 2 3 6 -> 3.
    crate::RunTrace {
        scenario: "hand".into(),
        scheduler: "fixed".into(),
        sample_time: 0.5,
        rows: vec![
            trace_row(0.0, 3.0, 0.5, 40.0, 1),
            trace_row(0.5, 4.0, 0.2, 10.0, 2),
            trace_row(1.0, 0.0, 0.1, 30.0, 3),
            trace_row(1.5, 0.0, 0.3, 20.0, 6),
        ],
        fallbacks: 2,
        ..crate::RunTrace::default()
    }
}
