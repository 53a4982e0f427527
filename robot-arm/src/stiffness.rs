//! How stiff the arm's dynamics are, against what an explicit RK4 step can
//! take.
//!
//! The linearisation of the dynamics at rest, `x' = A x`, has eigenvalues
//! that are the arm's modes: the damping of the motors reflected through
//! their gears over the joint's inertia, the smooth friction's slope, the
//! pendulum modes of gravity. RK4 with step `h` follows a mode `lambda` only
//! while its amplification `|R(lambda h)|`, `R(z) = 1 + z + z^2/2 + z^3/6 +
//! z^4/24`, stays at most 1 (on the negative real axis: `lambda h >= -2.785`).
//! A faster mode makes the integration blow up within a few steps, so a
//! scenario whose model or plant has one is refused before it runs, with the
//! substeps that would do and the parameters that made the mode fast.
//!
//! The modes are sampled over poses (the yaw does not matter; the pitch
//! joints over their range), at rest, with the exact Jacobian by dual
//! numbers. Physically unstable modes (positive real part, such as gravity's
//! at an upright pose) are the arm's own and are not held against the
//! integrator.

use nalgebra::{Complex, SMatrix, SVector};
use nmpc_core::{Dynamics, jacobian_rows, seed_vector};

use crate::dynamics::{ArmDynamics, FrictionLaw, mass_matrix};

/// The fastest decaying mode found over the sampled poses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FastestMode {
    /// The eigenvalue of the linearised dynamics, 1/s (real part negative or
    /// zero).
    pub eigenvalue: Complex<f64>,
    /// The pose where it was found, rad.
    pub q: [f64; 4],
}

/// The poses of the sample: every combination of these pitch angles, yaw 0.
const PITCH: [f64; 3] = [
    -std::f64::consts::FRAC_PI_2,
    0.0,
    std::f64::consts::FRAC_PI_2,
];
const BEND: [f64; 5] = [
    -0.9 * std::f64::consts::PI,
    -std::f64::consts::FRAC_PI_2,
    0.0,
    std::f64::consts::FRAC_PI_2,
    0.9 * std::f64::consts::PI,
];

fn poses(extra: &[f64; 4]) -> impl Iterator<Item = [f64; 4]> + '_ {
    PITCH
        .iter()
        .flat_map(|&q2| {
            BEND.iter()
                .flat_map(move |&q3| BEND.map(|q4| [0.0, q2, q3, q4]))
        })
        .chain(std::iter::once(*extra))
}

/// The RK4 amplification factor `|R(z)|` of one step on `x' = lambda x`,
/// `z = lambda h`.
pub fn rk4_amplification(z: Complex<f64>) -> f64 {
    let z2 = z * z;
    let r = Complex::new(1.0, 0.0) + z + z2 / 2.0 + z2 * z / 6.0 + z2 * z2 / 24.0;
    r.norm()
}

/// Whether RK4 with step `h` is stable on the mode (allowing rounding).
pub fn rk4_stable(eigenvalue: Complex<f64>, h: f64) -> bool {
    rk4_amplification(eigenvalue * h) <= 1.0 + 1e-12
}

/// The fastest decaying mode of `dynamics` at rest over the sampled poses
/// (and `start`), or `None` when some mode is not finite (a parameter
/// overflowed the dynamics).
pub fn fastest_mode(dynamics: &ArmDynamics, start: &[f64; 4]) -> Option<FastestMode> {
    let mut fastest: Option<FastestMode> = None;
    for q in poses(start) {
        let x = SVector::<f64, 8>::from_fn(|i, _| if i < 4 { q[i] } else { 0.0 });
        let xs = seed_vector(&x);
        let f = dynamics.derivative(&xs, &SVector::<f64, 4>::zeros().map(Into::into));
        let a: SMatrix<f64, 8, 8> = jacobian_rows(&f);
        if !a.iter().all(|v| v.is_finite()) {
            return None;
        }
        for lambda in a.complex_eigenvalues().iter() {
            if !(lambda.re.is_finite() && lambda.im.is_finite()) {
                return None;
            }
            if lambda.re <= 0.0 && fastest.is_none_or(|m| lambda.norm() > m.eigenvalue.norm()) {
                fastest = Some(FastestMode {
                    eigenvalue: *lambda,
                    q,
                });
            }
        }
    }
    fastest
}

/// The fewest RK4 steps per `sample_time` that are stable on `mode`, or
/// `None` when more than `limit` would be needed.
pub fn min_substeps(mode: &FastestMode, sample_time: f64, limit: usize) -> Option<usize> {
    let stable = |n: usize| rk4_stable(mode.eigenvalue, sample_time / n as f64);
    if stable(1) {
        return Some(1);
    }
    if !stable(limit) {
        return None;
    }
    // Stability is monotone in the step along a ray from the origin into the
    // stable region's interior, so bisection finds the fewest steps.
    let (mut lo, mut hi) = (1, limit);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if stable(mid) { hi = mid } else { lo = mid }
    }
    Some(hi)
}

