//! The number type that models, costs and constraints are written over.

use num_dual::DualNum;

/// A real number or a dual number over `f64`.
///
/// Every function the solver differentiates is written once, generic over
/// `D: Number`, and is called with `f64` for simulation and with dual numbers
/// for exact derivatives: num-dual's, and on the hot paths the solver's own
/// first-order type, which keeps its derivatives in a plain vector and
/// implements the same `DualNum` trait (so a function must not assume a
/// particular dual type). `Number` is implemented for every
/// `D: DualNum<Primitive = f64> + Copy`, so the two bounds are interchangeable.
///
/// # Constants: `D` on the left
///
/// Arithmetic with an `f64` works with the `D` on the left: `x * 2.0`,
/// `x + 1.0`, `x / t`. With the `f64` on the left, `C0 - x` and `E / t` do
/// not compile: Rust's orphan rules forbid `impl Sub<D> for f64` for a
/// generic `D`. Write the constant as a `D` first, or turn the operation
/// around:
///
/// | wanted    | write                                  |
/// |-----------|----------------------------------------|
/// | `c - x`   | `D::from(c) - x` (or `-x + c`)         |
/// | `c / x`   | `x.recip() * c` (or `D::from(c) / x`)  |
/// | `c * x`   | `x * c`                                |
/// | `c + x`   | `x + c`                                |
/// | `c.powf(x)` | `(x * c.ln()).exp()`                 |
///
/// ```
/// use nmpc_core::Number;
///
/// /// An Arrhenius rate `k0 exp(-E / T)` and a deficit `c_in - c`.
/// fn rate<D: Number>(temperature: D, c: D) -> D {
///     let (k0, e, c_in) = (1.287e12, 9758.3, 5.1);
///     (temperature.recip() * -e).exp() * k0 * (D::from(c_in) - c)
/// }
///
/// let at = rate(400.0f64, 1.0);
/// assert!((at - 1.287e12 * (-9758.3f64 / 400.0).exp() * 4.1).abs() < 1e-9 * at);
/// // The same function on a dual number gives the derivative in T.
/// use nmpc_core::num_dual::{Dual64, DualNum};
/// let d = rate(Dual64::from(400.0).derivative(), Dual64::from(1.0));
/// assert!((d.eps - at * 9758.3 / (400.0 * 400.0)).abs() < 1e-9 * d.eps.abs());
/// ```
pub trait Number: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Number for T {}

