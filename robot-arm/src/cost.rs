//! The paper's normalised cost (robot-arm/docs/model.md#cost).

use nalgebra::SVector;
use nmpc_core::{Cost, MaxTerms, Number, Stage};

use crate::ArmParams;
use crate::error::{Error, invalid};
use crate::geometry::{Obstacle, min_clearance, pair_clearance, pair_clearances};
use crate::kinematics::end_effector;
use crate::path::Path;

/// The weights of the arm's cost, chosen once per control step by a
/// [`nmpc_core::WeightScheduler`]: `Q` on tracking, `R` on obstacle avoidance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostWeights {
    /// `Q`, the tracking weight (the paper's 10).
    pub q: f64,
    /// `R`, the obstacle weight (the paper's 0.8 or 1.3); exactly 0 means "no
    /// obstacle term": it is not evaluated at all.
    pub r: f64,
}

impl Default for CostWeights {
    /// `Q = 10`, `R = 0.8`: the paper's fixed weights with obstacles near the path.
    fn default() -> Self {
        Self { q: 10.0, r: 0.8 }
    }
}

/// The ranges that normalise the two distances in the cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistanceRanges {
    /// `[Dp_min, Dp_max]`, the tracking distance's range, m (the paper's [0, 2.4]).
    pub path: [f64; 2],
    /// `[Do_min, Do_max]`, the clearance's range, m (the paper's [0, 1.2]).
    pub obstacle: [f64; 2],
}

impl Default for DistanceRanges {
    fn default() -> Self {
        Self {
            path: [0.0, 2.4],
            obstacle: [0.0, 1.2],
        }
    }
}

impl DistanceRanges {
    /// Checks that each range is finite with `min < max`.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the range.
    pub fn validate(&self) -> Result<(), Error> {
        for (name, [lo, hi]) in [
            ("path_distance_range", self.path),
            ("obstacle_distance_range", self.obstacle),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(
                    name,
                    format!("[{lo}, {hi}]"),
                    "must be finite with min < max",
                ));
            }
        }
        Ok(())
    }
}

/// The paper's stage cost
///
/// ```text
/// l_j = Q (e^{Dp} - e^{Dp_min}) / (e^{Dp_max} - e^{Dp_min}) + R (e^{-Do} - e^{-Do_max}) / (e^{-Do_min} - e^{-Do_max})
/// ```
///
/// with `Dp` the distance from the predicted end-effector to the path's
/// reference point at the stage's time `t_j`, and `Do` the arm's clearance
/// from the obstacles at `t_j` (moving obstacles where they will be then).
/// Distances outside their ranges are not clamped (the terms extrapolate
/// smoothly). No terminal cost.
///
/// `Dp` is smoothed near zero as `sqrt(|e|^2 + delta^2) - delta`
/// ([`ArmCost::with_tracking_smoothing`], default `delta = 1 mm`): the exact
/// distance has a cone-shaped kink at zero where its Hessian is infinite;
/// the smoothed one differs from it by less than `delta` and has the same
/// minimiser. `delta = 0` gives the paper's exact distance.
///
/// The clearance is the minimum over links and obstacles, which has a kink
/// where the closest pair changes. Since the obstacle term is decreasing in
/// the distance, `R phi(min_i d_i) = max_i R phi(d_i)`: by default
/// ([`ObstacleTerm::Epigraph`]) the cost hands the solver one smooth term per
/// link-obstacle pair as its max part ([`nmpc_core::MaxTerms`]), which the SQP
/// lifts into an epigraph variable, so the kink never enters a gradient. The
/// objective is the same function either way.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmCost {
    params: ArmParams,
    path: Path,
    obstacles: Vec<Obstacle>,
    ranges: DistanceRanges,
    /// The ranges' exponentials, which every evaluation needs.
    normalization: Normalization,
    tracking_smoothing: f64,
    obstacle_term: ObstacleTerm,
}

