//! Rigid-body and DC-motor dynamics (described in
//! robot-arm/docs/model.md#dynamics and #motors).
//!
//! `M(q) q'' + C(q, q') + D(q') + G(q) = tau`, with the motors through their
//! gears in the symmetric form of robot-arm/docs/model.md#state-equation
//!
//! ```text
//! (diag(Jm / r^2) + M(q)) q'' = diag(KT / (Ra r)) V - diag((Bm + KE KT / Ra) / r^2) q' - C - G - D
//! ```
//!
//! `C` comes from `M` by the Christoffel symbols, with the partial derivatives
//! `dM/dq_k` written out analytically ([`mass_matrix_partials`]) so that they
//! stay exact for any [`Number`] (the tests check them against central finite
//! differences and against nested dual numbers).

use nalgebra::{SMatrix, SVector};
use std::ops::Mul;

use nmpc_core::dual::{Fwd64, seed_at};
use nmpc_core::{ContinuousLinearization, Dynamics, Number, sin_cos};

use crate::ArmParams;

/// A 4x4 matrix over `D`.
pub type Matrix4<D> = SMatrix<D, 4, 4>;
/// A 4-vector over `D`.
pub type Vector4<D> = SVector<D, 4>;

fn zero<D: Number>() -> D {
    D::from(0.0)
}

/// Sines and cosines that `M` and its partials need.
struct Trig<D> {
    s: [D; 3],       // sin(phi2), sin(phi3), sin(phi4): absolute pitch angles
    c: [D; 3],       // cos of the same
    s3: D,           // sin q3
    c3: D,           // cos q3
    s4: D,           // sin q4
    c4: D,           // cos q4
    s34: D,          // sin(q3 + q4)
    c34: D,          // cos(q3 + q4)
    r: [D; 3],       // radial distance of each rod's start from the yaw axis
    dr: [[D; 3]; 3], // dr[i][k]: d r_i / d q_{k+2}
}

impl<D: Number> Trig<D> {
    /// The plain values.
    fn re(&self) -> Trig<f64> {
        let re = |v: &[D; 3]| v.map(|x| x.re());
        Trig {
            s: re(&self.s),
            c: re(&self.c),
            s3: self.s3.re(),
            c3: self.c3.re(),
            s4: self.s4.re(),
            c4: self.c4.re(),
            s34: self.s34.re(),
            c34: self.c34.re(),
            r: re(&self.r),
            dr: self.dr.map(|row| re(&row)),
        }
    }
}

fn trig<D: Number>(params: &ArmParams, q: &Vector4<D>) -> Trig<D> {
    let [_, l2, l3, _] = params.link_lengths;
    // Three sin_cos and the angle-sum identities for the rest: the
    // trigonometry is a large part of a prediction's inner loop.
    let (s2, c2) = sin_cos(q[1]);
    let (s3, c3) = sin_cos(q[2]);
    let (s4, c4) = sin_cos(q[3]);
    let (s23, c23) = (s2 * c3 + c2 * s3, c2 * c3 - s2 * s3);
    let (s234, c234) = (s23 * c4 + c23 * s4, c23 * c4 - s23 * s4);
    let (s34, c34) = (s3 * c4 + c3 * s4, c3 * c4 - s3 * s4);
    let z = zero::<D>();
    Trig {
        s: [s2, s23, s234],
        c: [c2, c23, c234],
        s3,
        c3,
        s4,
        c4,
        s34,
        c34,
        r: [z, c2 * l2, c2 * l2 + c23 * l3],
        dr: [
            [z, z, z],
            [-s2 * l2, z, z],
            [-s2 * l2 - s23 * l3, -s23 * l3, z],
        ],
    }
}

/// The pitch block of `M` (rows and columns of joints 2..4) as
/// `A + c3 P3 + c34 P34 + c4 P4` (robot-arm/docs/model.md#mass-matrix): the
/// constant part
/// `A = [[a22, a23, a24], [a23, a23, a24], [a24, a24, a24]]` and the
/// constant patterns
/// `P3 = b3 [[1, 1/2, 0], [1/2, 0, 0], [0, 0, 0]]`,
/// `P34 = b34 [[1, 1/2, 1/2], [1/2, 0, 0], [1/2, 0, 0]]`,
/// `P4 = b4 [[1, 1, 1/2], [1, 1, 1/2], [1/2, 1/2, 0]]`.
struct Pitch {
    a22: f64,
    a23: f64,
    a24: f64,
    b3: f64,
    b34: f64,
    b4: f64,
}

