//! The QP solvers an SQP iteration calls: Clarabel's interior point on
//! dense and sparse QPs (the general path), a primal active-set method for
//! small dense QPs, dense linear algebra, and the solver for the
//! stage-structured QPs of optimal control.

mod active_set;
mod clarabel_qp;
pub(crate) mod dense;
pub mod ocp_qp;

pub(crate) use active_set::ActiveSet;
pub use clarabel_qp::QpFailure;
pub(crate) use clarabel_qp::{Assembler, DenseQp, QpSolver, SparseQpSolver};
