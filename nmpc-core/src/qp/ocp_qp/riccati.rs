//! The Newton system of one interior-point iteration, an equality-constrained
//! QP over the stages with the barrier terms folded into the stage Hessians:
//!
//! ```text
//! min sum_k 1/2 dz_k' H_k dz_k + g_k' dz_k   s.t.  dx_{k+1} = A_k dx_k + B_k du_k + f_k,  dx_0 = 0,
//! ```
//!
//! solved by eliminating each stage's local variables (a Schur complement
//! per stage), then the backward Riccati recursion (a Cholesky factor of
//! each stage's input block) and the forward substitution.
//!
//! Where stages read the previous input (`coupled`), the recursion's state
//! is `(x_k, v_k)` with `v_k = u_{k-1}` and `v_{k+1} = u_k`: the cost-to-go
//! gains the blocks `P_vx`, `P_vv` and the vector `p_v` beside `P_xx` and
//! `p_x`, and the feedback reads `du_{k-1}` as well as `dx_k`. The own
//! Hessian and gradient of `v_k` are kept in stage `k - 1`'s input block
//! (`v_k` is `u_{k-1}`), so a stage's `v` parts are its cross blocks alone. The matrix work
//! ([`Riccati::factorize`]) is done once per iteration; each right-hand side
//! ([`Riccati::solve`]) costs matrix-vector products only.

use nalgebra::{SMatrix, SVector};

use crate::qp::dense::cholesky_in_place;

/// The factorisation's data and its solution, per stage `0..=N`.
pub(super) struct Riccati<const NX: usize, const NU: usize> {
    n: usize,
    /// Offsets of each stage's local variables in the flat arrays.
    pub loc_off: Vec<usize>,
    /// Offsets of each stage's `ne x ne` block in `hee`.
    pub hee_off: Vec<usize>,

    /// Hessian blocks in `(x, u)`, barrier terms included; the locals'
    /// Schur complement is subtracted by `factorize`.
    pub q: Vec<SMatrix<f64, NX, NX>>,
    pub s: Vec<SMatrix<f64, NU, NX>>,
    pub r: Vec<SMatrix<f64, NU, NU>>,
    /// Locals' Hessian (column-major per stage; replaced by its Cholesky
    /// factor) and, per local, its coupling rows with `x` and `u` (replaced
    /// by `L^-1` times them).
    pub hee: Vec<f64>,
    pub hex: Vec<SVector<f64, NX>>,
    pub heu: Vec<SVector<f64, NU>>,

    /// Whether any stage reads the previous input; then the blocks below
    /// take part (they are zero and skipped otherwise).
    pub coupled: bool,
    /// Per stage, the cross blocks with the previous input `v_k = u_{k-1}`:
    /// the Newton system has `v' mvx x` and `u' muv v`; per local, its
    /// coupling with `v` (replaced by `L^-1` times it).
    pub mvx: Vec<SMatrix<f64, NU, NX>>,
    pub muv: Vec<SMatrix<f64, NU, NU>>,
    pub hev: Vec<SVector<f64, NU>>,

    /// Gradients of the right-hand side.
    pub gx: Vec<SVector<f64, NX>>,
    pub gu: Vec<SVector<f64, NU>>,
    pub ge: Vec<f64>,
    /// Dynamics offsets `f_k`, `k < N`.
    pub f: Vec<SVector<f64, NX>>,

    /// Riccati matrices, `Y = L^-1 S_bar` (the feedback gain is `-L^-T Y`)
    /// and the input blocks' Cholesky factors `L`.
    p: Vec<SMatrix<f64, NX, NX>>,
    k: Vec<SMatrix<f64, NU, NX>>,
    l: Vec<SMatrix<f64, NU, NU>>,
    /// Vector parts of the recursion (`kff` holds `L^-1 h`; the
    /// feedforward is `-L^-T` times it).
    pv: Vec<SVector<f64, NX>>,
    kff: Vec<SVector<f64, NU>>,
    we: Vec<f64>,
    /// The previous input's parts of the recursion: `P_vx`, `P_vv`, `p_v`,
    /// `Y_v = L^-1 S_uv` and each stage's input gradient with the next
    /// stage's reduced `v` gradient added.
    pvx: Vec<SMatrix<f64, NU, NX>>,
    pvv: Vec<SMatrix<f64, NU, NU>>,
    pvl: Vec<SVector<f64, NU>>,
    kv: Vec<SMatrix<f64, NU, NU>>,
    gur: Vec<SVector<f64, NU>>,

