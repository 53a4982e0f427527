//! Closed-loop simulation: a plant, a loop that records every step, and
//! summary statistics.

use std::time::Duration;

use nalgebra::SVector;

use crate::{
    Constraint, Controller, Cost, CostParts, Dynamics, Error, Model, Report, WeightScheduler,
};

/// The real system the controller acts on: it may differ from the model.
///
/// [`IntegratedPlant`] simulates continuous dynamics; a plant of its own
/// can add disturbances, delays or measurement noise.
///
/// ```
/// use nmpc_core::nalgebra::SVector;
/// use nmpc_core::simulate::Plant;
///
/// /// An integrator pushed by a constant disturbance.
/// struct Pushed(f64);
///
/// impl Plant<1, 1> for Pushed {
///     fn advance(&mut self, _t: f64, x: &SVector<f64, 1>, u: &SVector<f64, 1>, duration: f64) -> SVector<f64, 1> {
///         x + (u.add_scalar(self.0)) * duration
///     }
/// }
///
/// let x = Pushed(0.5).advance(0.0, &SVector::from([1.0]), &SVector::from([-0.5]), 0.1);
/// assert_eq!(x[0], 1.0);
/// ```
pub trait Plant<const NX: usize, const NU: usize> {
    /// The state after `duration` seconds from `x` at time `t` under the
    /// input `u`, held constant.
    fn advance(
        &mut self,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        duration: f64,
    ) -> SVector<f64, NX>;
}

/// A plant simulated from continuous dynamics by RK4 with a fixed number of
/// steps per sampling period (finer than the model's, typically).
#[derive(Clone, Debug)]
pub struct IntegratedPlant<F> {
    dynamics: F,
    substeps: usize,
}

impl<F> IntegratedPlant<F> {
    /// `substeps` RK4 steps per call of [`Plant::advance`].
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when `substeps` is zero or above
    /// [`crate::MAX_SUBSTEPS`].
    pub fn new(dynamics: F, substeps: usize) -> Result<Self, Error> {
        if substeps > crate::MAX_SUBSTEPS {
            return Err(Error::InvalidSetting {
                name: "plant_substeps",
                value: format!("{substeps} (limit {})", crate::MAX_SUBSTEPS),
                reason: "more integration steps per sample than the plant accepts",
            });
        }
        if substeps == 0 {
            return Err(Error::InvalidSetting {
                name: "plant_substeps",
                value: "0".into(),
                reason: "the plant needs at least one integration step per sample",
            });
        }
        Ok(Self { dynamics, substeps })
    }

    /// The plant's dynamics.
    pub fn dynamics(&self) -> &F {
        &self.dynamics
    }
}

impl<F: Dynamics<NX, NU>, const NX: usize, const NU: usize> Plant<NX, NU> for IntegratedPlant<F> {
    fn advance(
        &mut self,
        _t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        duration: f64,
    ) -> SVector<f64, NX> {
        crate::rk4(
            |x, u| self.dynamics.derivative(x, u),
            x,
            u,
            duration,
            self.substeps,
        )
    }
}

/// One control step of a closed loop.
#[derive(Clone, Debug)]
pub struct StepRecord<const NX: usize, const NU: usize, W> {
    /// The step's number, from 0.
    pub step: usize,
    /// The time of the measurement.
    pub time: f64,
    /// The measured state.
    pub state: SVector<f64, NX>,
    /// The input applied until the next step.
    pub input: SVector<f64, NU>,
    /// The weights the scheduler chose.
    pub weights: W,
    /// The solver's report.
    pub report: Report,
    /// The predicted states `x_1..x_Np`.
    pub predicted_states: Vec<SVector<f64, NX>>,
}

/// A recorded closed loop.
#[derive(Clone, Debug)]
pub struct ClosedLoop<const NX: usize, const NU: usize, W> {
    /// Every step, in order.
    pub records: Vec<StepRecord<NX, NU, W>>,
    /// The state after the last step's input was applied.
    pub final_state: SVector<f64, NX>,
    /// The time at `final_state`.
    pub final_time: f64,
}

/// Statistics of a closed loop's solves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Control steps.
    pub steps: usize,
    /// Median solve time.
    pub solve_time_median: Duration,
    /// 95th percentile of the solve time (nearest rank).
    pub solve_time_p95: Duration,
    /// Largest solve time.
    pub solve_time_max: Duration,
    /// Mean SQP iterations per step.
    pub sqp_iterations_mean: f64,
    /// Steps whose status is converged.
    pub converged: usize,
    /// Steps that returned the shifted last plan (no iteration succeeded).
    pub fallbacks: usize,
}

impl<const NX: usize, const NU: usize, W> ClosedLoop<NX, NU, W> {
    /// Solve-time and iteration statistics.
    pub fn summary(&self) -> Summary {
        let reports: Vec<Report> = self.records.iter().map(|r| r.report).collect();
        summarize(&reports)
    }
}

/// Statistics over any set of reports.
pub fn summarize(reports: &[Report]) -> Summary {
    let mut times: Vec<Duration> = reports.iter().map(|r| r.solve_time).collect();
    times.sort();
    let n = reports.len();
    Summary {
        steps: n,
        solve_time_median: crate::stats::median(&times).unwrap_or_default(),
        solve_time_p95: crate::stats::nearest_rank(&times, 95).unwrap_or_default(),
        solve_time_max: times.last().copied().unwrap_or_default(),
        sqp_iterations_mean: if n == 0 {
            0.0
        } else {
            reports.iter().map(|r| r.sqp_iterations as f64).sum::<f64>() / n as f64
        },
        converged: reports.iter().filter(|r| r.status.is_converged()).count(),
        fallbacks: reports.iter().filter(|r| r.fallback).count(),
    }
}

