//! The hanging chain of masses (acados's `chain_mass` example, after
//! Kouzoupis et al. 2018), shared by the `chain` example, the benchmark and
//! the root package's tests: the model, its rest state, the cost, the wall
//! and the closed loop.
//!
//! Mass 0 is fixed at the origin, masses `1..=M` hang free (`M = masses -
//! 2`, each of [`MASS`] kg, linked by springs of stiffness [`STIFFNESS`] and
//! rest length [`REST_LENGTH`]), and the last mass `M + 1` is moved
//! directly: its velocity is the input `u` in R^3. The state is `(p_1, ..,
//! p_{M+1}, v_1, .., v_M)`, `6 M + 3` numbers. The controller brings the
//! chain back to rest after it was shaken, with the masses kept behind the
//! wall `y >= -0.05` at a price (soft).
//!
//! The formulation, as acados states it:
//! - the predictor is RK4 with one step per sample ([`SAMPLE_TIME`]), the
//!   plant RK4 with [`PLANT_SUBSTEPS`] steps per sample;
//! - the cost is `sum_{k<N} Ts [1/2 |x_k - x_rest|_Q^2 + 1/2 |u_k|_R^2 +
//!   sum_i (Z/2 s_{k,i}^2 + z s_{k,i})] + 1/2 |x_N - x_rest|_Q^2` with `Q =
//!   2 diag(q)`, `q = 1` but `M + 1` on the last mass's position, `R = 0.02
//!   I`, `Z = 1e3`, `z = 1`;
//! - `|u_k| <= 1` componentwise, and the wall `y(p_i) >= -0.05 - s_{k,i}`,
//!   `s_{k,i} >= 0`, for the masses `i = 1..=M+1` at the stages `k =
//!   1..N-1`.
//!
//! How that maps onto the crate:
//! - Each mass's wall row is a soft row with the L1 price `Ts z`. Soft rows
//!   of one price share one slack per stage (priced at their largest
//!   violation, [`Constraint::softening`]); rows of different prices get
//!   slacks of their own, so row `i` is priced `Ts z (1 + i 1e-9)`: a slack
//!   per mass, as acados has, at prices that differ from `Ts z` by at most
//!   `6e-9` relative.
//! - The softening has one price per row, linear; the quadratic price `Ts
//!   Z/2 s^2` is in the cost as `Ts Z/2 max(0, -0.05 - y)^2`. At the
//!   optimum `s = max(0, -0.05 - y)` (the slack is the violation or zero),
//!   so the two are the same problem.
//! - The cost's stage `j` sees `x_j` and `u_{j-1}` ([`Stage`]): the state
//!   terms of stages `1..N-1` and the input terms of all `N` stages are
//!   acados's stage terms (the one of `x_0` is a constant), the terminal
//!   term is acados's terminal term.
//! - Hessian: multiple shooting refuses `HessianApproximation::GaussNewton`;
//!   the default `Exact` is a generalised Gauss-Newton Hessian (the cost's
//!   exact Hessian, the dynamics' curvature left out), which for this
//!   quadratic cost is acados's Gauss-Newton Hessian.
//! - acados starts its first solve from `x_k = x_rest`, `u_k = 0`; here the
//!   first plan holds `u = 0` and its states are that plan's prediction from
//!   the measured state (the crate has no initial state trajectory). The
//!   first step's optimum is the same; its iteration count may differ.

// Each of the example, the benchmark and the test uses part of the module.
#![allow(dead_code)]

use std::time::Duration;

use nmpc_core::nalgebra::{Matrix3, SVector, Vector3};
use nmpc_core::simulate::{IntegratedPlant, Plant, summarize};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Discretized, Dynamics, Fixed, Formulation, Integrator,
    IterationMode, Number, QpAccuracy, QpMethod, Report, Settings, Softening, Stage,
};

