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
