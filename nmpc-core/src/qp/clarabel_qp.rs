//! The QP inside each SQP iteration: dense data, solved by Clarabel with its
//! sparsity built once and only values updated afterwards.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use crate::qp::dense::cholesky_in_place;

/// A convex QP `min 1/2 z'Hz + q'z  s.t.  Az <= b`, stored densely
/// (column-major) with a structural pattern that never changes.
#[derive(Clone, Debug)]
pub(crate) struct DenseQp {
    pub n: usize,
    pub m: usize,
    /// `n x n`, symmetric, column-major.
    pub h: Vec<f64>,
    pub q: Vec<f64>,
    /// `m x n`, column-major.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
}

impl DenseQp {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            h: vec![0.0; n * n],
            q: vec![0.0; n],
            a: vec![0.0; m * n],
            b: vec![0.0; m],
        }
    }

    /// Whether every entry of the data is finite.
    pub fn is_finite(&self) -> bool {
        (self.h.iter().chain(&self.q).chain(&self.a).chain(&self.b)).all(|v| v.is_finite())
    }

    #[inline]
    pub fn a_mut(&mut self, row: usize, col: usize) -> &mut f64 {
        &mut self.a[col * self.m + row]
    }
}

/// Why a QP gave no usable solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum QpFailure {
    /// The linearised constraints admit no solution.
    Infeasible,
    /// Clarabel stopped at its iteration or time limit.
    NotConverged,
    /// Clarabel reported a numerical error or no progress.
    Numerical,
    /// The QP's data contained NaN or infinite values.
    NonFiniteData,
    /// The Hessian could not be factorised.
    Factorisation,
}

impl core::fmt::Display for QpFailure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            QpFailure::Infeasible => "the linearised constraints are infeasible",
            QpFailure::NotConverged => "the QP solver reached its iteration limit",
            QpFailure::Numerical => "the QP solver reported a numerical error",
            QpFailure::NonFiniteData => "the QP data is not finite",
            QpFailure::Factorisation => "the Hessian is not positive definite",
        })
    }
}

/// One Clarabel instance: built at the first solve, its data updated in place
/// afterwards (rebuilt only if an update is refused).
struct Clarabel {
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
}

impl Clarabel {
    fn new(cones: Vec<SupportedConeT<f64>>) -> Self {
        Self {
            cones,
            settings: DefaultSettings::<f64> {
                verbose: false,
                presolve_enable: false,
                max_iter: 100,
                // SQP steps near a solution are tiny: the QP must be solved to
                // a finer accuracy than its defaults, or the step's rounding
                // spoils the line search.
                tol_gap_abs: 1e-10,
                tol_gap_rel: 1e-10,
                tol_feas: 1e-10,
                ..DefaultSettings::default()
            },
            solver: None,
        }
    }

    /// Solves with this data; writes the primal solution and multipliers and
    /// returns Clarabel's iteration count.
    // Clarabel's update traits are implemented for sized types: `Vec`, not `[f64]`.
    #[allow(clippy::ptr_arg)]
    fn run(
        &mut self,
        p: &CscMatrix<f64>,
        q: &Vec<f64>,
        a: &CscMatrix<f64>,
        b: &Vec<f64>,
        x: &mut [f64],
        z: &mut [f64],
    ) -> Result<u32, QpFailure> {
        let updated = match self.solver.as_mut() {
            Some(s) => s
                .update_P(&p.nzval)
                .and_then(|_| s.update_A(&a.nzval))
                .and_then(|_| s.update_q(q))
                .and_then(|_| s.update_b(b))
                .is_ok(),
            None => false,
        };
        if !updated {
            match DefaultSolver::new(p, q, a, b, &self.cones, self.settings.clone()) {
                Ok(s) => self.solver = Some(s),
                Err(_) => return Err(QpFailure::Numerical),
            }
        }
        let solver = self.solver.as_mut().expect("solver was just built");
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                x.copy_from_slice(&sol.x);
                z.copy_from_slice(&sol.z);
                if x.iter().chain(z.iter()).all(|v| v.is_finite()) {
                    Ok(sol.iterations)
                } else {
                    Err(QpFailure::Numerical)
                }
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Err(QpFailure::Infeasible)
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => Err(QpFailure::NotConverged),
            _ => Err(QpFailure::Numerical),
        }
    }
}

