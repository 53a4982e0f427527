//! The number type that models, costs and constraints are written over.

use num_dual::DualNum;

/// A real number or a dual number over `f64`.
///
/// Every function the solver differentiates is written once, generic over
/// `D: Number`, and is called with `f64` for simulation and with num-dual's
/// dual numbers for exact derivatives. `Number` is implemented for every
/// `D: DualNum<Primitive = f64> + Copy`, so the two bounds are interchangeable.
///
/// Constants enter through `D::from(c)` or by arithmetic with `f64`
/// (`x * 2.0`, `x + 1.0`).
pub trait Number: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Number for T {}
