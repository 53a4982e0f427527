//! Forward kinematics and the inverse kinematics of the start pose
//! (robot-arm/docs/model.md#kinematics, #start-pose).
//!
//! Every function is generic over [`Number`], so that the same code gives
//! positions (`f64`) and their exact derivatives (dual numbers).

use nalgebra::{SVector, Vector3};
use nmpc_core::{Number, sin_cos};

use crate::ArmParams;
use crate::error::Error;

/// A straight segment between two points: one link of the arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment<D: Number> {
    /// The segment's first point.
    pub start: Vector3<D>,
    /// The segment's last point.
    pub end: Vector3<D>,
}

/// The joints' positions `P0..P4` (m): the column's foot `P0 = (0, 0, -l1)`,
/// the shoulder `P1 = 0`, the elbow `P2`, the wrist `P3` and the tip `P4`
/// (the end-effector).
pub fn joint_positions<D: Number>(params: &ArmParams, q: &SVector<D, 4>) -> [Vector3<D>; 5] {
    chain(params, q, 4)
}

/// `P0..P_last` as [`joint_positions`] computes them (`last` from 1 to 4);
/// the entries after `P_last` are zero.
fn chain<D: Number>(params: &ArmParams, q: &SVector<D, 4>, last: usize) -> [Vector3<D>; 5] {
    let [l1, l2, l3, l4] = params.link_lengths;
    let zero = D::from(0.0);
    let mut p = [Vector3::new(zero, zero, zero); 5];
    p[0] = Vector3::new(zero, zero, D::from(-l1));
    if last < 2 {
        return p;
    }
    let (s1, c1) = sin_cos(q[0]);
    let along = |phi: D, l: f64| {
        let (s, c) = sin_cos(phi);
        Vector3::new(c1 * c * l, s1 * c * l, s * l)
    };
    let mut phi = q[1];
    p[2] = p[1] + along(phi, l2);
    for (j, l) in [(3, l3), (4, l4)] {
        if j > last {
            break;
        }
        phi += q[j - 1];
        p[j] = p[j - 1] + along(phi, l);
    }
    p
}

/// The end-effector position `p = (c1 rho, s1 rho, h)` of the paper's Eq. 1, m.
pub fn end_effector<D: Number>(params: &ArmParams, q: &SVector<D, 4>) -> Vector3<D> {
    let [_, l2, l3, l4] = params.link_lengths;
    let (s1, c1) = sin_cos(q[0]);
    let (s2, c2) = sin_cos(q[1]);
    let (s23, c23) = sin_cos(q[1] + q[2]);
    let (s234, c234) = sin_cos(q[1] + q[2] + q[3]);
    let rho = c2 * l2 + c23 * l3 + c234 * l4;
    let h = s2 * l2 + s23 * l3 + s234 * l4;
    Vector3::new(c1 * rho, s1 * rho, h)
}

/// The four links as segments: link 1 the column `P0-P1`, then `P1-P2`,
/// `P2-P3`, `P3-P4`.
pub fn link_segments<D: Number>(params: &ArmParams, q: &SVector<D, 4>) -> [Segment<D>; 4] {
    let p = joint_positions(params, q);
    std::array::from_fn(|i| Segment {
        start: p[i],
        end: p[i + 1],
    })
}

/// Link `link` (1 to 4, as in [`link_segments`]) alone: only the chain up to
/// its end is computed, by the same code as [`joint_positions`], so the
/// result equals `link_segments(params, q)[link - 1]` exactly. The cost's
/// exact curvature of one link-obstacle term runs on second-order dual
/// numbers, where the links beyond the one in question would be most of
/// the work.
///
/// # Panics
/// When `link` is 0 or above 4.
pub fn link_segment<D: Number>(params: &ArmParams, q: &SVector<D, 4>, link: usize) -> Segment<D> {
    assert!(
        (1..=4).contains(&link),
        "the arm has links 1 to 4, not {link}"
    );
    let p = chain(params, q, link);
    Segment {
        start: p[link - 1],
        end: p[link],
    }
}

