//! Constraints of the arm's control problem: the hard clearance constraint,
//! and the voltage and joint-velocity bounds.

use nalgebra::SVector;
use nmpc_core::{Bounds, Constraint, Number, Stage};

use crate::ArmParams;
use crate::error::{Error, invalid};
use crate::geometry::{Obstacle, pair_clearances};

/// The optional hard clearance constraint `Do >= min_clearance` at every
/// predicted step (robot-arm/docs/model.md#constraints; off in the paper's
/// reproduction).
///
/// One row per link and obstacle, `min_clearance - dist(link, obstacle) <= 0`,
/// so that the minimum's kink never enters the problem: `4 * obstacles` rows,
/// obstacle-major (row `4 k + i` is link `i + 1` against obstacle `k`). The
/// column (link 1) does not move, so its rows are constant in `q`. Moving
/// obstacles are taken where they are at the stage's time.
#[derive(Clone, Debug, PartialEq)]
pub struct ClearanceConstraint {
    params: ArmParams,
    obstacles: Vec<Obstacle>,
    min_clearance: f64,
}

impl ClearanceConstraint {
    /// `Do >= min_clearance` (m) for the arm of `params` among `obstacles`.
    ///
    /// # Errors
    /// [`Error::Invalid`] when `min_clearance` is negative or not finite.
    pub fn new(
        params: ArmParams,
        obstacles: Vec<Obstacle>,
        min_clearance: f64,
    ) -> Result<Self, Error> {
        if !(min_clearance.is_finite() && min_clearance >= 0.0) {
            return Err(invalid(
                "min_clearance",
                min_clearance,
                "must be non-negative and finite",
            ));
        }
        Ok(Self {
            params,
            obstacles,
            min_clearance,
        })
    }

    /// The minimum clearance, m.
    pub fn min_clearance(&self) -> f64 {
        self.min_clearance
    }

    /// Replaces the obstacles by where they are believed to be, between
    /// control steps (as [`crate::ArmCost::set_obstacles`]).
    ///
    /// # Errors
    /// [`Error::Invalid`] naming `obstacles` when the count differs: the
    /// problem's rows are fixed when the controller is built.
    pub fn set_obstacles(&mut self, obstacles: &[Obstacle]) -> Result<(), Error> {
        crate::cost::same_count(self.obstacles.len(), obstacles.len())?;
        self.obstacles.copy_from_slice(obstacles);
        Ok(())
    }
}

impl Constraint<8, 4> for ClearanceConstraint {
    fn count(&self) -> usize {
        4 * self.obstacles.len()
    }

    /// The clearances depend on the joint angles only.
    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 8, 4>, out: &mut [D]) {
        let (t, x) = (s.t, s.x);
        let q = SVector::<D, 4>::from_fn(|i, _| x[i]);
        pair_clearances(&self.params, &q, &self.obstacles, t, out);
        for v in out.iter_mut() {
            *v = -*v + self.min_clearance;
        }
    }
}

/// `-V_limit <= V_i <= V_limit` (the paper's 24 V) on the four motor voltages.
///
/// # Errors
/// [`Error::Core`] when the limit is NaN or negative.
pub fn input_bounds(params: &ArmParams) -> Result<Bounds<4>, Error> {
    Ok(Bounds::symmetric(
        "input",
        SVector::repeat(params.voltage_limit),
    )?)
}

/// The price per rad/s and stage of exceeding the joint-velocity bound
/// ([`state_bounds`]): an exact L1 penalty, far above the bound's
/// multipliers on the paper's scenarios, so that the soft bound holds
/// wherever the hard one can.
pub const VELOCITY_BOUND_PENALTY: f64 = 1.0e4;

