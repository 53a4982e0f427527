//! Distances between the arm's links and spherical obstacles.
//!
//! The clearance `Do` is the minimum over the four link segments and all
//! obstacles of the distance from the obstacle's centre to the segment minus
//! its radius: exact for a sphere and a segment. Generic over [`Number`] so
//! that the cost can use it inside the prediction; the minimum is a hard
//! minimum (its derivative is that of the closest pair; it has a kink where
//! the closest pair changes).

use nalgebra::{SVector, Vector3};
use nmpc_core::Number;
use num_dual::{Dual64, DualSVec64, DualStruct};

use crate::ArmParams;
use crate::error::{Error, invalid};
use crate::kinematics::{Segment, link_segment, link_segments};

/// A spherical obstacle, possibly moving at constant velocity: its centre at
/// time `t` is `center + velocity * t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// The centre at `t = 0`, m.
    pub center: Vector3<f64>,
    /// The radius, m (positive).
    pub radius: f64,
    /// The velocity of the centre, m/s (zero for a fixed obstacle).
    pub velocity: Vector3<f64>,
}

impl Obstacle {
    /// A fixed sphere.
    ///
    /// # Errors
    /// [`Error::Invalid`] when the radius is not positive or a coordinate is
    /// not finite.
    pub fn fixed(center: Vector3<f64>, radius: f64) -> Result<Self, Error> {
        Self::moving(center, radius, Vector3::zeros())
    }

    /// A sphere whose centre moves at constant `velocity` from `center` at `t = 0`.
    ///
    /// # Errors
    /// As [`Obstacle::fixed`], and for a velocity that is not finite.
    pub fn moving(
        center: Vector3<f64>,
        radius: f64,
        velocity: Vector3<f64>,
    ) -> Result<Self, Error> {
        if !center.iter().all(|v| v.is_finite()) {
            return Err(invalid("center", format!("{center:?}"), "must be finite"));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(invalid("radius", radius, "must be positive and finite"));
        }
        if !velocity.iter().all(|v| v.is_finite()) {
            return Err(invalid(
                "velocity",
                format!("{velocity:?}"),
                "must be finite",
            ));
        }
        Ok(Self {
            center,
            radius,
            velocity,
        })
    }

    /// The centre at time `t`, m.
    pub fn center_at(&self, t: f64) -> Vector3<f64> {
        self.center + self.velocity * t
    }
}

/// The distance from point `p` to the segment, m. Exact: the closest point of
/// the segment is the projection of `p` clamped to the segment's ends.
pub fn point_segment_distance<D: Number>(segment: &Segment<D>, p: &Vector3<D>) -> D {
    let d = segment.end - segment.start;
    let w = p - segment.start;
    let len2 = d.dot(&d);
    let t = if len2.re() <= 0.0 {
        D::from(0.0)
    } else {
        let t = w.dot(&d) / len2;
        if t.re() <= 0.0 {
            D::from(0.0)
        } else if t.re() >= 1.0 {
            D::from(1.0)
        } else {
            t
        }
    };
    let e = w - d * t;
    e.dot(&e).sqrt()
}

/// The clearance between a segment and a sphere: the distance from the
/// centre to the segment minus the radius, m (negative when they intersect).
pub fn sphere_clearance<D: Number>(segment: &Segment<D>, center: &Vector3<D>, radius: f64) -> D {
    point_segment_distance(segment, center) - radius
}

/// The closest link-obstacle pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clearance<D> {
    /// The clearance, m (negative when the link and the obstacle intersect).
    pub distance: D,
    /// The link, numbered as in robot-arm/docs/model.md#kinematics: 1 is the
    /// column `P0-P1`, 4 the last.
    pub link: usize,
    /// The obstacle's index in the slice given.
    pub obstacle: usize,
}

/// The minimum over all links and all obstacles (obstacle `i` centred at
/// `center(i)`), or `None` without obstacles.
fn min_over<D: Number>(
    segments: &[Segment<D>; 4],
    count: usize,
    center: impl Fn(usize) -> (Vector3<D>, f64),
) -> Option<Clearance<D>> {
    let mut best: Option<Clearance<D>> = None;
    for obstacle in 0..count {
        let (c, radius) = center(obstacle);
        for (i, seg) in segments.iter().enumerate() {
            let distance = sphere_clearance(seg, &c, radius);
            if best.is_none_or(|b| distance.re() < b.distance.re()) {
                best = Some(Clearance {
                    distance,
                    link: i + 1,
                    obstacle,
                });
            }
        }
    }
    best
}

/// The clearance of each link from each obstacle at time `t`, written
/// obstacle-major into `out` (`out[4 * obstacle + link - 1]` for links
/// 1..=4), which must hold `4 * obstacles.len()` values.
///
/// # Panics
/// When `out` is shorter than `4 * obstacles.len()`.
pub fn pair_clearances<D: Number>(
    params: &ArmParams,
    q: &SVector<D, 4>,
    obstacles: &[Obstacle],
    t: f64,
    out: &mut [D],
) {
    let segments = link_segments(params, q);
    for (k, ob) in obstacles.iter().enumerate() {
        let c = ob.center_at(t).map(D::from);
        for (i, seg) in segments.iter().enumerate() {
            out[4 * k + i] = sphere_clearance(seg, &c, ob.radius);
        }
    }
}

