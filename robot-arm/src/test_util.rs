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
