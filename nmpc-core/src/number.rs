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
/// Constants enter through `D::from(c)` or by arithmetic with `f64`
/// (`x * 2.0`, `x + 1.0`).
pub trait Number: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Number for T {}