impl Pitch {
    fn new(params: &ArmParams) -> Self {
        let [_, l2, l3, l4] = params.link_lengths;
        let [_, m2, m3, m4] = params.link_masses;
        Self {
            a22: m2 * l2 * l2 / 3.0
                + m3 * (l2 * l2 + l3 * l3 / 3.0)
                + m4 * (l2 * l2 + l3 * l3 + l4 * l4 / 3.0),
            a23: m3 * l3 * l3 / 3.0 + m4 * (l3 * l3 + l4 * l4 / 3.0),
            a24: m4 * l4 * l4 / 3.0,
            b3: m3 * l2 * l3 + 2.0 * m4 * l2 * l3,
            b34: m4 * l2 * l4,
            b4: m4 * l3 * l4,
        }
    }

    /// The block's upper triangle `[m22, m23, m24, m33, m34, m44]`.
    fn block<D: Number>(&self, t: &Trig<D>) -> [D; 6] {
        let (c3, c34, c4) = (t.c3, t.c34, t.c4);
        [
            c3 * self.b3 + c34 * self.b34 + c4 * self.b4 + self.a22,
            c3 * (self.b3 / 2.0) + c34 * (self.b34 / 2.0) + c4 * self.b4 + self.a23,
            c34 * (self.b34 / 2.0) + c4 * (self.b4 / 2.0) + self.a24,
            c4 * self.b4 + self.a23,
            c4 * (self.b4 / 2.0) + self.a24,
            D::from(self.a24),
        ]
    }
}

/// The yaw inertia `M11 = J1 + sum_i m_i (r_i^2 + r_i l_i cos phi_i +
/// l_i^2 cos^2 phi_i / 3)` and its partials along q2, q3, q4 (`phi_i`
/// depends on q2..q_i, `r_i` on q2..q_{i-1}).
fn yaw_inertia<D: Number>(params: &ArmParams, t: &Trig<D>) -> (D, [D; 3]) {
    let [_, l2, l3, l4] = params.link_lengths;
    let [_, m2, m3, m4] = params.link_masses;
    let (l, m) = ([l2, l3, l4], [m2, m3, m4]);
    let mut m11 = D::from(params.base_inertia);
    let mut dm11 = [zero::<D>(); 3];
    for i in 0..3 {
        let (r, c, s, li) = (t.r[i], t.c[i], t.s[i], l[i]);
        let mut rod = c * c * (li * li / 3.0);
        let mut d_c = c * (2.0 * li * li / 3.0);
        // The first rod starts on the yaw axis (r = 0): its terms in r are
        // left out rather than computed as zeros on every dual direction.
        if i > 0 {
            rod = r * r + r * c * li + rod;
            d_c = r * li + d_c;
        }
        m11 += rod * m[i];
        // d/dq_k of the rod's term: r (through q2..q_{i+1}) and cos(phi_i)
        // (through q2..q_{i+2}) both move; `d_c` is the coefficient of dc.
        for (k, dm) in dm11.iter_mut().enumerate().take(i + 1) {
            let mut term = -(d_c * s);
            if k < i {
                // The coefficient of dr.
                term += (r * 2.0 + c * li) * t.dr[i][k];
            }
            *dm += term * m[i];
        }
    }
    (m11, dm11)
}

fn mass_from_trig<D: Number>(params: &ArmParams, t: &Trig<D>) -> Matrix4<D> {
    let (m11, _) = yaw_inertia(params, t);
    let [m22, m23, m24, m33, m34, m44] = Pitch::new(params).block(t);
    let z = zero::<D>();
    Matrix4::new(
        m11, z, z, z, //
        z, m22, m23, m24, //
        z, m23, m33, m34, //
        z, m24, m34, m44,
    )
}

/// The rigid-body inertia matrix `M(q)` (kg m^2), without the motors'
/// reflected inertia (robot-arm/docs/model.md#mass-matrix).
pub fn mass_matrix<D: Number>(params: &ArmParams, q: &Vector4<D>) -> Matrix4<D> {
    mass_from_trig(params, &trig(params, q))
}

