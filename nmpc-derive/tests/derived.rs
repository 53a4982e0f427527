//! Behaviour of derived models: predictions against the same model written by
//! hand, Jacobians against num-dual called directly and against central finite
//! differences, and every integrator and attribute form.

use approx::assert_relative_eq;
use nmpc_core::nalgebra::{SMatrix, SVector};
use nmpc_core::num_dual::{DualNum, DualSVec64, jacobian};
use nmpc_core::{Dynamics, Model, Number};
use proptest::prelude::*;

/// Cart-pole parameters (Barto, Sutton and Anderson 1983, frictionless).
#[derive(Clone, Copy, Debug)]
struct CartPoleParameters {
    cart_mass: f64,
    pole_mass: f64,
    half_length: f64,
    gravity: f64,
}

const PARAMETERS: CartPoleParameters = CartPoleParameters {
    cart_mass: 1.0,
    pole_mass: 0.1,
    half_length: 0.5,
    gravity: 9.81,
};

/// The cart-pole's continuous dynamics, shared by the derived and the
/// hand-written model. State: position, angle from upright, their rates.
fn cart_pole<D: Number>(
    p: &CartPoleParameters,
    x: &SVector<D, 4>,
    u: &SVector<D, 1>,
) -> SVector<D, 4> {
    let (theta, velocity, rate) = (x[1], x[2], x[3]);
    let (sin, cos) = (theta.sin(), theta.cos());
    let total_mass = p.cart_mass + p.pole_mass;
    let pole_moment = p.pole_mass * p.half_length;
    let push = (u[0] + sin * rate * rate * pole_moment) / total_mass;
    let angular_acceleration = (sin * p.gravity - cos * push)
        / ((cos * cos * (-p.pole_mass / total_mass) + 4.0 / 3.0) * p.half_length);
    let acceleration = push - cos * angular_acceleration * (pole_moment / total_mass);
    SVector::from([velocity, rate, acceleration, angular_acceleration])
}

/// Derived: RK4, five substeps, the sample time from the field `sample_time`.
#[derive(Model)]
#[model(states = 4, inputs = 1, dynamics = ode, integrator = rk4, substeps = 5)]
struct DerivedCartPole {
    parameters: CartPoleParameters,
    sample_time: f64,
}

impl DerivedCartPole {
    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 1>) -> SVector<D, 4> {
        cart_pole(&self.parameters, x, u)
    }
}

/// The same model by hand, with the trait's default (two-pass) `linearize`.
struct HandCartPole {
    parameters: CartPoleParameters,
    sample_time: f64,
}

impl Model<4, 1> for HandCartPole {
    fn sample_time(&self) -> f64 {
        self.sample_time
    }

    fn predict<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 1>) -> SVector<D, 4> {
        nmpc_core::rk4(
            |x, u| cart_pole(&self.parameters, x, u),
            x,
            u,
            self.sample_time,
            5,
        )
    }
}

const DERIVED: DerivedCartPole = DerivedCartPole {
    parameters: PARAMETERS,
    sample_time: 0.05,
};
const HAND: HandCartPole = HandCartPole {
    parameters: PARAMETERS,
    sample_time: 0.05,
};

/// A state and an input from proptest's ranges, around the upright pole.
fn point() -> impl Strategy<Value = (SVector<f64, 4>, SVector<f64, 1>)> {
    (
        -2.0..2.0f64,
        -1.0..1.0f64,
        -3.0..3.0f64,
        -3.0..3.0f64,
        -10.0..10.0f64,
    )
        .prop_map(|(p, theta, v, w, force)| {
            (SVector::from([p, theta, v, w]), SVector::from([force]))
        })
}

