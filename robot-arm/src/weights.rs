//! The arm's fuzzy weight tuning (described in `docs/model.md#fuzzy-weights`): a rule
//! base with inputs `Do` (minimum distance to an obstacle, m) and `dDo` (its
//! rate, m/s) and outputs `Q` and `R`, behind a gate. Around each obstacle
//! there is a boundary region of 0.2 m: while `Do >= 0.2` the weights are
//! exactly `Q = 10, R = 0` and the rules are not consulted.
//!
//! Two rule bases ship: the paper's ([`PAPER_FCL`], 15 rules, min / min /
//! max / centroid, `systems/arm_weights.fcl`) and the same rules with
//! membership functions and output sets tuned over a scenario family
//! ([`TUNED_FCL`], `systems/arm_weights_tuned.fcl`, made by the `tune`
//! example). Any other FCL file with the same four variables runs through
//! [`RuleBase::load`] and [`FuzzySource::Custom`].
//!
//! ```
//! let mut arm = robot_arm::weights::ArmWeights::new()?;
//! assert_eq!(arm.weights(0.5, 0.0)?, (10.0, 0.0));
//! let (q, r) = arm.weights(0.0, -0.1)?;
//! assert!((q - 5.4167).abs() < 1e-4 && (r - 4.5833).abs() < 1e-4);
//! # Ok::<(), fuzzy::Error>(())
//! ```

use std::sync::Arc;

use fuzzy::{Engine, Error as FuzzyError, System, fcl};

use crate::error::Error;

/// The paper's rule base, FCL text (`robot-arm/systems/arm_weights.fcl`).
pub const PAPER_FCL: &str = include_str!("../systems/arm_weights.fcl");

/// The tuned rule base, FCL text (`robot-arm/systems/arm_weights_tuned.fcl`).
pub const TUNED_FCL: &str = include_str!("../systems/arm_weights_tuned.fcl");

/// The arm's weight scheduler: a rule base plus the 0.2 m gate.
#[derive(Debug, Clone)]
pub struct ArmWeights {
    engine: Engine,
    gate: f64,
    idx: [usize; 4],
}

impl ArmWeights {
    /// The paper's rule base's FCL text (the same as [`PAPER_FCL`]).
    pub const FCL: &'static str = PAPER_FCL;

    /// The width of the boundary region around an obstacle (m).
    pub const BOUNDARY: f64 = 0.2;

    /// The weights outside the boundary region: `(Q, R) = (10, 0)`.
    pub const OUTSIDE: (f64, f64) = (10.0, 0.0);

    /// The paper's rule base with the 0.2 m gate.
    ///
    /// # Errors
    /// Only if the embedded file were broken (a test checks it is not).
    pub fn new() -> Result<Self, FuzzyError> {
        Self::from_system(fcl::load(PAPER_FCL)?, Self::BOUNDARY)
    }

