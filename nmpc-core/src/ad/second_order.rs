//! Second-order models of one stage's cost by dual numbers: value,
//! gradient and Hessian in the state, the input and the previous input, and
//! the cross blocks between them.

use nalgebra::{SMatrix, SVector};
use num_dual::{Derivative, Dual2SVec64, DualSVec64, HyperDualSVec64};

use crate::ad::fwd::Fwd64;
use crate::problem::cost::Objective;
use crate::problem::model::seed_vector;
use crate::{Number, Stage};

/// The input-dependent part of a stage's second-order model.
pub(crate) struct InputTerms<const NX: usize, const NU: usize> {
    pub gu: SVector<f64, NU>,
    pub huu: SMatrix<f64, NU, NU>,
    pub hxu: SMatrix<f64, NX, NU>,
}

/// A scalar function of a stage's point `(x, u, u_prev)`, on any number
/// type: what the x-Hessians below differentiate. `None` when the function
/// is not available (a cost without a single max term).
pub(crate) trait StageScalar<const NX: usize, const NU: usize> {
    fn eval<D: Number>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        up: &SVector<D, NU>,
    ) -> Option<D>;
}

/// Which of a stage's cost scalars a [`CostTerm`] evaluates.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Term {
    /// The stage cost.
    Stage,
    /// The terminal cost (in `x` alone).
    Terminal,
    /// Max term `index` ([`Objective::max_term`]).
    Max(usize),
}

/// One cost scalar of stage `j` at time `t`.
pub(crate) struct CostTerm<'a, C: Objective<NX, NU>, const NX: usize, const NU: usize> {
    pub cost: &'a C,
    pub j: usize,
    pub t: f64,
    pub w: &'a C::Weights,
    pub term: Term,
}

impl<C: Objective<NX, NU>, const NX: usize, const NU: usize> StageScalar<NX, NU>
    for CostTerm<'_, C, NX, NU>
{
    fn eval<D: Number>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        up: &SVector<D, NU>,
    ) -> Option<D> {
        let stage = Stage::new(self.j, self.t, x, u, up);
        match self.term {
            Term::Stage => Some(self.cost.stage(&stage, self.w)),
            Term::Terminal => Some(self.cost.terminal(self.t, x, self.w)),
            Term::Max(index) => self.cost.max_term(&stage, self.w, index),
        }
    }
}

/// The components of `x` that `f` reads at this point (`idx[..count]`, in
/// increasing order): one first-order pass whose seeds are NaN, so that a
/// derivative is NaN exactly where its direction entered the computation
/// (a product with zero or a difference with itself keeps the NaN) and
/// zero where it never did. A component read only along branches the
/// point does not take is not read here, and its row of the Hessian is
/// zero here in any case.
fn read_components<F: StageScalar<NX, NU>, const NX: usize, const NU: usize>(
    f: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    up: &SVector<f64, NU>,
) -> Option<([usize; NX], usize)> {
    let xd = SVector::<Fwd64<NX>, NX>::from_fn(|i, _| {
        let mut v = Fwd64::<NX>::from(x[i]);
        v.eps.0[i] = f64::NAN;
        v
    });
    let v = f.eval(&xd, &u.map(Fwd64::<NX>::from), &up.map(Fwd64::<NX>::from))?;
    let mut idx = [0; NX];
    let mut count = 0;
    for i in 0..NX {
        if v.eps.0[i] != 0.0 {
            idx[count] = i;
            count += 1;
        }
    }
    Some((idx, count))
}

/// Value, gradient and Hessian of `f` in `x` on second-order duals over
/// `K` directions, the components `idx` seeded in the first `idx.len()`.
fn x_second_order_on<F, const K: usize, const NX: usize, const NU: usize>(
    f: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    up: &SVector<f64, NU>,
    idx: &[usize],
) -> Option<(f64, SVector<f64, NX>, SMatrix<f64, NX, NX>)>
where
    F: StageScalar<NX, NU>,
{
    let mut xd = x.map(Dual2SVec64::<K>::from_re);
    for (slot, &i) in idx.iter().enumerate() {
        xd[i] = Dual2SVec64::<K>::from_re(x[i]).derivative(slot);
    }
    let v = f.eval(
        &xd,
        &u.map(Dual2SVec64::<K>::from_re),
        &up.map(Dual2SVec64::<K>::from_re),
    )?;
    let (re, g, h) = dual2_parts(&v);
    let mut grad = SVector::<f64, NX>::zeros();
    let mut hess = SMatrix::<f64, NX, NX>::zeros();
    for (a, &ia) in idx.iter().enumerate() {
        grad[ia] = g[a];
        for (b, &ib) in idx.iter().enumerate() {
            hess[(ia, ib)] = h[(a, b)];
        }
    }
    Some((re, grad, hess))
}