/// `[A B]` by central differences of `predict` with step `h` in each of the
/// five directions.
fn central_differences(
    model: &impl Model<4, 1>,
    x: &SVector<f64, 4>,
    u: &SVector<f64, 1>,
) -> SMatrix<f64, 4, 5> {
    let h = 1e-6;
    let mut jac = SMatrix::<f64, 4, 5>::zeros();
    for j in 0..5 {
        let shifted = |sign: f64| {
            let (mut x, mut u) = (*x, *u);
            if j < 4 {
                x[j] += sign * h;
            } else {
                u[0] += sign * h;
            }
            model.predict(&x, &u)
        };
        jac.set_column(j, &((shifted(1.0) - shifted(-1.0)) / (2.0 * h)));
    }
    jac
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The derived one-pass Jacobian agrees with `num_dual::jacobian` over the
    /// stacked vector `z = (x, u)` of the same step function, and with
    /// central differences.
    #[test]
    fn jacobians_match_num_dual_and_finite_differences((x, u) in point()) {
        let linear = DERIVED.linearize(&x, &u);

        let (next, reference) = jacobian(
            |z: SVector<DualSVec64<5>, 5>| {
                let x = z.fixed_rows::<4>(0).into_owned();
                let u = z.fixed_rows::<1>(4).into_owned();
                DERIVED.predict(&x, &u)
            },
            &SVector::<f64, 5>::from([x[0], x[1], x[2], x[3], u[0]]),
        );
        // Same arithmetic, seeded differently: equal to rounding.
        assert_relative_eq!(linear.next, next, max_relative = 1e-14);
        assert_relative_eq!(linear.a, reference.fixed_columns::<4>(0).into_owned(), epsilon = 1e-12, max_relative = 1e-12);
        assert_relative_eq!(linear.b, reference.fixed_columns::<1>(4).into_owned(), epsilon = 1e-12, max_relative = 1e-12);

        // Central differences: truncation O(h^2) and rounding O(eps / h),
        // both far below 1e-6 for h = 1e-6 and this smooth model.
        let differences = central_differences(&DERIVED, &x, &u);
        assert_relative_eq!(linear.a, differences.fixed_columns::<4>(0).into_owned(), epsilon = 1e-6, max_relative = 1e-6);
        assert_relative_eq!(linear.b, differences.fixed_columns::<1>(4).into_owned(), epsilon = 1e-6, max_relative = 1e-6);
    }

    /// The derived model predicts exactly what the hand-written one does: the
    /// expansion calls `nmpc_core::rk4` with the same closure, step and count.
    #[test]
    fn derived_equals_hand_written((x, u) in point()) {
        prop_assert_eq!(DERIVED.predict(&x, &u), HAND.predict(&x, &u));
        prop_assert_eq!(DERIVED.sample_time(), HAND.sample_time());
        let derived = DERIVED.linearize(&x, &u);
        let hand = HAND.linearize(&x, &u);
        prop_assert_eq!(derived.next, hand.next);
        // One pass over five directions or two passes over four and one: each
        // derivative component goes through the same operations.
        assert_relative_eq!(derived.a, hand.a, epsilon = 1e-14, max_relative = 1e-14);
        assert_relative_eq!(derived.b, hand.b, epsilon = 1e-14, max_relative = 1e-14);
    }
}

#[test]
fn dynamics_impl_calls_the_method() {
    let x = SVector::from([0.1, 0.2, 0.3, 0.4]);
    let u = SVector::from([1.5]);
    assert_eq!(
        <DerivedCartPole as Dynamics<4, 1>>::derivative(&DERIVED, &x, &u),
        cart_pole(&PARAMETERS, &x, &u)
    );
}

/// A damped oscillator `x'' = -k x - c x' + u`: explicit Euler with a run-time
/// number of substeps, the sample time from an associated constant, and the
/// method bound written with `DualNum` directly.
#[derive(Model)]
#[model(
    states = 2,
    inputs = 1,
    dynamics = Self::oscillator,
    integrator = euler,
    substeps = self.substeps,
    sample_time = Self::SAMPLE_TIME
)]
struct Oscillator {
    stiffness: f64,
    damping: f64,
    substeps: usize,
}

impl Oscillator {
    const SAMPLE_TIME: f64 = 0.1;

    fn oscillator<T: DualNum<Primitive = f64> + Copy>(
        &self,
        x: &SVector<T, 2>,
        u: &SVector<T, 1>,
    ) -> SVector<T, 2> {
        SVector::from([x[1], u[0] - x[0] * self.stiffness - x[1] * self.damping])
    }
}