/// The fewest masses (two fixed ends and one free mass).
pub const MIN_MASSES: usize = 3;
/// The most masses the example is built for.
pub const MAX_MASSES: usize = 6;
/// Each free mass, kg.
pub const MASS: f64 = 0.033;
/// The springs' stiffness, N/m.
pub const STIFFNESS: f64 = 1.0;
/// The springs' rest length, m.
pub const REST_LENGTH: f64 = 0.033;
/// Gravity's acceleration, m/s^2 (along `-z`).
pub const GRAVITY: f64 = 9.81;
/// The wall: every mass keeps `y >= WALL` (soft).
pub const WALL: f64 = -0.05;
/// The wall rows' linear slack price per stage, before the factor `Ts`.
pub const SLACK_LINEAR: f64 = 1.0;
/// The wall rows' quadratic slack price per stage (`Z` of `Z/2 s^2`),
/// before the factor `Ts`.
pub const SLACK_QUADRATIC: f64 = 1e3;
/// The input weight (`R = R_WEIGHT I`).
pub const R_WEIGHT: f64 = 0.02;
/// Sampling time, s.
pub const SAMPLE_TIME: f64 = 0.2;
/// Prediction and control horizon, samples.
pub const HORIZON: usize = 40;
/// Closed-loop steps.
pub const STEPS: usize = 25;
/// RK4 steps per sample of the simulated plant.
pub const PLANT_SUBSTEPS: usize = 10;
/// The samples of [`DRIVE_INPUT`] that shake the chain out of rest before
/// the loop starts.
pub const DRIVE_STEPS: usize = 5;
/// The input that shakes the chain.
pub const DRIVE_INPUT: [f64; 3] = [-1.0, 1.0, 1.0];
/// The input bound, componentwise, m/s.
pub const INPUT_LIMIT: f64 = 1.0;
/// The SQP's KKT tolerance.
pub const KKT_TOLERANCE: f64 = 1e-6;
/// The SQP's iteration cap, cold start included.
pub const MAX_ITERATIONS: usize = 50;

/// The number of free masses `M` of a chain with `NX = 6 M + 3` states.
pub const fn free_masses(nx: usize) -> usize {
    (nx - 3) / 6
}

/// The number of states of a chain of `masses` masses, both ends included.
pub const fn states(masses: usize) -> usize {
    6 * (masses - 2) + 3
}

/// The chain's continuous dynamics with `NX = 6 M + 3` states.
#[derive(Clone, Copy, Debug, Default)]
pub struct Chain<const NX: usize>;

impl<const NX: usize> Chain<NX> {
    /// Refuses, at compile time, a state count that is no chain's.
    const SHAPE: () = assert!(
        NX >= 9 && (NX - 3).is_multiple_of(6),
        "a chain has 6 M + 3 states"
    );
    /// The free masses.
    pub const FREE: usize = {
        let () = Self::SHAPE;
        free_masses(NX)
    };

    /// The predictor: RK4, one step per sample.
    ///
    /// # Errors
    /// None for these constants; [`Discretized::new`]'s errors otherwise.
    pub fn predictor() -> Result<Discretized<Self>, nmpc_core::Error> {
        Discretized::new(Chain, Integrator::Rk4 { substeps: 1 }, SAMPLE_TIME)
    }

    /// The position of mass `i` (`1..=M+1`) in `x`.
    fn position<D: Number>(x: &SVector<D, NX>, i: usize) -> [D; 3] {
        let o = 3 * (i - 1);
        [x[o], x[o + 1], x[o + 2]]
    }
}

impl<const NX: usize> Dynamics<NX, 3> for Chain<NX> {
    fn derivative<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, 3>) -> SVector<D, NX> {
        let m = Self::FREE;
        let velocities = 3 * (m + 1);
        let mut dx = SVector::<D, NX>::from_element(D::from(0.0));
        for i in 0..3 * m {
            dx[i] = x[velocities + i];
        }
        for c in 0..3 {
            dx[3 * m + c] = u[c];
        }
        // The link forces per unit mass, F_j = (D/m)(1 - L/|d_j|) d_j; mass
        // i's acceleration is F_{i+1} - F_i + g.
        let mut previous = [D::from(0.0); 3];
        let mut force_before = [D::from(0.0); 3];
        for j in 1..=m + 1 {
            let p = Self::position(x, j);
            let d = [p[0] - previous[0], p[1] - previous[1], p[2] - previous[2]];
            let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let scale = length.recip() * (-STIFFNESS * REST_LENGTH / MASS) + STIFFNESS / MASS;
            let force = [d[0] * scale, d[1] * scale, d[2] * scale];
            if j >= 2 {
                let o = velocities + 3 * (j - 2);
                for c in 0..3 {
                    dx[o + c] = force[c] - force_before[c];
                }
                dx[o + 2] -= GRAVITY;
            }
            previous = p;
            force_before = force;
        }
        dx
    }
}