/// Solves [`DenseQp`]s of one fixed shape.
pub(crate) struct QpSolver {
    n: usize,
    m: usize,
    p: CscMatrix<f64>,
    p_index: Vec<usize>,
    a: CscMatrix<f64>,
    a_index: Vec<usize>,
    clarabel: Clarabel,
    /// The primal solution.
    pub x: Vec<f64>,
    /// The multipliers of `Az <= b` (non-negative).
    pub z: Vec<f64>,
    /// Cholesky scratch for the unconstrained case.
    chol: Vec<f64>,
    /// Clarabel's iterations at the last solve.
    pub iterations: u32,
}

impl QpSolver {
    /// `h_pattern(i, j)` (for `i <= j`) and `a_pattern(row, col)` say which
    /// entries may ever be non-zero; the pattern is fixed from here on.
    pub fn new(
        n: usize,
        m: usize,
        h_pattern: impl Fn(usize, usize) -> bool,
        a_pattern: impl Fn(usize, usize) -> bool,
    ) -> Self {
        let (p, p_index) = csc_from_pattern(n, n, |i, j| i <= j && h_pattern(i, j));
        let (a, a_index) = csc_from_pattern(m, n, a_pattern);
        Self {
            n,
            m,
            p,
            p_index,
            a,
            a_index,
            clarabel: Clarabel::new(vec![SupportedConeT::NonnegativeConeT(m)]),
            x: vec![0.0; n],
            z: vec![0.0; m],
            chol: vec![0.0; n * n],
            iterations: 0,
        }
    }

    /// The number of structural non-zeros of `P` and `A` (fixed for the
    /// solver's life).
    pub fn pattern_sizes(&self) -> (usize, usize) {
        (self.p.nzval.len(), self.a.nzval.len())
    }

    pub fn solve(&mut self, qp: &DenseQp) -> Result<(), QpFailure> {
        debug_assert_eq!((qp.n, qp.m), (self.n, self.m));
        if !qp.is_finite() {
            return Err(QpFailure::NonFiniteData);
        }
        if self.m == 0 {
            return self.solve_unconstrained(qp);
        }
        for (v, &k) in self.p.nzval.iter_mut().zip(&self.p_index) {
            *v = qp.h[k];
        }
        for (v, &k) in self.a.nzval.iter_mut().zip(&self.a_index) {
            *v = qp.a[k];
        }
        self.iterations =
            self.clarabel
                .run(&self.p, &qp.q, &self.a, &qp.b, &mut self.x, &mut self.z)?;
        Ok(())
    }

    /// Without constraints the QP is the linear system `H z = -q`.
    fn solve_unconstrained(&mut self, qp: &DenseQp) -> Result<(), QpFailure> {
        self.chol.copy_from_slice(&qp.h);
        if !cholesky_in_place(&mut self.chol, self.n) {
            return Err(QpFailure::Factorisation);
        }
        for (x, q) in self.x.iter_mut().zip(&qp.q) {
            *x = -q;
        }
        cholesky_solve(&self.chol, self.n, &mut self.x);
        self.iterations = 0;
        Ok(())
    }
}

/// A CSC matrix holding every entry the pattern allows (explicit zeros
/// included, so that later value updates keep the same structure), and for
/// each stored entry its index in a dense column-major array.
fn csc_from_pattern(
    rows: usize,
    cols: usize,
    pattern: impl Fn(usize, usize) -> bool,
) -> (CscMatrix<f64>, Vec<usize>) {
    let mut colptr = Vec::with_capacity(cols + 1);
    let mut rowval = Vec::new();
    let mut index = Vec::new();
    colptr.push(0);
    for j in 0..cols {
        for i in 0..rows {
            if pattern(i, j) {
                rowval.push(i);
                index.push(j * rows + i);
            }
        }
        colptr.push(rowval.len());
    }
    let nzval = vec![0.0; rowval.len()];
    (CscMatrix::new(rows, cols, colptr, rowval, nzval), index)
}