#[test]
fn euler_with_runtime_substeps_is_linear_and_exact() {
    let (k, c, n) = (2.0, 0.3, 4);
    let model = Oscillator {
        stiffness: k,
        damping: c,
        substeps: n,
    };
    assert_eq!(model.sample_time(), 0.1);
    // Reference: Euler on a linear system is x+ = (I + hM)^n x + sum_i (I + hM)^i h N u.
    let h = 0.1 / n as f64;
    let m = SMatrix::<f64, 2, 2>::new(0.0, 1.0, -k, -c);
    let step = SMatrix::<f64, 2, 2>::identity() + m * h;
    let a = step.pow(n as u32);
    let input = SVector::<f64, 2>::new(0.0, h);
    let b = (0..n).fold(SVector::<f64, 2>::zeros(), |sum, i| {
        sum + step.pow(i as u32) * input
    });
    let x = SVector::from([0.7, -0.2]);
    let u = SVector::from([0.4]);
    let linear = model.linearize(&x, &u);
    assert_relative_eq!(linear.a, a, epsilon = 1e-14);
    assert_relative_eq!(linear.b.column(0).into_owned(), b, epsilon = 1e-14);
    assert_relative_eq!(linear.next, a * x + b * u[0], epsilon = 1e-14);
    assert_eq!(linear.next, model.predict(&x, &u));
}

/// The cart-pole again, with its continuous Jacobians written by hand (here
/// by num-dual over the stacked `z = (x, u)`, outside the derive's own dual
/// type) and carried through the RK4 stages by `jacobian = ...`.
#[derive(Model)]
#[model(states = 4, inputs = 1, dynamics = ode, integrator = rk4, substeps = 5, jacobian = ode_jacobian)]
struct JacobianCartPole {
    parameters: CartPoleParameters,
    sample_time: f64,
}

impl JacobianCartPole {
    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 1>) -> SVector<D, 4> {
        cart_pole(&self.parameters, x, u)
    }

    fn ode_jacobian(
        &self,
        x: &SVector<f64, 4>,
        u: &SVector<f64, 1>,
    ) -> nmpc_core::ContinuousLinearization<4, 1> {
        let z = SVector::<f64, 5>::from_fn(|i, _| if i < 4 { x[i] } else { u[0] });
        let (_, jac) = jacobian(
            |z: SVector<DualSVec64<5>, 5>| {
                let x = SVector::from_fn(|i, _| z[i]);
                cart_pole(&self.parameters, &x, &SVector::from([z[4]]))
            },
            &z,
        );
        // The value from the `f64` dynamics: num-dual's own arithmetic may
        // round differently, and `linearize` should give `predict`'s bits.
        nmpc_core::ContinuousLinearization {
            derivative: self.ode(x, u),
            a: jac.fixed_columns::<4>(0).into_owned(),
            b: jac.fixed_columns::<1>(4).into_owned(),
        }
    }
}

/// The oscillator with its constant Jacobians, through Euler's steps.
#[derive(Model)]
#[model(
    states = 2,
    inputs = 1,
    dynamics = oscillator,
    integrator = euler,
    substeps = 3,
    sample_time = 0.1,
    jacobian = oscillator_jacobian
)]
struct JacobianOscillator {
    stiffness: f64,
    damping: f64,
}