/// Value, gradient and Hessian of `f` in `x`, with second-order duals over
/// only the components `f` reads at this point ([`read_components`]): a
/// stage cost of the arm reads its four joint angles of eight states, and
/// the Hessian's work grows with the square of the directions. Every
/// entry is computed by the same operations as over all `NX` directions
/// (each entry of a dual's gradient and Hessian depends only on the same
/// entries of the operands'), so the result is the same to the last bit.
pub(crate) fn x_second_order<F: StageScalar<NX, NU>, const NX: usize, const NU: usize>(
    f: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    up: &SVector<f64, NU>,
) -> Option<(f64, SVector<f64, NX>, SMatrix<f64, NX, NX>)> {
    if NX <= 4 {
        let all: [usize; NX] = std::array::from_fn(|i| i);
        return x_second_order_on::<F, NX, NX, NU>(f, x, u, up, &all);
    }
    let (idx, count) = read_components(f, x, u, up)?;
    let idx = &idx[..count];
    if count <= 2 {
        x_second_order_on::<F, 2, NX, NU>(f, x, u, up, idx)
    } else if count <= 4 {
        x_second_order_on::<F, 4, NX, NU>(f, x, u, up, idx)
    } else {
        x_second_order_on::<F, NX, NX, NU>(f, x, u, up, idx)
    }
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
    let f = CostTerm {
        cost,
        j,
        t,
        w,
        term: Term::Stage,
    };
    x_second_order(&f, x, u, up).unwrap_or_else(not_evaluated)
}

/// Value, gradient and Hessian of the terminal cost in `x`.
pub(crate) fn terminal_second_order<C: Objective<NX, NU>, const NX: usize, const NU: usize>(
    cost: &C,
    t: f64,
    x: &SVector<f64, NX>,
    w: &C::Weights,
) -> (f64, SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    let f = CostTerm {
        cost,
        j: 0,
        t,
        w,
        term: Term::Terminal,
    };
    let u = SVector::<f64, NU>::zeros();
    x_second_order(&f, x, &u, &u).unwrap_or_else(not_evaluated)
}

/// NaN parts, which the finiteness checks of the linearisation report: for
/// a function that did not evaluate (the stage and terminal costs always
/// do).
fn not_evaluated<const NX: usize>() -> (f64, SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    (
        f64::NAN,
        SVector::repeat(f64::NAN),
        SMatrix::repeat(f64::NAN),
    )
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
pub(crate) fn seed_second<const N: usize>(v: &SVector<f64, N>) -> SVector<Dual2SVec64<N>, N> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A function of the components `reads` of an 8-vector (and of the
    /// input, which the x-Hessian holds constant), with a branch on the
    /// point and a product with zero.
    struct Reads(Vec<usize>);

    impl StageScalar<8, 2> for Reads {
        fn eval<D: Number>(
            &self,
            x: &SVector<D, 8>,
            u: &SVector<D, 2>,
            _up: &SVector<D, 2>,
        ) -> Option<D> {
            let mut v = u[0] * u[1] + 0.5;
            for (n, &i) in self.0.iter().enumerate() {
                let xi = x[i];
                v += if xi.re() > 0.0 {
                    (xi * v).sin() + xi * xi * (n as f64 + 1.0)
                } else {
                    (xi * 0.3).exp() * v
                };
            }
            // Reads component 7 but contributes nothing to the value.
            Some(v + x[7] * 0.0)
        }
    }

    /// The same on second-order duals over all eight components.
    fn full(f: &Reads, x: &SVector<f64, 8>, u: &SVector<f64, 2>) -> Dual2SVec64<8> {
        let ud = u.map(Dual2SVec64::<8>::from_re);
        f.eval(&seed_second(x), &ud, &ud).unwrap()
    }

    #[test]
    fn read_components_finds_what_the_point_reads() {
        let x = SVector::<f64, 8>::from_fn(|i, _| 0.4 - 0.1 * i as f64);
        let u = SVector::<f64, 2>::new(0.7, -1.1);
        let (idx, n) = read_components(&Reads(vec![5, 1]), &x, &u, &u).unwrap();
        assert_eq!(&idx[..n], &[1, 5, 7]);
        let (idx, n) = read_components(&Reads(vec![]), &x, &u, &u).unwrap();
        assert_eq!(&idx[..n], &[7]);
    }

    /// Over the components read alone, in every size class (one to four
    /// components, then all eight), the value, gradient and Hessian equal
    /// num-dual's over all eight directions to the last bit.
    #[test]
    fn reading_fewer_components_changes_no_bit() {
        let u = SVector::<f64, 2>::new(0.7, -1.1);
        for reads in [vec![], vec![2], vec![6, 0], vec![1, 3, 4], (0..7).collect()] {
            for shift in [0.0, 0.35] {
                let x = SVector::<f64, 8>::from_fn(|i, _| 0.4 - 0.1 * i as f64 + shift);
                let f = Reads(reads.clone());
                let (re, g, h) = x_second_order(&f, &x, &u, &u).unwrap();
                let want = full(&f, &x, &u);
                let wg = want.v1.0.map(|g| g.transpose()).unwrap();
                let wh = want.v2.0.unwrap_or_else(SMatrix::zeros);
                assert_eq!(re.to_bits(), want.re.to_bits(), "value, reads {reads:?}");
                for i in 0..8 {
                    assert_eq!(
                        g[i].to_bits(),
                        wg[i].to_bits(),
                        "gradient {i}, reads {reads:?}"
                    );
                    for j in 0..8 {
                        assert_eq!(
                            h[(i, j)].to_bits(),
                            wh[(i, j)].to_bits(),
                            "Hessian ({i}, {j}), reads {reads:?}"
                        );
                    }
                }
            }
        }
    }
}
