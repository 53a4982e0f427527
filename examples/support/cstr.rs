//! do-mpc's continuous stirred tank reactor (CSTR) example, shared by the
//! `cstr` example, the benchmark and the root package's tests: the model with
//! do-mpc's published parameters in its own units (hours, litres, mol,
//! kJ, degrees Celsius), the cost, the soft temperature limit and the closed
//! loop.
//!
//! Reactions A -> B -> C and 2A -> D in a jacketed tank; the inputs are the
//! feed `F` (1/h, the dilution rate) and the heat flow `Q_dot` (kJ/h) into
//! the jacket; the controller drives the concentration of B to 0.6 mol/l
//! (or to a set point changed mid-run through the cost's parameter).

// Each of the example, the benchmark and the test uses part of the module.
#![allow(dead_code)]

use std::time::Duration;

use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, LoopLimits, run_closed_loop_fed, summarize};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Fixed, Model, Number, Report, Settings, Softening, Stage,
};

/// The states: concentrations of A and B (mol/l), reactor and jacket
/// temperatures (degrees Celsius).
pub const STATES: [&str; 4] = ["C_a", "C_b", "T_R", "T_K"];
/// The inputs: feed (1/h) and heat flow into the jacket (kJ/h).
pub const INPUTS: [&str; 2] = ["F", "Q_dot"];
/// The set point of the concentration of B, mol/l.
pub const CB_SET_POINT: f64 = 0.6;
/// The soft upper limit of the reactor temperature, degrees Celsius.
pub const TR_LIMIT: f64 = 140.0;
/// The price per degree (and stage) above [`TR_LIMIT`], as do-mpc's
/// `penalty_term_cons`.
pub const TR_PENALTY: f64 = 1e2;
/// do-mpc's initial state.
pub const X0: [f64; 4] = [0.8, 0.5, 134.14, 130.0];
/// Prediction (and control) horizon, samples.
pub const HORIZON: usize = 20;
/// Closed-loop steps of the example.
pub const STEPS: usize = 50;
/// RK4 steps per sample of the simulated plant (1.8 s each).
pub const PLANT_SUBSTEPS: usize = 10;
/// The scale of each state for the solver (do-mpc's `mpc.scaling`): the
/// temperatures are around 100 degrees, the concentrations around 1.
pub const X_SCALE: [f64; 4] = [1.0, 1.0, 100.0, 100.0];
/// The scale of each input for the solver (do-mpc's `mpc.scaling`).
pub const U_SCALE: [f64; 2] = [100.0, 2000.0];
/// do-mpc's input-move penalties (its `rterm`) on `F` and `Q_dot`, on the
/// moves divided by [`U_SCALE`].
pub const RTERM: [f64; 2] = [0.1, 1e-3];

/// The reactor with do-mpc's parameters (`alpha = beta = 1`, the nominal
/// case of its uncertain ones). Time in hours: the sampling time is
/// 0.005 h (18 s).
///
/// RK4 with 2 steps per sample (0.0025 h): the fastest rates of the
/// linearised dynamics are the dilution `F` (up to 100/h), the reactions'
/// `K_1 + 2 K_3 C_a` (about 110/h at 140 degrees and C_a = 2) and the jacket's
/// `K_w A_R / (m_k Cp_k)` (87/h), so `h |lambda|` stays near 0.5, well inside
/// RK4's stability interval (2.78 on the negative real axis), and the
/// model's one-sample error against the finely integrated plant stays far
/// below the set-point tolerance. One step per sample would still be
/// stable (about 1.1) but four times less accurate.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 4, inputs = 2, dynamics = ode, integrator = rk4, substeps = 2, sample_time = 0.005)]
pub struct Cstr {
    /// Uncertain activation-energy factor of 2A -> D.
    pub alpha: f64,
    /// Uncertain rate factor of A -> B.
    pub beta: f64,
}

/// Pre-exponential factors, 1/h (A -> B, B -> C) and l/(mol h) (2A -> D).
const K0_AB: f64 = 1.287e12;
const K0_BC: f64 = 1.287e12;
const K0_AD: f64 = 9.043e9;
/// Activation energies over the gas constant, K.
const E_A_AB: f64 = 9758.3;
const E_A_BC: f64 = 9758.3;
const E_A_AD: f64 = 8560.0;
/// Reaction enthalpies, kJ/mol.
const H_R_AB: f64 = 4.2;
const H_R_BC: f64 = -11.0;
const H_R_AD: f64 = -41.85;
/// Density (kg/l), heat capacities (kJ/(kg K)), wall area (m^2), volume (l),
/// coolant mass (kg), inflow temperature (degrees C), heat transfer
/// coefficient (kJ/(h m^2 K)), feed concentration of A (mol/l).
const ROU: f64 = 0.9342;
const CP: f64 = 3.01;
const CP_K: f64 = 2.0;
const A_R: f64 = 0.215;
const V_R: f64 = 10.01;
const M_K: f64 = 5.0;
const T_IN: f64 = 130.0;
const K_W: f64 = 4032.0;
const C_A0: f64 = (5.7 + 4.5) / 2.0;