/// One entry of [`pair_clearances`]: the clearance of link `link` (1..=4)
/// from `obstacle` at time `t`, m.
pub fn pair_clearance<D: Number>(
    params: &ArmParams,
    q: &SVector<D, 4>,
    obstacle: &Obstacle,
    t: f64,
    link: usize,
) -> D {
    let c = obstacle.center_at(t).map(D::from);
    sphere_clearance(&link_segment(params, q, link), &c, obstacle.radius)
}

/// The clearance `Do` of the arm at joint angles `q` from the obstacles at
/// time `t` (moving obstacles at their position then), with the closest link
/// and obstacle; `None` without obstacles.
pub fn min_clearance<D: Number>(
    params: &ArmParams,
    q: &SVector<D, 4>,
    obstacles: &[Obstacle],
    t: f64,
) -> Option<Clearance<D>> {
    let segments = link_segments(params, q);
    min_over(&segments, obstacles.len(), |i| {
        (obstacles[i].center_at(t).map(D::from), obstacles[i].radius)
    })
}

/// The clearance and its exact gradient with respect to `q` (m/rad), by
/// dual numbers on the kinematics; `None` without obstacles.
pub fn clearance_gradient(
    params: &ArmParams,
    q: &SVector<f64, 4>,
    obstacles: &[Obstacle],
    t: f64,
) -> Option<(Clearance<f64>, SVector<f64, 4>)> {
    let qd = nmpc_core::seed_vector(q);
    let c = min_clearance::<DualSVec64<4>>(params, &qd, obstacles, t)?;
    let grad = nmpc_core::jacobian_rows(&SVector::<DualSVec64<4>, 1>::new(c.distance)).transpose();
    Some((
        Clearance {
            distance: c.distance.re(),
            link: c.link,
            obstacle: c.obstacle,
        },
        grad,
    ))
}

