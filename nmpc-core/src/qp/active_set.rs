//! A dense primal active-set method (Nocedal & Wright, *Numerical
//! Optimization*, 2nd ed., Algorithm 16.3) for the small condensed QPs of
//! single shooting.
//!
//! Why beside Clarabel: a condensed QP of the paper's arm has 14 variables
//! and about 90 rows, of which a handful are active, and the active set
//! changes little from one SQP iteration to the next. An interior point
//! spends about 14 iterations of a sparse LDL^T on it; the active-set
//! method starts on the rows that are active at the linearisation point and
//! usually needs one to three small dense solves. It is only used from a
//! feasible start with a linearly independent working set; whenever it
//! cannot finish (an infeasible start, a singular system, its iteration
//! cap, an answer that fails the final check), the caller falls back to
//! Clarabel. Its answer is checked afresh against every row (feasibility,
//! stationarity, complementarity): a KKT point of the convex QP, hence its
//! solution, whatever path it took.

use crate::qp::DenseQp;

/// Scratch and result of the active-set method for QPs of one shape.
pub(crate) struct ActiveSet {
    n: usize,
    m: usize,
    /// The primal solution.
    pub x: Vec<f64>,
    /// The multipliers of `Az <= b` (non-negative; zero off the working set).
    pub z: Vec<f64>,
    /// Working-set rows, in the order of the multipliers in `rhs`.
    work: Vec<usize>,
    in_work: Vec<bool>,
    /// `A x` and `A p`.
    ax: Vec<f64>,
    ap: Vec<f64>,
    /// The saddle-point system `[H A_W'; A_W 0]`, row-major, and its right side.
    kkt: Vec<f64>,
    rhs: Vec<f64>,
}

