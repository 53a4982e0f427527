//! Small dense linear algebra on column-major slices, without allocation.

/// Makes the symmetric `n x n` column-major matrix `h` positive definite by
/// clipping its eigenvalues from below at `floor`: `h <- V max(L, floor) V'`,
/// or with `mirror` by replacing each below `floor` by its magnitude:
/// `h <- V max(|L|, floor) V'` for those (an eigenvalue above the floor is
/// kept either way).
///
/// `work` must hold `2 n^2 + n` values. Cyclic Jacobi for small matrices
/// (allocation-free, accurate to rounding); nalgebra's symmetric eigensolver
/// above [`JACOBI_LIMIT`]. Below that limit a matrix that decouples (a stage
/// Hessian whose inputs do not meet its states, or states without curvature)
/// is clipped block by block: the eigenvalues of a block-diagonal matrix are
/// its blocks', and a block of one is a scalar.
pub(crate) fn clip_eigenvalues(
    h: &mut [f64],
    n: usize,
    floor: f64,
    mirror: bool,
    work: &mut [f64],
) {
    if n == 0 {
        return;
    }
    if n > JACOBI_LIMIT {
        let m = nalgebra::DMatrix::from_column_slice(n, n, h);
        let eig = nalgebra::SymmetricEigen::new(m);
        let lam = eig.eigenvalues.map(|l| convexified(l, floor, mirror));
        let v = &eig.eigenvectors;
        let r = v * nalgebra::DMatrix::from_diagonal(&lam) * v.transpose();
        h.copy_from_slice(r.as_slice());
        return;
    }
    // Connected components of the sparsity pattern, by union-find.
    let mut parent = [0usize; JACOBI_LIMIT];
    for (i, p) in parent.iter_mut().enumerate().take(n) {
        *p = i;
    }
    let root = |parent: &[usize; JACOBI_LIMIT], mut i: usize| {
        while parent[i] != i {
            i = parent[i];
        }
        i
    };
    for j in 0..n {
        for i in 0..j {
            if h[j * n + i] != 0.0 || h[i * n + j] != 0.0 {
                let (ri, rj) = (root(&parent, i), root(&parent, j));
                parent[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let mut members = [0usize; JACOBI_LIMIT];
    for r in 0..n {
        if parent[r] != r {
            continue;
        }
        let mut m = 0;
        for i in r..n {
            if root(&parent, i) == r {
                members[m] = i;
                m += 1;
            }
        }
        let idx = &members[..m];
        if m == 1 {
            h[r * n + r] = convexified(h[r * n + r], floor, mirror);
            continue;
        }
        let (a, rest) = work.split_at_mut(m * m);
        let (v, rest) = rest.split_at_mut(m * m);
        let lam = &mut rest[..m];
        for (bj, &j) in idx.iter().enumerate() {
            for (bi, &i) in idx.iter().enumerate() {
                a[bj * m + bi] = h[j * n + i];
            }
        }
        // A block whose eigenvalues all lie above the floor is its own
        // clipping: left as it is, without the decomposition's rounding.
        if definite_above(a, m, floor, v) {
            continue;
        }
        jacobi_eigen(a, v, m);
        for i in 0..m {
            lam[i] = convexified(a[i * m + i], floor, mirror);
        }
        for bj in 0..m {
            for bi in bj..m {
                let mut s = 0.0;
                for k in 0..m {
                    s += v[k * m + bi] * lam[k] * v[k * m + bj];
                }
                let (i, j) = (idx[bi], idx[bj]);
                h[j * n + i] = s;
                h[i * n + j] = s;
            }
        }
    }
}

/// One eigenvalue `l` of the model, clipped at `floor` or mirrored.
fn convexified(l: f64, floor: f64, mirror: bool) -> f64 {
    if mirror && l < floor {
        l.abs().max(floor)
    } else {
        l.max(floor)
    }
}

/// Whether the symmetric `m x m` column-major `a - floor I` is positive
/// definite: its Cholesky factorisation (into `l`, `m^2` values) meets only
/// positive pivots.
fn definite_above(a: &[f64], m: usize, floor: f64, l: &mut [f64]) -> bool {
    let l = &mut l[..m * m];
    l.copy_from_slice(&a[..m * m]);
    for j in 0..m {
        l[j * m + j] -= floor;
    }
    cholesky_in_place(l, m)
}

/// Lower Cholesky factor of a symmetric positive definite column-major
/// `n x n` matrix, in place (the strict upper triangle is left as it was).
/// Returns false when a pivot is not positive and finite.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[k * n + j] * a[k * n + j];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in (j + 1)..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= a[k * n + i] * a[k * n + j];
            }
            a[j * n + i] = s / d;
        }
    }
    true
}

