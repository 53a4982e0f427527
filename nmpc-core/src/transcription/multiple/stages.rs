//! Multiple shooting's per-stage work over a range of stages: the dynamics'
//! Jacobians, the merit's terms (defects, costs, violations), and the
//! stage-wise second-order cost models with the constraint rows. Each
//! stage's result depends on that stage's point alone, so a range runs the
//! same on any thread; [`fork`] spreads the ranges over the calling thread
//! and a team of helpers.

use std::ops::Range;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{SMatrix, SVector};
use num_dual::Dual2SVec64;

use super::{Layout, Point};
use crate::ad::fwd::{self, Fwd64};
use crate::ad::second_order::{
    CostTerm, Term, seed_second, stage_input_terms, stage_previous_input_terms,
    stage_second_order_x, terminal_second_order, x_second_order,
};
use crate::problem::cost::Objective;
use crate::qp::dense::clip_eigenvalues;
use crate::sqp::{Pricing, Problem};
use crate::team::{Team, lock};
use crate::{Constraint, Formulation, Model, Stage};

/// Outputs that split at a stage into two disjoint ranges.
pub(super) trait Split: Sized + Send {
    /// The first `stages` stages and the rest.
    fn split_at(self, stages: usize) -> (Self, Self);
}

/// Runs `job` over `count` stages from `first`, as `pieces` contiguous
/// ranges of about equal length, each with its own scratch
/// (`scratch.len() >= pieces`), on the calling thread and `team`'s helpers.
/// Returns whether every range's job did.
pub(super) fn fork<O, S, F>(
    team: &Team,
    pieces: usize,
    first: usize,
    count: usize,
    out: O,
    scratch: &mut [S],
    job: &F,
) -> bool
where
    O: Split,
    S: Send,
    F: Fn(Range<usize>, O, &mut S) -> bool + Sync,
{
    let pieces = pieces.clamp(1, count.max(1));
    if pieces == 1 {
        return job(first..first + count, out, &mut scratch[0]);
    }
    let len = |piece: usize| count * (piece + 1) / pieces - count * piece / pieces;
    // Each piece's range, outputs and scratch, taken once by whichever
    // thread claims the piece.
    let mut parts = Vec::with_capacity(pieces);
    let (mut rest, mut rest_scratch) = (out, scratch);
    let mut start = first;
    for piece in 0..pieces {
        let n = len(piece);
        let (this, tail) = rest.split_at(n);
        rest = tail;
        let (sc, tail) = std::mem::take(&mut rest_scratch).split_at_mut(1);
        rest_scratch = tail;
        parts.push(Mutex::new(Some((start..start + n, this, &mut sc[0]))));
        start += n;
    }
    let all = AtomicBool::new(true);
    team.run(pieces, &|piece| {
        let part = lock(&parts[piece]).take();
        if let Some((range, out, sc)) = part
            && !job(range, out, sc)
        {
            all.store(false, Ordering::Relaxed);
        }
    });
    all.load(Ordering::Relaxed)
}

/// The dynamics' Jacobians and predictions of a range of stages `i`
/// (`F(x_i, u_i)`).
pub(super) struct DynamicsOut<'a, const NX: usize, const NU: usize> {
    pub a: &'a mut [SMatrix<f64, NX, NX>],
    pub b: &'a mut [SMatrix<f64, NX, NU>],
    pub next: &'a mut [SVector<f64, NX>],
}

impl<const NX: usize, const NU: usize> Split for DynamicsOut<'_, NX, NU> {
    fn split_at(self, stages: usize) -> (Self, Self) {
        let (a0, a1) = self.a.split_at_mut(stages);
        let (b0, b1) = self.b.split_at_mut(stages);
        let (n0, n1) = self.next.split_at_mut(stages);
        (
            DynamicsOut {
                a: a0,
                b: b0,
                next: n0,
            },
            DynamicsOut {
                a: a1,
                b: b1,
                next: n1,
            },
        )
    }
}