/// The constants of the two terms' normalisation: `e^{Dp_min}`,
/// `e^{Dp_max} - e^{Dp_min}`, `e^{-Do_max}` and `e^{-Do_min} - e^{-Do_max}`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Normalization {
    path_low: f64,
    path_span: f64,
    obstacle_low: f64,
    obstacle_span: f64,
}

impl Normalization {
    fn of(ranges: &DistanceRanges) -> Self {
        let [p_lo, p_hi] = ranges.path;
        let [o_lo, o_hi] = ranges.obstacle;
        Self {
            path_low: p_lo.exp(),
            path_span: p_hi.exp() - p_lo.exp(),
            obstacle_low: (-o_hi).exp(),
            obstacle_span: (-o_lo).exp() - (-o_hi).exp(),
        }
    }
}

/// How the obstacle term reaches the solver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ObstacleTerm {
    /// One term per link-obstacle pair, in the cost's max part (epigraph).
    #[default]
    Epigraph,
    /// The minimum distance inside the smooth stage cost (kinks included).
    Min,
}

impl ArmCost {
    /// The cost of tracking `path` among `obstacles` with the arm of `params`
    /// (only its link lengths are used), with the paper's distance ranges.
    pub fn new(params: ArmParams, path: Path, obstacles: Vec<Obstacle>) -> Self {
        Self {
            params,
            path,
            obstacles,
            ranges: DistanceRanges::default(),
            normalization: Normalization::of(&DistanceRanges::default()),
            tracking_smoothing: 1e-3,
            obstacle_term: ObstacleTerm::default(),
        }
    }

    /// Another formulation of the obstacle term (the objective is the same).
    pub fn with_obstacle_term(mut self, term: ObstacleTerm) -> Self {
        self.obstacle_term = term;
        self
    }

    /// `R` times the normalised obstacle penalty of a clearance `d`.
    fn obstacle_penalty<D: Number>(&self, d: D, r: f64) -> D {
        let n = &self.normalization;
        ((-d).exp() - n.obstacle_low) * (r / n.obstacle_span)
    }

    /// Other normalisation ranges.
    ///
    /// # Errors
    /// As [`DistanceRanges::validate`].
    pub fn with_ranges(mut self, ranges: DistanceRanges) -> Result<Self, Error> {
        ranges.validate()?;
        self.ranges = ranges;
        self.normalization = Normalization::of(&ranges);
        Ok(self)
    }

    /// Another smoothing length `delta` of the tracking distance, m (0 for the
    /// exact distance).
    ///
    /// # Errors
    /// [`Error::Invalid`] for a negative or non-finite length.
    pub fn with_tracking_smoothing(mut self, delta: f64) -> Result<Self, Error> {
        if !(delta.is_finite() && delta >= 0.0) {
            return Err(invalid(
                "tracking_smoothing",
                delta,
                "must be non-negative and finite",
            ));
        }
        self.tracking_smoothing = delta;
        Ok(self)
    }

    /// The path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Replaces the obstacles by where they are believed to be (measured
    /// ones, [`crate::ObstacleSensor`]), between control steps.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming `obstacles` when the count differs from the
    /// cost's: the problem's max terms are fixed when the controller is
    /// built.
    pub fn set_obstacles(&mut self, obstacles: &[Obstacle]) -> Result<(), Error> {
        same_count(self.obstacles.len(), obstacles.len())?;
        self.obstacles.copy_from_slice(obstacles);
        Ok(())
    }

    /// The normalisation ranges.
    pub fn ranges(&self) -> &DistanceRanges {
        &self.ranges
    }

    /// The tracking distance `Dp` (smoothed as the cost uses it) of the
    /// end-effector at joint angles `q` from the reference at time `t`, m.
    pub fn tracking_distance<D: Number>(&self, t: f64, q: &SVector<D, 4>) -> D {
        let p = end_effector(&self.params, q);
        let r = self.path.reference(t);
        let e = p - r.map(D::from);
        let e2 = e.dot(&e);
        let delta = self.tracking_smoothing;
        if delta > 0.0 {
            (e2 + delta * delta).sqrt() - delta
        } else if e2.re() > 0.0 {
            e2.sqrt()
        } else {
            // The exact distance at zero: value 0, derivative taken as 0
            // (a subgradient) instead of 0/0.
            D::from(0.0)
        }
    }