/// `M(q)` and its exact partial derivatives `dM/dq_k`, `k = 1..4` (index
/// `k - 1`; `dM/dq1 = 0` since nothing depends on the yaw angle).
pub fn mass_matrix_partials<D: Number>(
    params: &ArmParams,
    q: &Vector4<D>,
) -> (Matrix4<D>, [Matrix4<D>; 4]) {
    let t = trig(params, q);
    let mass = mass_from_trig(params, &t);
    let Pitch { b3, b34, b4, .. } = Pitch::new(params);
    let mut d = [Matrix4::<D>::zeros(); 4];
    let (_, dm11) = yaw_inertia(params, &t);
    for (k, v) in dm11.into_iter().enumerate() {
        d[k + 1][(0, 0)] = v;
    }
    let set_sym = |mat: &mut Matrix4<D>, i: usize, j: usize, v: D| {
        mat[(i, j)] = v;
        mat[(j, i)] = v;
    };
    // d/dq3: c3 -> -s3, c34 -> -s34.
    let d3 = &mut d[2];
    set_sym(d3, 1, 1, -(t.s3 * b3 + t.s34 * b34));
    set_sym(d3, 1, 2, -(t.s3 * (b3 / 2.0) + t.s34 * (b34 / 2.0)));
    set_sym(d3, 1, 3, -(t.s34 * (b34 / 2.0)));
    // d/dq4: c34 -> -s34, c4 -> -s4.
    let d4 = &mut d[3];
    set_sym(d4, 1, 1, -(t.s34 * b34 + t.s4 * b4));
    set_sym(d4, 1, 2, -(t.s34 * (b34 / 2.0) + t.s4 * b4));
    set_sym(d4, 1, 3, -(t.s34 * (b34 / 2.0) + t.s4 * (b4 / 2.0)));
    set_sym(d4, 2, 2, -(t.s4 * b4));
    set_sym(d4, 2, 3, -(t.s4 * (b4 / 2.0)));
    (mass, d)
}

/// `G` from the absolute pitch angles' cosines.
fn gravity_from_trig<D: Number>(params: &ArmParams, t: &Trig<D>) -> Vector4<D> {
    let [_, l2, l3, l4] = params.link_lengths;
    let [_, m2, m3, m4] = params.link_masses;
    let g = params.gravity;
    let g4 = t.c[2] * (g * m4 * l4 / 2.0);
    let g3 = t.c[1] * (g * (m3 * l3 / 2.0 + m4 * l3)) + g4;
    let g2 = t.c[0] * (g * (m2 * l2 / 2.0 + m3 * l2 + m4 * l2)) + g3;
    Vector4::new(zero(), g2, g3, g4)
}

/// The gravity torques `G(q) = dV/dq`, N m (robot-arm/docs/model.md#gravity).
pub fn gravity<D: Number>(params: &ArmParams, q: &Vector4<D>) -> Vector4<D> {
    gravity_from_trig(params, &trig(params, q))
}

/// The potential energy `V = sum_i m_i g z_ci` of links 2-4 (J; the column's
/// is constant and left out).
pub fn potential_energy<D: Number>(params: &ArmParams, q: &Vector4<D>) -> D {
    let [_, l2, l3, l4] = params.link_lengths;
    let [_, m2, m3, m4] = params.link_masses;
    let g = params.gravity;
    let z2 = q[1].sin() * l2;
    let z3 = (q[1] + q[2]).sin() * l3;
    let z4 = (q[1] + q[2] + q[3]).sin() * l4;
    (z2 * (m2 / 2.0) + (z2 + z3 * 0.5) * m3 + (z2 + z3 + z4 * 0.5) * m4) * g
}

/// The kinetic energy `q'^T M(q) q' / 2` of the links (J), without the motors.
pub fn kinetic_energy<D: Number>(params: &ArmParams, q: &Vector4<D>, qd: &Vector4<D>) -> D {
    let m = mass_matrix(params, q);
    (m * qd).dot(qd) * 0.5
}