    /// The solution: steps and the dynamics' multipliers.
    pub dx: Vec<SVector<f64, NX>>,
    pub du: Vec<SVector<f64, NU>>,
    pub de: Vec<f64>,
    pub pi: Vec<SVector<f64, NX>>,
}

impl<const NX: usize, const NU: usize> Riccati<NX, NU> {
    /// Storage for `locals[k]` local variables at stage `k = 0..=N`.
    pub fn new(locals: &[usize]) -> Self {
        let stages = locals.len();
        let mut loc_off = Vec::with_capacity(stages + 1);
        let mut hee_off = Vec::with_capacity(stages + 1);
        let (mut a, mut b) = (0, 0);
        for &ne in locals {
            loc_off.push(a);
            hee_off.push(b);
            a += ne;
            b += ne * ne;
        }
        loc_off.push(a);
        hee_off.push(b);
        Self {
            n: stages - 1,
            loc_off,
            hee_off,
            q: vec![SMatrix::zeros(); stages],
            s: vec![SMatrix::zeros(); stages],
            r: vec![SMatrix::zeros(); stages],
            hee: vec![0.0; b],
            hex: vec![SVector::zeros(); a],
            heu: vec![SVector::zeros(); a],
            coupled: false,
            mvx: vec![SMatrix::zeros(); stages],
            muv: vec![SMatrix::zeros(); stages],
            hev: vec![SVector::zeros(); a],
            gx: vec![SVector::zeros(); stages],
            gu: vec![SVector::zeros(); stages],
            ge: vec![0.0; a],
            f: vec![SVector::zeros(); stages],
            p: vec![SMatrix::zeros(); stages],
            k: vec![SMatrix::zeros(); stages],
            l: vec![SMatrix::zeros(); stages],
            pv: vec![SVector::zeros(); stages],
            kff: vec![SVector::zeros(); stages],
            we: vec![0.0; a],
            pvx: vec![SMatrix::zeros(); stages],
            pvv: vec![SMatrix::zeros(); stages],
            pvl: vec![SVector::zeros(); stages],
            kv: vec![SMatrix::zeros(); stages],
            gur: vec![SVector::zeros(); stages],
            dx: vec![SVector::zeros(); stages],
            du: vec![SVector::zeros(); stages],
            de: vec![0.0; a],
            pi: vec![SVector::zeros(); stages],
        }
    }

    fn locals(&self, k: usize) -> (usize, usize) {
        (self.loc_off[k], self.loc_off[k + 1] - self.loc_off[k])
    }

    /// Eliminates the locals and runs the backward recursion's matrix part.
    /// Returns false when a block is not positive definite.
    pub fn factorize(
        &mut self,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        reg: f64,
    ) -> bool {
        let n = self.n;
        for k in 0..=n {
            if !self.eliminate_locals(k, reg) {
                return false;
            }
        }
        self.p[n] = self.q[n];
        if self.coupled {
            return self.factorize_coupled(a, b, reg);
        }
        for k in (0..n).rev() {
            let p = &self.p[k + 1];
            let pa = p * a[k];
            let pb = p * b[k];
            let mut r_bar = self.r[k] + b[k].tr_mul(&pb);
            for i in 0..NU {
                r_bar[(i, i)] += reg;
            }
            let s_bar = self.s[k] + b[k].tr_mul(&pa);
            let q_bar = self.q[k] + a[k].tr_mul(&pa);
            let Some(chol) = r_bar.cholesky() else {
                return false;
            };
            let l = chol.unpack();
            // Y = L^-1 S_bar: then P = Q_bar - Y'Y and the gain is -L^-T Y.
            let mut y = s_bar;
            if !l.solve_lower_triangular_mut(&mut y) {
                return false;
            }
            let pk = q_bar - y.tr_mul(&y);
            self.p[k] = (pk + pk.transpose()) * 0.5;
            self.k[k] = y;
            self.l[k] = l;
            if !self.p[k].iter().all(|v| v.is_finite()) {
                return false;
            }
        }
        true
    }

