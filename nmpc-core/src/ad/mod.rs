//! Automatic differentiation: the number type models are generic over,
//! first-order forward duals, and second-order models of a stage's cost.

pub(crate) mod fwd;
pub(crate) mod number;
pub(crate) mod second_order;