/// The rest state: velocities zero, the last mass at `(6 L (M + 1), 0, 0)`
/// and the free masses where every acceleration is zero.
///
/// At rest each mass's links balance its weight, so the link forces per
/// unit mass are `F_j = F_1 + (j - 1) (0, 0, g)`, and each link is
/// stretched along its force to `d_j = (L / |F_j| + m / D) F_j`. Newton's
/// method on the three components of `F_1` closes the chain: `sum_j d_j`
/// is the last mass's position.
///
/// # Errors
/// A message when Newton's method does not converge (it does for every
/// chain of the example).
pub fn rest_state<const NX: usize>() -> Result<SVector<f64, NX>, String> {
    let m = Chain::<NX>::FREE;
    let links = m + 1;
    let end = Vector3::new(6.0 * REST_LENGTH * links as f64, 0.0, 0.0);
    let lift = Vector3::new(0.0, 0.0, GRAVITY);
    let link = |f: &Vector3<f64>| (REST_LENGTH / f.norm() + MASS / STIFFNESS) * f;
    let residual = |f1: &Vector3<f64>| {
        (0..links)
            .map(|j| link(&(f1 + lift * j as f64)))
            .sum::<Vector3<f64>>()
            - end
    };
    // A symmetric chain's first link carries half the weight of the free
    // masses; the horizontal tension stretches each link to about its share
    // of the span.
    let mut f1 = Vector3::new(end.x / links as f64 / MASS, 0.0, -GRAVITY * m as f64 / 2.0);
    let mut r = residual(&f1);
    for _ in 0..100 {
        if r.norm() <= 1e-15 * end.norm() {
            break;
        }
        let jacobian: Matrix3<f64> = (0..links)
            .map(|j| {
                let f = f1 + lift * j as f64;
                let n = f.norm();
                Matrix3::identity() * (REST_LENGTH / n + MASS / STIFFNESS)
                    - f * f.transpose() * (REST_LENGTH / (n * n * n))
            })
            .sum();
        let step = jacobian
            .lu()
            .solve(&(-r))
            .ok_or("the rest state's Newton matrix is singular")?;
        // Backtracking keeps the residual falling from a poor first guess.
        let mut t = 1.0;
        loop {
            let trial = f1 + step * t;
            let rt = residual(&trial);
            if rt.norm() < r.norm() || t < 1e-8 {
                f1 = trial;
                r = rt;
                break;
            }
            t *= 0.5;
        }
    }
    if r.norm() > 1e-12 {
        return Err(format!(
            "the rest state's Newton iteration stopped at a residual of {:.1e} m",
            r.norm()
        ));
    }
    let mut x = SVector::<f64, NX>::zeros();
    let mut p = Vector3::zeros();
    for j in 0..links {
        p += link(&(f1 + lift * j as f64));
        x.fixed_rows_mut::<3>(3 * j).copy_from(&p);
    }
    // The last mass exactly where it is placed.
    x.fixed_rows_mut::<3>(3 * m).copy_from(&end);
    Ok(x)
}

/// The state weights `q` (`Q = 2 diag(q)`): 1, but `M + 1` on the last
/// mass's position.
pub fn state_weights<const NX: usize>() -> SVector<f64, NX> {
    let m = Chain::<NX>::FREE;
    SVector::from_fn(|i, _| {
        if (3 * m..3 * m + 3).contains(&i) {
            (m + 1) as f64
        } else {
            1.0
        }
    })
}

/// acados's cost, with the wall's quadratic slack price (see the module's
/// docs).
#[derive(Clone, Debug)]
pub struct ChainCost<const NX: usize> {
    /// The rest state the chain is driven to.
    pub rest: SVector<f64, NX>,
    /// The state weights `q`.
    pub q: SVector<f64, NX>,
    /// The horizon `N`: stage `N`'s state is priced by the terminal term.
    pub horizon: usize,
}

impl<const NX: usize> ChainCost<NX> {
    /// The cost of driving to `rest` over `horizon` samples.
    pub fn new(rest: SVector<f64, NX>, horizon: usize) -> Self {
        Self {
            rest,
            q: state_weights::<NX>(),
            horizon,
        }
    }

    /// `1/2 |x - x_rest|_Q^2 = sum_i q_i (x_i - x_rest,i)^2`.
    fn state_term<D: Number>(&self, x: &SVector<D, NX>) -> D {
        let mut l = D::from(0.0);
        for i in 0..NX {
            let e = x[i] - self.rest[i];
            l += e * e * self.q[i];
        }
        l
    }
}