/// The sine and cosine of `x`, with the real part's pair from the `libm`
/// crate's `sincos` (FreeBSD's msun, in Rust: within one unit in the last
/// place, and the same bits on every platform).
///
/// It is `x.sin_cos()` for any [`Number`], made for the inner loops of
/// models: on x86-64 Linux, glibc's `sincos` behind `f64::sin_cos` takes
/// about 1.7 times as long, and a robot's dynamics call it for every joint
/// angle at every integrator stage. Plain numbers and first-order dual
/// numbers (the solver's own, num-dual's `Dual64` and `DualSVec64`) take
/// the derivative from the same pair, `sin(a + d) = sin a + d cos a`, which
/// is exact to first order; higher-order dual numbers use their own
/// `sin_cos`.
///
/// ```
/// use nmpc_core::num_dual::{Dual64, DualNum};
/// use nmpc_core::sin_cos;
///
/// let (s, c) = sin_cos(0.5f64);
/// assert!((s - 0.5f64.sin()).abs() <= f64::EPSILON * s.abs());
/// assert!((c - 0.5f64.cos()).abs() <= f64::EPSILON * c.abs());
/// let (s, c) = sin_cos(Dual64::from(0.5).derivative());
/// assert!((s.eps - 0.5f64.cos()).abs() <= f64::EPSILON);
/// assert!((c.eps + 0.5f64.sin()).abs() <= f64::EPSILON);
/// ```
#[inline]
pub fn sin_cos<D: Number>(x: D) -> (D, D) {
    match D::NDERIV {
        0 | 1 => {
            let a = x.re();
            let (s, c) = libm::sincos(a);
            if D::NDERIV == 0 {
                (D::from(s), D::from(c))
            } else {
                // `d` has a zero real part, so `d * d` vanishes.
                let d = x - a;
                (d * c + s, d * -s + c)
            }
        }
        _ => x.sin_cos(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ad::fwd::seed_at;
    use nalgebra::SVector;
    use num_dual::{Dual2SVec64, Dual64, DualSVec64, HyperDual64};

    /// Angles across several periods, near the reduction's boundaries
    /// (multiples of pi/4), tiny, huge and signed zeros.
    fn angles() -> Vec<f64> {
        let mut xs: Vec<f64> = (-4000..=4000).map(|i| i as f64 * 2.5e-3).collect();
        for k in -16..=16 {
            let b = k as f64 * std::f64::consts::FRAC_PI_4;
            xs.extend([b, b + 1e-12, b - 1e-12, f64::from_bits(b.to_bits() + 1)]);
        }
        xs.extend([0.0, -0.0, 1e-300, -1e-20, 1e5, -3.7e8, 1e22, 1.5e300]);
        xs
    }

    #[test]
    fn plain_numbers_agree_with_the_standard_library_to_an_ulp() {
        for x in angles() {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            // One unit in the last place of the larger of the two results
            // bounds both libraries' errors added up.
            let ulp = |v: f64| 2.0 * f64::EPSILON * v.abs().max(f64::MIN_POSITIVE);
            assert!(
                (s - s0).abs() <= ulp(s0),
                "sin({x:e}): {s:e} against {s0:e}"
            );
            assert!(
                (c - c0).abs() <= ulp(c0),
                "cos({x:e}): {c:e} against {c0:e}"
            );
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "sin_cos({x}) = ({s}, {c})");
        }
    }

    #[test]
    fn first_order_derivatives_are_the_cosine_and_minus_the_sine() {
        for x in angles().into_iter().filter(|x| x.abs() < 1e3) {
            let (s, c) = sin_cos(Dual64::from(x).derivative());
            let (s0, c0) = x.sin_cos();
            let tol = 4.0 * f64::EPSILON;
            assert!(
                (s.eps - c0).abs() <= tol && (c.eps + s0).abs() <= tol,
                "at {x}"
            );
            // A vector of directions, scaled: the chain rule through `d`.
            let v = seed_at::<1, 2>(&SVector::from([x]), 0)[0] * 3.0 - 2.0 * x;
            let (s0, c0) = v.re.sin_cos();
            let (s, c) = sin_cos(v);
            assert!((s.eps.0[0] - 3.0 * c0).abs() <= 3.0 * tol);
            assert!((c.eps.0[0] + 3.0 * s0).abs() <= 3.0 * tol);
            assert_eq!((s.eps.0[1], c.eps.0[1]), (0.0, 0.0));
            assert_eq!(sin_cos(v).0.re, sin_cos(v.re).0);
            let d = DualSVec64::<2>::from_re(x).derivative(1) * -2.0;
            let (s, c) = sin_cos(d);
            let (s1, c1) = d.sin_cos();
            let g = |v: DualSVec64<2>| {
                v.eps
                    .unwrap_generic(nalgebra::Const::<2>, nalgebra::Const::<1>)
            };
            let (ds, dc, ds1, dc1) = (g(s), g(c), g(s1), g(c1));
            assert!((ds - ds1).amax() <= 2.0 * tol && (dc - dc1).amax() <= 2.0 * tol);
        }
    }

    #[test]
    fn higher_orders_keep_their_own_sin_cos() {
        let x = Dual2SVec64::<2>::from_re(0.7).derivative(0) + 0.1;
        let (s, c) = sin_cos(x);
        let (s0, c0) = x.sin_cos();
        assert_eq!((s, c), (s0, c0));
        let h = HyperDual64::from_re(-1.3).derivative1().derivative2();
        assert_eq!(sin_cos(h), h.sin_cos());
    }
}