/// The Christoffel matrix `C(q, q')` with `C_ij = sum_k Gamma_ijk q'_k`, so that
/// the centrifugal and Coriolis torques are `C(q, q') q'` and
/// `dM/dt - 2 C(q, q')` is skew-symmetric.
pub fn coriolis_matrix<D: Number>(
    params: &ArmParams,
    q: &Vector4<D>,
    qd: &Vector4<D>,
) -> Matrix4<D> {
    let (_, dm) = mass_matrix_partials(params, q);
    Matrix4::from_fn(|i, j| {
        let mut v = zero::<D>();
        for k in 0..4 {
            // Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2
            v += (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k] * 0.5;
        }
        v
    })
}

/// The centrifugal and Coriolis torques `C_i = sum_{j,k} Gamma_ijk q'_j q'_k`,
/// N m, computed as `dM/dt q' - (1/2) d(q'^T M q')/dq` (the same sum,
/// regrouped).
pub fn coriolis<D: Number>(params: &ArmParams, q: &Vector4<D>, qd: &Vector4<D>) -> Vector4<D> {
    let (_, dm) = mass_matrix_partials(params, q);
    coriolis_from_partials(&dm, qd)
}

fn coriolis_from_partials<D: Number>(dm: &[Matrix4<D>; 4], qd: &Vector4<D>) -> Vector4<D> {
    let mut m_dot = Matrix4::<D>::zeros();
    for k in 1..4 {
        m_dot += dm[k] * qd[k];
    }
    let first = m_dot * qd;
    Vector4::from_fn(|i, _| first[i] - (dm[i] * qd).dot(qd) * 0.5)
}

/// How Coulomb friction's sign is computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FrictionLaw {
    /// `Dd tanh(q' / eps)`, smooth, for the prediction model (derivatives exist).
    #[default]
    Smooth,
    /// `Dd sgn(q')`, exact, with `sgn(0) = 0`, for a simulated plant.
    Sign,
}

/// The joint friction torques `D_i = Dv q'_i + Dd sgn(q'_i)` (paper Eq. 6), N m.
pub fn friction<D: Number>(params: &ArmParams, qd: &Vector4<D>, law: FrictionLaw) -> Vector4<D> {
    qd.map(|v| {
        let sign = match law {
            FrictionLaw::Smooth => smooth_sign(v / params.friction_smoothing),
            FrictionLaw::Sign => D::from(sign_of(v.re())),
        };
        v * params.viscous_friction + sign * params.coulomb_friction
    })
}