    /// The two normalised terms at time `t` and joint angles `q`, without
    /// weights: `(tracking, obstacle)`; the obstacle term is `None` without
    /// obstacles.
    pub fn terms<D: Number>(&self, t: f64, q: &SVector<D, 4>) -> (D, Option<D>) {
        let n = &self.normalization;
        let dp = self.tracking_distance(t, q);
        let tracking = (dp.exp() - n.path_low) / n.path_span;
        let obstacle = min_clearance(&self.params, q, &self.obstacles, t)
            .map(|c| ((-c.distance).exp() - n.obstacle_low) / n.obstacle_span);
        (tracking, obstacle)
    }
}

impl Cost<8, 4> for ArmCost {
    type Weights = CostWeights;

    fn stage<D: Number>(&self, s: &Stage<'_, D, 8, 4>, weights: &CostWeights) -> D {
        let (t, x) = (s.t, s.x);
        let q = SVector::<D, 4>::from_fn(|i, _| x[i]);
        let n = &self.normalization;
        let dp = self.tracking_distance(t, &q);
        let mut cost = (dp.exp() - n.path_low) * (weights.q / n.path_span);
        if self.obstacle_term == ObstacleTerm::Min
            && weights.r != 0.0
            && let Some(c) = min_clearance(&self.params, &q, &self.obstacles, t)
        {
            cost += self.obstacle_penalty(c.distance, weights.r);
        }
        cost
    }

    /// The cost depends on the joint angles only: the solver takes no
    /// derivatives in the previous input.
    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

impl MaxTerms<8, 4> for ArmCost {
    fn max_term_count(&self) -> usize {
        match self.obstacle_term {
            ObstacleTerm::Epigraph => 4 * self.obstacles.len(),
            ObstacleTerm::Min => 0,
        }
    }

    fn max_terms<D: Number>(&self, s: &Stage<'_, D, 8, 4>, weights: &CostWeights, out: &mut [D]) {
        let (t, x) = (s.t, s.x);
        if weights.r == 0.0 {
            // R = 0: no obstacle term at all (robot-arm/docs/model.md#cost):
            // constant zero terms.
            out.fill(D::from(0.0));
            return;
        }
        let q = SVector::<D, 4>::from_fn(|i, _| x[i]);
        pair_clearances(&self.params, &q, &self.obstacles, t, out);
        for v in out.iter_mut() {
            *v = self.obstacle_penalty(*v, weights.r);
        }
    }