/// `-q'_limit <= q'_i <= q'_limit` (the paper's 400 deg/s, in rad/s) on the
/// joint velocities, soft at [`VELOCITY_BOUND_PENALTY`]; the joint angles
/// are unbounded.
///
/// Soft, on its own sides, whatever `Settings::state_bound_softening`
/// says: the bound is the paper's guard against singular configurations, not
/// a limit of the motors (their voltage bound is hard), and the results in
/// the README and `robot-arm/docs` are with this penalty.
///
/// # Errors
/// [`Error::Core`] when the limit is NaN or negative.
pub fn state_bounds(params: &ArmParams) -> Result<Bounds<8>, Error> {
    let limit = SVector::<f64, 8>::from_fn(|i, _| {
        if i < 4 {
            f64::INFINITY
        } else {
            params.velocity_limit
        }
    });
    let mut bounds = Bounds::symmetric("state", limit)?;
    for joint in 4..8 {
        bounds = bounds.soft(joint, VELOCITY_BOUND_PENALTY)?;
    }
    Ok(bounds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn clearance_rows_are_min_clearance_minus_distance() {
        let p = ArmParams::default();
        let ob = Obstacle::fixed(Vector3::new(0.0, 0.0, -0.1), 0.05).unwrap();
        let c = ClearanceConstraint::new(p, vec![ob], 0.02).unwrap();
        assert_eq!(Constraint::<8, 4>::count(&c), 4);
        // q = 0: the arm lies along +x at z = 0; the obstacle sits on the column.
        let x = SVector::<f64, 8>::zeros();
        let mut out = [0.0; 4];
        c.evaluate(
            &Stage::new(1, 0.0, &x, &SVector::zeros(), &SVector::zeros()),
            &mut out,
        );
        let want = [
            0.02 + 0.05,
            0.02 - (0.1 - 0.05),
            0.02 - ((0.5f64).hypot(0.1) - 0.05),
            0.02 - ((0.9f64).hypot(0.1) - 0.05),
        ];
        for (g, w) in out.iter().zip(want) {
            approx::assert_relative_eq!(*g, w, epsilon = 1e-14);
        }
        assert!(ClearanceConstraint::new(ArmParams::default(), vec![], -0.1).is_err());
    }

    #[test]
    fn clearance_rows_derivatives_match_finite_differences() {
        let p = ArmParams::default();
        let obstacles = vec![
            Obstacle::fixed(Vector3::new(0.45, 0.0, 0.1), 0.05).unwrap(),
            Obstacle::moving(
                Vector3::new(0.6, 0.4, 0.4),
                0.05,
                Vector3::new(0.0, -0.01, 0.0),
            )
            .unwrap(),
        ];
        let c = ClearanceConstraint::new(p, obstacles, 0.01).unwrap();
        let mut seed = 59;
        for _ in 0..10 {
            let q = crate::test_util::random_q(&mut seed);
            let x = SVector::<f64, 8>::from_fn(|i, _| if i < 4 { q[i] } else { 0.3 });
            let g = |x: &SVector<f64, 8>| {
                let mut out = [0.0; 8];
                c.evaluate(
                    &Stage::new(3, 7.0, x, &SVector::zeros(), &SVector::zeros()),
                    &mut out,
                );
                SVector::<f64, 8>::from(out)
            };
            let xd = nmpc_core::seed_vector(&x);
            let mut out = [num_dual::DualSVec64::<8>::from(0.0); 8];
            c.evaluate(
                &Stage::new(3, 7.0, &xd, &SVector::zeros(), &SVector::zeros()),
                &mut out,
            );
            let jac = nmpc_core::jacobian_rows(&SVector::<_, 8>::from(out));
            let fd = crate::test_util::central_jacobian(g, &x, 1e-6);
            approx::assert_relative_eq!(jac, fd, epsilon = 1e-7);
        }
    }

    #[test]
    fn bounds_from_the_parameters() {
        let p = ArmParams::default();
        let u = input_bounds(&p).unwrap();
        assert_eq!(u.upper()[2], 24.0);
        assert_eq!(u.lower()[0], -24.0);
        let x = state_bounds(&p).unwrap();
        assert_eq!(x.upper()[0], f64::INFINITY);
        approx::assert_relative_eq!(x.upper()[5], 400f64.to_radians());
        approx::assert_relative_eq!(x.lower()[7], -400f64.to_radians());
        let soft = Some(nmpc_core::Softening::Soft {
            penalty: VELOCITY_BOUND_PENALTY,
        });
        for joint in 4..8 {
            assert_eq!(
                (x.lower_softening(joint), x.upper_softening(joint)),
                (soft, soft)
            );
        }
    }
}
