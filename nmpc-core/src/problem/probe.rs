//! Finding out whether a cost or constraints read the previous input, by
//! the derivatives with respect to it at a few points.
//!
//! A function that never reads `u_prev` has a derivative with respect to it
//! that is exactly zero, whatever the point: the dual numbers carry no
//! contribution of a seed that no operation touches. A function that reads
//! it has a derivative that is zero only on a thin set (a move penalty at
//! `u == u_prev`), which points drawn around the operating point miss. A
//! probe whose value or derivative is not finite proves nothing, and counts
//! as reading it.

use nalgebra::SVector;

use crate::ad::fwd::{Fwd64, seed_at};
use crate::problem::cost::Objective;
use crate::{Constraint, Stage};

/// Where the previous input is probed: a stage's index and time and the
/// stage view's values.
pub(crate) struct ProbePoint<const NX: usize, const NU: usize> {
    pub index: usize,
    pub t: f64,
    pub x: SVector<f64, NX>,
    pub u: SVector<f64, NU>,
    pub u_prev: SVector<f64, NU>,
}

/// SplitMix64, for reproducible probe points.
struct Mix(u64);

impl Mix {
    /// A value in `[-1, 1)`.
    fn sym(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// The probe points around the measured state `x` and the input `u` at
/// the stages `1`, `2` and `np` (times `t + j dt`): the point itself with
/// `u_prev = u` and perturbations of each part by a tenth of its size (at
/// least 0.1).
pub(crate) fn points<const NX: usize, const NU: usize>(
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    (t, dt, np): (f64, f64, usize),
) -> Vec<ProbePoint<NX, NU>> {
    let mut rng = Mix(0x5EED);
    let mut near = |v: f64| v + 0.1 * v.abs().max(1.0) * rng.sym();
    let mut stages = vec![1, 2.min(np), np];
    stages.dedup();
    let mut out = Vec::new();
    for &j in &stages {
        let t = t + j as f64 * dt;
        out.push(ProbePoint {
            index: j,
            t,
            x: *x,
            u: *u,
            u_prev: *u,
        });
        for _ in 0..3 {
            out.push(ProbePoint {
                index: j,
                t,
                x: x.map(&mut near),
                u: u.map(&mut near),
                u_prev: u.map(&mut near),
            });
        }
    }
    out
}

/// Whether a value read the seeded previous input (or proves nothing).
fn reads<const NU: usize>(v: &Fwd64<NU>) -> bool {
    !v.re.is_finite() || v.eps.0.iter().any(|d| *d != 0.0)
}

/// The stage view at `p` with `u_prev` seeded.
fn seeded<const NX: usize, const NU: usize>(
    p: &ProbePoint<NX, NU>,
) -> (
    SVector<Fwd64<NU>, NX>,
    SVector<Fwd64<NU>, NU>,
    SVector<Fwd64<NU>, NU>,
) {
    (
        p.x.map(Fwd64::<NU>::from),
        p.u.map(Fwd64::<NU>::from),
        seed_at::<NU, NU>(&p.u_prev, 0),
    )
}

/// Whether the cost (its stage cost, residuals and max terms, `counts` of
/// the latter two) reads the previous input at any of `points`.
pub(crate) fn cost_reads<O: Objective<NX, NU>, const NX: usize, const NU: usize>(
    cost: &O,
    w: &O::Weights,
    (residuals, max_terms): (usize, usize),
    points: &[ProbePoint<NX, NU>],
) -> bool {
    let mut out = vec![Fwd64::<NU>::from(0.0); residuals.max(max_terms)];
    points.iter().any(|p| {
        let (x, u, up) = seeded(p);
        let s = Stage::new(p.index, p.t, &x, &u, &up);
        if reads(&cost.stage(&s, w)) {
            return true;
        }
        cost.residuals(&s, w, &mut out[..residuals]);
        if out[..residuals].iter().any(reads) {
            return true;
        }
        cost.max_terms(&s, w, &mut out[..max_terms]);
        out[..max_terms].iter().any(reads)
    })
}

/// Whether the constraints read the previous input at any of `points`.
pub(crate) fn constraints_read<G: Constraint<NX, NU>, const NX: usize, const NU: usize>(
    constraints: &G,
    points: &[ProbePoint<NX, NU>],
) -> bool {
    let mut out = vec![Fwd64::<NU>::from(0.0); constraints.count()];
    points.iter().any(|p| {
        let (x, u, up) = seeded(p);
        constraints.evaluate(&Stage::new(p.index, p.t, &x, &u, &up), &mut out);
        out.iter().any(reads)
    })
}