    /// Another rule base with the same variable names (`Do`, `dDo`; `Q`,
    /// `R`) and a gate at `boundary`.
    ///
    /// # Errors
    /// [`FuzzyError::Unknown`] if a variable is missing,
    /// [`FuzzyError::InvalidSystem`] if there are other inputs; engine build
    /// errors.
    pub fn from_system(system: System, boundary: f64) -> Result<Self, FuzzyError> {
        let find = |name: &str, input: bool| {
            let i = if input {
                system.input_index(name)
            } else {
                system.output_index(name)
            };
            i.ok_or_else(|| FuzzyError::Unknown {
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
            return Err(FuzzyError::InvalidSystem(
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
    /// [`FuzzyError::NanInput`] if an input is NaN.
    pub fn weights(&mut self, distance: f64, rate: f64) -> Result<(f64, f64), FuzzyError> {
        if distance.is_nan() || rate.is_nan() {
            return Err(FuzzyError::NanInput {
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

/// A rule base for the arm's weights: its name in reports, its FCL text and
/// the parsed system, checked to have the arm's variables.
#[derive(Debug, Clone)]
pub struct RuleBase {
    label: String,
    fcl: String,
    system: System,
}

impl RuleBase {
    /// Parses FCL text; `label` names the rule base in reports.
    ///
    /// # Errors
    /// FCL syntax errors; a system without the arm's variables (see
    /// [`ArmWeights::from_system`]).
    pub fn from_fcl(label: impl Into<String>, text: &str) -> Result<Self, FuzzyError> {
        let system = fcl::load(text)?;
        ArmWeights::from_system(system.clone(), ArmWeights::BOUNDARY)?;
        Ok(Self {
            label: label.into(),
            fcl: text.to_string(),
            system,
        })
    }

    /// A system built in memory (for example by the tuner); its FCL text is
    /// the fuzzy crate's writer's.
    ///
    /// # Errors
    /// As [`RuleBase::from_fcl`].
    pub fn from_system(label: impl Into<String>, system: System) -> Result<Self, FuzzyError> {
        ArmWeights::from_system(system.clone(), ArmWeights::BOUNDARY)?;
        Ok(Self {
            label: label.into(),
            fcl: fcl::write(&system),
            system,
        })
    }

    /// Reads an FCL file; the label is `fuzzy:` and the file's stem.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read, [`Error::TooLarge`] when
    /// it is above [`crate::input::MAX_RULE_BASE_BYTES`] (checked before
    /// reading); [`Error::RuleBase`] naming the file when it is not valid FCL
    /// or lacks the arm's variables.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, Error> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = crate::input::read_text(path, crate::input::MAX_RULE_BASE_BYTES, "rule base")?;
        let stem = path
            .file_stem()
            .map_or_else(|| file.clone(), |s| s.to_string_lossy().into_owned());
        Self::from_fcl(format!("fuzzy:{stem}"), &text).map_err(|e| Error::RuleBase {
            file,
            problem: e.to_string(),
        })
    }

    /// The name in reports.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The FCL text.
    pub fn fcl(&self) -> &str {
        &self.fcl
    }

    /// The parsed system.
    pub fn system(&self) -> &System {
        &self.system
    }

    /// The scheduler: this rule base behind the 0.2 m gate.
    ///
    /// # Errors
    /// Engine build errors (not expected: the system was checked when made).
    pub fn scheduler(&self) -> Result<ArmWeights, FuzzyError> {
        ArmWeights::from_system(self.system.clone(), ArmWeights::BOUNDARY)
    }
}

impl PartialEq for RuleBase {
    fn eq(&self, other: &Self) -> bool {
        self.label == other.label && self.fcl == other.fcl
    }
}

/// Which rule base a fuzzy scheduler runs.
#[derive(Debug, Clone, PartialEq)]
pub enum FuzzySource {
    /// The paper's rule base ([`PAPER_FCL`]); reported as `fuzzy`.
    Paper,
    /// The shipped tuned rule base ([`TUNED_FCL`]); reported as `fuzzy-tuned`.
    Tuned,
    /// Any other rule base with the arm's variables; reported by its label.
    Custom(Arc<RuleBase>),
}

impl FuzzySource {
    /// The name in reports.
    pub fn label(&self) -> &str {
        match self {
            FuzzySource::Paper => "fuzzy",
            FuzzySource::Tuned => "fuzzy-tuned",
            FuzzySource::Custom(base) => base.label(),
        }
    }

    /// The FCL text of the rule base.
    pub fn fcl(&self) -> &str {
        match self {
            FuzzySource::Paper => PAPER_FCL,
            FuzzySource::Tuned => TUNED_FCL,
            FuzzySource::Custom(base) => base.fcl(),
        }
    }

    /// The scheduler: the rule base behind the 0.2 m gate.
    ///
    /// # Errors
    /// Only if an embedded file were broken (a test checks they are not).
    pub fn scheduler(&self) -> Result<ArmWeights, FuzzyError> {
        match self {
            FuzzySource::Paper | FuzzySource::Tuned => {
                ArmWeights::from_system(fcl::load(self.fcl())?, ArmWeights::BOUNDARY)
            }
            FuzzySource::Custom(base) => base.scheduler(),
        }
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
        for source in [FuzzySource::Paper, FuzzySource::Tuned] {
            let mut a = source.scheduler().unwrap();
            for i in 0..40 {
                for j in 0..21 {
                    let d = 0.2 * i as f64 / 40.0;
                    let v = -0.15 + 0.3 * j as f64 / 20.0;
                    let (q, r) = a.weights(d, v).unwrap();
                    assert!((5.0..10.0).contains(&q), "{source:?} {d} {v} {q}");
                    assert!(r > 0.0 && r <= 5.0, "{source:?} {d} {v} {r}");
                }
            }
        }
    }

    #[test]
    fn a_system_without_the_arms_variables_is_refused() {
        let text = PAPER_FCL.replace("dDo", "rate");
        let e = RuleBase::from_fcl("x", &text).unwrap_err();
        assert!(e.to_string().contains("dDo"), "{e}");
        let dir = std::env::temp_dir().join(format!("rule-base-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("renamed.fcl");
        std::fs::write(&file, &text).unwrap();
        let e = RuleBase::load(&file).unwrap_err().to_string();
        assert!(e.contains("renamed.fcl") && e.contains("dDo"), "{e}");
        std::fs::write(&file, PAPER_FCL).unwrap();
        let base = RuleBase::load(&file).unwrap();
        assert_eq!(base.label(), "fuzzy:renamed");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