impl ActiveSet {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            x: vec![0.0; n],
            z: vec![0.0; m],
            work: Vec::with_capacity(n),
            in_work: vec![false; m],
            ax: vec![0.0; m],
            ap: vec![0.0; m],
            kkt: vec![0.0; 4 * n * n],
            rhs: vec![0.0; 2 * n],
        }
    }

    /// Solves `qp` from the feasible point `x0`, starting with the working
    /// set `w0` (rows active at `x0`, linearly independent). `H` must be
    /// positive definite on the null space of every working set the method
    /// meets (for the condensed QPs: `H` is positive definite on the input
    /// increments, and every epigraph and slack variable is pinned by a
    /// working row). Returns false, leaving `x` and `z` unspecified, when the
    /// start is infeasible, a system is singular, or `max_iterations` solves
    /// do not reach a KKT point.
    pub fn solve(&mut self, qp: &DenseQp, x0: &[f64], w0: &[usize], max_iterations: usize) -> bool {
        let (n, m) = (self.n, self.m);
        debug_assert_eq!((qp.n, qp.m), (n, m));
        self.x.copy_from_slice(x0);
        self.in_work.fill(false);
        self.work.clear();
        for &r in w0 {
            if self.work.len() == n || self.in_work[r] {
                return false;
            }
            self.work.push(r);
            self.in_work[r] = true;
        }
        mul_rows(qp, &self.x, &mut self.ax);
        let feasible_tol = |b: f64| 1e-12 * (1.0 + b.abs());
        // (NaN rows count as violated.)
        let holds = |r: usize| self.ax[r] <= qp.b[r] + feasible_tol(qp.b[r]);
        if !(0..m).all(holds) {
            return false;
        }
        // The row just dropped: theory says the next step leaves it
        // (a'p < 0); rounding must not let it block that step at once.
        let mut dropped = None;
        for _ in 0..max_iterations {
            let k = self.assemble(qp);
            if !lu_solve(&mut self.kkt[..k * k], &mut self.rhs[..k], k) {
                return false;
            }
            let p = &self.rhs[..n];
            let x_scale = 1.0 + self.x.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            let p_norm = p.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            if !p_norm.is_finite() {
                return false;
            }
            if p_norm <= 1e-12 * x_scale {
                // Stationary on the working set: optimal unless a multiplier
                // is negative; then that row leaves the working set.
                let lam = &self.rhs[n..k];
                let scale = lam.iter().fold(1.0f64, |s, v| s.max(v.abs()));
                let (t_min, l_min) =
                    lam.iter()
                        .enumerate()
                        .fold(
                            (0, f64::INFINITY),
                            |b, (t, &l)| if l < b.1 { (t, l) } else { b },
                        );
                if self.work.is_empty() || l_min >= -1e-10 * scale {
                    self.z.fill(0.0);
                    for (t, &r) in self.work.iter().enumerate() {
                        self.z[r] = lam[t].max(0.0);
                    }
                    return self.verify(qp);
                }
                let r = self.work.remove(t_min);
                self.in_work[r] = false;
                dropped = Some(r);
                continue;
            }
            // The longest step along p that keeps every other row feasible.
            mul_rows(qp, p, &mut self.ap);
            let mut alpha = 1.0;
            let mut blocking = None;
            for r in 0..m {
                if self.in_work[r] || dropped == Some(r) {
                    continue;
                }
                let ap = self.ap[r];
                if ap > 1e-14 * p_norm {
                    let t = (qp.b[r] - self.ax[r]).max(0.0) / ap;
                    if t < alpha {
                        alpha = t;
                        blocking = Some(r);
                    }
                }
            }
            for (x, p) in self.x.iter_mut().zip(&self.rhs[..n]) {
                *x += alpha * p;
            }
            for (ax, ap) in self.ax.iter_mut().zip(&self.ap) {
                *ax += alpha * ap;
            }
            dropped = None;
            if let Some(r) = blocking {
                if self.work.len() == n {
                    return false;
                }
                self.work.push(r);
                self.in_work[r] = true;
            }
        }
        false
    }

    /// Checks the answer afresh against every row (rounding accumulates
    /// over the steps): primal feasibility, stationarity of the Lagrangian
    /// and complementarity, each to a tolerance relative to the data.
    fn verify(&mut self, qp: &DenseQp) -> bool {
        let (n, m) = (self.n, self.m);
        mul_rows(qp, &self.x, &mut self.ax);
        for r in 0..m {
            let slack = qp.b[r] - self.ax[r];
            let tol = 1e-9 * (1.0 + qp.b[r].abs() + self.ax[r].abs());
            // (NaN fails both tests.)
            let feasible = slack >= -tol;
            if !feasible || self.z[r] * slack.max(0.0) > tol * (1.0 + self.z[r]) {
                return false;
            }
        }
        for i in 0..n {
            // Each component against the size of its own terms.
            let (mut g, mut size) = (qp.q[i], 1.0 + qp.q[i].abs());
            for j in 0..n {
                let v = qp.h[j * n + i] * self.x[j];
                g += v;
                size += v.abs();
            }
            for r in 0..m {
                let v = qp.a[i * m + r] * self.z[r];
                g += v;
                size += v.abs();
            }
            let stationary = g.abs() <= 1e-9 * size;
            if !stationary {
                return false;
            }
        }
        true
    }

    /// The working set at the end of the last solve (its active rows).
    pub fn working_set(&self) -> &[usize] {
        &self.work
    }

    /// Writes `[H A_W'; A_W 0]` and `[-(H x + q); 0]`; returns their order.
    fn assemble(&mut self, qp: &DenseQp) -> usize {
        let (n, m) = (self.n, self.m);
        let k = n + self.work.len();
        let kkt = &mut self.kkt[..k * k];
        kkt.fill(0.0);
        for i in 0..n {
            for j in 0..n {
                kkt[i * k + j] = qp.h[j * n + i];
            }
        }
        for (t, &r) in self.work.iter().enumerate() {
            for c in 0..n {
                let a = qp.a[c * m + r];
                kkt[(n + t) * k + c] = a;
                kkt[c * k + n + t] = a;
            }
        }
        for i in 0..n {
            let mut g = qp.q[i];
            for j in 0..n {
                g += qp.h[j * n + i] * self.x[j];
            }
            self.rhs[i] = -g;
        }
        self.rhs[n..k].fill(0.0);
        k
    }
}

/// `out = A v` for the QP's row-major view of its column-major `A`.
fn mul_rows(qp: &DenseQp, v: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for (c, &vc) in v.iter().enumerate() {
        if vc != 0.0 {
            let col = &qp.a[c * qp.m..(c + 1) * qp.m];
            for (o, a) in out.iter_mut().zip(col) {
                *o += a * vc;
            }
        }
    }
}