/// Solves `L L' x = b` in place with the factor from [`cholesky_in_place`].
pub(crate) fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut s = x[i];
        for k in 0..i {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in (i + 1)..n {
            s -= l[i * n + k] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
}

/// Records the structure of a sparse QP once, then takes its values in the
/// same order at every iteration: one assembly routine serves both, so the
/// pattern and the values cannot drift apart.
#[derive(Clone, Debug, Default)]
pub(crate) struct Assembler {
    recording: bool,
    entries: Vec<(usize, usize)>,
    values: Vec<f64>,
    next: usize,
}

impl Assembler {
    /// Starts recording the structure.
    pub fn recording() -> Self {
        Self {
            recording: true,
            ..Self::default()
        }
    }

    /// Ends recording; values are taken from now on.
    pub fn finish_recording(&mut self) {
        self.recording = false;
        self.values = vec![0.0; self.entries.len()];
    }

    /// The recorded structure.
    pub fn entries(&self) -> &[(usize, usize)] {
        &self.entries
    }

    /// The values of the last round, in recording order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Starts a new round of values.
    pub fn begin(&mut self) {
        self.next = 0;
    }

    /// The entry at `(row, col)`: recorded, or given its value.
    #[inline]
    pub fn put(&mut self, row: usize, col: usize, value: f64) {
        if self.recording {
            self.entries.push((row, col));
        } else {
            debug_assert_eq!(self.entries[self.next], (row, col));
            self.values[self.next] = value;
            self.next += 1;
        }
    }
}

/// A CSC matrix holding exactly the recorded entries, and for each recorded
/// entry its position in the matrix's values.
fn csc_from_entries(
    rows: usize,
    cols: usize,
    entries: &[(usize, usize)],
) -> (CscMatrix<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..entries.len()).collect();
    order.sort_by_key(|&k| (entries[k].1, entries[k].0));
    let mut colptr = vec![0usize; cols + 1];
    let mut rowval = Vec::with_capacity(entries.len());
    let mut pos = vec![0usize; entries.len()];
    for (p, &k) in order.iter().enumerate() {
        let (r, c) = entries[k];
        debug_assert!(r < rows && c < cols);
        colptr[c + 1] += 1;
        rowval.push(r);
        pos[k] = p;
    }
    for c in 0..cols {
        colptr[c + 1] += colptr[c];
    }
    let nzval = vec![0.0; rowval.len()];
    (CscMatrix::new(rows, cols, colptr, rowval, nzval), pos)
}

/// A sparse QP `min 1/2 z'Pz + q'z  s.t.  A_eq z = b_eq, A_in z <= b_in`
/// solved by Clarabel, its structure fixed at construction (the first `n_eq`
/// rows are equalities).
pub(crate) struct SparseQpSolver {
    p: CscMatrix<f64>,
    p_pos: Vec<usize>,
    a: CscMatrix<f64>,
    a_pos: Vec<usize>,
    clarabel: Clarabel,
    /// Linear cost.
    pub q: Vec<f64>,
    /// Right-hand sides.
    pub b: Vec<f64>,
    /// The primal solution.
    pub x: Vec<f64>,
    /// The multipliers (free for equalities, non-negative for inequalities).
    pub z: Vec<f64>,
    /// Clarabel's iterations at the last solve.
    pub iterations: u32,
}

impl SparseQpSolver {
    /// `p_entries` (upper triangle) and `a_entries` are the recorded
    /// structures of `P` and `A`.
    pub fn new(
        n: usize,
        m: usize,
        n_eq: usize,
        p_entries: &[(usize, usize)],
        a_entries: &[(usize, usize)],
    ) -> Self {
        let (p, p_pos) = csc_from_entries(n, n, p_entries);
        let (a, a_pos) = csc_from_entries(m, n, a_entries);
        let mut cones = Vec::new();
        if n_eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(n_eq));
        }
        if m > n_eq {
            cones.push(SupportedConeT::NonnegativeConeT(m - n_eq));
        }
        Self {
            p,
            p_pos,
            a,
            a_pos,
            clarabel: Clarabel::new(cones),
            q: vec![0.0; n],
            b: vec![0.0; m],
            x: vec![0.0; n],
            z: vec![0.0; m],
            iterations: 0,
        }
    }

    /// Solves with the values of `p_values` and `a_values` (in recording
    /// order) and the current `q`, `b`.
    pub fn solve(&mut self, p_values: &[f64], a_values: &[f64]) -> Result<(), QpFailure> {
        if !(p_values
            .iter()
            .chain(a_values)
            .chain(&self.q)
            .chain(&self.b))
        .all(|v| v.is_finite())
        {
            return Err(QpFailure::NonFiniteData);
        }
        for (v, &k) in p_values.iter().zip(&self.p_pos) {
            self.p.nzval[k] = *v;
        }
        for (v, &k) in a_values.iter().zip(&self.a_pos) {
            self.a.nzval[k] = *v;
        }
        self.iterations =
            self.clarabel
                .run(&self.p, &self.q, &self.a, &self.b, &mut self.x, &mut self.z)?;
        Ok(())
    }

    /// The number of structural non-zeros of `P` and `A`.
    pub fn pattern_sizes(&self) -> (usize, usize) {
        (self.p.nzval.len(), self.a.nzval.len())
    }
}