/// `sgn(v)`, with `sgn(0) = 0`.
fn sign_of(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `tanh(x)` as `(1 - e) / (1 + e)` with `e = exp(-2 |x|)`: exact for any
/// [`Number`] and one exponential instead of the `sinh / cosh` (four) of the
/// generic `tanh`, which dominated the dual-number dynamics.
fn smooth_sign<D: Number>(x: D) -> D {
    tanh_parts(x).1
}

/// `(e, tanh(x))` with `e = exp(-2 |x|)`, as [`smooth_sign`] computes them.
fn tanh_parts<D: Number>(x: D) -> (D, D) {
    if x.re() >= 0.0 {
        let e = (x * -2.0).exp();
        (e, (-e + 1.0) / (e + 1.0))
    } else {
        let e = (x * 2.0).exp();
        (e, (e - 1.0) / (e + 1.0))
    }
}

/// One joint's friction torque at velocity `v` and its slope `dD/dv`, in
/// plain `f64` (the sign law's slope is its viscous part, as a dual number
/// gives it). Each joint's friction depends on its own velocity alone, so
/// the Jacobian needs only these diagonal slopes, not dual numbers over all
/// four velocities.
fn friction_slope(params: &ArmParams, v: f64, law: FrictionLaw) -> (f64, f64) {
    let (sign, dsign) = match law {
        FrictionLaw::Smooth => {
            let eps = params.friction_smoothing;
            let (sign, slope) = smooth_sign_slope(v / eps);
            (sign, slope / eps)
        }
        FrictionLaw::Sign => (sign_of(v), 0.0),
    };
    (
        v * params.viscous_friction + sign * params.coulomb_friction,
        params.viscous_friction + dsign * params.coulomb_friction,
    )
}

/// [`smooth_sign`] in `f64` with its derivative `1 - tanh^2 = 4 e / (1 + e)^2`,
/// `e = exp(-2 |x|)`, accurate where `tanh` is near one.
fn smooth_sign_slope(x: f64) -> (f64, f64) {
    let (e, sign) = tanh_parts(x);
    let d = e + 1.0;
    (sign, 4.0 * e / (d * d))
}

/// The centrifugal and Coriolis torques from the pitch block's constant
/// patterns: with `w = (q2', q3', q4')`, `dM_b/dt w` and `w' dM_b/dq w` need
/// only `P3 w`, `P34 w`, `P4 w`. The angles' terms (`T`) and the velocities
/// (`D`) may be different number types, so that the velocities' derivatives
/// can be taken at plain `f64` angles.
fn coriolis_terms<T: Number, D: Number + Mul<T, Output = D>>(
    pitch: &Pitch,
    t: &Trig<T>,
    dm11: &[T; 3],
    qd: &Vector4<D>,
) -> [D; 4] {
    let Pitch { b3, b34, b4, .. } = *pitch;
    let w = [qd[1], qd[2], qd[3]];
    // P3 w's third entry is zero and left out.
    let p3w = [w[0] * b3 + w[1] * (b3 / 2.0), w[0] * (b3 / 2.0)];
    let half34 = w[0] * (b34 / 2.0);
    let p34w = [w[0] * b34 + (w[1] + w[2]) * (b34 / 2.0), half34, half34];
    let w01 = w[0] + w[1];
    let p4w = [
        w01 * b4 + w[2] * (b4 / 2.0),
        w01 * b4 + w[2] * (b4 / 2.0),
        w01 * (b4 / 2.0),
    ];
    let dot = |a: &[D; 3]| w[0] * a[0] + w[1] * a[1] + w[2] * a[2];
    let (wp3w, wp34w, wp4w) = (w[0] * p3w[0] + w[1] * p3w[1], dot(&p34w), dot(&p4w));
    // dB/dt w, with dc3/dt = -s3 q3', dc34/dt = -s34 (q3' + q4'), dc4/dt = -s4 q4'.
    let k3 = w[1] * t.s3;
    let k34 = (w[1] + w[2]) * t.s34;
    let k4 = w[2] * t.s4;
    let bdot_w: [D; 3] = [
        -(k3 * p3w[0] + k34 * p34w[0] + k4 * p4w[0]),
        -(k3 * p3w[1] + k34 * p34w[1] + k4 * p4w[1]),
        -(k34 * p34w[2] + k4 * p4w[2]),
    ];
    // (1/2) w^T dB/dq_i w for q3 and q4 (zero for q2).
    let half_quad = [
        -(wp3w * t.s3 + wp34w * t.s34) * 0.5,
        -(wp34w * t.s34 + wp4w * t.s4) * 0.5,
    ];
    let qd1_sq_half = qd[0] * qd[0] * 0.5;
    let m11_dot = w[0] * dm11[0] + w[1] * dm11[1] + w[2] * dm11[2];
    [
        m11_dot * qd[0],
        bdot_w[0] - qd1_sq_half * dm11[0],
        bdot_w[1] - half_quad[0] - qd1_sq_half * dm11[1],
        bdot_w[2] - half_quad[1] - qd1_sq_half * dm11[2],
    ]
}

/// Solves `(diag(Jr) + M) q'' = rhs`: the yaw row alone (`M1j = 0`), then
/// the pitch block (its upper triangle `block`) by a 3x3 LDL^T.
fn solve_mass<D: Number>(m11: D, block: [D; 6], jr: &[f64; 4], rhs: [D; 4]) -> Vector4<D> {
    let qdd1 = rhs[0] / (m11 + jr[0]);
    let [m22, s01, s02, m33, s12, m44] = block;
    let (s00, s11, s22) = (m22 + jr[1], m33 + jr[2], m44 + jr[3]);
    let d0 = s00;
    let (l10, l20) = (s01 / d0, s02 / d0);
    let d1 = s11 - l10 * s01;
    let e21 = s12 - l20 * s01;
    let l21 = e21 / d1;
    let d2 = s22 - l20 * s02 - l21 * e21;
    let y0 = rhs[1];
    let y1 = rhs[2] - l10 * y0;
    let y2 = rhs[3] - l20 * y0 - l21 * y1;
    let x2 = y2 / d2;
    let x1 = y1 / d1 - l21 * x2;
    let x0 = y0 / d0 - l10 * x1 - l20 * x2;
    Vector4::new(qdd1, x0, x1, x2)
}

/// `diag(Jr) + M` factored once in `f64` (the yaw row's reciprocal and the
/// pitch block's LDL^T with reciprocal pivots), for many right-hand sides.
struct MassFactor {
    inv_yaw: f64,
    inv_d: [f64; 3],
    l: [f64; 3],
}

impl MassFactor {
    fn new(m11: f64, block: [f64; 6], jr: &[f64; 4]) -> Self {
        let [m22, s01, s02, m33, s12, m44] = block;
        let d0 = m22 + jr[1];
        let (l10, l20) = (s01 / d0, s02 / d0);
        let d1 = m33 + jr[2] - l10 * s01;
        let e21 = s12 - l20 * s01;
        let l21 = e21 / d1;
        let d2 = m44 + jr[3] - l20 * s02 - l21 * e21;
        Self {
            inv_yaw: 1.0 / (m11 + jr[0]),
            inv_d: [1.0 / d0, 1.0 / d1, 1.0 / d2],
            l: [l10, l20, l21],
        }
    }

    fn solve(&self, rhs: [f64; 4]) -> [f64; 4] {
        let [l10, l20, l21] = self.l;
        let y0 = rhs[1];
        let y1 = rhs[2] - l10 * y0;
        let y2 = rhs[3] - l20 * y0 - l21 * y1;
        let x2 = y2 * self.inv_d[2];
        let x1 = y1 * self.inv_d[1] - l21 * x2;
        let x0 = y0 * self.inv_d[0] - l10 * x1 - l20 * x2;
        [rhs[0] * self.inv_yaw, x0, x1, x2]
    }
}

/// Solves `A x = b` for a symmetric positive definite `A` by Cholesky, over any
/// [`Number`]. A matrix that is not positive definite gives NaN entries.
pub fn solve_spd<D: Number, const N: usize>(
    a: &SMatrix<D, N, N>,
    b: &SVector<D, N>,
) -> SVector<D, N> {
    let mut l = SMatrix::<D, N, N>::zeros();
    for j in 0..N {
        let mut diag = a[(j, j)];
        for k in 0..j {
            diag -= l[(j, k)] * l[(j, k)];
        }
        let ljj = diag.sqrt();
        l[(j, j)] = ljj;
        for i in j + 1..N {
            let mut v = a[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / ljj;
        }
    }
    // L y = b, then L^T x = y.
    let mut y = *b;
    for i in 0..N {
        for k in 0..i {
            let t = l[(i, k)] * y[k];
            y[i] -= t;
        }
        y[i] /= l[(i, i)];
    }
    let mut x = y;
    for i in (0..N).rev() {
        for k in i + 1..N {
            let t = l[(k, i)] * x[k];
            x[i] -= t;
        }
        x[i] /= l[(i, i)];
    }
    x
}

/// The arm with its motors as continuous dynamics `x' = f(x, u)`: state
/// `x = [q1..q4, q'1..q'4]` (rad, rad/s), input `u = [V1..V4]` (V).
///
/// The same type serves the prediction model ([`ArmDynamics::model`], smooth
/// friction) and the simulated plant ([`ArmDynamics::plant`], exact sign
/// friction, possibly other parameters: model mismatch).
#[derive(Clone, Debug, PartialEq)]
pub struct ArmDynamics {
    /// The physical parameters.
    pub params: ArmParams,
    /// How Coulomb friction's sign is computed.
    pub friction: FrictionLaw,
}

impl ArmDynamics {
    /// The prediction model's dynamics: smooth friction.
    pub fn model(params: ArmParams) -> Self {
        Self {
            params,
            friction: FrictionLaw::Smooth,
        }
    }

    /// A simulated plant's dynamics: exact sign friction.
    pub fn plant(params: ArmParams) -> Self {
        Self {
            params,
            friction: FrictionLaw::Sign,
        }
    }

    /// The joint accelerations `q''` (rad/s^2) at joint angles `q`, velocities
    /// `qd` and voltages `v`.
    ///
    /// This is the prediction's inner loop (a hundred evaluations on dual
    /// numbers per linearisation), so it is written for the arm's structure
    /// rather than through [`mass_matrix_partials`] and [`coriolis`]: the yaw
    /// row decouples (`M1j = 0`), the pitch block is
    /// `A + c3 P3 + c34 P34 + c4 P4` with constant `P`s, so `C` needs only
    /// three small products, and the solve is one division and a 3x3 LDL^T.
    /// A test checks it against the general Christoffel form.
    pub fn accelerations<D: Number>(
        &self,
        q: &Vector4<D>,
        qd: &Vector4<D>,
        v: &Vector4<D>,
    ) -> Vector4<D> {
        let p = &self.params;
        let t = trig(p, q);
        let (m11, dm11) = yaw_inertia(p, &t);
        let pitch = Pitch::new(p);
        let coriolis = coriolis_terms(&pitch, &t, &dm11, qd);
        let gravity = gravity_from_trig(p, &t);
        let f = friction(p, qd, self.friction);
        let jr = p.reflected_inertia();
        let br = p.reflected_damping();
        let kv = p.voltage_gain();
        let rhs: [D; 4] =
            std::array::from_fn(|i| v[i] * kv[i] - qd[i] * br[i] - coriolis[i] - gravity[i] - f[i]);
        solve_mass(m11, pitch.block(&t), &jr, rhs)
    }

    /// `x' = f(x, u)` and its Jacobians, by the arm's structure: `q''`
    /// depends on the voltages linearly and on the velocities only through
    /// the centrifugal, Coriolis and friction torques, so dual numbers run
    /// over the three pitch angles alone (through everything; nothing
    /// depends on the yaw angle) and over the four velocities through the
    /// centrifugal and Coriolis torques (each joint's friction slope is
    /// taken in plain `f64`); the mass matrix is solved for the rest in
    /// plain `f64`. The prediction model's derive carries it
    /// through RK4 ([`nmpc_core::rk4_linearization`]); a test checks it
    /// against dual numbers over all twelve directions. Its value is
    /// [`ArmDynamics::ode`]'s to rounding (a dual number divides by
    /// multiplying with the reciprocal).
    pub fn ode_jacobian(
        &self,
        x: &SVector<f64, 8>,
        u: &SVector<f64, 4>,
    ) -> ContinuousLinearization<8, 4> {
        type F3 = Fwd64<3>;
        let p = &self.params;
        let q = Vector4::from_fn(|i, _| x[i]);
        let qd = Vector4::from_fn(|i, _| x[i + 4]);
        let pitch = Pitch::new(p);
        let jr = p.reflected_inertia();
        let br = p.reflected_damping();
        let kv = p.voltage_gain();
        // The pitch angles q2..q4 seeded (nothing depends on the yaw
        // angle): the mass matrix, gravity and the Coriolis terms move; the
        // velocities' own torques do not.
        let qs = Vector4::from_fn(|i, _| match i {
            0 => F3::from_re(q[0]),
            _ => F3::seeded(q[i], i - 1),
        });
        let t = trig(p, &qs);
        let (m11, dm11) = yaw_inertia(p, &t);
        let block = pitch.block(&t);
        let coriolis = coriolis_terms(&pitch, &t, &dm11, &qd.map(F3::from_re));
        let gravity = gravity_from_trig(p, &t);
        // The velocities seeded, at plain angles: Coriolis (friction has
        // its per-joint slopes).
        let t0 = t.re();
        let dm11_0 = dm11.map(|v| v.re);
        let w = seed_at::<4, 4>(&qd, 0);
        let coriolis_w = coriolis_terms(&pitch, &t0, &dm11_0, &w);
        let f: [(f64, f64); 4] = std::array::from_fn(|i| friction_slope(p, qd[i], self.friction));
        let rhs: [F3; 4] = std::array::from_fn(|i| {
            F3::from_re(u[i] * kv[i] - qd[i] * br[i]) - coriolis[i] - gravity[i] - f[i].0
        });
        let by_q = solve_mass(m11, block, &jr, rhs);
        let mass = MassFactor::new(m11.re, block.map(|v| v.re), &jr);
        let mut a = SMatrix::<f64, 8, 8>::zeros();
        let mut b = SMatrix::<f64, 8, 4>::zeros();
        let mut derivative = SVector::<f64, 8>::zeros();
        for i in 0..4 {
            a[(i, i + 4)] = 1.0;
            derivative[i] = qd[i];
            derivative[i + 4] = by_q[i].re;
            for j in 1..4 {
                a[(i + 4, j)] = by_q[i].eps.0[j - 1];
            }
        }
        for j in 0..4 {
            // Column j of d rhs / d q' and of d rhs / d v, through the mass
            // matrix.
            let drhs: [f64; 4] = std::array::from_fn(|i| {
                let own = if i == j { br[i] + f[i].1 } else { 0.0 };
                -own - coriolis_w[i].eps.0[j]
            });
            let col = mass.solve(drhs);
            let mut unit = [0.0; 4];
            unit[j] = kv[j];
            let colv = mass.solve(unit);
            for i in 0..4 {
                a[(i + 4, j + 4)] = col[i];
                b[(i + 4, j)] = colv[i];
            }
        }
        ContinuousLinearization { derivative, a, b }
    }

    /// `x' = [q', q'']`, the same as [`Dynamics::derivative`], as an inherent
    /// generic function.
    pub fn ode<D: Number>(&self, x: &SVector<D, 8>, u: &SVector<D, 4>) -> SVector<D, 8> {
        let q = Vector4::from_fn(|i, _| x[i]);
        let qd = Vector4::from_fn(|i, _| x[i + 4]);
        let qdd = self.accelerations(&q, &qd, u);
        SVector::<D, 8>::from_fn(|i, _| if i < 4 { qd[i] } else { qdd[i - 4] })
    }
}

impl Dynamics<8, 4> for ArmDynamics {
    fn derivative<D: Number>(&self, x: &SVector<D, 8>, u: &SVector<D, 4>) -> SVector<D, 8> {
        self.ode(x, u)
    }
}

/// The prediction model: the arm's dynamics discretised over one sample by
/// RK4 with `substeps` steps, derived with `#[derive(Model)]`; its exact
/// Jacobians come from [`ArmDynamics::ode_jacobian`] carried through the RK4
/// stages (the derive's `jacobian` key), which is cheaper than dual numbers
/// over all 12 state and input directions.
#[derive(Clone, Debug, PartialEq, nmpc_core::Model)]
#[model(
    states = 8,
    inputs = 4,
    dynamics = ode,
    integrator = rk4,
    substeps = self.substeps,
    sample_time = self.sample_time,
    jacobian = ode_jacobian
)]
pub struct ServoArm {
    /// The continuous dynamics (smooth friction for the prediction).
    pub dynamics: ArmDynamics,
    /// The sampling time `T`, s.
    pub sample_time: f64,
    /// RK4 steps per sample.
    pub substeps: usize,
}