/// Solves the `k x k` row-major system in place (Gaussian elimination with
/// partial pivoting; the solution replaces `rhs`). False when a pivot is
/// negligible against the matrix's largest entry: the system is singular.
fn lu_solve(a: &mut [f64], rhs: &mut [f64], k: usize) -> bool {
    let scale = a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    if !(scale.is_finite() && scale > 0.0) {
        return false;
    }
    for col in 0..k {
        let (mut piv, mut best) = (col, a[col * k + col].abs());
        for row in col + 1..k {
            let v = a[row * k + col].abs();
            if v > best {
                (piv, best) = (row, v);
            }
        }
        if best <= 1e-13 * scale {
            return false;
        }
        if piv != col {
            for c in 0..k {
                a.swap(col * k + c, piv * k + c);
            }
            rhs.swap(col, piv);
        }
        let d = a[col * k + col];
        for row in col + 1..k {
            let f = a[row * k + col] / d;
            if f != 0.0 {
                for c in col + 1..k {
                    a[row * k + c] -= f * a[col * k + c];
                }
                rhs[row] -= f * rhs[col];
            }
        }
    }
    for row in (0..k).rev() {
        let mut v = rhs[row];
        for c in row + 1..k {
            v -= a[row * k + c] * rhs[c];
        }
        rhs[row] = v / a[row * k + row];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::QpSolver;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Strictly convex QPs with random rows, from the feasible start 0 (every
    /// `b >= 0`), against Clarabel's interior point.
    #[test]
    fn matches_the_interior_point_on_random_qps() {
        let mut seed = 7;
        let mut solved = 0;
        for trial in 0..200 {
            let n = 2 + trial % 6;
            let m = 1 + (trial * 7) % 15;
            let mut qp = DenseQp::new(n, m);
            // H = L L' + 0.1 I.
            let l: Vec<f64> = (0..n * n).map(|_| lcg(&mut seed) - 0.5).collect();
            for i in 0..n {
                for j in 0..n {
                    let mut v = if i == j { 0.1 } else { 0.0 };
                    for t in 0..n {
                        v += l[i * n + t] * l[j * n + t];
                    }
                    qp.h[j * n + i] = v;
                }
            }
            for v in qp.q.iter_mut() {
                *v = 4.0 * (lcg(&mut seed) - 0.5);
            }
            for v in qp.a.iter_mut() {
                *v = 2.0 * (lcg(&mut seed) - 0.5);
            }
            for (r, v) in qp.b.iter_mut().enumerate() {
                // Some rows active at the start.
                *v = if r % 4 == 0 { 0.0 } else { lcg(&mut seed) };
            }
            let mut reference = QpSolver::new(n, m, |_, _| true, |_, _| true);
            reference.solve(&qp).expect("Clarabel solves it");
            let mut active = ActiveSet::new(n, m);
            if !active.solve(&qp, &vec![0.0; n], &[], 10 * (n + m)) {
                continue;
            }
            solved += 1;
            for (a, b) in active.x.iter().zip(&reference.x) {
                assert!(
                    (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
                    "trial {trial}: x {a} vs {b}"
                );
            }
            // Multipliers may be non-unique (several rows through one
            // point): check the KKT conditions with them instead.
            for i in 0..n {
                let mut r = qp.q[i];
                for j in 0..n {
                    r += qp.h[j * n + i] * active.x[j];
                }
                for row in 0..m {
                    r += qp.a[i * m + row] * active.z[row];
                }
                assert!(r.abs() <= 1e-9, "trial {trial}: stationarity {r}");
            }
            for row in 0..m {
                let ax: f64 = (0..n).map(|c| qp.a[c * m + row] * active.x[c]).sum();
                let slack = qp.b[row] - ax;
                assert!(slack >= -1e-10 && active.z[row] >= 0.0, "trial {trial}");
                assert!(
                    active.z[row] * slack <= 1e-10,
                    "trial {trial}: complementarity"
                );
            }
        }
        // Degenerate starts may end in the fallback, but not often.
        assert!(solved >= 190, "solved {solved} of 200");
    }

    #[test]
    fn refuses_an_infeasible_start_and_a_dependent_working_set() {
        let mut qp = DenseQp::new(2, 2);
        qp.h = vec![1.0, 0.0, 0.0, 1.0];
        qp.q = vec![-1.0, -1.0];
        // x1 <= -1 is violated at 0.
        qp.a = vec![1.0, 1.0, 0.0, 0.0];
        qp.b = vec![-1.0, 0.0];
        let mut active = ActiveSet::new(2, 2);
        assert!(!active.solve(&qp, &[0.0, 0.0], &[], 10));
        // Two copies of the same row x1 <= 0: singular with both working.
        qp.b = vec![0.0, 0.0];
        assert!(!active.solve(&qp, &[0.0, 0.0], &[0, 1], 10));
        // One of them suffices: x = (0, 1), multiplier 1 on that row.
        assert!(active.solve(&qp, &[0.0, 0.0], &[0], 10));
        assert_eq!(active.x, vec![0.0, 1.0]);
        assert_eq!(active.z[0] + active.z[1], 1.0);
    }
}