    fn max_term<D: Number>(
        &self,
        s: &Stage<'_, D, 8, 4>,
        weights: &CostWeights,
        index: usize,
    ) -> Option<D> {
        let (t, x) = (s.t, s.x);
        if weights.r == 0.0 {
            return Some(D::from(0.0));
        }
        let q = SVector::<D, 4>::from_fn(|i, _| x[i]);
        // Obstacle-major, as in `pair_clearances`.
        let d = pair_clearance(
            &self.params,
            &q,
            &self.obstacles[index / 4],
            t,
            index % 4 + 1,
        );
        Some(self.obstacle_penalty(d, weights.r))
    }
}

/// Refuses a replacement list of obstacles whose count is not the
/// problem's.
pub(crate) fn same_count(built: usize, given: usize) -> Result<(), Error> {
    if built == given {
        return Ok(());
    }
    Err(invalid(
        "obstacles",
        format!("{given} obstacles"),
        format!("the controller was built with {built}; the count is fixed"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::start_pose;
    use crate::path::Polyline;
    use crate::test_util::{random_q, uniform};
    use approx::assert_relative_eq;
    use nalgebra::Vector3;

    fn setup() -> ArmCost {
        let path = Path::Polyline(
            Polyline::new(
                vec![
                    Vector3::new(0.6, -0.3, 0.2),
                    Vector3::new(0.6, 0.3, 0.2),
                    Vector3::new(0.6, 0.3, 0.6),
                    Vector3::new(0.6, -0.3, 0.6),
                ],
                true,
                0.04,
            )
            .unwrap(),
        );
        let obstacles = vec![
            Obstacle::fixed(Vector3::new(0.45, 0.0, 0.1), 0.05).unwrap(),
            Obstacle::moving(
                Vector3::new(0.6, 0.4, 0.4),
                0.05,
                Vector3::new(0.0, -0.01, 0.0),
            )
            .unwrap(),
        ];
        ArmCost::new(ArmParams::default(), path, obstacles)
    }

    fn state(q: SVector<f64, 4>) -> SVector<f64, 8> {
        SVector::from_fn(|i, _| if i < 4 { q[i] } else { 0.0 })
    }

    #[test]
    fn one_max_term_is_that_entry_of_all_terms_with_its_curvature() {
        use num_dual::Dual2SVec64;
        let cost = setup();
        let w = CostWeights { q: 10.0, r: 1.3 };
        let mut seed = 5;
        for _ in 0..10 {
            let q = random_q(&mut seed);
            let x = SVector::<Dual2SVec64<8>, 8>::from_fn(|i, _| {
                let v = if i < 4 { q[i] } else { 0.0 };
                Dual2SVec64::<8>::from_re(v).derivative(i)
            });
            let u = SVector::<Dual2SVec64<8>, 4>::zeros();
            let t = 3.0 * uniform(&mut seed);
            let mut all = vec![Dual2SVec64::<8>::from_re(0.0); cost.max_term_count()];
            cost.max_terms(&Stage::new(2, t, &x, &u, &u), &w, &mut all);
            for (k, want) in all.iter().enumerate() {
                let one = cost
                    .max_term(&Stage::new(2, t, &x, &u, &u), &w, k)
                    .expect("the arm computes one term");
                assert_eq!(one.re, want.re);
                assert_eq!(one.v1, want.v1);
                assert_eq!(one.v2, want.v2);
            }
        }
    }

    #[test]
    fn stage_cost_by_the_formula() {
        let cost = setup();
        let p = ArmParams::default();
        let q = SVector::<f64, 4>::new(0.1, 0.9, -1.0, -0.8);
        let t = 12.0;
        // Independently: the end-effector from Eq. 1, the reference 0.48 m
        // along the bottom edge, clearance by the per-pair formula.
        let ee = end_effector(&p, &q);
        let dp = ((ee - Vector3::new(0.6, 0.18, 0.2)).norm_squared() + 1e-6).sqrt() - 1e-3;
        let mut pairs = [0.0; 8];
        crate::geometry::pair_clearances(&p, &q, cost.obstacles(), t, &mut pairs);
        let d_o = pairs.iter().copied().fold(f64::INFINITY, f64::min);
        let w = CostWeights { q: 10.0, r: 1.3 };
        let want = 10.0 * (dp.exp() - 1.0) / (2.4f64.exp() - 1.0)
            + 1.3 * ((-d_o).exp() - (-1.2f64).exp()) / (1.0 - (-1.2f64).exp());
        // The default formulation: the smooth stage plus the largest of the
        // per-pair terms is the paper's cost.
        let mut terms = [0.0; 8];
        assert_eq!(cost.max_term_count(), 8);
        cost.max_terms(
            &Stage::new(1, t, &state(q), &SVector::zeros(), &SVector::zeros()),
            &w,
            &mut terms,
        );
        let got = cost.stage(
            &Stage::new(1, t, &state(q), &SVector::zeros(), &SVector::zeros()),
            &w,
        ) + terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_relative_eq!(got, want, epsilon = 1e-14);
        // The min formulation: the same value inside the stage cost.
        let min_form = cost.clone().with_obstacle_term(ObstacleTerm::Min);
        assert_eq!(min_form.max_term_count(), 0);
        let got = min_form.stage(
            &Stage::new(1, t, &state(q), &SVector::zeros(), &SVector::zeros()),
            &w,
        );
        assert_relative_eq!(got, want, epsilon = 1e-14);
        // R = 0: the tracking term alone.
        let got0 = cost.stage(
            &Stage::new(1, t, &state(q), &SVector::zeros(), &SVector::zeros()),
            &CostWeights { q: 10.0, r: 0.0 },
        );
        assert_relative_eq!(
            got0,
            10.0 * (dp.exp() - 1.0) / (2.4f64.exp() - 1.0),
            epsilon = 1e-14
        );
    }

    #[test]
    fn on_the_path_far_from_obstacles_costs_nothing() {
        let path = Path::Polyline(
            Polyline::new(
                vec![Vector3::new(0.6, -0.3, 0.2), Vector3::new(0.6, 0.3, 0.2)],
                false,
                0.04,
            )
            .unwrap(),
        );
        let cost = ArmCost::new(ArmParams::default(), path, vec![])
            .with_tracking_smoothing(0.0)
            .unwrap();
        let q = start_pose(&ArmParams::default(), &Vector3::new(0.6, -0.3, 0.2)).unwrap();
        let w = CostWeights { q: 10.0, r: 1.3 };
        let (c, grad): (f64, SVector<f64, 8>) = num_dual::gradient(
            |x| {
                cost.stage(
                    &Stage::new(1, 0.0, &x, &SVector::zeros(), &SVector::zeros()),
                    &w,
                )
            },
            &state(q),
        );
        assert!(c.abs() < 1e-12, "{c}");
        assert!(grad.iter().all(|g| g.is_finite()));
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let cost = setup();
        let mut seed = 53;
        for _ in 0..10 {
            let q = random_q(&mut seed);
            let t = 50.0 * uniform(&mut seed);
            let w = CostWeights { q: 10.0, r: 0.8 };
            let x = state(q);
            let (_, grad, hess): (f64, SVector<f64, 8>, nalgebra::SMatrix<f64, 8, 8>) =
                num_dual::hessian(
                    |x| {
                        cost.stage(
                            &Stage::new(2, t, &x, &SVector::zeros(), &SVector::zeros()),
                            &w,
                        )
                    },
                    &x,
                );
            let f = |x: &SVector<f64, 8>| {
                cost.stage(
                    &Stage::new(2, t, x, &SVector::zeros(), &SVector::zeros()),
                    &w,
                )
            };
            let h = 1e-5;
            for k in 0..8 {
                let mut xp = x;
                xp[k] += h;
                let mut xm = x;
                xm[k] -= h;
                let fd = (f(&xp) - f(&xm)) / (2.0 * h);
                assert!((grad[k] - fd).abs() < 1e-6, "d/dx{k}: {} vs {fd}", grad[k]);
                // Hessian column by central differences of the dual gradient.
                let g = |x: &SVector<f64, 8>| {
                    let xd = nmpc_core::seed_vector(x);
                    let v = cost.stage(
                        &Stage::new(2, t, &xd, &SVector::zeros(), &SVector::zeros()),
                        &w,
                    );
                    nmpc_core::jacobian_rows(&SVector::<_, 1>::new(v)).transpose()
                };
                let col = (g(&xp) - g(&xm)) / (2.0 * h);
                for i in 0..8 {
                    assert!(
                        (hess[(i, k)] - col[i]).abs() < 1e-4 * (1.0 + col[i].abs()),
                        "H[{i},{k}]"
                    );
                }
            }
            // Velocities do not enter the cost.
            assert!(grad.iter().skip(4).all(|g| *g == 0.0));
        }
    }

    #[test]
    fn ranges_are_validated() {
        let r = DistanceRanges {
            path: [1.0, 1.0],
            obstacle: [0.0, 1.2],
        };
        assert!(
            r.validate()
                .unwrap_err()
                .to_string()
                .contains("path_distance_range")
        );
        assert!(setup().with_tracking_smoothing(-1.0).is_err());
    }
}
