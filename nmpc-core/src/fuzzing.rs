//! Bodies of the fuzz targets, shared by `fuzz/` (cargo-fuzz) and the
//! bounded property tests, so that the two cannot drift apart. Not a public
//! API.

use nalgebra::SVector;

use crate::{Bounds, Controller, Cost, Fixed, Formulation, HessianApproximation, IterationMode};
use crate::{Model, Number, Settings, Softening, Stage};

/// Reads numbers from fuzz input: whole bit patterns, so NaN, infinities,
/// subnormals and huge values all occur.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        // Past the end of the input every choice takes its default.
        let (first, rest) = self
            .0
            .split_first()
            .map_or((u8::MAX, &[][..]), |(f, r)| (*f, r));
        self.0 = rest;
        first
    }

    /// A number that is usually `default`, sometimes a tame variation of
    /// it, and sometimes any bit pattern at all.
    fn f64_or(&mut self, default: f64) -> f64 {
        let tag = self.u8();
        let mut b = [0u8; 8];
        if tag % 16 < 3 {
            for v in &mut b {
                *v = self.u8();
            }
        }
        match tag % 16 {
            0 => f64::from_le_bytes(b),
            1 => f64::from(i16::from_le_bytes([b[0], b[1]])) / 64.0,
            2 => default * (1.0 + f64::from(b[0]) / 32.0),
            _ => default,
        }
    }

    fn usize(&mut self, max: usize) -> usize {
        let v = u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()]) as usize;
        // Huge counts test the limits' refusals; counts within the limits
        // stay small, so that one input's solve takes milliseconds (a long
        // horizon's solve takes time in proportion, which is not a defect).
        match self.u8() % 16 {
            0 => usize::MAX - v,
            15 => 1 + v % max,
            _ => v % (max + 1),
        }
    }
}

/// A damped pendulum on a cart-free pivot, discretised by hand (explicit
/// Euler with 4 substeps): state (angle, rate), input torque.
#[derive(Clone, Copy, Debug)]
struct Pendulum;

impl Model<2, 1> for Pendulum {
    fn sample_time(&self) -> f64 {
        0.05
    }

    fn predict<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        let h = 0.0125;
        let mut s = *x;
        for _ in 0..4 {
            let acc = -(s[0].sin() * 9.81) - s[1] * 0.1 + u[0];
            s = SVector::from([s[0] + s[1] * h, s[1] + acc * h]);
        }
        s
    }
}

/// Drives the angle to a target with a scheduled input weight.
#[derive(Clone, Copy, Debug)]
struct Target(f64);

impl Cost<2, 1> for Target {
    type Weights = f64;

    fn stage<D: Number>(&self, s: &Stage<'_, D, 2, 1>, w: &f64) -> D {
        let (x, u) = (s.x, s.u);
        let e = x[0] - self.0;
        e * e + x[1] * x[1] * 0.01 + u[0] * u[0] * *w
    }
}

/// Builds a controller from arbitrary settings, bounds and weights and steps
/// it from arbitrary states and times. Panics (the fuzzer's finding) when
/// anything panics, or when a step returns an input that is not finite or
/// not within the input bounds; errors are the expected outcome of bad
/// input.
pub fn controller_step(data: &[u8]) {
    let mut d = Bytes(data);
    let defaults = Settings::default();
    let settings = Settings {
        prediction_horizon: d.usize(40),
        control_horizon: d.usize(40),
        formulation: if d.u8() % 2 == 0 {
            Formulation::SingleShooting
        } else {
            Formulation::MultipleShooting
        },
        hessian: match d.u8() % 3 {
            0 => HessianApproximation::Exact,
            1 => HessianApproximation::GaussNewton,
            _ => HessianApproximation::DampedBfgs,
        },
        mode: if d.u8() % 2 == 0 {
            IterationMode::Sqp
        } else {
            IterationMode::RealTimeIteration
        },
        max_iterations: d.usize(30),
        kkt_tolerance: d.f64_or(defaults.kkt_tolerance),
        objective_tolerance: d.f64_or(1e-8),
        regularization: d.f64_or(defaults.regularization),
        constraint_softening: Softening::Soft {
            penalty: d.f64_or(1e4),
        },
        state_bound_softening: if d.u8() % 2 == 0 {
            Softening::Hard
        } else {
            Softening::Soft {
                penalty: d.f64_or(1e4),
            }
        },
        armijo: d.f64_or(defaults.armijo),
        min_step: d.f64_or(defaults.min_step),
        // Small, so that the estimate refuses large horizons quickly.
        memory_limit: 64 << 20,
        ..defaults
    };
    let input = Bounds::new(
        "input",
        SVector::from([d.f64_or(-3.0)]),
        SVector::from([d.f64_or(3.0)]),
    );
    let state = Bounds::new(
        "state",
        SVector::from([d.f64_or(f64::NEG_INFINITY), d.f64_or(-20.0)]),
        SVector::from([d.f64_or(f64::INFINITY), d.f64_or(20.0)]),
    );
    let (Ok(input), Ok(state)) = (input, state) else {
        return;
    };
    let target = d.f64_or(0.5);
    let weight = d.f64_or(1e-3);
    // A side of its own: soft at an arbitrary price, or hard.
    let state = match d.u8() % 3 {
        0 => state,
        1 => match state.soft_upper(1, d.f64_or(10.0)) {
            Ok(state) => state,
            Err(_) => return,
        },
        _ => state.hard(0).expect("component 0 exists"),
    };
    let Ok(mut controller) = Controller::builder(Pendulum, Target(target), Fixed(weight))
        .settings(settings)
        .input_bounds(input)
        .state_bounds(state)
        .build()
    else {
        return;
    };
    for k in 0..3 {
        let x = SVector::from([d.f64_or(0.1), d.f64_or(0.0)]);
        let t = d.f64_or(k as f64 * 0.05);
        if let Ok(step) = controller.step(t, &x) {
            let u = step.input;
            assert!(u.iter().all(|v| v.is_finite()), "non-finite input {u:?}");
            assert!(input.contains(&u), "input {u:?} outside {input:?}");
        }
    }
}