    /// The backward recursion's matrix part with the previous input's
    /// blocks (see the module's docs).
    fn factorize_coupled(
        &mut self,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        reg: f64,
    ) -> bool {
        let n = self.n;
        self.pvx[n] = self.mvx[n];
        self.pvv[n] = SMatrix::zeros();
        for k in (0..n).rev() {
            let p = &self.p[k + 1];
            let pa = p * a[k];
            let pb = p * b[k];
            let vb = self.pvx[k + 1] * b[k];
            let mut r_bar = self.r[k] + b[k].tr_mul(&pb) + vb + vb.transpose() + self.pvv[k + 1];
            for i in 0..NU {
                r_bar[(i, i)] += reg;
            }
            let s_bar = self.s[k] + b[k].tr_mul(&pa) + self.pvx[k + 1] * a[k];
            let q_bar = self.q[k] + a[k].tr_mul(&pa);
            let Some(chol) = r_bar.cholesky() else {
                return false;
            };
            let l = chol.unpack();
            let mut y = s_bar;
            let mut yv = if k > 0 { self.muv[k] } else { SMatrix::zeros() };
            if !l.solve_lower_triangular_mut(&mut y) || !l.solve_lower_triangular_mut(&mut yv) {
                return false;
            }
            let pk = q_bar - y.tr_mul(&y);
            self.p[k] = (pk + pk.transpose()) * 0.5;
            self.pvx[k] = self.mvx[k] - yv.tr_mul(&y);
            let vv = yv.tr_mul(&yv);
            self.pvv[k] = -(vv + vv.transpose()) * 0.5;
            self.k[k] = y;
            self.kv[k] = yv;
            self.l[k] = l;
            if !(self.p[k].iter().all(|v| v.is_finite())
                && self.pvx[k].iter().all(|v| v.is_finite()))
            {
                return false;
            }
        }
        true
    }

    /// Factorises the locals' block `Hee = L L'` in place, replaces the
    /// coupling rows by `L^-1 [Hex Heu]` and subtracts their Schur complement
    /// from the stage's `(x, u)` blocks.
    fn eliminate_locals(&mut self, k: usize, reg: f64) -> bool {
        let (o, ne) = self.locals(k);
        if ne == 0 {
            return true;
        }
        let h = &mut self.hee[self.hee_off[k]..self.hee_off[k + 1]];
        for j in 0..ne {
            h[j * ne + j] += reg;
        }
        if !cholesky_in_place(h, ne) {
            return false;
        }
        for j in 0..ne {
            let mut yx = self.hex[o + j];
            let mut yu = self.heu[o + j];
            for i in 0..j {
                let lji = h[i * ne + j];
                yx -= self.hex[o + i] * lji;
                yu -= self.heu[o + i] * lji;
            }
            let d = h[j * ne + j];
            yx /= d;
            yu /= d;
            self.hex[o + j] = yx;
            self.heu[o + j] = yu;
            self.q[k] -= yx * yx.transpose();
            self.s[k] -= yu * yx.transpose();
            self.r[k] -= yu * yu.transpose();
        }
        if self.coupled && k > 0 {
            for j in 0..ne {
                let mut yv = self.hev[o + j];
                for i in 0..j {
                    yv -= self.hev[o + i] * h[i * ne + j];
                }
                yv /= h[j * ne + j];
                self.hev[o + j] = yv;
                let (yx, yu) = (self.hex[o + j], self.heu[o + j]);
                self.mvx[k] -= yv * yx.transpose();
                self.muv[k] -= yu * yv.transpose();
                self.r[k - 1] -= yv * yv.transpose();
            }
        }
        true
    }

    /// Solves for one right-hand side (`gx`, `gu`, `ge`, `f`) with the
    /// factorisation: writes `dx`, `du`, `de` and `pi`.
    pub fn solve(&mut self, a: &[SMatrix<f64, NX, NX>], b: &[SMatrix<f64, NX, NU>]) {
        let n = self.n;
        // Fold the locals' gradient into the stage's: g_w - Y' L^-1 g_e.
        for k in 0..=n {
            let (o, ne) = self.locals(k);
            if ne == 0 {
                continue;
            }
            let h = &self.hee[self.hee_off[k]..self.hee_off[k + 1]];
            for j in 0..ne {
                let mut w = self.ge[o + j];
                for i in 0..j {
                    w -= h[i * ne + j] * self.we[o + i];
                }
                self.we[o + j] = w / h[j * ne + j];
            }
        }
        let reduced_gx = |me: &Self, k: usize| -> SVector<f64, NX> {
            let (o, ne) = me.locals(k);
            let mut g = me.gx[k];
            for j in 0..ne {
                g -= me.hex[o + j] * me.we[o + j];
            }
            g
        };
        let reduced_gu = |me: &Self, k: usize| -> SVector<f64, NU> {
            let (o, ne) = me.locals(k);
            let mut g = me.gu[k];
            for j in 0..ne {
                g -= me.heu[o + j] * me.we[o + j];
            }
            g
        };
        if self.coupled {
            self.solve_coupled(a, b);
            return;
        }
        self.pv[n] = reduced_gx(self, n);
        for k in (0..n).rev() {
            let v = self.p[k + 1] * self.f[k] + self.pv[k + 1];
            let h = reduced_gu(self, k) + b[k].tr_mul(&v);
            // w = L^-1 h; the feedforward is -L^-T w, and K'h = -Y'w.
            let mut w = h;
            self.l[k].solve_lower_triangular_mut(&mut w);
            self.kff[k] = w;
            self.pv[k] = reduced_gx(self, k) + a[k].tr_mul(&v) - self.k[k].tr_mul(&w);
        }
        self.dx[0] = SVector::zeros();
        for k in 0..n {
            let mut du = -(self.k[k] * self.dx[k] + self.kff[k]);
            self.l[k].tr_solve_lower_triangular_mut(&mut du);
            let dx1 = a[k] * self.dx[k] + b[k] * du + self.f[k];
            self.du[k] = du;
            self.dx[k + 1] = dx1;
            self.pi[k] = self.p[k + 1] * dx1 + self.pv[k + 1];
        }
        self.du[n] = SVector::zeros();
        self.pi[n] = SVector::zeros();
        self.solve_locals();
    }

