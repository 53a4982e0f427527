//! The expansion compiles warning-free in a crate that denies missing docs,
//! unnecessary qualifications and the other strict lints users turn on, with
//! every item the expansion names also imported at the call site (clippy's
//! pedantic and nursery groups included, when run under clippy).
#![deny(
    warnings,
    missing_docs,
    unused_qualifications,
    unused_results,
    unused_import_braces,
    trivial_casts,
    trivial_numeric_casts,
    unreachable_pub,
    missing_debug_implementations,
    rust_2018_idioms,
    clippy::pedantic,
    clippy::nursery
)]

use nmpc_core::nalgebra::SVector;
use nmpc_core::num_dual::DualSVec64;
use nmpc_core::{Dynamics, Linearization, Model, Number, euler, rk4};

/// A pendulum; RK4 with the default sample-time field.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, substeps = 3)]
pub struct Pendulum {
    /// Length in metres.
    pub length: f64,
    /// Sampling time in seconds.
    pub sample_time: f64,
}

impl Pendulum {
    /// x' = f(x, u).
    pub fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0] - x[0].sin() * (9.81 / self.length)])
    }
}

/// Euler with a run-time substep count and a constant sample time.
#[derive(Clone, Copy, Debug, Model)]
#[model(
    states = 2,
    inputs = 1,
    dynamics = ode,
    integrator = euler,
    substeps = self.substeps,
    sample_time = SAMPLE_TIME
)]
pub struct Coarse {
    /// Steps per sampling period.
    pub substeps: usize,
}

/// Sampling time of [`Coarse`].
pub const SAMPLE_TIME: f64 = 0.01;

impl Coarse {
    /// x' = f(x, u).
    pub fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0]])
    }
}

/// A discrete map, generic over a parameter.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 1, inputs = 1, dynamics = step, integrator = discrete, sample_time = self.dt)]
pub struct Map<P>
where
    P: Copy + Into<f64>,
{
    /// Gain.
    pub gain: P,
    /// Sampling time in seconds.
    pub dt: f64,
}

impl<P: Copy + Into<f64>> Map<P> {
    /// x(k+1) = F(x(k), u(k)).
    pub fn step<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([x[0] + u[0] * self.gain.into()])
    }
}

fn linearize_any<M: Model<2, 1>>(model: &M) -> Linearization<2, 1> {
    model.linearize(&SVector::from([0.1, 0.0]), &SVector::from([0.0]))
}

#[test]
#[expect(
    clippy::float_cmp,
    reason = "exact: the same operations in the same order as by hand"
)]
fn expansion_is_usable_under_strict_lints() {
    let pendulum = Pendulum {
        length: 1.0,
        sample_time: 0.02,
    };
    let coarse = Coarse { substeps: 2 };
    assert!(linearize_any(&pendulum).a[(0, 0)] < 1.0);
    assert_eq!(linearize_any(&coarse).a[(0, 0)], 1.0);

    let x = SVector::from([0.1, 0.0]);
    let u = SVector::from([0.0]);
    let by_hand = rk4(|x, u| pendulum.ode(x, u), &x, &u, 0.02, 3);
    assert_eq!(pendulum.predict(&x, &u), by_hand);
    let by_hand = euler(|x, u| coarse.ode(x, u), &x, &u, SAMPLE_TIME, 2);
    assert_eq!(coarse.predict(&x, &u), by_hand);
    let dual = pendulum.derivative(&x.map(DualSVec64::<1>::from), &u.map(DualSVec64::<1>::from));
    assert_eq!(dual[0].re, 0.0);

    let map = Map {
        gain: 2.0f32,
        dt: 0.5,
    };
    assert_eq!(map.sample_time(), 0.5);
    assert_eq!(map.linearize(&SVector::from([1.0]), &u).b[(0, 0)], 2.0);
}