/// `|l2 + l3 e^{i b} + l4 e^{2 i b}|`: the shoulder-to-tip distance when the
/// elbow and the wrist are both bent by `b`.
fn bent_reach(l: [f64; 3], b: f64) -> (f64, f64) {
    let re = l[0] + l[1] * b.cos() + l[2] * (2.0 * b).cos();
    let im = l[1] * b.sin() + l[2] * (2.0 * b).sin();
    (re.hypot(im), im.atan2(re))
}

/// The inverse kinematics of the start pose: the end-effector on `target`,
/// elbow up, with equal elbow and wrist bends `q3 = q4 <= 0`
/// (robot-arm/docs/model.md#start-pose). Returns `q` in radians.
///
/// `q1 = atan2(y, x)` points the arm's plane at the target (0 on the yaw
/// axis). In that plane the shoulder-to-tip distance depends on the common
/// bend `b = q3 = q4` alone, `f(b) = |l2 + l3 e^{ib} + l4 e^{2ib}|`, which
/// increases on `[b*, 0]` with `cos b* = -(l2 l3 + l3 l4) / (4 l2 l4)` (or
/// `b* = -pi`); `b` is found there by bisection, and `q2` turns the bent chain
/// onto the target. A negative bend keeps the elbow above the shoulder-target
/// line: elbow up.
///
/// # Errors
/// [`Error::OutOfReach`] when the target's distance from the shoulder lies
/// outside `[f(b*), f(0)]`, or is not finite.
pub fn start_pose(params: &ArmParams, target: &Vector3<f64>) -> Result<SVector<f64, 4>, Error> {
    let [_, l2, l3, l4] = params.link_lengths;
    let l = [l2, l3, l4];
    let rho = target.x.hypot(target.y);
    let distance = rho.hypot(target.z);
    let k = (l2 * l3 + l3 * l4) / (4.0 * l2 * l4);
    let b_min = if k >= 1.0 {
        -std::f64::consts::PI
    } else {
        -(-k).acos()
    };
    let max_reach = bent_reach(l, 0.0).0;
    let min_reach = bent_reach(l, b_min).0;
    if !(distance.is_finite() && distance <= max_reach && distance >= min_reach) {
        return Err(Error::OutOfReach {
            point: [target.x, target.y, target.z],
            distance,
            min_reach,
            max_reach,
        });
    }
    let (mut lo, mut hi) = (b_min, 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if bent_reach(l, mid).0 < distance {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= f64::EPSILON {
            break;
        }
    }
    let b = 0.5 * (lo + hi);
    let (_, chain_angle) = bent_reach(l, b);
    let q1 = if rho > 0.0 {
        target.y.atan2(target.x)
    } else {
        0.0
    };
    let q2 = target.z.atan2(rho) - chain_angle;
    Ok(SVector::<f64, 4>::new(q1, q2, b, b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{central_jacobian, random_q};
    use approx::assert_relative_eq;

    #[test]
    fn one_link_alone_is_that_link_of_all_four() {
        let p = ArmParams::default();
        let mut seed = 11;
        for _ in 0..50 {
            let q = random_q(&mut seed);
            let all = link_segments(&p, &q);
            for link in 1..=4 {
                // The same operations in the same order: equal bit for bit.
                assert_eq!(link_segment(&p, &q, link), all[link - 1], "link {link}");
            }
            // And on dual numbers, derivatives included (a dual number's
            // `==` compares its value only).
            let mut qd = q.map(num_dual::Dual64::from_re);
            qd[1].eps = 1.0;
            qd[3].eps = -0.5;
            let all = link_segments(&p, &qd);
            for link in 1..=4 {
                let one = link_segment(&p, &qd, link);
                let parts = |s: &Segment<num_dual::Dual64>| {
                    let points = [s.start, s.end];
                    points.map(|v| v.map(|d| (d.re, d.eps)))
                };
                assert_eq!(parts(&one), parts(&all[link - 1]), "link {link}");
            }
        }
    }

    #[test]
    fn forward_kinematics_matches_eq_1_and_segments_meet() {
        let p = ArmParams::default();
        let [_, l2, l3, l4] = p.link_lengths;
        let mut seed = 7;
        for _ in 0..50 {
            let q = random_q(&mut seed);
            let (c1, s1) = (q[0].cos(), q[0].sin());
            let a2 = q[1];
            let a3 = q[1] + q[2];
            let a4 = q[1] + q[2] + q[3];
            let rho = l2 * a2.cos() + l3 * a3.cos() + l4 * a4.cos();
            let h = l2 * a2.sin() + l3 * a3.sin() + l4 * a4.sin();
            let eq1 = Vector3::new(c1 * rho, s1 * rho, h);
            let ee = end_effector(&p, &q);
            let joints = joint_positions(&p, &q);
            assert_relative_eq!(ee, eq1, epsilon = 1e-14);
            assert_relative_eq!(joints[4], eq1, epsilon = 1e-14);
            let segs = link_segments(&p, &q);
            assert_eq!(segs[0].start, Vector3::new(0.0, 0.0, -0.3));
            assert_eq!(segs[0].end, Vector3::zeros());
            for i in 0..3 {
                assert_eq!(segs[i].end, segs[i + 1].start);
            }
            for (i, s) in segs.iter().enumerate() {
                assert_relative_eq!((s.end - s.start).norm(), p.link_lengths[i], epsilon = 1e-14);
            }
            assert_relative_eq!(segs[3].end, eq1, epsilon = 1e-14);
        }
    }

    #[test]
    fn kinematics_derivatives_match_finite_differences() {
        let p = ArmParams::default();
        let mut seed = 13;
        for _ in 0..20 {
            let q = random_q(&mut seed);
            let (_, jac): (Vector3<f64>, nalgebra::SMatrix<f64, 3, 4>) =
                num_dual::jacobian(|q| end_effector(&p, &q), &q);
            let fd = central_jacobian(|q| end_effector(&p, q), &q, 1e-6);
            assert_relative_eq!(jac, fd, epsilon = 1e-8);
            for joint in 2..5 {
                let (_, jac): (Vector3<f64>, nalgebra::SMatrix<f64, 3, 4>) =
                    num_dual::jacobian(|q| joint_positions(&p, &q)[joint], &q);
                let fd = central_jacobian(|q| joint_positions(&p, q)[joint], &q, 1e-6);
                assert_relative_eq!(jac, fd, epsilon = 1e-8);
            }
        }
    }

    #[test]
    fn start_pose_is_the_spec_pose() {
        // The rectangle's first corner (robot-arm/docs/model.md#start-pose).
        let p = ArmParams::default();
        let target = Vector3::new(0.6, -0.3, 0.2);
        let q = start_pose(&p, &target).unwrap();
        let deg = q.map(f64::to_degrees);
        let want = [-26.5651, 70.9795, -69.9466, -69.9466];
        for i in 0..4 {
            assert!(
                (deg[i] - want[i]).abs() < 1e-4,
                "q{} = {} deg, expected {}",
                i + 1,
                deg[i],
                want[i]
            );
        }
        let elbow = joint_positions(&p, &q)[2];
        assert!((elbow.z - 0.473).abs() < 5e-4, "elbow z = {}", elbow.z);
        assert_relative_eq!(end_effector(&p, &q), target, epsilon = 1e-12);
    }

    #[test]
    fn start_pose_reaches_points_of_the_workspace() {
        let p = ArmParams::default();
        for target in [
            Vector3::new(0.6, 0.3, 0.6),
            Vector3::new(-0.2, 0.1, -0.5),
            Vector3::new(0.0, 0.0, 1.1),
            Vector3::new(1.2, 0.0, 0.0),
        ] {
            let q = start_pose(&p, &target).unwrap();
            assert_relative_eq!(end_effector(&p, &q), target, epsilon = 1e-9);
            assert!(q[2] <= 0.0 && q[2] == q[3]);
        }
    }

    #[test]
    fn start_pose_out_of_reach_is_a_clear_error() {
        let p = ArmParams::default();
        let err = start_pose(&p, &Vector3::new(1.0, 0.0, 1.0)).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("out of reach") && msg.contains("1.4142"),
            "{msg}"
        );
        // Too close to the shoulder for equal bends.
        assert!(start_pose(&p, &Vector3::new(0.05, 0.0, 0.0)).is_err());
    }
}
