//! Small dense linear algebra on column-major slices, without allocation.

/// Makes the symmetric `n x n` column-major matrix `h` positive definite by
/// clipping its eigenvalues from below at `floor`: `h <- V max(L, floor) V'`.
///
/// `work` must hold `2 n^2 + n` values. Cyclic Jacobi for small matrices
/// (allocation-free, accurate to rounding); nalgebra's symmetric eigensolver
/// above [`JACOBI_LIMIT`].
pub(crate) fn clip_eigenvalues(h: &mut [f64], n: usize, floor: f64, work: &mut [f64]) {
    if n == 0 {
        return;
    }
    if n > JACOBI_LIMIT {
        let m = nalgebra::DMatrix::from_column_slice(n, n, h);
        let eig = nalgebra::SymmetricEigen::new(m);
        let lam = eig.eigenvalues.map(|l| l.max(floor));
        let v = &eig.eigenvectors;
        let r = v * nalgebra::DMatrix::from_diagonal(&lam) * v.transpose();
        h.copy_from_slice(r.as_slice());
        return;
    }
    let (a, rest) = work.split_at_mut(n * n);
    let (v, lam) = rest.split_at_mut(n * n);
    a.copy_from_slice(h);
    jacobi_eigen(a, v, n);
    for i in 0..n {
        lam[i] = a[i * n + i].max(floor);
    }
    for j in 0..n {
        for i in j..n {
            let mut s = 0.0;
            for k in 0..n {
                s += v[k * n + i] * lam[k] * v[k * n + j];
            }
            h[j * n + i] = s;
            h[i * n + j] = s;
        }
    }
}

/// Above this size the eigen-decomposition uses nalgebra.
pub(crate) const JACOBI_LIMIT: usize = 24;

/// Cyclic Jacobi: on return `a` is diagonal (its eigenvalues) and the columns
/// of `v` are the eigenvectors.
fn jacobi_eigen(a: &mut [f64], v: &mut [f64], n: usize) {
    v.fill(0.0);
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let norm: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm == 0.0 {
        return;
    }
    for _sweep in 0..50 {
        let mut off = 0.0;
        for j in 0..n {
            for i in 0..j {
                off += a[j * n + i] * a[j * n + i];
            }
        }
        if off.sqrt() <= 1e-15 * norm {
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = a[q * n + p];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let app = a[p * n + p];
                let aqq = a[q * n + q];
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[p * n + k];
                    let akq = a[q * n + k];
                    a[p * n + k] = c * akp - s * akq;
                    a[q * n + k] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[k * n + p];
                    let aqk = a[k * n + q];
                    a[k * n + p] = c * apk - s * aqk;
                    a[k * n + q] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[p * n + k];
                    let vkq = v[q * n + k];
                    v[p * n + k] = c * vkp - s * vkq;
                    v[q * n + k] = s * vkp + c * vkq;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_a_positive_definite_matrix_and_lifts_negative_eigenvalues() {
        // [[2, 1], [1, 2]] has eigenvalues 1 and 3: unchanged by a floor of 0.5.
        let mut h = vec![2.0, 1.0, 1.0, 2.0];
        let mut work = vec![0.0; 2 * 4 + 2];
        clip_eigenvalues(&mut h, 2, 0.5, &mut work);
        for (a, b) in h.iter().zip([2.0, 1.0, 1.0, 2.0]) {
            assert!((a - b).abs() < 1e-12);
        }
        // [[1, 2], [2, 1]] has eigenvalues -1 (vector (1,-1)/sqrt2) and 3
        // (vector (1,1)/sqrt2); clipping -1 to 1 gives [[2, 1], [1, 2]].
        let mut h = vec![1.0, 2.0, 2.0, 1.0];
        clip_eigenvalues(&mut h, 2, 1.0, &mut work);
        for (a, b) in h.iter().zip([2.0, 1.0, 1.0, 2.0]) {
            assert!((a - b).abs() < 1e-12, "{h:?}");
        }
    }

    #[test]
    fn jacobi_and_nalgebra_agree() {
        let n = JACOBI_LIMIT + 1;
        let mut h = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                h[j * n + i] = ((i * 7 + j * 7) % 11) as f64 - 5.0 + if i == j { 1.0 } else { 0.0 };
            }
        }
        let mut big = h.clone();
        let mut work = vec![0.0; 2 * n * n + n];
        clip_eigenvalues(&mut big, n, 0.1, &mut work);
        let mut small = h.clone();
        let (a, rest) = work.split_at_mut(n * n);
        let (v, _) = rest.split_at_mut(n * n);
        a.copy_from_slice(&small);
        jacobi_eigen(a, v, n);
        let mut lam: Vec<f64> = (0..n).map(|i| a[i * n + i].max(0.1)).collect();
        for j in 0..n {
            for i in 0..n {
                small[j * n + i] = (0..n).map(|k| v[k * n + i] * lam[k] * v[k * n + j]).sum();
            }
        }
        lam.clear();
        for (x, y) in big.iter().zip(&small) {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
    }
}