/// Linearises the dynamics at `(xs[i], us[i])` for the stages `range`
/// (`out` holds exactly those). False when a Jacobian is not finite; the
/// stages after it in the range are then left as they were.
pub(super) fn dynamics<const NX: usize, const NU: usize, M: Model<NX, NU>>(
    model: &M,
    xs: &[SVector<f64, NX>],
    us: &[SVector<f64, NU>],
    range: Range<usize>,
    out: DynamicsOut<'_, NX, NU>,
) -> bool {
    for (o, i) in range.enumerate() {
        let lin = model.linearize(&xs[i], &us[i]);
        if !(lin.a.iter().chain(lin.b.iter()).all(|v| v.is_finite())) {
            return false;
        }
        out.a[o] = lin.a;
        out.b[o] = lin.b;
        out.next[o] = lin.next;
    }
    true
}

/// One stage's terms of the merit, summed over the stages in stage order
/// by the caller.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct StageMerit {
    /// The defect's 1-norm.
    pub defect: f64,
    pub stage_cost: f64,
    /// The terminal cost (the last stage only) and the largest max term.
    pub terminal_cost: f64,
    pub max_term: f64,
    /// The constraint rows' hard violation, soft price and largest value.
    pub g_hard: f64,
    pub g_soft: f64,
    pub g_max: f64,
    /// The state bounds' hard violation, soft price and largest violation.
    pub x_hard: f64,
    pub x_soft: f64,
    pub x_max: f64,
}

/// The merit's terms and the defects of a range of stages `j`.
pub(super) struct MeritOut<'a, const NX: usize> {
    pub defect: &'a mut [SVector<f64, NX>],
    pub terms: &'a mut [StageMerit],
}

impl<const NX: usize> Split for MeritOut<'_, NX> {
    fn split_at(self, stages: usize) -> (Self, Self) {
        let (d0, d1) = self.defect.split_at_mut(stages);
        let (t0, t1) = self.terms.split_at_mut(stages);
        (
            MeritOut {
                defect: d0,
                terms: t0,
            },
            MeritOut {
                defect: d1,
                terms: t1,
            },
        )
    }
}

/// What the merit's terms read beside the problem: the layout, the rows'
/// prices, the state bounds' finite sides, and the point (states `xs`,
/// stage inputs `us`, the linearisation's predictions `next`).
pub(super) struct MeritAt<'a, const NX: usize, const NU: usize> {
    pub lay: &'a Layout,
    pub g_price: &'a Pricing,
    pub x_price: &'a Pricing,
    pub state_rows: &'a [(usize, bool)],
    pub xs: &'a [SVector<f64, NX>],
    pub us: &'a [SVector<f64, NU>],
    pub next: &'a [SVector<f64, NX>],
    pub at: Point,
}

/// The merit's terms of the stages `range` (`j`, from 1): the defect
/// `F(x_{j-1}, u_{j-1}) - x_j` (zero at a simulated point, from `next` at
/// the linearised one), the costs and the rows' violations.
pub(super) fn merit<const NX: usize, const NU: usize, M, C, G>(
    p: &Problem<'_, NX, NU, M, C, G>,
    m: &MeritAt<'_, NX, NU>,
    range: Range<usize>,
    out: MeritOut<'_, NX>,
    sc: &mut StageScratch<NX, NU>,
) where
    M: Model<NX, NU>,
    C: Objective<NX, NU>,
    G: Constraint<NX, NU>,
{
    let Problem {
        model,
        cost,
        constraints,
        w,
        state_bounds,
        t0,
        dt,
        last_input,
        ..
    } = *p;
    let lay = m.lay;
    for (o, j) in range.enumerate() {
        let ui = m.us[j - 1];
        let up = if j >= 2 { m.us[j - 2] } else { *last_input };
        let t = t0 + j as f64 * dt;
        let xj = m.xs[j];
        let stage = Stage::new(j, t, &xj, &ui, &up);
        let d = match m.at {
            Point::Simulated => SVector::zeros(),
            Point::Linearized => m.next[j - 1] - xj,
            Point::Current | Point::Trial => model.predict(&m.xs[j - 1], &ui) - xj,
        };
        out.defect[o] = d;
        let mut terms = StageMerit {
            defect: d.iter().map(|v| v.abs()).sum::<f64>(),
            stage_cost: cost.stage(&stage, w),
            ..StageMerit::default()
        };
        if j == lay.np {
            terms.terminal_cost = cost.terminal(t, &xj, w);
        }
        if lay.nh > 0 {
            cost.max_terms(&stage, w, &mut sc.hf);
            terms.max_term = sc.hf.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        }
        if lay.ng > 0 {
            constraints.evaluate(&stage, &mut sc.gf);
            let gf = &sc.gf;
            (terms.g_hard, terms.g_soft) = m.g_price.stage_violation(|r| gf[r]);
            terms.g_max = gf.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        }
        let side = |&(i, upper): &(usize, bool)| {
            if upper {
                xj[i] - state_bounds.upper()[i]
            } else {
                state_bounds.lower()[i] - xj[i]
            }
        };
        (terms.x_hard, terms.x_soft) = m.x_price.stage_violation(|k| side(&m.state_rows[k]));
        terms.x_max = m
            .state_rows
            .iter()
            .map(side)
            .fold(f64::NEG_INFINITY, f64::max);
        out.terms[o] = terms;
    }
}