impl JacobianOscillator {
    fn oscillator<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0] - x[0] * self.stiffness - x[1] * self.damping])
    }

    fn oscillator_jacobian(
        &self,
        x: &SVector<f64, 2>,
        u: &SVector<f64, 1>,
    ) -> nmpc_core::ContinuousLinearization<2, 1> {
        nmpc_core::ContinuousLinearization {
            derivative: self.oscillator(x, u),
            a: SMatrix::<f64, 2, 2>::new(0.0, 1.0, -self.stiffness, -self.damping),
            b: SMatrix::<f64, 2, 1>::new(0.0, 1.0),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// With `jacobian`, RK4's sensitivities from the continuous Jacobians
    /// are the Jacobians of the same steps that dual numbers through them
    /// give, and the value is the same bits.
    #[test]
    fn hand_jacobians_through_rk4_match_dual_numbers((x, u) in point()) {
        let model = JacobianCartPole { parameters: PARAMETERS, sample_time: 0.05 };
        let through = model.linearize(&x, &u);
        let dual = DERIVED.linearize(&x, &u);
        prop_assert_eq!(through.next, DERIVED.predict(&x, &u));
        assert_relative_eq!(through.a, dual.a, epsilon = 1e-13, max_relative = 1e-13);
        assert_relative_eq!(through.b, dual.b, epsilon = 1e-13, max_relative = 1e-13);
    }
}

#[test]
fn hand_jacobians_through_euler_are_the_linear_map() {
    let (k, c, n) = (2.0, 0.3, 3);
    let model = JacobianOscillator {
        stiffness: k,
        damping: c,
    };
    // Euler on a linear system: x+ = (I + hM)^n x + sum_i (I + hM)^i h N u.
    let h = 0.1 / n as f64;
    let step = SMatrix::<f64, 2, 2>::identity() + SMatrix::<f64, 2, 2>::new(0.0, 1.0, -k, -c) * h;
    let b = (0..n).fold(SVector::<f64, 2>::zeros(), |sum, i| {
        sum + step.pow(i as u32) * SVector::<f64, 2>::new(0.0, h)
    });
    let x = SVector::from([0.7, -0.2]);
    let u = SVector::from([0.4]);
    let linear = model.linearize(&x, &u);
    assert_relative_eq!(linear.a, step.pow(n as u32), epsilon = 1e-14);
    assert_relative_eq!(linear.b.column(0).into_owned(), b, epsilon = 1e-14);
    assert_eq!(linear.next, model.predict(&x, &u));
}

/// A discrete-time map (a Hénon map with an additive input): the method is the
/// predictor itself; the sample time is a literal.
#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = henon, integrator = discrete, sample_time = 1.0)]
struct Henon {
    a: f64,
    b: f64,
}

impl Henon {
    fn henon<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([-(x[0] * x[0]) * self.a + x[1] + u[0] + 1.0, x[0] * self.b])
    }
}

#[test]
fn discrete_is_the_method_with_analytic_jacobians() {
    let map = Henon { a: 1.4, b: 0.3 };
    let x = SVector::from([0.5, -0.25]);
    let u = SVector::from([0.125]);
    assert_eq!(map.predict(&x, &u), map.henon(&x, &u));
    assert_eq!(map.sample_time(), 1.0);
    let linear = map.linearize(&x, &u);
    // dF/dx = [[-2 a x0, 1], [b, 0]], dF/du = [1, 0]^T.
    assert_eq!(
        linear.a,
        SMatrix::<f64, 2, 2>::new(-2.0 * 1.4 * 0.5, 1.0, 0.3, 0.0)
    );
    assert_eq!(linear.b, SMatrix::<f64, 2, 1>::new(1.0, 0.0));
}

/// Parameters of a generic plant.
trait Gain {
    fn gain(&self) -> f64;
}

impl Gain for f64 {
    fn gain(&self) -> f64 {
        *self
    }
}

/// Generic over its parameters, with a `where` clause and a lifetime, and a
/// type parameter named `D` (the generated methods then use another name).
#[derive(Model)]
#[model(states = 1, inputs = 1, dynamics = ode, integrator = rk4, sample_time = self.dt)]
struct Integrator<'a, D, const SCALE: usize>
where
    D: Gain,
{
    gain: &'a D,
    dt: f64,
}

impl<D: Gain, const SCALE: usize> Integrator<'_, D, SCALE> {
    fn ode<N: Number>(&self, x: &SVector<N, 1>, u: &SVector<N, 1>) -> SVector<N, 1> {
        SVector::from([u[0] * (self.gain.gain() * SCALE as f64) - x[0] * 0.0])
    }
}