    /// The right-hand side's recursion with the previous input's blocks,
    /// after the locals' gradients are folded (`we`).
    fn solve_coupled(&mut self, a: &[SMatrix<f64, NX, NX>], b: &[SMatrix<f64, NX, NU>]) {
        let n = self.n;
        for k in 0..=n {
            let (o, ne) = self.locals(k);
            let mut gx = self.gx[k];
            let mut gu = self.gu[k];
            for j in 0..ne {
                gx -= self.hex[o + j] * self.we[o + j];
                gu -= self.heu[o + j] * self.we[o + j];
            }
            self.pv[k] = gx;
            self.gur[k] = gu;
        }
        // A stage's reduced gradient in `v_k = u_{k-1}` is stage `k - 1`'s.
        for k in 1..=n {
            let (o, ne) = self.locals(k);
            for j in 0..ne {
                let v = self.hev[o + j] * self.we[o + j];
                self.gur[k - 1] -= v;
            }
        }
        self.pvl[n] = SVector::zeros();
        for k in (0..n).rev() {
            let v = self.p[k + 1] * self.f[k] + self.pv[k + 1];
            let h = self.gur[k] + b[k].tr_mul(&v) + self.pvx[k + 1] * self.f[k] + self.pvl[k + 1];
            let mut w = h;
            self.l[k].solve_lower_triangular_mut(&mut w);
            self.kff[k] = w;
            self.pv[k] += a[k].tr_mul(&v) - self.k[k].tr_mul(&w);
            self.pvl[k] = -self.kv[k].tr_mul(&w);
        }
        self.dx[0] = SVector::zeros();
        for k in 0..n {
            let mut du = -(self.k[k] * self.dx[k] + self.kff[k]);
            if k > 0 {
                du -= self.kv[k] * self.du[k - 1];
            }
            self.l[k].tr_solve_lower_triangular_mut(&mut du);
            let dx1 = a[k] * self.dx[k] + b[k] * du + self.f[k];
            self.du[k] = du;
            self.dx[k + 1] = dx1;
            self.pi[k] = self.p[k + 1] * dx1 + self.pvx[k + 1].tr_mul(&du) + self.pv[k + 1];
        }
        self.du[n] = SVector::zeros();
        self.pi[n] = SVector::zeros();
        self.solve_locals();
    }

    /// The locals' steps from the states' and inputs' (and, where coupled,
    /// the previous inputs'): `de = -L^-T (L^-1 g_e + Y [dx; du; dv])`.
    fn solve_locals(&mut self) {
        let n = self.n;
        for k in 0..=n {
            let (o, ne) = self.locals(k);
            if ne == 0 {
                continue;
            }
            let h = &self.hee[self.hee_off[k]..self.hee_off[k + 1]];
            for j in 0..ne {
                self.de[o + j] = self.we[o + j]
                    + self.hex[o + j].dot(&self.dx[k])
                    + self.heu[o + j].dot(&self.du[k]);
                if self.coupled && k > 0 {
                    self.de[o + j] += self.hev[o + j].dot(&self.du[k - 1]);
                }
            }
            for j in (0..ne).rev() {
                let mut v = self.de[o + j];
                for i in (j + 1)..ne {
                    v -= h[j * ne + i] * self.de[o + i];
                }
                self.de[o + j] = v / h[j * ne + j];
            }
            for j in 0..ne {
                self.de[o + j] = -self.de[o + j];
            }
        }
    }
}
