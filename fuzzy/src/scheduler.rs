//! A fuzzy system as an nmpc-core [`WeightScheduler`] (feature `nmpc`).
//!
//! ```
//! use fuzzy::{Engine, FuzzyScheduler, fcl};
//! use nalgebra::SVector;
//! use nmpc_core::{SchedulerContext, WeightScheduler};
//!
//! // The input weight grows as the distance (the state's first entry) shrinks.
//! let engine = Engine::new(fcl::load(
//!     "FUNCTION_BLOCK w
//!      VAR_INPUT d : REAL; END_VAR
//!      VAR_OUTPUT r : REAL; END_VAR
//!      FUZZIFY d RANGE := (0 .. 1); TERM near := (0, 1) (1, 0); TERM far := (0, 0) (1, 1); END_FUZZIFY
//!      DEFUZZIFY r RANGE := (0 .. 4);
//!        TERM small := Triangle 0 1 2; TERM big := Triangle 2 3 4; METHOD : COG;
//!      END_DEFUZZIFY
//!      RULEBLOCK b AND : MIN; ACT : MIN; ACCU : MAX;
//!        RULE 1 : IF d IS near THEN r IS big; RULE 2 : IF d IS far THEN r IS small;
//!      END_RULEBLOCK
//!      END_FUNCTION_BLOCK",
//! )?)?;
//! // state = (distance, rate); weights = (Q, R) with Q fixed at 10
//! let mut scheduler = FuzzyScheduler::new(
//!     engine,
//!     |c: &SchedulerContext<'_, 2, 1>, x: &mut [f64]| x[0] = c.state[0],
//!     |y: &[f64]| (10.0, y[0]),
//! );
//! let state = SVector::<f64, 2>::new(0.0, -0.1);
//! let context = SchedulerContext { step: 0, time: 0.0, state: &state, last_input: None, last_prediction: &[] };
//! // only `near` fires, fully: the centroid of the triangle (2, 3, 4)
//! let (q, r) = scheduler.weights(&context).expect("weights");
//! assert!(q == 10.0 && (r - 3.0).abs() < 1e-12);
//! # Ok::<(), fuzzy::Error>(())
//! ```

use crate::engine::Engine;
use core::marker::PhantomData;
use nmpc_core::{SchedulerContext, SchedulerError, WeightScheduler};

/// An [`Engine`] with two mappings: from the controller's context to the
/// system's inputs, and from the system's outputs to the cost's weights.
///
/// The input buffer is allocated once, in [`FuzzyScheduler::new`]; each call
/// of [`WeightScheduler::weights`] fills it, evaluates the engine (which
/// allocates nothing) and maps the outputs. Evaluation errors (for example
/// no rule firing for an output whose policy is [`crate::NoFire::Error`])
/// are returned as the scheduler's error.
pub struct FuzzyScheduler<W, I, O> {
    engine: Engine,
    to_inputs: I,
    to_weights: O,
    inputs: Vec<f64>,
    _weights: PhantomData<fn() -> W>,
}

impl<W, I, O> FuzzyScheduler<W, I, O> {
    /// The scheduler of `engine`: `to_inputs(context, inputs)` writes the
    /// system's inputs (in its input order, `inputs.len()` of them),
    /// `to_weights(outputs)` makes the weights from its outputs (in output order).
    pub fn new<const NX: usize, const NU: usize>(
        engine: Engine,
        to_inputs: I,
        to_weights: O,
    ) -> Self
    where
        I: FnMut(&SchedulerContext<'_, NX, NU>, &mut [f64]),
        O: FnMut(&[f64]) -> W,
    {
        let n = engine.system().inputs().len();
        FuzzyScheduler {
            engine,
            to_inputs,
            to_weights,
            inputs: vec![0.0; n],
            _weights: PhantomData,
        }
    }

    /// The engine (for example to see which rules fired at the last step).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Mutable access to the engine (to change its integration or reset it).
    pub fn engine_mut(&mut self) -> &mut Engine {
        &mut self.engine
    }
}

impl<W, I, O> core::fmt::Debug for FuzzyScheduler<W, I, O> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FuzzyScheduler")
            .field("system", &self.engine.system().name())
            .field("inputs", &self.inputs)
            .finish_non_exhaustive()
    }
}

impl<W, I, O, const NX: usize, const NU: usize> WeightScheduler<NX, NU> for FuzzyScheduler<W, I, O>
where
    W: Clone + core::fmt::Debug,
    I: FnMut(&SchedulerContext<'_, NX, NU>, &mut [f64]),
    O: FnMut(&[f64]) -> W,
{
    type Weights = W;

    fn weights(&mut self, context: &SchedulerContext<'_, NX, NU>) -> Result<W, SchedulerError> {
        (self.to_inputs)(context, &mut self.inputs);
        let y = self.engine.evaluate(&self.inputs)?;
        Ok((self.to_weights)(y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fcl;
    use nalgebra::SVector;

    #[test]
    fn errors_reach_the_controller() {
        // an output without DEFAULT and a point where no rule fires
        let src = "FUNCTION_BLOCK f
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM lo := (0, 1) (0.5, 0); END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 1); TERM a := Triangle 0 0.25 0.5; METHOD : COG; END_DEFUZZIFY
RULEBLOCK r RULE 1 : IF x IS lo THEN y IS a; END_RULEBLOCK
END_FUNCTION_BLOCK";
        let engine = Engine::new(fcl::load(src).unwrap()).unwrap();
        let mut s = FuzzyScheduler::new(
            engine,
            |c: &SchedulerContext<'_, 1, 1>, x: &mut [f64]| x[0] = c.state[0],
            |y: &[f64]| y[0],
        );
        let state = SVector::<f64, 1>::new(0.0);
        let ctx = SchedulerContext {
            step: 0,
            time: 0.0,
            state: &state,
            last_input: None,
            last_prediction: &[],
        };
        assert!((s.weights(&ctx).unwrap() - 0.25).abs() < 1e-12);
        let state = SVector::<f64, 1>::new(0.9);
        let ctx = SchedulerContext {
            state: &state,
            ..ctx
        };
        let e = s.weights(&ctx).unwrap_err();
        assert!(e.to_string().contains("no rule fired"), "{e}");
        assert_eq!(s.engine().system().name(), "f");
    }
}
