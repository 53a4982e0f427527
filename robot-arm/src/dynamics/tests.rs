//! The checks of the dynamics listed in robot-arm/docs/model.md#checks.

use super::*;
use crate::test_util::{central_jacobian, random_q, uniform};
use approx::assert_relative_eq;
use nalgebra::Vector3;
use num_dual::Dual64;

/// An independent computation of `M(q)`: the links as slender rods with
/// uniform mass density, `M = J1 e1 e1^T + sum_i (m_i / l_i) int_0^{l_i} J(s)^T J(s) ds`,
/// where `J(s)` is the Jacobian of the rod's point at arc length `s`, taken by
/// dual numbers of the kinematics. `J` is linear in `s`, so two-point
/// Gauss-Legendre quadrature is exact.
fn mass_by_quadrature(p: &ArmParams, q: &Vector4<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    m[(0, 0)] = p.base_inertia;
    for link in 1..4 {
        let l = p.link_lengths[link];
        let density = p.link_masses[link] / l;
        for node in [-1.0 / 3f64.sqrt(), 1.0 / 3f64.sqrt()] {
            let s = 0.5 * l * (1.0 + node);
            let point = |q: SVector<num_dual::DualSVec64<4>, 4>| {
                let joints = crate::kinematics::joint_positions(p, &q);
                let dir = (joints[link + 1] - joints[link]) / num_dual::DualSVec64::<4>::from(l);
                joints[link] + dir * num_dual::DualSVec64::<4>::from(s)
            };
            let (_, jac): (Vector3<f64>, SMatrix<f64, 3, 4>) = num_dual::jacobian(point, q);
            m += jac.transpose() * jac * (density * 0.5 * l);
        }
    }
    m
}

#[test]
fn mass_matrix_is_spd_and_matches_the_rod_model() {
    let p = ArmParams::default();
    let mut seed = 11;
    for _ in 0..100 {
        let q = random_q(&mut seed);
        let m = mass_matrix(&p, &q);
        assert_relative_eq!(m, m.transpose(), epsilon = 0.0);
        let eig = m.symmetric_eigen().eigenvalues;
        assert!(eig.min() > 0.0, "not positive definite at {q:?}: {eig:?}");
        assert_relative_eq!(m, mass_by_quadrature(&p, &q), epsilon = 1e-12);
    }
}

#[test]
fn mass_matrix_straight_arm_by_hand() {
    // q = 0: the arm is straight and horizontal. About the shoulder's pitch
    // axis a rod from a to a + l has inertia m (a^2 + a l + l^2 / 3).
    let p = ArmParams::default();
    let m = mass_matrix(&p, &Vector4::<f64>::zeros());
    let m22 = 1.5 * 0.25 / 3.0 + 1.0 * (0.25 + 0.2 + 0.16 / 3.0) + 0.5 * (0.81 + 0.27 + 0.03);
    assert_relative_eq!(m[(1, 1)], m22, epsilon = 1e-14);
    // Horizontal rods about the vertical axis: the same sums, plus J1.
    assert_relative_eq!(m[(0, 0)], m22 + 0.01, epsilon = 1e-14);
    assert_relative_eq!(m[(3, 3)], 0.5 * 0.09 / 3.0, epsilon = 1e-14);
    for j in 1..4 {
        assert_eq!(m[(0, j)], 0.0);
    }
}

