//! Random stage-structured QPs and their reference solution by Clarabel on
//! the same QP written as one sparse problem (x_0 eliminated), shared by the
//! OCP QP tests and bench.

#![allow(dead_code)]
#![expect(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nmpc_core::nalgebra::{DMatrix, SVector};
use nmpc_core::ocp_qp::{OcpQp, OcpQpSolution, StageDims};

/// SplitMix64: a small seeded generator, enough for test data.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in `[-1, 1)`.
    pub fn sym(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

/// What a random QP contains.
#[derive(Clone, Copy, Debug, Default)]
pub struct Options {
    /// `A` with spectral radius above one.
    pub unstable: bool,
    /// Boxes on every input.
    pub input_boxes: bool,
    /// Boxes on some state components at some stages.
    pub state_boxes: bool,
    /// Up to this many general rows per stage.
    pub rows: usize,
    /// Drop one side of bounds at random (`±inf`).
    pub one_sided: bool,
    /// An epigraph local with three max terms at some stages.
    pub epigraph: bool,
    /// Make some sides soft.
    pub soft: bool,
    /// Make some general rows read one state component alone (row `r` reads
    /// component `r mod NX`).
    pub unit_rows: bool,
    /// Make the first max term of every epigraph a constant, `d <= e`: a
    /// row on the local alone (a max term's constant branch).
    pub constant_branches: bool,
    /// Stages from 1 on read the previous input: cross blocks `s_vx`,
    /// `s_uv` (the joint Hessian over `(x_k, u_k, u_{k-1})` drawn positive
    /// definite, its `u_{k-1}` block added to stage `k - 1`'s `r_uu`) and
    /// rows' coefficients `rows_v`; some rows are rate bounds `u_k - u_{k-1}`.
    pub previous: bool,
}

/// A random QP with strictly convex stage costs.
pub fn random_qp<const NX: usize, const NU: usize>(
    rng: &mut Rng,
    n: usize,
    o: Options,
) -> OcpQp<NX, NU> {
    let dims: Vec<StageDims> = (0..=n)
        .map(|_| {
            let epi = o.epigraph && rng.chance(0.5);
            let plain = if o.rows > 0 { rng.below(o.rows + 1) } else { 0 };
            StageDims {
                rows: plain + if epi { 3 } else { 0 },
                locals: usize::from(epi),
            }
        })
        .collect();
    let mut qp = OcpQp::<NX, NU>::new(n, |k| dims[k]);
    for i in 0..NX {
        qp.initial_state[i] = rng.sym();
    }
    let prev = |k: usize| o.previous && k > 0;
    for k in 0..=n {
        let nz = NX + NU + if prev(k) { NU } else { 0 };
        let g = DMatrix::from_fn(nz, nz, |_, _| rng.sym());
        let h = &g * g.transpose() / nz as f64 + DMatrix::identity(nz, nz) * 0.1;
        if prev(k) {
            let pr = NX + NU;
            let before = &mut qp.stages[k - 1];
            for c in 0..NU {
                for r in 0..NU {
                    before.r_uu[(r, c)] += h[(pr + r, pr + c)];
                }
            }
            let st = &mut qp.stages[k];
            for c in 0..NX {
                for r in 0..NU {
                    st.s_vx[(r, c)] = h[(pr + r, c)];
                }
            }
            for c in 0..NU {
                for r in 0..NU {
                    st.s_uv[(r, c)] = h[(NX + r, pr + c)];
                }
            }
        }
        let st = &mut qp.stages[k];
        for c in 0..NX {
            for r in 0..NX {
                st.q_xx[(r, c)] = h[(r, c)];
            }
            for r in 0..NU {
                st.s_ux[(r, c)] = h[(NX + r, c)];
            }
        }
        for c in 0..NU {
            for r in 0..NU {
                st.r_uu[(r, c)] = h[(NX + r, NX + c)];
            }
        }
        for i in 0..NX {
            st.q_x[i] = rng.sym();
            st.b_offset[i] = 0.1 * rng.sym();
        }
        for i in 0..NU {
            st.r_u[i] = rng.sym();
        }
        let scale = 1.0 / (NX as f64).sqrt();
        for c in 0..NX {
            for r in 0..NX {
                st.a[(r, c)] = if o.unstable {
                    (if r == c { 1.1 } else { 0.0 }) + 0.3 * scale * rng.sym()
                } else {
                    0.5 * scale * rng.sym()
                };
            }
        }
        for c in 0..NU {
            for r in 0..NX {
                st.b[(r, c)] = rng.sym();
            }
        }
        let soft = |rng: &mut Rng| {
            if o.soft && rng.chance(0.3) {
                1.0 + 9.0 * rng.unit()
            } else {
                f64::INFINITY
            }
        };
        if o.input_boxes {
            for i in 0..NU {
                let c = 0.1 + 0.9 * rng.unit();
                st.u_bounds.lower[i] = -c;
                st.u_bounds.upper[i] = c;
                if o.one_sided && rng.chance(0.3) {
                    if rng.chance(0.5) {
                        st.u_bounds.lower[i] = f64::NEG_INFINITY;
                    } else {
                        st.u_bounds.upper[i] = f64::INFINITY;
                    }
                }
                st.u_bounds.lower_penalty[i] = soft(rng);
                st.u_bounds.upper_penalty[i] = soft(rng);
            }
        }
        if o.state_boxes && k > 0 {
            for i in 0..NX {
                if rng.chance(0.4) {
                    let c = 0.2 + 0.8 * rng.unit();
                    st.x_bounds.lower[i] = if o.one_sided && rng.chance(0.3) {
                        f64::NEG_INFINITY
                    } else {
                        -c
                    };
                    st.x_bounds.upper[i] = c;
                    st.x_bounds.lower_penalty[i] = soft(rng);
                    st.x_bounds.upper_penalty[i] = soft(rng);
                }
            }
        }
        let d = dims[k];
        let plain = d.rows - 3 * d.locals;
        for r in 0..d.rows {
            st.rows_x[r] = SVector::from_fn(|_, _| rng.sym());
            st.rows_u[r] = SVector::from_fn(|_, _| rng.sym());
            // Distinct components within a stage (parallel rows would make
            // the QP degenerate).
            if o.unit_rows && rng.chance(0.6) {
                let i = r % NX;
                let c = if rng.chance(0.5) {
                    1.0
                } else {
                    -0.5 - rng.unit()
                };
                st.rows_x[r] = SVector::zeros();
                st.rows_x[r][i] = c;
                st.rows_u[r] = SVector::zeros();
            }
            if prev(k) {
                st.rows_v[r] = SVector::from_fn(|_, _| rng.sym());
                // A rate bound on one input component, where the stage has
                // inputs.
                if k < n && r < NU && rng.chance(0.5) {
                    st.rows_x[r] = SVector::zeros();
                    st.rows_u[r] = SVector::zeros();
                    st.rows_v[r] = SVector::zeros();
                    st.rows_u[r][r] = 1.0;
                    st.rows_v[r][r] = -1.0;
                }
            }
            if r < plain {
                let lo = -0.5 - rng.unit();
                let hi = 0.5 + rng.unit();
                st.row_bounds.lower[r] = lo;
                st.row_bounds.upper[r] = hi;
                if o.one_sided && rng.chance(0.4) {
                    if rng.chance(0.5) {
                        st.row_bounds.lower[r] = f64::NEG_INFINITY;
                    } else {
                        st.row_bounds.upper[r] = f64::INFINITY;
                    }
                }
                st.row_bounds.lower_penalty[r] = soft(rng);
                st.row_bounds.upper_penalty[r] = soft(rng);
            } else {
                // Max term: c'[x;u] + d <= e.
                st.rows_e[r] = -1.0;
                st.row_bounds.upper[r] = -0.3 * rng.sym();
                if o.constant_branches && r == plain {
                    st.rows_x[r] = SVector::zeros();
                    st.rows_u[r] = SVector::zeros();
                }
            }
        }
        if d.locals == 1 {
            st.local_cost[0] = 1.0;
        }
    }
    qp
}

#[derive(Clone, Copy)]
enum Kind {
    X,
    U,
    E,
    Row,
}

/// A Clarabel solver set up for `qp` (x_0 eliminated), with what maps its
/// answer back to stages.
pub struct ClarabelQp {
    pub solver: DefaultSolver<f64>,
    constant: f64,
    sides: Vec<(usize, Kind, usize, bool, f64, f64)>,
    side_soft_col: Vec<Option<usize>>,
    neq: usize,
    loc_off: Vec<usize>,
}

/// Sets Clarabel up on `qp` written as one sparse problem; the objective
/// it reports misses the constant that eliminating `x_0` removed (kept in
/// the result).
pub fn clarabel_setup<const NX: usize, const NU: usize>(qp: &OcpQp<NX, NU>) -> ClarabelQp {
    let n = qp.horizon();
    let mut loc_off = vec![0];
    for st in &qp.stages {
        loc_off.push(loc_off.last().unwrap() + st.local_cost.len());
    }
    let col_x = |k: usize| (k - 1) * NX;
    let col_u = |k: usize| n * NX + k * NU;
    let col_e = |k: usize, j: usize| n * NX + n * NU + loc_off[k] + j;
    let nbase = n * NX + n * NU + loc_off[n + 1];
    let x0 = qp.initial_state;

    // Sides: (stage, kind, index, upper, bound, penalty).
    let mut sides = Vec::new();
    for (k, st) in qp.stages.iter().enumerate() {
        let mut add = |kind, i, l: f64, u: f64, pl: f64, pu: f64| {
            if l.is_finite() {
                sides.push((k, kind, i, false, l, pl));
            }
            if u.is_finite() {
                sides.push((k, kind, i, true, u, pu));
            }
        };
        let b = &st.x_bounds;
        for i in 0..NX {
            add(
                Kind::X,
                i,
                b.lower[i],
                b.upper[i],
                b.lower_penalty[i],
                b.upper_penalty[i],
            );
        }
        if k < n {
            let b = &st.u_bounds;
            for i in 0..NU {
                add(
                    Kind::U,
                    i,
                    b.lower[i],
                    b.upper[i],
                    b.lower_penalty[i],
                    b.upper_penalty[i],
                );
            }
        }
        let b = &st.local_bounds;
        for i in 0..b.lower.len() {
            add(
                Kind::E,
                i,
                b.lower[i],
                b.upper[i],
                b.lower_penalty[i],
                b.upper_penalty[i],
            );
        }
        let b = &st.row_bounds;
        for i in 0..b.lower.len() {
            add(
                Kind::Row,
                i,
                b.lower[i],
                b.upper[i],
                b.lower_penalty[i],
                b.upper_penalty[i],
            );
        }
    }
    let nsoft = sides.iter().filter(|s| s.5.is_finite()).count();
    let nvar = nbase + nsoft;

    // Cost.
    let (mut pi_, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    let mut q = vec![0.0; nvar];
    let mut constant = 0.0;
    let mut put_p = |i: usize, j: usize, v: f64| {
        if v != 0.0 {
            let (a, b) = if i <= j { (i, j) } else { (j, i) };
            pi_.push(a);
            pj.push(b);
            pv.push(v);
        }
    };
    for (k, st) in qp.stages.iter().enumerate() {
        if k == 0 {
            constant += 0.5 * x0.dot(&(st.q_xx * x0)) + st.q_x.dot(&x0);
        } else {
            for c in 0..NX {
                for r in 0..=c {
                    put_p(col_x(k) + r, col_x(k) + c, st.q_xx[(r, c)]);
                }
                q[col_x(k) + c] = st.q_x[c];
            }
        }
        if k < n {
            for c in 0..NU {
                for r in 0..=c {
                    put_p(col_u(k) + r, col_u(k) + c, st.r_uu[(r, c)]);
                }
                q[col_u(k) + c] = st.r_u[c];
            }
            if k == 0 {
                let lin = st.s_ux * x0;
                for c in 0..NU {
                    q[col_u(0) + c] += lin[c];
                }
            } else {
                for c in 0..NX {
                    for r in 0..NU {
                        // Upper triangle: x columns come before u columns.
                        put_p(col_x(k) + c, col_u(k) + r, st.s_ux[(r, c)]);
                    }
                }
            }
        }
        if k > 0 {
            for c in 0..NX {
                for r in 0..NU {
                    put_p(col_x(k) + c, col_u(k - 1) + r, st.s_vx[(r, c)]);
                }
            }
            if k < n {
                for c in 0..NU {
                    for r in 0..NU {
                        put_p(col_u(k - 1) + c, col_u(k) + r, st.s_uv[(r, c)]);
                    }
                }
            }
        }
        for (j, c) in st.local_cost.iter().enumerate() {
            q[col_e(k, j)] = *c;
        }
    }
    let p = CscMatrix::new_from_triplets(nvar, nvar, pi_, pj, pv);

    // Constraints: dynamics (zero cone), then sides and slack signs (non-negative cone).
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut row = 0;
    for k in 0..n {
        let st = &qp.stages[k];
        let mut rhs = st.b_offset;
        if k == 0 {
            rhs += st.a * x0;
        }
        for i in 0..NX {
            ai.push(row + i);
            aj.push(col_x(k + 1) + i);
            av.push(1.0);
            if k > 0 {
                for c in 0..NX {
                    ai.push(row + i);
                    aj.push(col_x(k) + c);
                    av.push(-st.a[(i, c)]);
                }
            }
            for c in 0..NU {
                ai.push(row + i);
                aj.push(col_u(k) + c);
                av.push(-st.b[(i, c)]);
            }
            b.push(rhs[i]);
        }
        row += NX;
    }
    let neq = row;
    let mut soft_col = nbase;
    let mut side_soft_col = Vec::new();
    for &(k, kind, i, upper, bound, rho) in &sides {
        let st = &qp.stages[k];
        // Coefficients of a'z over the variables and the constant from x_0.
        let mut coef: Vec<(usize, f64)> = Vec::new();
        let mut konst = 0.0;
        match kind {
            Kind::X => {
                if k == 0 {
                    konst += x0[i];
                } else {
                    coef.push((col_x(k) + i, 1.0));
                }
            }
            Kind::U => coef.push((col_u(k) + i, 1.0)),
            Kind::E => coef.push((col_e(k, i), 1.0)),
            Kind::Row => {
                let ne = st.local_cost.len();
                if k == 0 {
                    konst += st.rows_x[i].dot(&x0);
                } else {
                    for c in 0..NX {
                        coef.push((col_x(k) + c, st.rows_x[i][c]));
                    }
                }
                if k < n {
                    for c in 0..NU {
                        coef.push((col_u(k) + c, st.rows_u[i][c]));
                    }
                }
                if k > 0 {
                    for c in 0..NU {
                        coef.push((col_u(k - 1) + c, st.rows_v[i][c]));
                    }
                }
                for j in 0..ne {
                    coef.push((col_e(k, j), st.rows_e[i * ne + j]));
                }
            }
        }
        // upper: a'z - s <= u ; lower: -a'z - s <= -l.
        let sign = if upper { 1.0 } else { -1.0 };
        for (c, v) in coef {
            if v != 0.0 {
                ai.push(row);
                aj.push(c);
                av.push(sign * v);
            }
        }
        if rho.is_finite() {
            ai.push(row);
            aj.push(soft_col);
            av.push(-1.0);
            q[soft_col] = rho;
            side_soft_col.push(Some(soft_col));
            soft_col += 1;
        } else {
            side_soft_col.push(None);
        }
        b.push(sign * bound - sign * konst);
        row += 1;
    }
    for c in nbase..nvar {
        ai.push(row);
        aj.push(c);
        av.push(-1.0);
        b.push(0.0);
        row += 1;
    }
    let a = CscMatrix::new_from_triplets(row, nvar, ai, aj, av);
    let cones = [
        SupportedConeT::ZeroConeT(neq),
        SupportedConeT::NonnegativeConeT(row - neq),
    ];
    let settings = DefaultSettings::<f64> {
        verbose: false,
        max_iter: 200,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        tol_ktratio: 1e-10,
        ..DefaultSettings::default()
    };
    let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("clarabel setup");
    ClarabelQp {
        solver,
        constant,
        sides,
        side_soft_col,
        neq,
        loc_off,
    }
}

/// Clarabel's answer on `qp`, written into a copy of `template` (a solution
/// of the same shape), with its status; the objective includes the constant
/// that eliminating `x_0` removed.
pub fn clarabel_solve<const NX: usize, const NU: usize>(
    qp: &OcpQp<NX, NU>,
    template: &OcpQpSolution<NX, NU>,
) -> (SolverStatus, OcpQpSolution<NX, NU>) {
    let mut c = clarabel_setup(qp);
    c.solver.solve();
    let n = qp.horizon();
    let x0 = qp.initial_state;
    let loc_off = &c.loc_off;
    let col_x = |k: usize| (k - 1) * NX;
    let col_u = |k: usize| n * NX + k * NU;
    let col_e = |k: usize, j: usize| n * NX + n * NU + loc_off[k] + j;
    let (constant, sides, side_soft_col, neq) = (c.constant, &c.sides, &c.side_soft_col, c.neq);
    let s = &c.solver.solution;
    let mut out = template.clone();
    out.objective = s.obj_val + constant;
    for (k, so) in out.stages.iter_mut().enumerate() {
        so.x = if k == 0 {
            x0
        } else {
            SVector::from_column_slice(&s.x[col_x(k)..col_x(k) + NX])
        };
        so.u = if k < n {
            SVector::from_column_slice(&s.x[col_u(k)..col_u(k) + NU])
        } else {
            SVector::zeros()
        };
        for j in 0..so.locals.len() {
            so.locals[j] = s.x[col_e(k, j)];
        }
        so.dynamics_multiplier = if k < n {
            -SVector::from_column_slice(&s.z[k * NX..(k + 1) * NX])
        } else {
            SVector::zeros()
        };
        so.x_multipliers.lower.fill(0.0);
        so.x_multipliers.upper.fill(0.0);
        so.u_multipliers.lower.fill(0.0);
        so.u_multipliers.upper.fill(0.0);
        so.row_multipliers.lower.fill(0.0);
        so.row_multipliers.upper.fill(0.0);
        so.local_multipliers.lower.fill(0.0);
        so.local_multipliers.upper.fill(0.0);
    }
    for (idx, &(k, kind, i, upper, _, _)) in sides.iter().enumerate() {
        let z = s.z[neq + idx];
        let slack = side_soft_col[idx].map_or(0.0, |c| s.x[c]);
        let so = &mut out.stages[k];
        match (kind, upper) {
            (Kind::X, false) => (so.x_multipliers.lower[i], so.x_slacks.lower[i]) = (z, slack),
            (Kind::X, true) => (so.x_multipliers.upper[i], so.x_slacks.upper[i]) = (z, slack),
            (Kind::U, false) => (so.u_multipliers.lower[i], so.u_slacks.lower[i]) = (z, slack),
            (Kind::U, true) => (so.u_multipliers.upper[i], so.u_slacks.upper[i]) = (z, slack),
            (Kind::E, false) => {
                (so.local_multipliers.lower[i], so.local_slacks.lower[i]) = (z, slack)
            }
            (Kind::E, true) => {
                (so.local_multipliers.upper[i], so.local_slacks.upper[i]) = (z, slack)
            }
            (Kind::Row, false) => {
                (so.row_multipliers.lower[i], so.row_slacks.lower[i]) = (z, slack)
            }
            (Kind::Row, true) => (so.row_multipliers.upper[i], so.row_slacks.upper[i]) = (z, slack),
        }
    }
    (s.status, out)
}

/// The largest difference of the primal parts (states, inputs, locals),
/// relative to the reference's largest magnitude (at least 1).
pub fn primal_error<const NX: usize, const NU: usize>(
    a: &OcpQpSolution<NX, NU>,
    reference: &OcpQpSolution<NX, NU>,
) -> f64 {
    let mut diff: f64 = 0.0;
    let mut size: f64 = 1.0;
    for (s, r) in a.stages.iter().zip(&reference.stages) {
        diff = diff.max((s.x - r.x).amax()).max((s.u - r.u).amax());
        size = size.max(r.x.amax()).max(r.u.amax());
        for (e, f) in s.locals.iter().zip(&r.locals) {
            diff = diff.max((e - f).abs());
            size = size.max(f.abs());
        }
    }
    diff / size
}

/// The largest difference of the multipliers (dynamics, bounds, rows),
/// relative to the reference's largest magnitude (at least 1).
pub fn dual_error<const NX: usize, const NU: usize>(
    a: &OcpQpSolution<NX, NU>,
    reference: &OcpQpSolution<NX, NU>,
) -> f64 {
    let mut diff: f64 = 0.0;
    let mut size: f64 = 1.0;
    let mut cmp = |x: &[f64], y: &[f64]| {
        for (p, q) in x.iter().zip(y) {
            diff = diff.max((p - q).abs());
            size = size.max(q.abs());
        }
    };
    for (s, r) in a.stages.iter().zip(&reference.stages) {
        cmp(
            s.dynamics_multiplier.as_slice(),
            r.dynamics_multiplier.as_slice(),
        );
        cmp(
            s.x_multipliers.lower.as_slice(),
            r.x_multipliers.lower.as_slice(),
        );
        cmp(
            s.x_multipliers.upper.as_slice(),
            r.x_multipliers.upper.as_slice(),
        );
        cmp(
            s.u_multipliers.lower.as_slice(),
            r.u_multipliers.lower.as_slice(),
        );
        cmp(
            s.u_multipliers.upper.as_slice(),
            r.u_multipliers.upper.as_slice(),
        );
        cmp(&s.row_multipliers.lower, &r.row_multipliers.lower);
        cmp(&s.row_multipliers.upper, &r.row_multipliers.upper);
        cmp(&s.local_multipliers.lower, &r.local_multipliers.lower);
        cmp(&s.local_multipliers.upper, &r.local_multipliers.upper);
    }
    diff / size
}
