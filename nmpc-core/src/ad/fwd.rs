//! A first-order forward dual number whose derivative part is a plain
//! vector.
//!
//! num-dual's `DualVec` keeps its derivative as an `Option` (absent for
//! constants), so every operation branches on it and carries the tag; on the
//! solver's hot loops (a model's dynamics over a few seeded directions) that
//! costs most of the time (the measured ratio for the arm's RK4 step is in
//! the workspace's `docs/performance.md`, "Dual numbers").
//! [`Fwd`] stores the vector unconditionally. Its `DualNum` implementation
//! (the elementary functions' derivatives, the operators, the numeric traits)
//! comes from num-dual's own exported macros, the ones its `DualVec` is built
//! with, so both types follow the same formulas; only the product, the
//! quotient and the chain rule, which touch the derivative vector, are
//! written here.
//!
//! Users' models, costs and constraints are generic over [`crate::Number`],
//! which it implements, and need not name it; a hand-written Jacobian
//! (`#[model(jacobian = ...)]`) reaches it as [`crate::dual`].

// The macros' expansions name these items unqualified.
use nalgebra::allocator::Allocator;
use nalgebra::{Const, DefaultAllocator, Dim, OVector, SMatrix, SVector, Scalar, U1};
use num_dual::{
    DualNum, DualNumFloat, DualStruct, chain_rule, first, forward_binop, impl_add_sub_rem,
    impl_assign_ops, impl_comparisons, impl_derivatives, impl_dual, impl_dual_struct,
    impl_first_derivatives, impl_float_const, impl_from_f, impl_from_primitive, impl_inv,
    impl_iterator, impl_neg, impl_num, impl_scalar_op, impl_signed, impl_zero_one, second, third,
    zeroth,
};
use num_traits::{FloatConst, FromPrimitive, Inv, Num, One, Signed, Zero};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// The derivative part: one entry per seeded direction, always present.
#[derive(Clone, Debug, PartialEq)]
pub struct Grad<T: Scalar, D: Dim>(pub OVector<T, D>)
where
    DefaultAllocator: Allocator<D>;

impl<T: Scalar + Copy, const N: usize> Copy for Grad<T, Const<N>> {}

impl<T: DualNum, D: Dim> Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    /// Zeros. The length comes from the type: only static dimensions are
    /// used (a dynamic one would give an empty vector).
    #[inline]
    fn zeros() -> Self {
        let n = D::try_to_usize().unwrap_or(0);
        Self(OVector::from_element_generic(
            D::from_usize(n),
            U1,
            T::zero(),
        ))
    }

    /// `a * ca + b * cb`, element by element.
    #[inline]
    fn lincomb(a: &Self, ca: &T, b: &Self, cb: &T) -> Self {
        let mut out = a.clone();
        for (o, bi) in out.0.iter_mut().zip(b.0.iter()) {
            *o = o.clone() * ca + bi.clone() * cb;
        }
        out
    }
}

impl<T: DualNum, D: Dim> Mul<T> for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Self;
    #[inline]
    fn mul(mut self, f: T) -> Self {
        self *= f;
        self
    }
}

impl<T: DualNum, D: Dim> Mul<&T> for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Self;
    #[inline]
    fn mul(mut self, f: &T) -> Self {
        for e in self.0.iter_mut() {
            *e *= f.clone();
        }
        self
    }
}

impl<T: DualNum, D: Dim> MulAssign<T> for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    #[inline]
    fn mul_assign(&mut self, f: T) {
        for e in self.0.iter_mut() {
            *e *= f.clone();
        }
    }
}

impl<T: DualNum, D: Dim> DivAssign<T> for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    #[inline]
    fn div_assign(&mut self, f: T) {
        for e in self.0.iter_mut() {
            *e /= f.clone();
        }
    }
}

impl<T: DualNum, D: Dim> Add<&Grad<T, D>> for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Self;
    #[inline]
    fn add(mut self, other: &Self) -> Self {
        self += other.clone();
        self
    }
}

