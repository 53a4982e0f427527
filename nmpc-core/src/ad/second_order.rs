//! Second-order models of one stage's cost by dual numbers: value,
//! gradient and Hessian in the state, the input and the previous input, and
//! the cross blocks between them.

use nalgebra::{SMatrix, SVector};
use num_dual::{Derivative, Dual2SVec64, DualSVec64, HyperDualSVec64};

use crate::Stage;
use crate::ad::fwd::Fwd64;
use crate::problem::cost::Objective;
use crate::problem::model::seed_vector;

/// The input-dependent part of a stage's second-order model.
pub(crate) struct InputTerms<const NX: usize, const NU: usize> {
    pub gu: SVector<f64, NU>,
    pub huu: SMatrix<f64, NU, NU>,
    pub hxu: SMatrix<f64, NX, NU>,
}

/// Value, gradient and Hessian of stage `j` in `x` (second-order duals).
pub(crate) fn stage_second_order_x<C: Objective<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    j: usize,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    up: &SVector<f64, NU>,
    w: &C::Weights,
) -> (f64, SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    let xd = SVector::<Dual2SVec64<NX>, NX>::from_fn(|i, _| {
        Dual2SVec64::<NX>::from_re(x[i]).derivative(i)
    });
    let ud = u.map(Dual2SVec64::<NX>::from_re);
    let upd = up.map(Dual2SVec64::<NX>::from_re);
    let v = cost.stage(&Stage::new(j, t, &xd, &ud, &upd), w);
    dual2_parts(&v)
}

/// Value, gradient and Hessian of the terminal cost in `x`.
pub(crate) fn terminal_second_order<C: Objective<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    t: f64,
    x: &SVector<f64, NX>,
    w: &C::Weights,
) -> (f64, SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    let xd = SVector::<Dual2SVec64<NX>, NX>::from_fn(|i, _| {
        Dual2SVec64::<NX>::from_re(x[i]).derivative(i)
    });
    let v = cost.terminal(t, &xd, w);
    dual2_parts(&v)
}

/// Second-order duals with the first-order parts of `x` and no second-order
/// part: a point moving linearly along the seeded directions.
pub(crate) fn to_second_order<const N: usize, const R: usize>(
    x: &SVector<Fwd64<N>, R>,
) -> SVector<Dual2SVec64<N>, R> {
    x.map(|v| {
        Dual2SVec64::<N>::new(
            v.re,
            Derivative::some(v.eps.0.transpose()),
            Derivative::none(),
        )
    })
}

fn dual2_parts<const N: usize>(v: &Dual2SVec64<N>) -> (f64, SVector<f64, N>, SMatrix<f64, N, N>) {
    let g = v.v1.0.map(|g| g.transpose()).unwrap_or_else(SVector::zeros);
    let h = v.v2.0.unwrap_or_else(SMatrix::zeros);
    (v.re, g, h)
}

/// The stage's gradient in `u` and Hessian blocks `Huu`, `Hxu`, or `None`
/// when the stage does not depend on `u` at all (detected structurally: the
/// dual part stays empty).
pub(crate) fn stage_input_terms<C: Objective<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    j: usize,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    up: &SVector<f64, NU>,
    w: &C::Weights,
) -> Option<InputTerms<NX, NU>> {
    let upc = up.map(DualSVec64::<NU>::from);
    let probe = cost.stage(
        &Stage::new(j, t, &x.map(DualSVec64::<NU>::from), &seed_vector(u), &upc),
        w,
    );
    probe.eps.0?;
    let ud = seed_second::<NU>(u);
    let x2 = x.map(Dual2SVec64::<NU>::from_re);
    let up2 = up.map(Dual2SVec64::<NU>::from_re);
    let (_, gu, huu) = dual2_parts(&cost.stage(&Stage::new(j, t, &x2, &ud, &up2), w));
    let xh = seed_hyper_first::<NX, NU, NX>(x);
    let uh = seed_hyper_second::<NX, NU, NU>(u);
    let uph = up.map(HyperDualSVec64::<NX, NU>::from_re);
    let cross = cost.stage(&Stage::new(j, t, &xh, &uh, &uph), w);
    let hxu = cross.eps1eps2.0.unwrap_or_else(SMatrix::zeros);
    Some(InputTerms { gu, huu, hxu })
}

/// The terms of a stage's second-order model that involve its previous
/// input `p = u_{j-2}`: gradient `gp`, Hessian `Hpp` and the cross blocks
/// `Hxp` (rows x) and `Hup` (rows u), or `None` when the stage does not
/// depend on `p` (detected structurally, as for the input).
pub(crate) struct PreviousInputTerms<const NX: usize, const NU: usize> {
    pub gp: SVector<f64, NU>,
    pub hpp: SMatrix<f64, NU, NU>,
    pub hxp: SMatrix<f64, NX, NU>,
    pub hup: SMatrix<f64, NU, NU>,
}

pub(crate) fn stage_previous_input_terms<C: Objective<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    j: usize,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    up: &SVector<f64, NU>,
    w: &C::Weights,
) -> Option<PreviousInputTerms<NX, NU>> {
    let x1 = x.map(DualSVec64::<NU>::from);
    let u1 = u.map(DualSVec64::<NU>::from);
    let probe = cost.stage(&Stage::new(j, t, &x1, &u1, &seed_vector(up)), w);
    probe.eps.0?;
    let x2 = x.map(Dual2SVec64::<NU>::from_re);
    let u2 = u.map(Dual2SVec64::<NU>::from_re);
    let (_, gp, hpp) =
        dual2_parts(&cost.stage(&Stage::new(j, t, &x2, &u2, &seed_second::<NU>(up)), w));
    let xh = seed_hyper_first::<NX, NU, NX>(x);
    let uh = u.map(HyperDualSVec64::<NX, NU>::from_re);
    let uph = seed_hyper_second::<NX, NU, NU>(up);
    let cross = cost.stage(&Stage::new(j, t, &xh, &uh, &uph), w);
    let hxp = cross.eps1eps2.0.unwrap_or_else(SMatrix::zeros);
    let xh = x.map(HyperDualSVec64::<NU, NU>::from_re);
    let uh = seed_hyper_first::<NU, NU, NU>(u);
    let uph = seed_hyper_second::<NU, NU, NU>(up);
    let cross = cost.stage(&Stage::new(j, t, &xh, &uh, &uph), w);
    let hup = cross.eps1eps2.0.unwrap_or_else(SMatrix::zeros);
    Some(PreviousInputTerms { gp, hpp, hxp, hup })
}

/// `v` as second-order duals seeded in its own directions.
fn seed_second<const N: usize>(v: &SVector<f64, N>) -> SVector<Dual2SVec64<N>, N> {
    SVector::from_fn(|i, _| Dual2SVec64::<N>::from_re(v[i]).derivative(i))
}

/// `v` as hyper-duals seeded in the first set of directions.
fn seed_hyper_first<const A: usize, const B: usize, const R: usize>(
    v: &SVector<f64, R>,
) -> SVector<HyperDualSVec64<A, B>, R> {
    SVector::from_fn(|i, _| HyperDualSVec64::<A, B>::from_re(v[i]).derivative1(i))
}

/// `v` as hyper-duals seeded in the second set of directions.
fn seed_hyper_second<const A: usize, const B: usize, const R: usize>(
    v: &SVector<f64, R>,
) -> SVector<HyperDualSVec64<A, B>, R> {
    SVector::from_fn(|i, _| HyperDualSVec64::<A, B>::from_re(v[i]).derivative2(i))
}