#[test]
fn mass_partials_match_finite_differences_and_nested_duals() {
    let p = ArmParams::default();
    let mut seed = 5;
    for _ in 0..30 {
        let q = random_q(&mut seed);
        let (m0, dm) = mass_matrix_partials(&p, &q);
        assert_relative_eq!(m0, mass_matrix(&p, &q), epsilon = 0.0);
        for k in 0..4 {
            let h = 1e-6;
            let mut qp = q;
            qp[k] += h;
            let mut qm = q;
            qm[k] -= h;
            let fd = (mass_matrix(&p, &qp) - mass_matrix(&p, &qm)) / (2.0 * h);
            assert_relative_eq!(dm[k], fd, epsilon = 1e-8);
            let qd = Vector4::from_fn(|i, _| {
                let d = Dual64::from(q[i]);
                if i == k { d.derivative() } else { d }
            });
            let dual = mass_matrix(&p, &qd).map(|v| v.eps);
            assert_relative_eq!(dm[k], dual, epsilon = 1e-13);
        }
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential() {
    let p = ArmParams::default();
    let mut seed = 3;
    for _ in 0..30 {
        let q = random_q(&mut seed);
        let (_, grad) = num_dual::gradient(|q| potential_energy(&p, &q), &q);
        assert_relative_eq!(gravity(&p, &q), grad, epsilon = 1e-12);
    }
    // Horizontal straight arm: G2 = g (m2 l2/2 + m3 (l2 + l3/2) + m4 (l2 + l3 + l4/2)).
    let g = gravity(&p, &Vector4::<f64>::zeros());
    let g2 = 9.81 * (1.5 * 0.25 + 1.0 * 0.7 + 0.5 * 1.05);
    assert_relative_eq!(g[1], g2, epsilon = 1e-12);
}

#[test]
fn coriolis_matches_lagrange_and_skew_symmetry_holds() {
    let p = ArmParams::default();
    let mut seed = 17;
    for _ in 0..30 {
        let q = random_q(&mut seed);
        let qd = Vector4::from_fn(|_, _| 4.0 * (uniform(&mut seed) - 0.5));
        // dM/dt by central differences along the motion.
        let h = 1e-6;
        let m_dot = (mass_matrix(&p, &(q + qd * h)) - mass_matrix(&p, &(q - qd * h))) / (2.0 * h);
        // Lagrange: C = dM/dt q' - dT/dq, with dT/dq by dual numbers of T.
        let (_, dt_dq) = num_dual::gradient(
            |qq| kinetic_energy(&p, &qq, &qd.map(num_dual::DualVec::from_re)),
            &q,
        );
        let c = coriolis(&p, &q, &qd);
        assert_relative_eq!(c, m_dot * qd - dt_dq, epsilon = 1e-7);
        let cm = coriolis_matrix(&p, &q, &qd);
        assert_relative_eq!(cm * qd, c, epsilon = 1e-12);
        let n = m_dot - cm * 2.0;
        assert_relative_eq!(n + n.transpose(), Matrix4::zeros(), epsilon = 1e-7);
        let quad = qd.dot(&(m_dot * qd)) - 2.0 * qd.dot(&c);
        assert!(quad.abs() < 1e-7, "q'^T (dM/dt - 2C) q' = {quad}");
    }
}

fn free_arm(gravity: f64) -> ArmParams {
    ArmParams {
        viscous_friction: 0.0,
        coulomb_friction: 0.0,
        motor_inertia: [0.0; 4],
        motor_damping: [0.0; 4],
        back_emf_constant: [0.0; 4],
        gravity,
        ..ArmParams::default()
    }
}

fn energy_drift(params: ArmParams, step: f64, duration: f64) -> f64 {
    params.validate().unwrap();
    let dynamics = ArmDynamics::model(params.clone());
    let energy = |x: &SVector<f64, 8>| {
        let q = Vector4::from_fn(|i, _| x[i]);
        let qd = Vector4::from_fn(|i, _| x[i + 4]);
        kinetic_energy(&params, &q, &qd) + potential_energy(&params, &q)
    };
    let mut x = SVector::<f64, 8>::from_column_slice(&[0.3, 0.4, -0.8, 0.6, 1.0, -0.5, 1.5, -2.0]);
    let u = SVector::<f64, 4>::zeros();
    let e0 = energy(&x);
    let mut worst: f64 = 0.0;
    for _ in 0..(duration / step).round() as usize {
        x = nmpc_core::rk4(|x, u| dynamics.ode(x, u), &x, &u, step, 1);
        worst = worst.max((energy(&x) - e0).abs());
    }
    // Relative to the kinetic energy at the start (the potential's zero is arbitrary).
    let q0 = Vector4::new(0.3, 0.4, -0.8, 0.6);
    let qd0 = Vector4::new(1.0, -0.5, 1.5, -2.0);
    worst / kinetic_energy(&params, &q0, &qd0)
}

#[test]
fn free_arm_conserves_energy_without_gravity() {
    let drift = energy_drift(free_arm(0.0), 2e-3, 10.0);
    assert!(drift < 1e-8, "relative energy drift {drift}");
}

#[test]
fn free_arm_conserves_kinetic_plus_potential_energy() {
    // With gravity the free arm swings fast (it is a light triple pendulum
    // on a turntable), so RK4 needs a finer step for the same drift; the
    // drift falls as h^4, which shows that it is the integrator's and not
    // the model's.
    let fine = energy_drift(free_arm(9.81), 5e-4, 10.0);
    assert!(fine < 5e-6, "relative energy drift over 10 s: {fine}");
    let coarse = energy_drift(free_arm(9.81), 1e-3, 2.0);
    let finer = energy_drift(free_arm(9.81), 5e-4, 2.0);
    assert!(
        coarse / finer > 10.0,
        "drift over 2 s: {coarse} at 1 ms, {finer} at 0.5 ms: not fourth order"
    );
}

#[test]
fn spd_solve_matches_lu() {
    let mut seed = 23;
    for _ in 0..20 {
        let b = SMatrix::<f64, 4, 4>::from_fn(|_, _| uniform(&mut seed) - 0.5);
        let a = b * b.transpose() + SMatrix::<f64, 4, 4>::identity() * 0.1;
        let rhs = SVector::<f64, 4>::from_fn(|_, _| uniform(&mut seed));
        let x = solve_spd(&a, &rhs);
        let want = a.lu().solve(&rhs).unwrap();
        assert_relative_eq!(x, want, epsilon = 1e-10);
    }
}

#[test]
fn motor_constants_give_the_spec_numbers() {
    // robot-arm/docs/model.md#expected-behaviour: no-load speed at 24 V,
    // 17.6 deg/s on joints 1 and 2 and 175.6 deg/s on joints 3 and 4; time
    // constant 3.3 s (to one decimal: the exact values are 17.555 and
    // 175.55 deg/s).
    let p = ArmParams::default();
    let gain = p.voltage_gain();
    let damping = p.reflected_damping();
    let inertia = p.reflected_inertia();
    for (i, want) in [17.6, 17.6, 175.6, 175.6].into_iter().enumerate() {
        let speed = (24.0 * gain[i] / damping[i]).to_degrees();
        assert!((speed - want).abs() < 0.1, "joint {}: {speed} deg/s", i + 1);
        let tau = inertia[i] / damping[i];
        assert!((tau - 3.3).abs() < 0.05, "joint {}: {tau} s", i + 1);
    }
    // The ODE at that speed, joint 1 alone (M is block diagonal in joint 1):
    // the joint-1 acceleration vanishes without friction.
    let params = ArmParams {
        viscous_friction: 0.0,
        coulomb_friction: 0.0,
        ..p.clone()
    };
    let dynamics = ArmDynamics::model(params);
    let v1 = 24.0 * gain[0] / damping[0];
    let x = SVector::<f64, 8>::from_column_slice(&[0.0, 0.5, -0.5, -0.5, v1, 0.0, 0.0, 0.0]);
    let u = SVector::<f64, 4>::new(24.0, 0.0, 0.0, 0.0);
    assert!(dynamics.ode(&x, &u)[4].abs() < 1e-12);
}

#[test]
fn friction_laws() {
    let p = ArmParams::default();
    let qd = Vector4::new(1.0, -1.0, 0.0, 0.001);
    let smooth = friction(&p, &qd, FrictionLaw::Smooth);
    let sign = friction(&p, &qd, FrictionLaw::Sign);
    assert_relative_eq!(
        sign,
        Vector4::new(0.07, -0.07, 0.0, 0.00005 + 0.02),
        epsilon = 1e-15
    );
    assert_relative_eq!(smooth[0], 0.05 + 0.02 * (100f64).tanh(), epsilon = 1e-15);
    assert_relative_eq!(smooth[3], 0.00005 + 0.02 * (0.1f64).tanh(), epsilon = 1e-15);
    assert_eq!(smooth[2], 0.0);
}

#[test]
fn friction_slopes_match_the_friction_laws_by_dual_numbers() {
    let p = ArmParams::default();
    // Across the smooth law's knee (eps = 0.01 rad/s) and far out.
    for v in [
        -3.0, -0.02, -0.004, -1e-12, 0.0, 1e-12, 0.003, 0.01, 0.5, 40.0,
    ] {
        for law in [FrictionLaw::Smooth, FrictionLaw::Sign] {
            let d = friction(&p, &Vector4::repeat(Dual64::from_re(v).derivative()), law)[0];
            let (value, slope) = friction_slope(&p, v, law);
            assert_relative_eq!(value, d.re, epsilon = 1e-15, max_relative = 1e-14);
            assert_relative_eq!(slope, d.eps, epsilon = 1e-14, max_relative = 1e-13);
        }
    }
}

#[test]
fn dynamics_jacobian_matches_finite_differences() {
    let dynamics = ArmDynamics::model(ArmParams::default());
    let mut seed = 29;
    for _ in 0..10 {
        let q = random_q(&mut seed);
        let z = SVector::<f64, 12>::from_fn(|i, _| {
            if i < 4 {
                q[i]
            } else if i < 8 {
                uniform(&mut seed) - 0.5
            } else {
                48.0 * (uniform(&mut seed) - 0.5)
            }
        });
        let f = |z: SVector<num_dual::DualSVec64<12>, 12>| {
            let x = SVector::<_, 8>::from_fn(|i, _| z[i]);
            let u = SVector::<_, 4>::from_fn(|i, _| z[i + 8]);
            dynamics.ode(&x, &u)
        };
        let (_, jac): (SVector<f64, 8>, SMatrix<f64, 8, 12>) = num_dual::jacobian(f, &z);
        let fd = central_jacobian(
            |z: &SVector<f64, 12>| {
                let x = SVector::<f64, 8>::from_fn(|i, _| z[i]);
                let u = SVector::<f64, 4>::from_fn(|i, _| z[i + 8]);
                dynamics.ode(&x, &u)
            },
            &z,
            1e-6,
        );
        assert_relative_eq!(jac, fd, epsilon = 1e-6, max_relative = 1e-6);
    }
}

type Dual12 = num_dual::DualSVec64<12>;

/// `[df/dx df/du]` by num-dual over the stacked `z = (x, u)`.
fn twelve_directions(
    f: impl Fn(&SVector<Dual12, 8>, &SVector<Dual12, 4>) -> SVector<Dual12, 8>,
    x: &SVector<f64, 8>,
    u: &SVector<f64, 4>,
) -> SMatrix<f64, 8, 12> {
    let z = SVector::<f64, 12>::from_fn(|i, _| if i < 8 { x[i] } else { u[i - 8] });
    let g = |z: SVector<Dual12, 12>| {
        f(
            &SVector::from_fn(|i, _| z[i]),
            &SVector::from_fn(|i, _| z[i + 8]),
        )
    };
    num_dual::jacobian(g, &z).1
}

/// `a` and `b` against the blocks of `[A B]`, to `tol` of its largest entry.
fn assert_blocks(
    a: &SMatrix<f64, 8, 8>,
    b: &SMatrix<f64, 8, 4>,
    jac: &SMatrix<f64, 8, 12>,
    tol: f64,
) {
    let scale = jac.amax();
    assert_relative_eq!(
        *a,
        jac.fixed_columns::<8>(0).into_owned(),
        epsilon = tol * scale
    );
    assert_relative_eq!(
        *b,
        jac.fixed_columns::<4>(8).into_owned(),
        epsilon = tol * scale
    );
}

/// The structured Jacobian against num-dual over all twelve directions of
/// the plain dynamics (a second method), with both friction laws and at
/// speeds where smooth friction bends.
#[test]
fn structured_jacobian_matches_dual_numbers_over_every_direction() {
    for dynamics in [
        ArmDynamics::model(ArmParams::default()),
        ArmDynamics::plant(ArmParams::default()),
    ] {
        let mut seed = 31;
        for _ in 0..50 {
            let q = random_q(&mut seed);
            let speed = if uniform(&mut seed) < 0.5 { 0.02 } else { 3.0 };
            let z = SVector::<f64, 12>::from_fn(|i, _| {
                if i < 4 {
                    q[i]
                } else if i < 8 {
                    speed * (uniform(&mut seed) - 0.5)
                } else {
                    48.0 * (uniform(&mut seed) - 0.5)
                }
            });
            let x = SVector::<f64, 8>::from_fn(|i, _| z[i]);
            let u = SVector::<f64, 4>::from_fn(|i, _| z[i + 8]);
            let jac = twelve_directions(|x, u| dynamics.ode(x, u), &x, &u);
            let lin = dynamics.ode_jacobian(&x, &u);
            assert_relative_eq!(
                lin.derivative,
                dynamics.ode(&x, &u),
                epsilon = 1e-14,
                max_relative = 1e-14
            );
            assert_blocks(&lin.a, &lin.b, &jac, 1e-13);
        }
    }
}

/// The prediction model's linearisation (the structured Jacobian through
/// RK4) against dual numbers through the whole RK4 step.
#[test]
fn prediction_model_linearization_matches_dual_numbers_through_rk4() {
    use nmpc_core::Model;
    let model = prediction_model(ArmParams::default(), 0.5, 5).unwrap();
    let mut seed = 37;
    for _ in 0..20 {
        let q = random_q(&mut seed);
        let x = SVector::<f64, 8>::from_fn(|i, _| {
            if i < 4 {
                q[i]
            } else {
                uniform(&mut seed) - 0.5
            }
        });
        let u = SVector::<f64, 4>::from_fn(|_, _| 24.0 * (uniform(&mut seed) - 0.5));
        let jac = twelve_directions(|x, u| model.predict(x, u), &x, &u);
        let lin = model.linearize(&x, &u);
        assert_relative_eq!(
            lin.next,
            model.predict(&x, &u),
            epsilon = 1e-14,
            max_relative = 1e-14
        );
        assert_blocks(&lin.a, &lin.b, &jac, 1e-12);
    }
}

#[test]
fn prediction_model_linearization_matches_finite_differences() {
    use nmpc_core::Model;
    let model = prediction_model(ArmParams::default(), 0.5, 5).unwrap();
    let x =
        SVector::<f64, 8>::from_column_slice(&[-0.46, 1.24, -1.22, -1.22, 0.05, -0.1, 0.2, 0.1]);
    let u = SVector::<f64, 4>::new(10.0, -5.0, 3.0, -2.0);
    let lin = model.linearize(&x, &u);
    let fd_a = central_jacobian(|x: &SVector<f64, 8>| model.predict(x, &u), &x, 1e-6);
    let fd_b = central_jacobian(|u: &SVector<f64, 4>| model.predict(&x, u), &u, 1e-5);
    assert_relative_eq!(lin.a, fd_a, epsilon = 1e-6, max_relative = 1e-6);
    assert_relative_eq!(lin.b, fd_b, epsilon = 1e-6, max_relative = 1e-6);
    assert!(prediction_model(ArmParams::default(), 0.0, 5).is_err());
}

/// `q''` composed from the general pieces: `M` and `C` by the Christoffel
/// symbols of `dM/dq`, `G`, `D`, and a 4x4 Cholesky solve.
fn accelerations_by_christoffel<D: Number>(
    dynamics: &ArmDynamics,
    q: &Vector4<D>,
    qd: &Vector4<D>,
    v: &Vector4<D>,
) -> Vector4<D> {
    let p = &dynamics.params;
    let mut a = mass_matrix(p, q);
    let jr = p.reflected_inertia();
    for i in 0..4 {
        a[(i, i)] += jr[i];
    }
    let c = coriolis_matrix(p, q, qd) * qd;
    let g = gravity(p, q);
    let f = friction(p, qd, dynamics.friction);
    let (br, kv) = (p.reflected_damping(), p.voltage_gain());
    let rhs = Vector4::from_fn(|i, _| v[i] * kv[i] - qd[i] * br[i] - c[i] - g[i] - f[i]);
    solve_spd(&a, &rhs)
}

#[test]
fn structured_accelerations_match_the_christoffel_form() {
    // Unequal links and masses, so that no coefficient can stand in for another.
    let params = ArmParams {
        link_lengths: [0.3, 0.55, 0.35, 0.25],
        link_masses: [2.0, 1.7, 0.9, 0.6],
        motor_inertia: [0.2, 0.1, 0.02, 0.01],
        ..ArmParams::default()
    };
    let mut seed = 41;
    for dynamics in [
        ArmDynamics::model(params.clone()),
        ArmDynamics::plant(params),
    ] {
        for _ in 0..40 {
            let q = random_q(&mut seed);
            let qd = Vector4::from_fn(|_, _| 6.0 * (uniform(&mut seed) - 0.5));
            let v = Vector4::from_fn(|_, _| 48.0 * (uniform(&mut seed) - 0.5));
            let fast = dynamics.accelerations(&q, &qd, &v);
            let reference = accelerations_by_christoffel(&dynamics, &q, &qd, &v);
            assert_relative_eq!(fast, reference, epsilon = 1e-12, max_relative = 1e-10);
        }
    }
    // Derivatives too: every state and input direction at once.
    let dynamics = ArmDynamics::model(ArmParams::default());
    for _ in 0..10 {
        let z = SVector::<f64, 12>::from_fn(|i, _| {
            let r = uniform(&mut seed) - 0.5;
            [3.0, 3.0, 48.0][i / 4] * r
        });
        let split = |z: &SVector<num_dual::DualSVec64<12>, 12>| {
            let q = Vector4::from_fn(|i, _| z[i]);
            let qd = Vector4::from_fn(|i, _| z[i + 4]);
            let v = Vector4::from_fn(|i, _| z[i + 8]);
            (q, qd, v)
        };
        let (_, fast): (Vector4<f64>, SMatrix<f64, 4, 12>) = num_dual::jacobian(
            |z| {
                let (q, qd, v) = split(&z);
                dynamics.accelerations(&q, &qd, &v)
            },
            &z,
        );
        let (_, reference): (Vector4<f64>, SMatrix<f64, 4, 12>) = num_dual::jacobian(
            |z| {
                let (q, qd, v) = split(&z);
                accelerations_by_christoffel(&dynamics, &q, &qd, &v)
            },
            &z,
        );
        assert_relative_eq!(fast, reference, epsilon = 1e-10, max_relative = 1e-9);
    }
}

#[test]
fn smooth_sign_is_tanh_with_its_derivative() {
    for x in [-800.0, -20.0, -1.3, -1e-9, 0.0, 1e-9, 0.4, 3.0, 20.0, 800.0] {
        let v = smooth_sign(Dual64::from_re(x).derivative());
        assert_relative_eq!(
            v.re,
            f64::tanh(x),
            epsilon = 1e-15,
            epsilon = 1e-14,
            max_relative = 1e-14
        );
        let slope = 1.0 - f64::tanh(x).powi(2);
        assert_relative_eq!(v.eps, slope, epsilon = 1e-15, max_relative = 1e-13);
    }
}