impl<T: DualNum, D: Dim> Sub<&Grad<T, D>> for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Self;
    #[inline]
    fn sub(mut self, other: &Self) -> Self {
        self -= other.clone();
        self
    }
}

impl<T: DualNum, D: Dim> AddAssign for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    #[inline]
    fn add_assign(&mut self, other: Self) {
        for (e, o) in self.0.iter_mut().zip(other.0.iter()) {
            *e += o.clone();
        }
    }
}

impl<T: DualNum, D: Dim> SubAssign for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    #[inline]
    fn sub_assign(&mut self, other: Self) {
        for (e, o) in self.0.iter_mut().zip(other.0.iter()) {
            *e -= o.clone();
        }
    }
}

impl<T: DualNum, D: Dim> Neg for Grad<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Self;
    #[inline]
    fn neg(mut self) -> Self {
        for e in self.0.iter_mut() {
            *e = -e.clone();
        }
        self
    }
}

/// A first-order forward dual number: a value and its derivatives along
/// `D` seeded directions.
#[derive(Clone, Debug)]
pub struct Fwd<T: Scalar, D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    /// The value.
    pub re: T,
    /// The derivatives along the seeded directions.
    pub eps: Grad<T, D>,
}

impl<T: Scalar + Copy, const N: usize> Copy for Fwd<T, Const<N>> {}

/// The solver's instance: `f64` over `N` directions.
pub type Fwd64<const N: usize> = Fwd<f64, Const<N>>;

impl<T: DualNum, D: Dim> Fwd<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    /// A value with its derivatives.
    #[inline]
    pub fn new(re: T, eps: Grad<T, D>) -> Self {
        Self { re, eps }
    }

    /// A constant: zero derivatives.
    #[inline]
    pub fn from_re(re: T) -> Self {
        Self::new(re, Grad::zeros())
    }

    /// `f(self)` from `f0 = f(re)` and `f1 = f'(re)`.
    #[inline]
    fn chain_rule(&self, f0: T, f1: T) -> Self {
        Self::new(f0, self.eps.clone() * f1)
    }
}

impl<const N: usize> Fwd64<N> {
    /// The value `re` seeded along direction `index` (derivative 1 there).
    #[inline]
    pub fn seeded(re: f64, index: usize) -> Self {
        let mut v = Self::from_re(re);
        v.eps.0[index] = 1.0;
        v
    }
}

/* product rule */
impl<T: DualNum, D: Dim> Mul<&Fwd<T, D>> for &Fwd<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Fwd<T, D>;
    #[inline]
    fn mul(self, other: &Fwd<T, D>) -> Fwd<T, D> {
        Fwd::new(
            self.re.clone() * other.re.clone(),
            Grad::lincomb(&self.eps, &other.re, &other.eps, &self.re),
        )
    }
}

/* quotient rule */
impl<T: DualNum, D: Dim> Div<&Fwd<T, D>> for &Fwd<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    type Output = Fwd<T, D>;
    #[inline]
    fn div(self, other: &Fwd<T, D>) -> Fwd<T, D> {
        let inv = other.re.recip();
        let q = self.re.clone() * inv.clone();
        // (a' - q b') / b
        Fwd::new(
            q.clone(),
            Grad::lincomb(&self.eps, &inv, &other.eps, &(-q * inv.clone())),
        )
    }
}

impl<T: DualNum, D: Dim> fmt::Display for Fwd<T, D>
where
    DefaultAllocator: Allocator<D>,
{
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}", self.re)?;
        for (i, e) in self.eps.0.iter().enumerate() {
            write!(f, " + {e}ε{i}")?;
        }
        Ok(())
    }
}

impl_first_derivatives!(Fwd, [eps], [D], [D]);
impl_dual!(Fwd, [eps], [D], [D]);

/// A vector over `N` directions whose component `i` is seeded in direction
/// `offset + i` (states and inputs seeded together).
pub fn seed_at<const M: usize, const N: usize>(
    x: &SVector<f64, M>,
    offset: usize,
) -> SVector<Fwd64<N>, M> {
    SVector::from_fn(|i, _| Fwd64::<N>::seeded(x[i], offset + i))
}