/// The scratch one thread's stage linearisation works in.
pub(super) struct StageScratch<const NX: usize, const NU: usize> {
    gx: Vec<Fwd64<NX>>,
    gu: Vec<Fwd64<NU>>,
    gp: Vec<Fwd64<NU>>,
    h2: Vec<Dual2SVec64<NX>>,
    work: Vec<f64>,
    /// The merit's max terms and constraint rows at one stage.
    hf: Vec<f64>,
    gf: Vec<f64>,
}

impl<const NX: usize, const NU: usize> StageScratch<NX, NU> {
    pub fn new(lay: &Layout) -> Self {
        let (ng, nh, kh) = (lay.ng, lay.nh, lay.kh);
        Self {
            gx: vec![Fwd64::from(0.0); ng.max(nh)],
            gu: vec![Fwd64::from(0.0); ng.max(nh)],
            gp: vec![Fwd64::from(0.0); ng.max(nh)],
            h2: vec![Dual2SVec64::from(0.0); nh],
            work: vec![0.0; 2 * kh * kh + kh],
            hf: vec![0.0; nh],
            gf: vec![0.0; ng],
        }
    }
}

/// The stage linearisation's results for a range of stages `j` (the
/// stage-indexed arrays start at the range's first stage).
pub(super) struct StagesOut<'a, const NX: usize, const NU: usize> {
    /// Per stage, the `Layout::kh`-square Hessian in `(x_j, u_{j-1}[, u_{j-2}])`.
    pub hess: &'a mut [f64],
    pub grad_x: &'a mut [SVector<f64, NX>],
    /// The input terms' gradient in `u_{j-1}`, and the previous-input
    /// terms' in `u_{j-2}` (zero where there are none).
    pub grad_own: &'a mut [SVector<f64, NU>],
    pub grad_prev: &'a mut [SVector<f64, NU>],
    /// Per stage `ng` constraint rows and `nh` max terms.
    pub g: RowsOut<'a, NX, NU>,
    pub h: RowsOut<'a, NX, NU>,
    /// `Layout::kh^2`, `ng` and `nh`.
    pub sizes: (usize, usize, usize),
}

/// Rows' values and Jacobians in `x_j`, `u_{j-1}` and `u_{j-2}`, row after
/// row.
pub(super) struct RowsOut<'a, const NX: usize, const NU: usize> {
    pub val: &'a mut [f64],
    pub jx: &'a mut [SVector<f64, NX>],
    pub ju: &'a mut [SVector<f64, NU>],
    pub jp: &'a mut [SVector<f64, NU>],
}

impl<'a, const NX: usize, const NU: usize> RowsOut<'a, NX, NU> {
    /// The first `rows` rows and the rest.
    fn split_at(self, rows: usize) -> (Self, Self) {
        let (v0, v1) = self.val.split_at_mut(rows);
        let (x0, x1) = self.jx.split_at_mut(rows);
        let (u0, u1) = self.ju.split_at_mut(rows);
        let (p0, p1) = self.jp.split_at_mut(rows);
        (
            RowsOut {
                val: v0,
                jx: x0,
                ju: u0,
                jp: p0,
            },
            RowsOut {
                val: v1,
                jx: x1,
                ju: u1,
                jp: p1,
            },
        )
    }

