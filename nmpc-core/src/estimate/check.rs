//! Validation of the estimators' inputs and of the models' outputs.

use nalgebra::{Cholesky, DMatrix, SMatrix, SVector};

use super::{EstimateError, Position};

/// Relative tolerance of the symmetry test, against
/// `max(|a_ij|, |a_ji|, sqrt(|a_ii a_jj|))`: far above the rounding of a
/// matrix computed as a symmetric product, far below a typing error.
const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// `NonFinite` naming `name` for the first non-finite component of `v`.
pub(super) fn finite_vector<const N: usize>(
    name: &'static str,
    v: &SVector<f64, N>,
) -> Result<(), EstimateError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(EstimateError::NonFinite {
            name,
            position: Position::Index(i),
            value: v[i],
        }),
        None => Ok(()),
    }
}

/// The first non-finite entry of `m`, row by row.
fn first_non_finite<const R: usize, const C: usize>(
    m: &SMatrix<f64, R, C>,
) -> Option<(usize, usize)> {
    (0..R)
        .flat_map(|r| (0..C).map(move |c| (r, c)))
        .find(|&(r, c)| !m[(r, c)].is_finite())
}

/// `NonFiniteModel` naming `what` for the first non-finite component of
/// `v`.
pub(super) fn model_vector<const N: usize>(
    what: &'static str,
    v: &SVector<f64, N>,
) -> Result<(), EstimateError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(EstimateError::NonFiniteModel {
            what,
            position: Position::Index(i),
            value: v[i],
        }),
        None => Ok(()),
    }
}

/// `NonFiniteModel` naming `what` for the first non-finite entry of `m`.
pub(super) fn model_matrix<const R: usize, const C: usize>(
    what: &'static str,
    m: &SMatrix<f64, R, C>,
) -> Result<(), EstimateError> {
    match first_non_finite(m) {
        Some((r, c)) => Err(EstimateError::NonFiniteModel {
            what,
            position: Position::Entry(r, c),
            value: m[(r, c)],
        }),
        None => Ok(()),
    }
}

/// The smallest and largest eigenvalue of the symmetric `m`.
pub(super) fn eigenvalue_range<const N: usize>(m: &SMatrix<f64, N, N>) -> (f64, f64) {
    if N == 0 {
        return (0.0, 0.0);
    }
    let eigenvalues = DMatrix::from_fn(N, N, |r, c| m[(r, c)]).symmetric_eigenvalues();
    (eigenvalues.min(), eigenvalues.max())
}

/// `(m + m') / 2`.
pub(super) fn symmetrise<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (m + m.transpose()) * 0.5
}

/// Checks a covariance `name`: finite, symmetric to rounding, and positive
/// definite (`definite`) or semi-definite; returns its symmetric part.
///
/// Semi-definiteness allows an eigenvalue down to `-N * 8 eps` times the
/// largest one in magnitude: the rounding of an eigenvalue of an exactly
/// singular matrix. Definiteness is that of the Cholesky factorisation.
pub(super) fn covariance<const N: usize>(
    name: &'static str,
    m: &SMatrix<f64, N, N>,
    definite: bool,
) -> Result<SMatrix<f64, N, N>, EstimateError> {
    if let Some((r, c)) = first_non_finite(m) {
        return Err(EstimateError::NonFinite {
            name,
            position: Position::Entry(r, c),
            value: m[(r, c)],
        });
    }
    for r in 0..N {
        for c in r + 1..N {
            let (upper, lower) = (m[(r, c)], m[(c, r)]);
            let scale = upper
                .abs()
                .max(lower.abs())
                .max((m[(r, r)] * m[(c, c)]).abs().sqrt());
            if (upper - lower).abs() > SYMMETRY_TOLERANCE * scale {
                return Err(EstimateError::NotSymmetric {
                    name,
                    row: r,
                    column: c,
                    upper,
                    lower,
                });
            }
        }
    }
    let m = symmetrise(m);
    let (smallest, largest) = eigenvalue_range(&m);
    let accepted = if definite {
        Cholesky::new(m).is_some()
    } else {
        let magnitude = smallest.abs().max(largest.abs());
        smallest >= -(N as f64) * 8.0 * f64::EPSILON * magnitude
    };
    if accepted {
        Ok(m)
    } else {
        Err(EstimateError::Covariance {
            name,
            requirement: if definite {
                "positive definite"
            } else {
                "positive semi-definite"
            },
            smallest_eigenvalue: smallest,
            largest_eigenvalue: largest,
        })
    }
}