/// The derivative of each component of `f` (rows) in each of the `N` seeded
/// directions (columns).
pub fn jacobian<const M: usize, const N: usize>(f: &SVector<Fwd64<N>, M>) -> SMatrix<f64, M, N> {
    SMatrix::from_fn(|i, j| f[i].eps.0[j])
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::DualSVec64;

    /// The functions a model may call, on two inputs; domains chosen so that
    /// each is defined at the test points (`0 < x < 1 < y`).
    fn functions<D: DualNum<Primitive = f64> + Copy>(x: D, y: D) -> Vec<D> {
        let (s, c) = x.sin_cos();
        vec![
            x + y,
            x - y,
            x * y,
            x / y,
            -x,
            x * 2.5 + 1.0,
            x / 3.0 - 2.0,
            x.recip(),
            x.powi(3),
            y.powf(2.5),
            x.powd(y),
            x.sqrt(),
            y.cbrt(),
            x.exp(),
            x.exp2(),
            x.exp_m1(),
            y.ln(),
            y.log(3.0),
            y.log2(),
            y.log10(),
            x.ln_1p(),
            x.sin(),
            x.cos(),
            x.tan(),
            s * c,
            x.asin(),
            x.acos(),
            x.atan(),
            x.atan2(y),
            x.sinh(),
            x.cosh(),
            x.tanh(),
            x.asinh(),
            y.acosh(),
            x.atanh(),
            x.sph_j0(),
            x.sph_j1(),
            x.sph_j2(),
            (-x).abs(),
            x.mul_add(y, x),
            [x, y, x * y].into_iter().sum(),
            [x, y, x * y].into_iter().product(),
        ]
    }

    /// Every function against num-dual's `DualVec` (an independent
    /// implementation of the same rules) and against central differences.
    #[test]
    fn elementary_functions_match_num_dual_and_finite_differences() {
        for (x0, y0) in [(0.3, 1.7), (0.8, 2.9)] {
            let fast = functions(Fwd64::<2>::seeded(x0, 0), Fwd64::<2>::seeded(y0, 1));
            let reference = functions(
                DualSVec64::<2>::from(x0).derivative(0),
                DualSVec64::<2>::from(y0).derivative(1),
            );
            let h = 1e-6;
            let dx_plus = functions(x0 + h, y0);
            let dx_minus = functions(x0 - h, y0);
            let dy_plus = functions(x0, y0 + h);
            let dy_minus = functions(x0, y0 - h);
            for (k, (f, r)) in fast.iter().zip(&reference).enumerate() {
                let e = r.eps.unwrap_generic(Const::<2>, U1);
                assert_eq!(f.re, r.re, "value of function {k}");
                for d in 0..2 {
                    let tol = 1e-14 * (1.0 + e[d].abs());
                    assert!(
                        (f.eps.0[d] - e[d]).abs() <= tol,
                        "function {k}, direction {d}: {} against num-dual {}",
                        f.eps.0[d],
                        e[d]
                    );
                }
                let fd = [
                    (dx_plus[k] - dx_minus[k]) / (2.0 * h),
                    (dy_plus[k] - dy_minus[k]) / (2.0 * h),
                ];
                for (d, fd) in fd.into_iter().enumerate() {
                    assert!(
                        (f.eps.0[d] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                        "function {k}, direction {d}: {} against differences {fd}",
                        f.eps.0[d],
                    );
                }
            }
        }
    }

    #[test]
    fn constants_have_zero_derivatives_and_compare_by_value() {
        let c = Fwd64::<3>::from(2.0);
        assert_eq!(c.eps.0, nalgebra::SVector::<f64, 3>::zeros());
        let x = Fwd64::<3>::seeded(1.5, 2);
        assert!(x < c && x < 2.0 && c == 2.0);
        let y = x * c;
        assert_eq!(y.eps.0, nalgebra::SVector::<f64, 3>::new(0.0, 0.0, 2.0));
    }
}