impl Cstr {
    /// The nominal reactor, `alpha = beta = 1`.
    pub const NOMINAL: Cstr = Cstr {
        alpha: 1.0,
        beta: 1.0,
    };

    fn ode<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 2>) -> SVector<D, 4> {
        let (c_a, c_b, t_r, t_k) = (x[0], x[1], x[2], x[3]);
        let (f, q_dot) = (u[0], u[1]);
        // Arrhenius rates at the absolute temperature: exp(-E / T) as
        // exp(T^-1 * -E), since `f64 / D` is not an operator of `D`.
        let inv_t = (t_r + 273.15).recip();
        let k_1 = (inv_t * -E_A_AB).exp() * (self.beta * K0_AB);
        let k_2 = (inv_t * -E_A_BC).exp() * K0_BC;
        let k_3 = (inv_t * -(self.alpha * E_A_AD)).exp() * K0_AD;
        let wall = t_k - t_r; // heat flows from the jacket into the reactor when positive
        let dc_a = f * (-c_a + C_A0) - k_1 * c_a - k_3 * c_a * c_a;
        let dc_b = -(f * c_b) + k_1 * c_a - k_2 * c_b;
        let dt_r = (k_1 * c_a * H_R_AB + k_2 * c_b * H_R_BC + k_3 * c_a * c_a * H_R_AD)
            * (-1.0 / (ROU * CP))
            + f * (-t_r + T_IN)
            + wall * (K_W * A_R / (ROU * CP * V_R));
        let dt_k = (q_dot - wall * (K_W * A_R)) * (1.0 / (M_K * CP_K));
        SVector::from([dc_a, dc_b, dt_r, dt_k])
    }
}

/// do-mpc's objective: `(C_b - set_point)^2` at every stage and at the
/// end. The set point is a parameter: [`Controller::cost_mut`] changes it
/// between steps (do-mpc's time-varying parameter, `tvp`).
#[derive(Clone, Copy, Debug)]
pub struct CbTracking {
    /// The concentration of B to reach, mol/l.
    pub set_point: f64,
}

impl CbTracking {
    /// do-mpc's set point, [`CB_SET_POINT`].
    pub const DO_MPC: Self = Self {
        set_point: CB_SET_POINT,
    };
}

impl Cost<4, 2> for CbTracking {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 2>, _w: &()) -> D {
        let e = s.x[1] - self.set_point;
        // do-mpc's rterm, the input-move penalty, on the moves in do-mpc's
        // scaled units (the optimiser's variables there).
        let du = s.du();
        let (df, dq) = (du[0] * (1.0 / U_SCALE[0]), du[1] * (1.0 / U_SCALE[1]));
        e * e + df * df * RTERM[0] + dq * dq * RTERM[1]
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 4>, _w: &()) -> D {
        let e = x[1] - self.set_point;
        e * e
    }
}

/// do-mpc's soft constraint `T_R <= 140` (its `set_nl_cons`), one row per
/// stage, softened by the settings' constraint softening.
#[derive(Clone, Copy, Debug)]
pub struct ReactorTemperatureLimit;