    /// Row `i` from its evaluations seeded over `x` and over `u` (and over
    /// `u_prev`, when it is a variable).
    fn put(&mut self, i: usize, dx: &Fwd64<NX>, du: &Fwd64<NU>, dp: Option<&Fwd64<NU>>) {
        self.val[i] = dx.re;
        self.jx[i] = dx.eps.0;
        self.ju[i] = du.eps.0;
        self.jp[i] = dp.map_or_else(SVector::zeros, |d| d.eps.0);
    }
}

impl<const NX: usize, const NU: usize> Split for StagesOut<'_, NX, NU> {
    fn split_at(self, n: usize) -> (Self, Self) {
        let (kk, ng, nh) = self.sizes;
        let (hess0, hess1) = self.hess.split_at_mut(n * kk);
        let (gx0, gx1) = self.grad_x.split_at_mut(n);
        let (go0, go1) = self.grad_own.split_at_mut(n);
        let (gp0, gp1) = self.grad_prev.split_at_mut(n);
        let (g0, g1) = self.g.split_at(n * ng);
        let (h0, h1) = self.h.split_at(n * nh);
        (
            StagesOut {
                hess: hess0,
                grad_x: gx0,
                grad_own: go0,
                grad_prev: gp0,
                g: g0,
                h: h0,
                sizes: self.sizes,
            },
            StagesOut {
                hess: hess1,
                grad_x: gx1,
                grad_own: go1,
                grad_prev: gp1,
                g: g1,
                h: h1,
                sizes: self.sizes,
            },
        )
    }
}