/// The smallest inertia each joint sees over the sampled poses (the mass
/// matrix's diagonal plus the motor's reflected inertia), kg m^2.
pub fn smallest_joint_inertia(dynamics: &ArmDynamics, start: &[f64; 4]) -> [f64; 4] {
    let p = &dynamics.params;
    let reflected = p.reflected_inertia();
    let mut least = [f64::INFINITY; 4];
    for q in poses(start) {
        let m = mass_matrix(p, &SVector::from(q));
        for (i, l) in least.iter_mut().enumerate() {
            *l = l.min(m[(i, i)] + reflected[i]);
        }
    }
    least
}

/// The parameter most responsible for the fastest mode's speed, as a field
/// name of `[robot]` or `[plant]` (`motor_inertia[3]`, `gravity`, ...), and
/// the joint it concerns (from 0).
pub fn culprit(dynamics: &ArmDynamics, start: &[f64; 4], mode: &FastestMode) -> String {
    let p = &dynamics.params;
    // An oscillating mode is gravity's pendulum against the inertia.
    if mode.eigenvalue.im.abs() > mode.eigenvalue.re.abs() {
        return "gravity".into();
    }
    let inertia = smallest_joint_inertia(dynamics, start);
    let reflected = p.reflected_inertia();
    // Each joint's damping rate and its parts.
    let rate = |i: usize| -> (f64, [(String, f64); 4]) {
        let r2 = p.gear_ratio[i].powi(2);
        let smooth = match dynamics.friction {
            FrictionLaw::Smooth => p.coulomb_friction / p.friction_smoothing,
            FrictionLaw::Sign => 0.0,
        };
        let parts = [
            (format!("motor_damping[{i}]"), p.motor_damping[i] / r2),
            (
                format!("back_emf_constant[{i}]"),
                p.back_emf_constant[i] * p.torque_constant[i] / (p.armature_resistance[i] * r2),
            ),
            ("viscous_friction".to_string(), p.viscous_friction),
            ("coulomb_friction".to_string(), smooth),
        ];
        (
            parts.iter().map(|(_, b)| b).sum::<f64>() / inertia[i],
            parts,
        )
    };
    let joint = (0..4)
        .max_by(|&a, &b| rate(a).0.total_cmp(&rate(b).0))
        .unwrap_or(0);
    let (_, parts) = rate(joint);
    // A joint is light when its motor's reflected inertia `Jm / r^2` falls
    // below the links': a small rotor, or a gear that hardly reduces.
    let link = inertia[joint] - reflected[joint];
    if reflected[joint] < link {
        return if p.motor_inertia[joint] < link {
            format!("motor_inertia[{joint}]")
        } else {
            format!("gear_ratio[{joint}]")
        };
    }
    parts
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or_else(|| format!("motor_damping[{joint}]"), |(name, _)| name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ArmParams;

    #[test]
    fn amplification_matches_the_known_stability_limit() {
        // RK4's stability interval on the negative real axis ends at
        // z = -2.7853 (the real root of R(z) = -1).
        assert!(rk4_amplification(Complex::new(-2.78, 0.0)) < 1.0);
        assert!(rk4_amplification(Complex::new(-2.79, 0.0)) > 1.0);
        // On the imaginary axis it ends at 2 sqrt(2).
        assert!(rk4_amplification(Complex::new(0.0, 2.82)) < 1.0);
        assert!(rk4_amplification(Complex::new(0.0, 2.84)) > 1.0);
    }

    #[test]
    fn a_light_fourth_joint_has_the_damping_over_link_inertia_rate() {
        // With no rotor on joint 4 its inertia is the last rod's alone,
        // m4 l4^2 / 3 = 0.015 kg m^2 with the elbow and wrist coupled in;
        // the reflected damping is (Bm + KE KT / Ra) / r^2 = 6.0157 N m s/rad,
        // so the fastest mode decays at about 6.0157 / 0.015 = 401 /s or
        // faster (the coupled joints lower the effective inertia).
        let mut p = ArmParams::default();
        p.motor_inertia[3] = 0.0;
        let d = ArmDynamics::plant(p);
        let start = [0.0; 4];
        let mode = fastest_mode(&d, &start).unwrap();
        let b = (64e-4 + 0.7 * 0.5 / 6.51) / 0.01;
        assert!(mode.eigenvalue.norm() >= 0.99 * b / 0.015, "{mode:?}");
        // Stable with 50 steps of 0.01 s needs rate * h <= 2.785.
        let n = min_substeps(&mode, 0.5, 100_000).unwrap();
        assert!(rk4_stable(mode.eigenvalue, 0.5 / n as f64));
        assert!(!rk4_stable(mode.eigenvalue, 0.5 / (n - 1) as f64));
        assert!(n > 50, "{n}");
        assert_eq!(culprit(&d, &start, &mode), "motor_inertia[3]");
    }

    #[test]
    fn the_default_arm_is_far_from_stiff() {
        // Reflected inertia 2000 and 20 kg m^2 against reflected damping 601.6
        // and 6.02 N m s/rad: rates near 0.3 /s; the smooth friction adds
        // Dd / eps = 2 N m s/rad.
        let d = ArmDynamics::model(ArmParams::default());
        let mode = fastest_mode(&d, &[0.0; 4]).unwrap();
        assert!(mode.eigenvalue.norm() < 2.0, "{mode:?}");
        assert_eq!(min_substeps(&mode, 0.5, 100_000), Some(1));
    }
}