impl Constraint<4, 2> for ReactorTemperatureLimit {
    fn count(&self) -> usize {
        1
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 2>, out: &mut [D]) {
        out[0] = s.x[2] - TR_LIMIT;
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

/// The hard bounds on the states: do-mpc's, without the upper side of
/// `T_R`, which is the soft [`ReactorTemperatureLimit`].
pub fn state_bounds() -> Bounds<4> {
    Bounds::new(
        "state",
        SVector::from([0.1, 0.1, 50.0, 50.0]),
        SVector::from([2.0, 2.0, f64::INFINITY, 140.0]),
    )
    .expect("finite, ordered bounds")
}

/// The bounds on the inputs: `F` in [5, 100] 1/h, `Q_dot` in [-8500, 0] kJ/h.
pub fn input_bounds() -> Bounds<2> {
    Bounds::new(
        "input",
        SVector::from([5.0, -8500.0]),
        SVector::from([100.0, 0.0]),
    )
    .expect("finite, ordered bounds")
}

/// The controller's settings: do-mpc's horizon (inputs free over all of
/// it), the soft temperature limit priced as do-mpc prices it, hard state
/// bounds.
pub fn settings() -> Settings {
    let mut settings = Settings::with_horizons(HORIZON, HORIZON);
    settings.constraint_softening = Softening::Soft {
        penalty: TR_PENALTY,
    };
    settings.state_bound_softening = Softening::Hard;
    settings
}

/// What a closed loop of the reactor did.
#[derive(Clone, Debug)]
pub struct CstrRun {
    /// Every step's report.
    pub reports: Vec<Report>,
    /// The measured states, one per step, then the final state.
    pub states: Vec<SVector<f64, 4>>,
    /// The applied inputs, one per step.
    pub inputs: Vec<SVector<f64, 2>>,
    /// The set point each step drove `C_b` to, mol/l.
    pub set_points: Vec<f64>,
}

impl CstrRun {
    /// Control steps.
    pub fn steps(&self) -> usize {
        self.reports.len()
    }

    /// The share of steps whose solve converged.
    pub fn converged_fraction(&self) -> f64 {
        let converged = self
            .reports
            .iter()
            .filter(|r| r.status.is_converged())
            .count();
        converged as f64 / self.reports.len().max(1) as f64
    }

    /// The set point of the last step, mol/l.
    pub fn final_set_point(&self) -> f64 {
        self.set_points.last().copied().unwrap_or(CB_SET_POINT)
    }

    /// The concentration of B after the last step's input was applied.
    pub fn cb_final(&self) -> f64 {
        self.states.last().map_or(f64::NAN, |x| x[1])
    }

    /// The highest reactor temperature over the loop (measured states and
    /// the final one).
    pub fn tr_max(&self) -> f64 {
        self.states
            .iter()
            .map(|x| x[2])
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Median and 95th percentile (nearest rank) of the step's solve time.
    pub fn step_time(&self) -> (Duration, Duration) {
        let s = summarize(&self.reports);
        (s.solve_time_median, s.solve_time_p95)
    }

    /// The run as one JSON object (the example's `--json` output).
    pub fn json(&self) -> serde_json::Value {
        let (median, p95) = self.step_time();
        serde_json::json!({
            "steps": self.steps(),
            "converged_fraction": self.converged_fraction(),
            "cb_final": self.cb_final(),
            "set_point_final": self.final_set_point(),
            "tr_max": self.tr_max(),
            "median_step_us": median.as_secs_f64() * 1e6,
            "p95_step_us": p95.as_secs_f64() * 1e6,
        })
    }
}

/// A change of the set point during a closed loop: from step `step` on,
/// the controller drives `C_b` to `set_point`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetPointChange {
    /// The first step under the new set point.
    pub step: usize,
    /// The new set point, mol/l.
    pub set_point: f64,
}

/// `steps` closed-loop steps from do-mpc's initial state: the controller on
/// the RK4 model, the plant the same dynamics integrated finely
/// ([`PLANT_SUBSTEPS`] RK4 steps per sample). `scaled` gives the solver
/// do-mpc's scaling ([`X_SCALE`], [`U_SCALE`]); without it the solver works
/// in the natural units, where `Q_dot` spans thousands and the
/// concentrations tenths.
///
/// # Errors
/// Whatever building the controller or the closed loop returns.
pub fn run(scaled: bool, steps: usize) -> Result<CstrRun, nmpc_core::Error> {
    run_with(scaled, steps, None)
}

/// [`run`], with the set point changed mid-run through the cost's
/// parameter when `change` says so.
///
/// # Errors
/// Whatever building the controller or the closed loop returns.
pub fn run_with(
    scaled: bool,
    steps: usize,
    change: Option<SetPointChange>,
) -> Result<CstrRun, nmpc_core::Error> {
    let model = Cstr::NOMINAL;
    let mut builder = Controller::builder(model, CbTracking::DO_MPC, Fixed(()))
        .settings(settings())
        .input_bounds(input_bounds())
        .state_bounds(state_bounds())
        .constraints(ReactorTemperatureLimit);
    if scaled {
        builder = builder.scaling(SVector::from(X_SCALE), SVector::from(U_SCALE));
    }
    let mut controller = builder.build()?;
    let mut plant = IntegratedPlant::new(model, PLANT_SUBSTEPS)?;
    let mut set_points = Vec::with_capacity(steps);
    let log = run_closed_loop_fed(
        &mut controller,
        &mut plant,
        SVector::from(X0),
        0.0,
        steps,
        &LoopLimits::default(),
        |controller, k, _| {
            if let Some(c) = change
                && k == c.step
            {
                controller.cost_mut().set_point = c.set_point;
            }
            set_points.push(controller.cost().set_point);
        },
        |_| {},
    )?;
    let mut states: Vec<_> = log.records.iter().map(|r| r.state).collect();
    states.push(log.final_state);
    Ok(CstrRun {
        reports: log.records.iter().map(|r| r.report).collect(),
        states,
        inputs: log.records.iter().map(|r| r.input).collect(),
        set_points,
    })
}