impl ServoArm {
    fn ode<D: Number>(&self, x: &SVector<D, 8>, u: &SVector<D, 4>) -> SVector<D, 8> {
        self.dynamics.ode(x, u)
    }

    fn ode_jacobian(
        &self,
        x: &SVector<f64, 8>,
        u: &SVector<f64, 4>,
    ) -> ContinuousLinearization<8, 4> {
        self.dynamics.ode_jacobian(x, u)
    }
}

/// The prediction model (robot-arm/docs/model.md#discretisation):
/// [`ArmDynamics::model`] discretised over `sample_time` seconds by RK4 with
/// `substeps` steps (scenarios default to 5).
///
/// # Errors
/// [`nmpc_core::Error::InvalidSetting`] for a non-positive sampling time or
/// zero substeps.
pub fn prediction_model(
    params: ArmParams,
    sample_time: f64,
    substeps: usize,
) -> Result<ServoArm, nmpc_core::Error> {
    // The same checks as any discretisation.
    nmpc_core::Integrator::Rk4 { substeps }.validate()?;
    if !(sample_time.is_finite() && sample_time > 0.0) {
        return Err(nmpc_core::Error::InvalidSetting {
            name: "sample_time",
            value: sample_time.to_string(),
            reason: "the sampling time must be positive and finite",
        });
    }
    Ok(ServoArm {
        dynamics: ArmDynamics::model(params),
        sample_time,
        substeps,
    })
}

#[cfg(test)]
mod tests;