/// The clearance and its rate of change `dDo/dt = grad_q Do . q' + dDo/dc . v`
/// (m, m/s) at joint angles `q`, joint velocities `qd` and time `t`: the joint
/// motion's contribution plus the obstacles' own motion. Exact (one dual
/// number seeded along the motion); `None` without obstacles.
pub fn clearance_rate(
    params: &ArmParams,
    q: &SVector<f64, 4>,
    qd: &SVector<f64, 4>,
    obstacles: &[Obstacle],
    t: f64,
) -> Option<(Clearance<f64>, f64)> {
    let qq = SVector::<Dual64, 4>::from_fn(|i, _| Dual64::new(q[i], qd[i]));
    let segments = link_segments(params, &qq);
    let c = min_over(&segments, obstacles.len(), |i| {
        let ob = &obstacles[i];
        let p = ob.center_at(t);
        (
            Vector3::from_fn(|j, _| Dual64::new(p[j], ob.velocity[j])),
            ob.radius,
        )
    })?;
    Some((
        Clearance {
            distance: c.distance.re,
            link: c.link,
            obstacle: c.obstacle,
        },
        c.distance.eps,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{random_q, uniform};
    use approx::assert_relative_eq;

    /// The distance by sampling the segment: 1000 samples, then 1000 more
    /// around the best one (the distance along a segment is convex, so the
    /// refined grid brackets the minimum, to a resolution of 2e-6 of the
    /// segment's length).
    fn brute_force(seg: &Segment<f64>, p: &Vector3<f64>) -> f64 {
        let n = 1000;
        let at = |s: f64| (seg.start + (seg.end - seg.start) * s - p).norm();
        let best = (0..=n)
            .map(|i| i as f64 / n as f64)
            .fold((f64::INFINITY, 0.0), |b, s| {
                let d = at(s);
                if d < b.0 { (d, s) } else { b }
            });
        (0..=n)
            .map(|i| (best.1 + (2.0 * i as f64 / n as f64 - 1.0) / n as f64).clamp(0.0, 1.0))
            .map(at)
            .fold(best.0, f64::min)
    }

    #[test]
    fn point_segment_distance_matches_sampling() {
        let mut seed = 41;
        for _ in 0..100 {
            let mut v = || Vector3::from_fn(|_, _| 2.0 * uniform(&mut seed) - 1.0);
            let seg = Segment {
                start: v(),
                end: v(),
            };
            let p = v();
            let exact = point_segment_distance(&seg, &p);
            let sampled = brute_force(&seg, &p);
            // The sampled minimum is above the exact one by at most the
            // sampling's half-step error (second order near an interior minimum).
            assert!(exact <= sampled + 1e-12, "{exact} > {sampled}");
            assert!(sampled - exact < 1e-8, "{exact} vs {sampled}");
        }
        // Ends and degenerate segments.
        let seg = Segment {
            start: Vector3::new(0.0, 0.0, 0.0),
            end: Vector3::new(1.0, 0.0, 0.0),
        };
        assert_relative_eq!(
            point_segment_distance(&seg, &Vector3::new(2.0, 1.0, 0.0)),
            2f64.sqrt()
        );
        assert_relative_eq!(
            point_segment_distance(&seg, &Vector3::new(0.5, 0.0, 3.0)),
            3.0
        );
        let point = Segment {
            start: Vector3::new(1.0, 1.0, 1.0),
            end: Vector3::new(1.0, 1.0, 1.0),
        };
        assert_relative_eq!(
            point_segment_distance(&point, &Vector3::new(1.0, 1.0, 3.0)),
            2.0
        );
    }

    #[test]
    fn min_clearance_matches_sampling_over_links_and_obstacles() {
        let p = ArmParams::default();
        let mut seed = 43;
        for _ in 0..30 {
            let q = random_q(&mut seed);
            let obstacles: Vec<Obstacle> = (0..3)
                .map(|_| {
                    let c = Vector3::from_fn(|_, _| 2.0 * uniform(&mut seed) - 1.0);
                    Obstacle::fixed(c, 0.02 + 0.1 * uniform(&mut seed)).unwrap()
                })
                .collect();
            let c = min_clearance(&p, &q, &obstacles, 0.0).unwrap();
            let segs = link_segments(&p, &q);
            let mut best = (f64::INFINITY, 0, 0);
            for (k, ob) in obstacles.iter().enumerate() {
                for (i, s) in segs.iter().enumerate() {
                    let d = brute_force(s, &ob.center) - ob.radius;
                    if d < best.0 {
                        best = (d, i + 1, k);
                    }
                }
            }
            assert!(
                (c.distance - best.0).abs() < 1e-8,
                "{} vs {}",
                c.distance,
                best.0
            );
            assert_eq!((c.link, c.obstacle), (best.1, best.2));
        }
        assert!(min_clearance(&p, &SVector::<f64, 4>::zeros(), &[], 0.0).is_none());
    }

    #[test]
    fn gradient_and_rate_match_finite_differences() {
        let p = ArmParams::default();
        let obstacles = [
            Obstacle::fixed(Vector3::new(0.45, 0.0, 0.1), 0.05).unwrap(),
            Obstacle::moving(
                Vector3::new(0.6, 0.4, 0.4),
                0.05,
                Vector3::new(-0.02, 0.01, 0.03),
            )
            .unwrap(),
        ];
        let mut seed = 47;
        for _ in 0..30 {
            let q = random_q(&mut seed);
            let qd = SVector::<f64, 4>::from_fn(|_, _| uniform(&mut seed) - 0.5);
            let t = 3.0 * uniform(&mut seed);
            let (c, grad) = clearance_gradient(&p, &q, &obstacles, t).unwrap();
            let d =
                |q: &SVector<f64, 4>, t: f64| min_clearance(&p, q, &obstacles, t).unwrap().distance;
            let h = 1e-6;
            for k in 0..4 {
                let mut qp = q;
                qp[k] += h;
                let mut qm = q;
                qm[k] -= h;
                let fd = (d(&qp, t) - d(&qm, t)) / (2.0 * h);
                assert!(
                    (grad[k] - fd).abs() < 1e-6,
                    "dDo/dq{}: {} vs {fd}",
                    k + 1,
                    grad[k]
                );
            }
            let (c2, rate) = clearance_rate(&p, &q, &qd, &obstacles, t).unwrap();
            assert_eq!((c.link, c.obstacle), (c2.link, c2.obstacle));
            let fd = (d(&(q + qd * h), t + h) - d(&(q - qd * h), t - h)) / (2.0 * h);
            assert!((rate - fd).abs() < 1e-6, "dDo/dt: {rate} vs {fd}");
        }
    }

    #[test]
    fn pair_clearances_agree_with_the_minimum() {
        let p = ArmParams::default();
        let obstacles = [
            Obstacle::fixed(Vector3::new(0.45, 0.0, 0.1), 0.05).unwrap(),
            Obstacle::fixed(Vector3::new(0.0, 0.0, -0.2), 0.05).unwrap(),
        ];
        let q = SVector::<f64, 4>::new(0.1, 0.5, -0.7, -0.7);
        let mut out = [0.0; 8];
        pair_clearances(&p, &q, &obstacles, 0.0, &mut out);
        let c = min_clearance(&p, &q, &obstacles, 0.0).unwrap();
        let min = out.iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(min, c.distance);
        // The column (link 1) passes through the second obstacle's centre.
        assert_relative_eq!(out[4], -0.05, epsilon = 1e-15);
        assert_eq!((c.link, c.obstacle), (1, 1));
    }

    #[test]
    fn obstacles_are_validated() {
        assert!(
            Obstacle::fixed(Vector3::zeros(), -0.1)
                .unwrap_err()
                .to_string()
                .contains("radius")
        );
        assert!(Obstacle::fixed(Vector3::new(f64::NAN, 0.0, 0.0), 0.1).is_err());
    }
}