/// Above this size the eigen-decomposition uses nalgebra.
pub(crate) const JACOBI_LIMIT: usize = 24;

/// Cyclic Jacobi: on return `a` is diagonal (its eigenvalues) and the columns
/// of `v` are the eigenvectors.
#[inline(never)]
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
        clip_eigenvalues(&mut h, 2, 0.5, false, &mut work);
        for (a, b) in h.iter().zip([2.0, 1.0, 1.0, 2.0]) {
            assert!((a - b).abs() < 1e-12);
        }
        // [[1, 2], [2, 1]] has eigenvalues -1 (vector (1,-1)/sqrt2) and 3
        // (vector (1,1)/sqrt2); clipping -1 to 1 gives [[2, 1], [1, 2]].
        let mut h = vec![1.0, 2.0, 2.0, 1.0];
        clip_eigenvalues(&mut h, 2, 1.0, false, &mut work);
        for (a, b) in h.iter().zip([2.0, 1.0, 1.0, 2.0]) {
            assert!((a - b).abs() < 1e-12, "{h:?}");
        }
    }

    #[test]
    fn a_block_above_the_floor_is_left_bit_for_bit_and_one_just_below_is_clipped() {
        // [[a, b], [b, a]] has eigenvalues a + b and a - b along (1, 1) and
        // (1, -1): with a = 1, b = 0.999 they are 1.999 and 0.001.
        let mut work = vec![0.0; 2 * 4 + 2];
        let original = [1.0, 0.999, 0.999, 1.0];
        let mut h = original.to_vec();
        clip_eigenvalues(&mut h, 2, 0.0005, false, &mut work);
        assert_eq!(h, original);
        // Floor 0.01 lifts 0.001: (1.999 + 0.01) / 2 on the diagonal,
        // (1.999 - 0.01) / 2 off it.
        clip_eigenvalues(&mut h, 2, 0.01, false, &mut work);
        for (a, b) in h.iter().zip([1.0045, 0.9945, 0.9945, 1.0045]) {
            assert!((a - b).abs() < 1e-12, "{h:?}");
        }
        // A semi-definite block (eigenvalue 0 at floor 0) is not definite
        // above the floor; clipping leaves it as it is up to rounding.
        let mut h = vec![1.0, 1.0, 1.0, 1.0];
        clip_eigenvalues(&mut h, 2, 0.0, false, &mut work);
        for a in &h {
            assert!((a - 1.0).abs() < 1e-12, "{h:?}");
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
        clip_eigenvalues(&mut big, n, 0.1, false, &mut work);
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

    #[test]
    fn a_decoupled_matrix_is_clipped_as_nalgebra_clips_it_whole() {
        // Blocks {0, 3, 5} (indefinite), {1, 6}, {2} (negative) and {4}
        // (zero), interleaved.
        let n = 7;
        let mut h = vec![0.0; n * n];
        let mut set = |i: usize, j: usize, v: f64| {
            h[j * n + i] = v;
            h[i * n + j] = v;
        };
        set(0, 0, 1.0);
        set(3, 3, -2.0);
        set(5, 5, 0.5);
        set(0, 3, 1.5);
        set(3, 5, -0.7);
        set(1, 1, 2.0);
        set(6, 6, 1.0);
        set(1, 6, 3.0);
        set(2, 2, -4.0);
        let full = nalgebra::DMatrix::from_column_slice(n, n, &h);
        let eig = nalgebra::SymmetricEigen::new(full);
        let lam = eig.eigenvalues.map(|l| l.max(0.25));
        let v = &eig.eigenvectors;
        let expected = v * nalgebra::DMatrix::from_diagonal(&lam) * v.transpose();
        let mut work = vec![0.0; 2 * n * n + n];
        clip_eigenvalues(&mut h, n, 0.25, false, &mut work);
        for (x, y) in h.iter().zip(expected.iter()) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
        // The blocks stay decoupled.
        assert_eq!(h[n + 2], 0.0);
        assert_eq!(h[4 * n + 4], 0.25);
    }

    #[test]
    fn mirroring_replaces_negative_eigenvalues_by_their_magnitude() {
        // [[1, 2], [2, 1]] = 3 u u' - w w' with u = (1, 1)/sqrt2, w = (1, -1)/sqrt2;
        // mirrored, 3 u u' + w w' = [[2, 1], [1, 2]]; at a floor of 1.5 the
        // -1 becomes 1.5: [[2.25, 0.75], [0.75, 2.25]].
        let mut work = vec![0.0; 2 * 4 + 2];
        let mut h = vec![1.0, 2.0, 2.0, 1.0];
        clip_eigenvalues(&mut h, 2, 0.0, true, &mut work);
        for (a, b) in h.iter().zip([2.0, 1.0, 1.0, 2.0]) {
            assert!((a - b).abs() < 1e-12, "{h:?}");
        }
        let mut h = vec![1.0, 2.0, 2.0, 1.0];
        clip_eigenvalues(&mut h, 2, 1.5, true, &mut work);
        for (a, b) in h.iter().zip([2.25, 0.75, 0.75, 2.25]) {
            assert!((a - b).abs() < 1e-12, "{h:?}");
        }
        // A scalar block: -4 becomes 4; a positive definite block is kept.
        let mut h = vec![-4.0];
        clip_eigenvalues(&mut h, 1, 0.0, true, &mut work);
        assert_eq!(h, [4.0]);
        let original = [2.0, 1.0, 1.0, 2.0];
        let mut h = original.to_vec();
        clip_eigenvalues(&mut h, 2, 0.5, true, &mut work);
        assert_eq!(h, original);
    }

    #[test]
    fn mirroring_by_blocks_and_by_nalgebra_agree_with_the_full_decomposition() {
        // The decoupled matrix of the test above, and a dense one above
        // the Jacobi limit: V max(|L|, floor) V' from nalgebra's
        // decomposition of the whole matrix.
        let floor = 0.25;
        let reference = |h: &[f64], n: usize| {
            let eig = nalgebra::SymmetricEigen::new(nalgebra::DMatrix::from_column_slice(n, n, h));
            let lam = eig
                .eigenvalues
                .map(|l| if l < floor { l.abs().max(floor) } else { l });
            let v = &eig.eigenvectors;
            v * nalgebra::DMatrix::from_diagonal(&lam) * v.transpose()
        };
        let n = 7;
        let mut h = vec![0.0; n * n];
        for (i, j, v) in [
            (0, 0, 1.0),
            (3, 3, -2.0),
            (5, 5, 0.5),
            (0, 3, 1.5),
            (3, 5, -0.7),
            (1, 1, 2.0),
            (6, 6, 1.0),
            (1, 6, 3.0),
            (2, 2, -4.0),
        ] {
            h[j * n + i] = v;
            h[i * n + j] = v;
        }
        let expected = reference(&h, n);
        let mut work = vec![0.0; 2 * n * n + n];
        clip_eigenvalues(&mut h, n, floor, true, &mut work);
        for (x, y) in h.iter().zip(expected.iter()) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
        assert_eq!(h[2 * n + 2], 4.0);
        let n = JACOBI_LIMIT + 1;
        let mut h: Vec<f64> = (0..n * n)
            .map(|k| ((k % n) * 7 + (k / n) * 7) as f64 % 11.0 - 5.0)
            .collect();
        let expected = reference(&h, n);
        let mut work = vec![0.0; 2 * n * n + n];
        clip_eigenvalues(&mut h, n, floor, true, &mut work);
        for (x, y) in h.iter().zip(expected.iter()) {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
    }
}