#[test]
fn generic_structs_pass_their_generics_through() {
    let gain = 2.0;
    let model = Integrator::<'_, f64, 3> {
        gain: &gain,
        dt: 0.5,
    };
    let linear = model.linearize(&SVector::from([1.0]), &SVector::from([0.5]));
    // x+ = x + T g s u, exact for RK4 on a constant derivative.
    assert_eq!(linear.next[0], 1.0 + 0.5 * 6.0 * 0.5);
    assert_eq!(linear.a[(0, 0)], 1.0);
    assert_eq!(linear.b[(0, 0)], 0.5 * 6.0);
}

/// A plant without parameters: a unit struct, the sample time a constant.
/// The double integrator `p' = v`, `v' = u`.
#[derive(Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, sample_time = 0.25)]
struct DoubleIntegrator;

impl DoubleIntegrator {
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0]])
    }
}

#[test]
fn a_unit_struct_is_a_model() {
    let t = 0.25;
    let (x, u) = (SVector::from([0.5, -1.5]), SVector::from([2.0]));
    // RK4 is exact on this polynomial trajectory: p + v T + u T^2 / 2, v + u T.
    let linear = DoubleIntegrator.linearize(&x, &u);
    assert_eq!(DoubleIntegrator.sample_time(), t);
    assert_relative_eq!(
        linear.next,
        SVector::from([0.5 - 1.5 * t + 2.0 * t * t / 2.0, -1.5 + 2.0 * t]),
        epsilon = 1e-15
    );
    assert_relative_eq!(
        linear.a,
        SMatrix::<f64, 2, 2>::new(1.0, t, 0.0, 1.0),
        epsilon = 1e-15
    );
    assert_relative_eq!(
        linear.b,
        SMatrix::<f64, 2, 1>::new(t * t / 2.0, t),
        epsilon = 1e-15
    );
    assert_eq!(
        DoubleIntegrator.derivative(&x, &u),
        SVector::from([-1.5, 2.0])
    );
}

/// Positional parameters: a tuple struct `(rate, sample time)`, the scalar
/// plant `x' = -rate x + u`, its sample time the field `self.1`.
#[derive(Model)]
#[model(states = 1, inputs = 1, dynamics = ode, integrator = rk4, substeps = 2, sample_time = self.1)]
struct Decay(f64, f64);

impl Decay {
    fn ode<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([u[0] - x[0] * self.0])
    }
}

#[test]
fn a_tuple_struct_is_a_model() {
    let (rate, t, n) = (3.0, 0.4, 2);
    let plant = Decay(rate, t);
    assert_eq!(plant.sample_time(), t);
    // One RK4 step of length h on x' = l x + u (l = -rate) is
    // x+ = R(z) x + h S(z) u with z = h l, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
    // and S(z) = 1 + z/2 + z^2/6 + z^3/24; two steps compose.
    let h = t / n as f64;
    let z = -rate * h;
    let r = 1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0;
    let s = 1.0 + z / 2.0 + z * z / 6.0 + z * z * z / 24.0;
    let (x, u) = (0.8, -0.3);
    let once = |x: f64| r * x + h * s * u;
    let linear = plant.linearize(&SVector::from([x]), &SVector::from([u]));
    assert_relative_eq!(linear.next[0], once(once(x)), epsilon = 1e-14);
    assert_relative_eq!(linear.a[(0, 0)], r * r, epsilon = 1e-14);
    assert_relative_eq!(linear.b[(0, 0)], h * s * (r + 1.0), epsilon = 1e-14);
}

/// A unit struct with a discrete map: nothing but the method and a constant.
#[derive(Model)]
#[model(states = 1, inputs = 1, dynamics = step, integrator = discrete, sample_time = Self::T)]
struct Halve;

impl Halve {
    const T: f64 = 2.0;

    fn step<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([x[0] * 0.5 + u[0]])
    }
}

#[test]
fn a_unit_struct_may_be_discrete() {
    let linear = Halve.linearize(&SVector::from([3.0]), &SVector::from([1.0]));
    assert_eq!(Halve.sample_time(), 2.0);
    assert_eq!(linear.next[0], 2.5);
    assert_eq!((linear.a[(0, 0)], linear.b[(0, 0)]), (0.5, 1.0));
}
