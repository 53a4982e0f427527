//! The robot arm's fuzzy weight tuning (described in
//! `robot-arm/docs/model.md#fuzzy-weights`).
//!
//! The rule base is `systems/arm_weights.fcl` (embedded as [`ArmWeights::FCL`]):
//! inputs `Do` (minimum distance to an obstacle, m) and `dDo` (its rate,
//! m/s), outputs `Q` on `[5, 10]` and `R` on `[0, 5]`, 15 rules, min / min /
//! max / centroid, evaluated with the exact centroid. Around each obstacle
//! there is a boundary region of 0.2 m: while `Do >= 0.2` the weights are
//! exactly `Q = 10, R = 0` and the rules are not consulted.
//!
//! ```
//! let mut arm = fuzzy::arm::ArmWeights::new()?;
//! assert_eq!(arm.weights(0.5, 0.0)?, (10.0, 0.0));
//! let (q, r) = arm.weights(0.0, -0.1)?;
//! assert!((q - 5.4167).abs() < 1e-4 && (r - 4.5833).abs() < 1e-4);
//! # Ok::<(), fuzzy::Error>(())
//! ```

use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::system::System;

/// The arm's weight scheduler: the FCL rule base plus the 0.2 m gate.
#[derive(Debug, Clone)]
pub struct ArmWeights {
    engine: Engine,
    gate: f64,
    idx: [usize; 4],
}

impl ArmWeights {
    /// The rule base's FCL text (`fuzzy/systems/arm_weights.fcl`).
    pub const FCL: &'static str = include_str!("../systems/arm_weights.fcl");

    /// The width of the boundary region around an obstacle (m).
    pub const BOUNDARY: f64 = 0.2;

    /// The weights outside the boundary region: `(Q, R) = (10, 0)`.
    pub const OUTSIDE: (f64, f64) = (10.0, 0.0);

    /// The embedded rule base with the 0.2 m gate.
    ///
    /// # Errors
    /// Only if the embedded file were broken (a test checks it is not).
    pub fn new() -> Result<Self> {
        Self::from_system(crate::fcl::load(Self::FCL)?, Self::BOUNDARY)
    }

    /// Another rule base with the same variable names (`Do`, `dDo`; `Q`,
    /// `R`) and a gate at `boundary`.
    ///
    /// # Errors
    /// [`Error::Unknown`] if a variable is missing; engine build errors.
    pub fn from_system(system: System, boundary: f64) -> Result<Self> {
        let find = |name: &str, input: bool| {
            let i = if input {
                system.input_index(name)
            } else {
                system.output_index(name)
            };
            i.ok_or_else(|| Error::Unknown {
                kind: if input {
                    "input variable"
                } else {
                    "output variable"
                },
                name: name.to_string(),
            })
        };
        let idx = [
            find("Do", true)?,
            find("dDo", true)?,
            find("Q", false)?,
            find("R", false)?,
        ];
        if system.inputs().len() != 2 {
            return Err(Error::InvalidSystem(
                "the arm's rule base takes exactly Do and dDo".into(),
            ));
        }
        Ok(ArmWeights {
            engine: Engine::new(system)?,
            gate: boundary,
            idx,
        })
    }

    /// `(Q, R)` for distance `distance` (m) and its rate `rate` (m/s).
    ///
    /// # Errors
    /// [`Error::NanInput`] if an input is NaN.
    pub fn weights(&mut self, distance: f64, rate: f64) -> Result<(f64, f64)> {
        if distance.is_nan() || rate.is_nan() {
            return Err(Error::NanInput {
                variable: if distance.is_nan() { "Do" } else { "dDo" }.into(),
            });
        }
        if distance >= self.gate {
            return Ok(Self::OUTSIDE);
        }
        let mut x = [0.0; 2];
        x[self.idx[0]] = distance;
        x[self.idx[1]] = rate;
        let y = self.engine.evaluate(&x)?;
        Ok((y[self.idx[2]], y[self.idx[3]]))
    }

    /// The engine (to inspect fired rules after [`ArmWeights::weights`]).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The boundary distance of the gate.
    pub fn boundary(&self) -> f64 {
        self.gate
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn spec_values() {
        let mut a = ArmWeights::new().unwrap();
        // Do = 0, dDo = -0.1: VeryNear & Negative fire fully; Q VerySmall is the
        // right triangle (5, 1)-(6.25, 0), centroid 5 + 1.25/3; R VeryBig: 5 - 1.25/3.
        let (q, r) = a.weights(0.0, -0.1).unwrap();
        assert_abs_diff_eq!(q, 5.4167, epsilon = 1e-4);
        assert_abs_diff_eq!(r, 4.5833, epsilon = 1e-4);
        assert_abs_diff_eq!(q, 5.0 + 1.25 / 3.0, epsilon = 1e-12);
        // just inside the edge: VeryFar fires, Q VeryBig (10 - 1.25/3), R VerySmall (1.25/3)
        for rate in [-0.1, 0.0, 0.1] {
            let (q, r) = a.weights(0.2 - 1e-9, rate).unwrap();
            assert_abs_diff_eq!(q, 9.5833, epsilon = 1e-4);
            assert_abs_diff_eq!(r, 0.4167, epsilon = 1e-4);
        }
        assert_eq!(a.weights(0.2, 0.0).unwrap(), (10.0, 0.0));
        assert_eq!(a.weights(3.0, -5.0).unwrap(), (10.0, 0.0));
        assert!(a.weights(f64::NAN, 0.0).is_err());
        assert_eq!(a.engine().system().rule_count(), 15);
    }

    #[test]
    fn inside_the_region_weights_are_bounded() {
        let mut a = ArmWeights::new().unwrap();
        for i in 0..40 {
            for j in 0..21 {
                let d = 0.2 * i as f64 / 40.0;
                let v = -0.15 + 0.3 * j as f64 / 20.0;
                let (q, r) = a.weights(d, v).unwrap();
                assert!((5.0..10.0).contains(&q), "{d} {v} {q}");
                assert!(r > 0.0 && r <= 5.0, "{d} {v} {r}");
            }
        }
    }
}