/// When a closed loop gives up before its last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoopLimits {
    /// Stop with [`Error::Fallbacks`] once this many consecutive steps fell
    /// back to the shifted last plan (no SQP iteration succeeded); `None`
    /// (the default) runs to the end whatever the solver reports. A
    /// controller that falls back step after step is steering blind: a model
    /// unstable under its integrator, or a prediction that overflows.
    pub max_consecutive_fallbacks: Option<usize>,
}

impl LoopLimits {
    /// Stop after `count` consecutive fallbacks.
    pub fn max_consecutive_fallbacks(count: usize) -> Self {
        Self {
            max_consecutive_fallbacks: Some(count),
        }
    }
}

/// Runs `steps` control steps from `x0` at `t0`: measure, step the
/// controller, apply the input to the plant for one sampling period.
/// `observe` sees each record as it is made (for progress output).
///
/// The same as [`run_closed_loop_with`] without limits.
///
/// # Errors
/// Whatever [`Controller::step`] returns, and [`Error::NonFinite`] when the
/// plant's state becomes NaN or infinite.
pub fn run_closed_loop<const NX: usize, const NU: usize, M, C, S, G, P, Parts>(
    controller: &mut Controller<NX, NU, M, C, S, G, Parts>,
    plant: &mut P,
    x0: SVector<f64, NX>,
    t0: f64,
    steps: usize,
    observe: impl FnMut(&StepRecord<NX, NU, C::Weights>),
) -> Result<ClosedLoop<NX, NU, C::Weights>, Error>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
    P: Plant<NX, NU>,
    Parts: CostParts<NX, NU, C>,
{
    run_closed_loop_with(
        controller,
        plant,
        x0,
        t0,
        steps,
        &LoopLimits::default(),
        observe,
    )
}

/// Runs `steps` control steps from `x0` at `t0` as [`run_closed_loop`]
/// does, and stops early when `limits` say so.
///
/// The same as [`run_closed_loop_fed`] with nothing fed.
///
/// # Errors
/// As [`run_closed_loop_fed`].
pub fn run_closed_loop_with<const NX: usize, const NU: usize, M, C, S, G, P, Parts>(
    controller: &mut Controller<NX, NU, M, C, S, G, Parts>,
    plant: &mut P,
    x0: SVector<f64, NX>,
    t0: f64,
    steps: usize,
    limits: &LoopLimits,
    observe: impl FnMut(&StepRecord<NX, NU, C::Weights>),
) -> Result<ClosedLoop<NX, NU, C::Weights>, Error>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
    P: Plant<NX, NU>,
    Parts: CostParts<NX, NU, C>,
{
    run_closed_loop_fed(
        controller,
        plant,
        x0,
        t0,
        steps,
        limits,
        |_, _, _| {},
        observe,
    )
}

/// Runs `steps` control steps from `x0` at `t0` as [`run_closed_loop_with`]
/// does; before each step, `feed` gets the controller, the step's index and
/// its time, to set what the controller learns between steps (parameters
/// through [`Controller::model_mut`], [`Controller::cost_mut`] and
/// [`Controller::constraints_mut`]: a measured obstacle, a set point).
///
/// # Errors
/// Whatever [`Controller::step`] returns; [`Error::NonFinite`] when the
/// plant's state becomes NaN or infinite; [`Error::Fallbacks`], naming the
/// first step of the run and its status, when more consecutive steps fell
/// back than [`LoopLimits::max_consecutive_fallbacks`] allows.
#[allow(clippy::too_many_arguments)]
pub fn run_closed_loop_fed<const NX: usize, const NU: usize, M, C, S, G, P, Parts>(
    controller: &mut Controller<NX, NU, M, C, S, G, Parts>,
    plant: &mut P,
    x0: SVector<f64, NX>,
    t0: f64,
    steps: usize,
    limits: &LoopLimits,
    mut feed: impl FnMut(&mut Controller<NX, NU, M, C, S, G, Parts>, usize, f64),
    mut observe: impl FnMut(&StepRecord<NX, NU, C::Weights>),
) -> Result<ClosedLoop<NX, NU, C::Weights>, Error>
where
    M: Model<NX, NU>,
    C: Cost<NX, NU>,
    S: WeightScheduler<NX, NU, Weights = C::Weights>,
    G: Constraint<NX, NU>,
    P: Plant<NX, NU>,
    Parts: CostParts<NX, NU, C>,
{
    let dt = controller.model().sample_time();
    let mut x = x0;
    // Records grow as the loop runs: a loop stopped early allocates only
    // what it used.
    let mut records = Vec::new();
    // The first step of the current run of fallbacks, its time and status.
    let mut fallback_run: Option<(usize, f64, crate::Status)> = None;
    for k in 0..steps {
        let t = t0 + k as f64 * dt;
        feed(controller, k, t);
        let step = controller.step(t, &x)?;
        let record = StepRecord {
            step: k,
            time: t,
            state: x,
            input: step.input,
            weights: step.weights.clone(),
            report: step.report,
            predicted_states: step.predicted_states.to_vec(),
        };
        let u = step.input;
        observe(&record);
        if record.report.fallback {
            let (first_step, first_time, status) =
                *fallback_run.get_or_insert((k, t, record.report.status));
            let count = k + 1 - first_step;
            if limits
                .max_consecutive_fallbacks
                .is_some_and(|max| count >= max)
            {
                return Err(Error::Fallbacks {
                    first_step,
                    first_time,
                    count,
                    status,
                });
            }
        } else {
            fallback_run = None;
        }
        records.push(record);
        x = plant.advance(t, &x, &u, dt);
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "plant state",
                index: i,
                value: x[i],
            });
        }
    }
    Ok(ClosedLoop {
        records,
        final_state: x,
        final_time: t0 + steps as f64 * dt,
    })
}