impl<const NX: usize> Cost<NX, 3> for ChainCost<NX> {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, NX, 3>, _: &()) -> D {
        let u = s.u;
        let mut l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * (R_WEIGHT / 2.0);
        if s.index < self.horizon {
            l += self.state_term(s.x);
            // The wall's quadratic slack price, Z/2 max(0, WALL - y)^2.
            for i in 1..=Chain::<NX>::FREE + 1 {
                let violation = D::from(WALL) - s.x[3 * (i - 1) + 1];
                if violation.re() > 0.0 {
                    l += violation * violation * (SLACK_QUADRATIC / 2.0);
                }
            }
        }
        l * SAMPLE_TIME
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, NX>, _: &()) -> D {
        self.state_term(x)
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

/// The wall `y(p_i) >= WALL` for every mass but the fixed one, at the
/// stages `1..N-1`, each row soft with a slack of its own (see the module's
/// docs).
#[derive(Clone, Copy, Debug)]
pub struct Wall<const NX: usize> {
    /// The horizon `N`: stage `N` has no wall (its rows are constant and
    /// satisfied).
    pub horizon: usize,
}

impl<const NX: usize> Constraint<NX, 3> for Wall<NX> {
    fn count(&self) -> usize {
        Chain::<NX>::FREE + 1
    }

    fn softening(&self, row: usize) -> Option<Softening> {
        Some(Softening::Soft {
            penalty: SAMPLE_TIME * SLACK_LINEAR * (1.0 + row as f64 * 1e-9),
        })
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, NX, 3>, out: &mut [D]) {
        for (i, g) in out.iter_mut().enumerate() {
            *g = if s.index < self.horizon {
                D::from(WALL) - s.x[3 * i + 1]
            } else {
                D::from(-1.0)
            };
        }
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

/// The controller of a chain with `NX` states.
pub type ChainController<const NX: usize> =
    Controller<NX, 3, Discretized<Chain<NX>>, ChainCost<NX>, Fixed<()>, Wall<NX>>;

/// The settings: `Np = Nc = N`, the given formulation and mode, the KKT
/// tolerance and iteration cap of the SQP (cold start included), the QP
/// solver chosen automatically (the Riccati interior point in multiple
/// shooting, since `Nc = Np`).
///
/// The Hessian is the default `Exact`: multiple shooting refuses
/// `GaussNewton`, and `Exact` leaves the dynamics' curvature out, which for
/// this quadratic cost makes it acados's Gauss-Newton Hessian.
///
/// # Errors
/// None for these constants; [`Settings::builder`]'s otherwise.
pub fn settings(
    formulation: Formulation,
    mode: IterationMode,
) -> Result<Settings, nmpc_core::Error> {
    Settings::builder()
        .prediction_horizon(HORIZON)
        .control_horizon(HORIZON)
        .formulation(formulation)
        .mode(mode)
        .qp_method(QpMethod::Auto)
        // Measured on this chain: full QPs take the SQP to Clarabel's
        // iteration counts in less time than adaptive ones, and real-time
        // iteration to converged SQP's closed-loop cost.
        .qp_accuracy(QpAccuracy::Full)
        .kkt_tolerance(KKT_TOLERANCE)
        .max_iterations(MAX_ITERATIONS)
        .cold_start_max_iterations(MAX_ITERATIONS)
        .build()
}

/// The chain's controller with `settings`, driving to `rest`.
///
/// # Errors
/// Whatever building the controller returns.
pub fn controller<const NX: usize>(
    settings: Settings,
    rest: SVector<f64, NX>,
) -> Result<ChainController<NX>, nmpc_core::Error> {
    let horizon = settings.prediction_horizon;
    Controller::builder(
        Chain::<NX>::predictor()?,
        ChainCost::new(rest, horizon),
        Fixed(()),
    )
    .settings(settings)
    .input_bounds(Bounds::symmetric(
        "input",
        SVector::from_element(INPUT_LIMIT),
    )?)
    .constraints(Wall { horizon })
    .build()
}

/// The loop's initial state: the rest state shaken by [`DRIVE_INPUT`] for
/// [`DRIVE_STEPS`] samples of the plant.
///
/// # Errors
/// None for these constants; [`IntegratedPlant::new`]'s otherwise.
pub fn initial_state<const NX: usize>(
    rest: &SVector<f64, NX>,
) -> Result<SVector<f64, NX>, nmpc_core::Error> {
    let mut plant = IntegratedPlant::new(Chain::<NX>, PLANT_SUBSTEPS)?;
    let u = SVector::from(DRIVE_INPUT);
    let mut x = *rest;
    for k in 0..DRIVE_STEPS {
        x = plant.advance(k as f64 * SAMPLE_TIME, &x, &u, SAMPLE_TIME);
    }
    Ok(x)
}

/// What a closed loop of the chain did.
#[derive(Clone, Debug)]
pub struct ChainRun {
    /// The number of masses, both ends included.
    pub masses: usize,
    /// Full SQP or real-time iteration.
    pub mode: IterationMode,
    /// Every step's report.
    pub reports: Vec<Report>,
    /// `sum_k |x_k - x_rest|_Q^2 + |u_k|_R^2` over the measured states and
    /// the applied inputs (acados's closed-loop cost).
    pub closed_loop_cost: f64,
    /// The smallest `y - WALL` of the free masses over the measured states
    /// and the final one, m (negative: through the wall).
    pub min_wall_distance_m: f64,
    /// The first step's plan `u_0..u_{N-1}`.
    pub first_inputs: Vec<[f64; 3]>,
}

impl ChainRun {
    /// The solve times' median, 95th percentile (nearest rank) and maximum.
    pub fn step_times(&self) -> (Duration, Duration, Duration) {
        let s = summarize(&self.reports);
        let max = self
            .reports
            .iter()
            .map(|r| r.solve_time)
            .max()
            .unwrap_or_default();
        (s.solve_time_median, s.solve_time_p95, max)
    }

    /// The mean SQP iterations per step.
    pub fn sqp_iterations_mean(&self) -> f64 {
        summarize(&self.reports).sqp_iterations_mean
    }

    /// The QP rescues (Clarabel after the Riccati interior point failed)
    /// over the loop.
    pub fn qp_rescues(&self) -> usize {
        self.reports.iter().map(|r| r.qp_rescues).sum()
    }

    /// The mode's name on the command line.
    pub fn mode_name(&self) -> &'static str {
        match self.mode {
            IterationMode::RealTimeIteration => "rti",
            _ => "sqp",
        }
    }

    /// The run as one JSON object (the example's `--json` output).
    pub fn json(&self) -> serde_json::Value {
        let (median, p95, max) = self.step_times();
        serde_json::json!({
            "masses": self.masses,
            "mode": self.mode_name(),
            "median_step_us": median.as_secs_f64() * 1e6,
            "p95_step_us": p95.as_secs_f64() * 1e6,
            "max_step_us": max.as_secs_f64() * 1e6,
            "sqp_iterations_mean": self.sqp_iterations_mean(),
            "closed_loop_cost": self.closed_loop_cost,
            "min_wall_distance_m": self.min_wall_distance_m,
            "first_inputs": self.first_inputs,
        })
    }
}

/// The closed loop of a chain of `masses` masses ([`MIN_MASSES`] to
/// [`MAX_MASSES`]) with `settings` (usually [`settings`]'s).
///
/// # Errors
/// A message naming the number of masses when it is outside the range;
/// whatever building the controller or a step returns.
pub fn run(masses: usize, settings: Settings) -> Result<ChainRun, Box<dyn std::error::Error>> {
    match masses {
        3 => run_states::<{ states(3) }>(masses, settings),
        4 => run_states::<{ states(4) }>(masses, settings),
        5 => run_states::<{ states(5) }>(masses, settings),
        6 => run_states::<{ states(6) }>(masses, settings),
        _ => Err(format!(
            "{masses} masses: the chain is built for {MIN_MASSES} to {MAX_MASSES} masses"
        )
        .into()),
    }
}

fn run_states<const NX: usize>(
    masses: usize,
    settings: Settings,
) -> Result<ChainRun, Box<dyn std::error::Error>> {
    let rest = rest_state::<NX>()?;
    let mode = settings.mode;
    let mut controller = controller(settings, rest)?;
    let mut plant = IntegratedPlant::new(Chain::<NX>, PLANT_SUBSTEPS)?;
    let q = state_weights::<NX>() * 2.0;
    let free = Chain::<NX>::FREE;
    let wall_distance = |x: &SVector<f64, NX>| {
        (0..free)
            .map(|i| x[3 * i + 1] - WALL)
            .fold(f64::INFINITY, f64::min)
    };
    let mut x = initial_state(&rest)?;
    let mut reports = Vec::with_capacity(STEPS);
    let mut first_inputs = Vec::new();
    let mut cost = 0.0;
    let mut min_wall = wall_distance(&x);
    for k in 0..STEPS {
        let t = k as f64 * SAMPLE_TIME;
        let step = controller.step(t, &x)?;
        if k == 0 {
            first_inputs = step
                .predicted_inputs
                .iter()
                .map(|u| [u[0], u[1], u[2]])
                .collect();
        }
        let u = step.input;
        reports.push(step.report);
        let e = x - rest;
        cost += e.component_mul(&e).dot(&q) + u.norm_squared() * R_WEIGHT;
        x = plant.advance(t, &x, &u, SAMPLE_TIME);
        min_wall = min_wall.min(wall_distance(&x));
    }
    Ok(ChainRun {
        masses,
        mode,
        reports,
        closed_loop_cost: cost,
        min_wall_distance_m: min_wall,
        first_inputs,
    })
}