/// The second-order cost models (made positive semi-definite per stage) and
/// the constraint rows of the stages `range` (`j`, from 1), at the states
/// `xs[j]` and the stage inputs `us[j - 1]`.
pub(super) fn stages<const NX: usize, const NU: usize, M, C, G>(
    p: &Problem<'_, NX, NU, M, C, G>,
    lay: &Layout,
    xs: &[SVector<f64, NX>],
    us: &[SVector<f64, NU>],
    range: Range<usize>,
    mut out: StagesOut<'_, NX, NU>,
    sc: &mut StageScratch<NX, NU>,
) where
    M: Model<NX, NU>,
    C: Objective<NX, NU>,
    G: Constraint<NX, NU>,
{
    let Problem {
        cost,
        constraints,
        w,
        t0,
        dt,
        last_input,
        ..
    } = *p;
    let k = lay.kh;
    let pr = NX + NU;
    let mirror = p
        .settings
        .convexification
        .mirrors(Formulation::MultipleShooting, p.settings.mode);
    for (o, j) in range.enumerate() {
        let t = t0 + j as f64 * dt;
        let (x, u) = (xs[j], us[j - 1]);
        let up = if j >= 2 { us[j - 2] } else { *last_input };
        // The previous input is a variable from the second stage on.
        let prev_var = j >= 2;
        let (_, mut gx, mut hxx) = stage_second_order_x(cost, j, t, &x, &u, &up, w);
        if j == lay.np {
            let (_, tg, th) = terminal_second_order(cost, t, &x, w);
            gx += tg;
            hxx += th;
        }
        let h = &mut out.hess[o * k * k..(o + 1) * k * k];
        h.fill(0.0);
        for c in 0..NX {
            for r in 0..NX {
                h[c * k + r] = hxx[(r, c)];
            }
        }
        out.grad_prev[o] = SVector::zeros();
        out.grad_own[o] = SVector::zeros();
        if lay.cost_prev
            && prev_var
            && let Some(pt) = stage_previous_input_terms(cost, j, t, &x, &u, &up, w)
        {
            out.grad_prev[o] = pt.gp;
            for l in 0..NU {
                for r in 0..NX {
                    h[(pr + l) * k + r] = pt.hxp[(r, l)];
                    h[r * k + pr + l] = pt.hxp[(r, l)];
                }
                for l2 in 0..NU {
                    h[(pr + l2) * k + pr + l] = pt.hpp[(l, l2)];
                    // Hup: rows u, columns p, and its transpose.
                    h[(pr + l2) * k + NX + l] = pt.hup[(l, l2)];
                    h[(NX + l) * k + pr + l2] = pt.hup[(l, l2)];
                }
            }
        }
        if let Some(ut) = stage_input_terms(cost, j, t, &x, &u, &up, w) {
            out.grad_own[o] = ut.gu;
            for l in 0..NU {
                for r in 0..NX {
                    h[(NX + l) * k + r] = ut.hxu[(r, l)];
                    h[r * k + NX + l] = ut.hxu[(r, l)];
                }
                for l2 in 0..NU {
                    h[(NX + l2) * k + NX + l] = ut.huu[(l, l2)];
                }
            }
        }
        out.grad_x[o] = gx;
        // Constraint rows by first-order duals over x, then over u.
        if lay.ng > 0 {
            let ng = lay.ng;
            let (xd, ud, upd) = (
                fwd::seed_at::<NX, NX>(&x, 0),
                u.map(Fwd64::<NX>::from),
                up.map(Fwd64::<NX>::from),
            );
            constraints.evaluate(&Stage::new(j, t, &xd, &ud, &upd), &mut sc.gx[..ng]);
            let (xf, uf, upf) = (
                x.map(Fwd64::<NU>::from),
                fwd::seed_at::<NU, NU>(&u, 0),
                up.map(Fwd64::<NU>::from),
            );
            constraints.evaluate(&Stage::new(j, t, &xf, &uf, &upf), &mut sc.gu[..ng]);
            let g_prev = lay.g_prev && prev_var;
            if g_prev {
                let (uc, ups) = (u.map(Fwd64::<NU>::from), fwd::seed_at::<NU, NU>(&up, 0));
                constraints.evaluate(&Stage::new(j, t, &xf, &uc, &ups), &mut sc.gp[..ng]);
            }
            for r in 0..ng {
                let dp = g_prev.then_some(&sc.gp[r]);
                out.g.put(o * ng + r, &sc.gx[r], &sc.gu[r], dp);
            }
        }
        if lay.nh > 0 {
            let nh = lay.nh;
            let (xd, ud, upd) = (
                fwd::seed_at::<NX, NX>(&x, 0),
                u.map(Fwd64::<NX>::from),
                up.map(Fwd64::<NX>::from),
            );
            cost.max_terms(&Stage::new(j, t, &xd, &ud, &upd), w, &mut sc.gx[..nh]);
            let (xf, uf, upf) = (
                x.map(Fwd64::<NU>::from),
                fwd::seed_at::<NU, NU>(&u, 0),
                up.map(Fwd64::<NU>::from),
            );
            cost.max_terms(&Stage::new(j, t, &xf, &uf, &upf), w, &mut sc.gu[..nh]);
            let h_prev = lay.cost_prev && prev_var;
            if h_prev {
                let (uc, ups) = (u.map(Fwd64::<NU>::from), fwd::seed_at::<NU, NU>(&up, 0));
                cost.max_terms(&Stage::new(j, t, &xf, &uc, &ups), w, &mut sc.gp[..nh]);
            }
            let mut top = 0;
            for r in 0..nh {
                if sc.gx[r].re > sc.gx[top].re {
                    top = r;
                }
                let dp = h_prev.then_some(&sc.gp[r]);
                out.h.put(o * nh + r, &sc.gx[r], &sc.gu[r], dp);
            }
            // The state curvature of the largest term: over the states it
            // reads when the cost computes it alone, else over all.
            let term = CostTerm {
                cost,
                j,
                t,
                w,
                term: Term::Max(top),
            };
            let ht = match x_second_order(&term, &x, &u, &up) {
                Some((_, _, ht)) => ht,
                None => {
                    let x2 = seed_second(&x);
                    let u2 = u.map(Dual2SVec64::<NX>::from_re);
                    let up2 = up.map(Dual2SVec64::<NX>::from_re);
                    cost.max_terms(&Stage::new(j, t, &x2, &u2, &up2), w, &mut sc.h2);
                    sc.h2[top].v2.0.unwrap_or_else(SMatrix::zeros)
                }
            };
            for c in 0..NX {
                for r in 0..NX {
                    h[c * k + r] += ht[(r, c)];
                }
            }
        }
        // Positive semi-definite per stage (the floor comes on the diagonal).
        clip_eigenvalues(h, k, 0.0, mirror, &mut sc.work);
    }
}
