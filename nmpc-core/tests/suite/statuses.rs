//! Statuses that say what happened, on small plants at `Np = Nc = 30`: a
//! cold start from a plan of zeros that converges and says so, steps whose
//! tolerance is out of the arithmetic's reach ending stationary rather than
//! failed, and models that are not finite somewhere in their domain (trial
//! points refused and named, the integrator told from the domain, inputs
//! whose prediction is not finite replaced).

use std::cell::Cell;

use crate::common::Unicycle;
use nmpc_core::nalgebra::{SVector, Vector1, Vector2, Vector4};
use nmpc_core::simulate::{IntegratedPlant, Plant};
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Discretized, Dynamics, Fixed, Formulation, InputSource,
    Integrator, IterationMode, Model, NonFinite, NonFiniteCause, Number, Settings, Softening,
    Stage, Status,
};

const NP: usize = 30;
const DT: f64 = 0.1;

const UNICYCLE: Unicycle = Unicycle { drag: 0.2 };

/// A pair of double integrators with drag: position `(x, y)`, velocity;
/// the inputs are the accelerations. `ax` is not finite above
/// `finite_below` (a square root of a negative number), and NaN inside the
/// window `nan_window` (set between steps).
#[derive(Clone, Debug)]
struct Pair {
    finite_below: f64,
    nan_window: Cell<(f64, f64)>,
}

impl Pair {
    fn new(finite_below: f64) -> Self {
        Self {
            finite_below,
            nan_window: Cell::new((f64::NAN, f64::NAN)),
        }
    }
}

impl Dynamics<4, 2> for Pair {
    fn derivative<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 2>) -> SVector<D, 4> {
        // Zero inside the domain (with a zero derivative), NaN outside it.
        let gate = if self.finite_below.is_finite() {
            (-u[0] + self.finite_below).sqrt() * 0.0
        } else {
            D::from(0.0)
        };
        let (lo, hi) = self.nan_window.get();
        let ux = u[0].re();
        let window = if ux > lo && ux < hi {
            D::from(f64::NAN)
        } else {
            D::from(0.0)
        };
        SVector::from([
            x[2],
            x[3],
            u[0] + gate + window - x[2] * 0.2,
            u[1] - x[3] * 0.2,
        ])
    }
}

impl Model<4, 2> for Pair {
    fn sample_time(&self) -> f64 {
        DT
    }
    fn predict<D: Number>(&self, x: &SVector<D, 4>, u: &SVector<D, 2>) -> SVector<D, 4> {
        nmpc_core::rk4(|x, u| self.derivative(x, u), x, u, DT, 1)
    }
    fn continuous_dynamics(
        &self,
        x: &SVector<f64, 4>,
        u: &SVector<f64, 2>,
    ) -> Option<SVector<f64, 4>> {
        Some(self.derivative(x, u))
    }
}

/// To `goal` at rest, with penalties on both inputs' moves.
struct ToGoal {
    goal: f64,
    weight: f64,
}

impl Cost<4, 2> for ToGoal {
    type Weights = ();
    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 2>, _: &()) -> D {
        let (x, u, p) = (s.x, s.u, s.u_prev);
        let (ex, ey) = (x[0] - self.goal, x[1]);
        let (d0, d1) = (u[0] - p[0], u[1] - p[1]);
        (ex * ex + ey * ey) * self.weight
            + x[3] * x[3] * 0.1
            + (u[0] * u[0] + u[1] * u[1]) * 0.01
            + (d0 * d0 + d1 * d1) * 0.5
    }
    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 4>, _: &()) -> D {
        let ex = x[0] - self.goal;
        (ex * ex + x[1] * x[1]) * (10.0 * self.weight) + x[3] * x[3]
    }
    fn uses_previous_input(&self) -> Option<bool> {
        Some(true)
    }
}

/// A disc of radius 0.5 at (2, 0.3) to keep out of, softened.
struct Disc;

impl Constraint<4, 2> for Disc {
    fn count(&self) -> usize {
        1
    }
    fn softening(&self, _row: usize) -> Option<Softening> {
        Some(Softening::Soft { penalty: 100.0 })
    }
    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 2>, out: &mut [D]) {
        let (dx, dy) = (s.x[0] - 2.0, s.x[1] - 0.3);
        out[0] = -(dx * dx + dy * dy) + 0.25;
    }
}

fn settings(formulation: Formulation, mode: IterationMode) -> Settings {
    Settings::builder()
        .prediction_horizon(NP)
        .control_horizon(NP)
        .formulation(formulation)
        .mode(mode)
        .build()
        .expect("valid settings")
}

/// The plant as a new user writes it: move penalties on both inputs, a
/// bound on the turn rate's moves, a soft obstacle.
fn controller<M: Model<4, 2>>(
    model: M,
    settings: Settings,
    goal: f64,
) -> Controller<4, 2, M, ToGoal, Fixed<()>, Disc> {
    Controller::builder(model, ToGoal { goal, weight: 1.0 }, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", Vector2::new(2.0, 1.5)).expect("bounds"))
        .input_rate_bounds(Vector2::new(f64::INFINITY, 0.3), Softening::Hard)
        .expect("rate bounds")
        .constraints(Disc)
        .build()
        .expect("build")
}

const FORMULATIONS: [Formulation; 2] = [Formulation::SingleShooting, Formulation::MultipleShooting];

#[test]
fn a_cold_start_from_zeros_converges_at_np_30_and_says_so() {
    let x0 = Vector4::zeros();
    let mut first_inputs = Vec::new();
    for formulation in FORMULATIONS {
        let settings = settings(formulation, IterationMode::Sqp);
        let cap = settings.max_iterations;
        let mut ctrl = controller(UNICYCLE, settings.clone(), 4.0);
        let step = ctrl.step(0.0, &x0).unwrap();
        let (first, input) = (step.report, step.input);
        assert!(first.cold_start, "{formulation:?}: {first}");
        assert_eq!(first.status, Status::Converged, "{formulation:?}: {first}");
        assert!(first.kkt_residual <= first.kkt_tolerance);
        // More iterations than any later step may take.
        assert!(first.sqp_iterations > cap, "{formulation:?}: {first}");
        assert!(first.to_string().contains("a cold start"), "{first}");
        first_inputs.push(input);
        // The same first step with the plain cap stops at it.
        let mut capped = settings.clone();
        capped.cold_start_max_iterations = cap;
        let r = controller(UNICYCLE, capped, 4.0)
            .step(0.0, &x0)
            .unwrap()
            .report;
        assert!(
            !r.status.is_converged() && r.sqp_iterations == cap,
            "{formulation:?}: {r}"
        );
        // The steps after it are warm, and capped as usual.
        let mut plant = IntegratedPlant::new(UNICYCLE, 10).unwrap();
        let mut x = plant.advance(0.0, &x0, &input, DT);
        for k in 1..4 {
            let step = ctrl.step(k as f64 * DT, &x).unwrap();
            let r = step.report;
            assert!(!r.cold_start && r.sqp_iterations <= cap, "step {k}: {r}");
            assert!(!r.to_string().contains("cold"), "{r}");
            x = plant.advance(k as f64 * DT, &x, &step.input, DT);
        }
        // A reset starts cold again, and solves the first problem again.
        ctrl.reset(Vector2::zeros());
        let again = ctrl.step(0.0, &x0).unwrap();
        assert!(again.report.cold_start, "{}", again.report);
        assert_eq!(again.report.status, Status::Converged);
        assert!(
            (again.input - input).amax() < 1e-6,
            "{formulation:?}: {} against {}",
            again.input,
            input
        );
    }
    // Two transcriptions of the same problem, both converged: the same
    // first input.
    assert!(
        (first_inputs[0] - first_inputs[1]).amax() < 1e-4,
        "single {} against multiple shooting {}",
        first_inputs[0],
        first_inputs[1]
    );
}

#[test]
fn real_time_iteration_reports_its_cold_start_and_takes_one_iteration() {
    for formulation in FORMULATIONS {
        let mut ctrl = controller(
            UNICYCLE,
            settings(formulation, IterationMode::RealTimeIteration),
            4.0,
        );
        let first = ctrl.step(0.0, &Vector4::zeros()).unwrap().report;
        assert!(
            first.cold_start && first.sqp_iterations == 1,
            "{formulation:?}: {first}"
        );
        let next = ctrl.step(DT, &Vector4::zeros()).unwrap().report;
        assert!(!next.cold_start && next.sqp_iterations == 1, "{next}");
    }
}

#[test]
fn the_cold_start_cap_is_validated() {
    for (value, part) in [
        (0, "at least one"),
        (nmpc_core::MAX_ITERATIONS + 1, "limit"),
    ] {
        let err = Settings::builder()
            .cold_start_max_iterations(value)
            .build()
            .unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("cold_start_max_iterations") && text.contains(part),
            "{text}"
        );
    }
}

/// A closed loop of `steps` steps on the pair (finite everywhere) from
/// rest, the obstacle near the path to (4, 0), with the tolerance `tol`: the
/// reports and the inputs.
fn pair_loop(
    formulation: Formulation,
    tol: f64,
    steps: usize,
) -> Vec<(nmpc_core::Report, Vector2<f64>)> {
    let mut s = settings(formulation, IterationMode::Sqp);
    s.kkt_tolerance = tol;
    let mut ctrl = controller(Pair::new(f64::INFINITY), s, 4.0);
    let mut plant = IntegratedPlant::new(Pair::new(f64::INFINITY), 10).unwrap();
    let mut x = Vector4::zeros();
    (0..steps)
        .map(|k| {
            let t = k as f64 * DT;
            let step = ctrl.step(t, &x).unwrap();
            let out = (step.report, step.input);
            x = plant.advance(t, &x, &step.input, DT);
            out
        })
        .collect()
}

#[test]
fn a_tolerance_out_of_reach_ends_stationary_not_failed() {
    for formulation in FORMULATIONS {
        let tight = pair_loop(formulation, 1e-14, 30);
        let usual = pair_loop(formulation, 1e-6, 30);
        let mut stationary = 0;
        for (k, ((r, u), (r_usual, u_usual))) in tight.iter().zip(&usual).enumerate() {
            // Within the usual tolerance every step converges.
            assert_eq!(r_usual.status, Status::Converged, "step {k}: {r_usual}");
            // Below 1e-14 the merit cannot resolve the last steps: a
            // stationary point, not a failure, and no fallback.
            assert!(
                matches!(r.status, Status::Converged | Status::Stationary),
                "{formulation:?}, step {k}: {r}"
            );
            assert!(!r.status.is_failure() && !r.fallback, "{r}");
            if r.status == Status::Stationary {
                stationary += 1;
                assert!(r.kkt_residual > r.kkt_tolerance, "{r}");
                let text = r.to_string();
                assert!(
                    text.starts_with("stationary") && text.contains("(tolerance 1.000e-14)"),
                    "{text}"
                );
            }
            // The stationary plans are the converged ones.
            assert!(
                (u - u_usual).amax() < 1e-4,
                "{formulation:?}, step {k}: {u} against {u_usual}"
            );
        }
        assert!(stationary > 0, "{formulation:?}: no stationary step");
    }
}

#[test]
fn every_step_that_meets_the_tolerance_is_converged() {
    for formulation in FORMULATIONS {
        let mut s = settings(formulation, IterationMode::Sqp);
        s.max_iterations = 10;
        let mut ctrl = controller(UNICYCLE, s, 4.0);
        let mut plant = IntegratedPlant::new(UNICYCLE, 10).unwrap();
        let mut x = Vector4::zeros();
        for k in 0..40 {
            let t = k as f64 * DT;
            let step = ctrl.step(t, &x).unwrap();
            let r = step.report;
            if r.kkt_residual <= r.kkt_tolerance {
                assert_eq!(r.status, Status::Converged, "step {k}: {r}");
            }
            if matches!(r.status, Status::LineSearchFailed | Status::Stalled) {
                assert!(r.kkt_residual > r.kkt_tolerance, "step {k}: {r}");
            }
            x = plant.advance(t, &x, &step.input, DT);
        }
    }
}

#[test]
fn trial_points_outside_the_domain_are_refused_and_named() {
    // The acceleration towards a goal 10 m away wants the bound, 2; the
    // model is not finite above 0.9.
    for formulation in FORMULATIONS {
        for mode in [IterationMode::Sqp, IterationMode::RealTimeIteration] {
            let model = Pair::new(0.9);
            let mut ctrl = controller(model.clone(), settings(formulation, mode), 10.0);
            let mut plant = IntegratedPlant::new(Pair::new(0.9), 10).unwrap();
            let mut x = Vector4::zeros();
            let mut refused = 0;
            for k in 0..10 {
                let t = k as f64 * DT;
                let step = ctrl.step(t, &x).unwrap();
                let r = step.report;
                let label = format!("{formulation:?} {mode:?}, step {k}: {r}");
                // A plan at the domain's edge may find no trial inside it (the
                // QP does not see the edge; most SQP steps here fail their
                // line search, and several fall back): the input is still
                // the plan's, whose prediction is finite.
                assert_eq!(r.input_source, InputSource::Plan, "{label}");
                assert!(step.input[0] <= 0.9, "{label}");
                assert!(
                    model.predict(&x, &step.input).iter().all(|v| v.is_finite()),
                    "{label}"
                );
                if r.non_finite_trials > 0 {
                    refused += 1;
                    let Some(NonFinite::State {
                        input,
                        cause,
                        stage,
                        ..
                    }) = r.first_non_finite_trial
                    else {
                        panic!("{label}");
                    };
                    // The domain's edge, by construction.
                    assert!(input.values()[0] > 0.9, "{label}");
                    assert_eq!(cause, NonFiniteCause::Domain, "{label}");
                    assert!((1..=NP).contains(&stage), "{label}");
                    let text = r.to_string();
                    assert!(
                        text.contains("refused as not finite")
                            && text.contains("outside its domain")
                            && !text.contains("substeps"),
                        "{text}"
                    );
                }
                x = plant.advance(t, &x, &step.input, DT);
            }
            assert!(refused > 0, "{formulation:?} {mode:?}: no trial refused");
        }
    }
}

/// `x' = -c sinh(x) + u`: finite everywhere and stable, but one RK4 step
/// of 0.1 s at `c = 1000` from `x = 1` overshoots to `sinh` of 1e26, which
/// overflows; a thousand steps follow it.
#[derive(Clone, Copy, Debug)]
struct SinhLag;

impl Dynamics<1, 1> for SinhLag {
    fn derivative<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([-(x[0].sinh() * 1000.0) + u[0]])
    }
}

/// The same RK4 step, as a predictor written by hand: no continuous
/// dynamics to consult.
#[derive(Clone, Copy, Debug)]
struct HandSinhLag;

impl Model<1, 1> for HandSinhLag {
    fn sample_time(&self) -> f64 {
        DT
    }
    fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        nmpc_core::rk4(|x, u| SinhLag.derivative(x, u), x, u, DT, 1)
    }
}

/// Drives the state to zero.
struct Settle;

impl Cost<1, 1> for Settle {
    type Weights = ();
    fn stage<D: Number>(&self, s: &Stage<'_, D, 1, 1>, _: &()) -> D {
        let e = s.x[0].atan();
        e * e + s.u[0] * s.u[0] * 1e-3
    }
}

fn first_status<M: Model<1, 1>>(model: M) -> Status {
    let mut ctrl = Controller::builder(model, Settle, Fixed(()))
        .settings(Settings::with_horizons(10, 2))
        .build()
        .unwrap();
    ctrl.step(0.0, &Vector1::new(1.0)).unwrap().report.status
}

#[test]
fn substeps_are_suggested_only_where_the_integrator_is_the_cause() {
    // The dynamics are finite at (1, 0), their RK4 step is not: the
    // integrator.
    let coarse = Discretized::new(SinhLag, Integrator::Rk4 { substeps: 1 }, DT).unwrap();
    let status = first_status(coarse);
    assert!(
        matches!(
            status,
            Status::NonFiniteModel(NonFinite::State {
                stage: 1,
                component: 0,
                cause: NonFiniteCause::Integration,
                ..
            })
        ),
        "{status}"
    );
    assert!(status.to_string().contains("try more substeps"), "{status}");
    // And more substeps do help: a thousand (h c = 0.1) predict finitely.
    let fine = Discretized::new(SinhLag, Integrator::Rk4 { substeps: 1000 }, DT).unwrap();
    let x: Vector1<f64> = fine.predict(&Vector1::new(1.0), &Vector1::new(0.0));
    assert!(x[0].is_finite() && x[0].abs() < 1.0, "{x}");
    assert!(!matches!(first_status(fine), Status::NonFiniteModel(_)));
    // A predictor without continuous dynamics, whose state had not grown:
    // nothing says the integrator, so no substeps are suggested.
    let status = first_status(HandSinhLag);
    assert!(
        matches!(
            status,
            Status::NonFiniteModel(NonFinite::State {
                cause: NonFiniteCause::Domain,
                ..
            })
        ),
        "{status}"
    );
    assert!(!status.to_string().contains("substeps"), "{status}");
}

#[test]
fn a_model_nan_at_the_initial_input_is_named_and_never_applied() {
    // The model is not finite for an acceleration above 0.9; the initial
    // input is 1.5.
    for formulation in FORMULATIONS {
        for mode in [IterationMode::Sqp, IterationMode::RealTimeIteration] {
            let model = Pair::new(0.9);
            let mut ctrl = Controller::builder(
                model.clone(),
                ToGoal {
                    goal: 4.0,
                    weight: 1.0,
                },
                Fixed(()),
            )
            .settings(settings(formulation, mode))
            .input_bounds(Bounds::symmetric("input", Vector2::new(2.0, 1.5)).unwrap())
            .initial_input(Vector2::new(1.5, 0.0))
            .build()
            .unwrap();
            let x0 = Vector4::zeros();
            let label = format!("{formulation:?} {mode:?}");
            let step = ctrl.step(0.0, &x0).unwrap();
            let r = step.report;
            let Status::NonFiniteModel(NonFinite::State {
                stage,
                input,
                cause,
                ..
            }) = r.status
            else {
                panic!("{label}: {r}");
            };
            assert_eq!((stage, input.values()), (1, &[1.5, 0.0][..]), "{label}");
            assert_eq!(cause, NonFiniteCause::Domain, "{label}");
            assert!(!r.status.to_string().contains("substeps"), "{r}");
            assert!(r.fallback, "{label}: {r}");
            // The plan's and the initial input are the same non-finite one;
            // there is no earlier plan: zero, whose prediction is finite.
            assert_eq!(r.input_source, InputSource::Zero, "{label}: {r}");
            assert_eq!(step.input, Vector2::zeros());
            assert!(
                model
                    .predict(&x0, &step.input)
                    .iter()
                    .all(|v| v.is_finite())
            );
            assert!(r.to_string().contains("input: zero clamped"), "{r}");
            // The next step starts from it, cold, and solves.
            let next = ctrl.step(DT, &x0).unwrap();
            let r = next.report;
            assert!(r.cold_start && !r.fallback, "{label}: {r}");
            assert_eq!(r.input_source, InputSource::Plan, "{label}: {r}");
            assert!(next.input[0] <= 0.9, "{label}: {}", next.input);
        }
    }
}

#[test]
fn a_replaced_input_is_the_held_one_then_the_last_finite_plans() {
    for formulation in FORMULATIONS {
        let model = Pair::new(f64::INFINITY);
        let mut ctrl = controller(model, settings(formulation, IterationMode::Sqp), 1.0);
        let mut plant = IntegratedPlant::new(Pair::new(f64::INFINITY), 10).unwrap();
        let mut x = Vector4::zeros();
        // Steps until the plan's first three accelerations are apart (not
        // at their bound).
        let mut k = 0;
        let (plan, gap) = loop {
            let t = k as f64 * DT;
            let step = ctrl.step(t, &x).unwrap();
            assert_eq!(step.report.input_source, InputSource::Plan);
            let plan = step.predicted_inputs.to_vec();
            x = plant.advance(t, &x, &step.input, DT);
            k += 1;
            let (p0, p1, p2) = (plan[0][0], plan[1][0], plan[2][0]);
            let gap = (p1 - p0).abs().min((p2 - p0).abs());
            if gap > 1e-3 {
                break (plan, gap);
            }
            assert!(k < 20, "{formulation:?}: no plan of distinct accelerations");
        };
        let (p0, p1) = (plan[0][0], plan[1][0]);
        let label = format!("{formulation:?}");
        // The next step starts from the plan shifted, whose first input p1
        // the model no longer predicts: the last input held, p0.
        ctrl.model()
            .nan_window
            .set((p1 - 0.5 * gap, p1 + 0.5 * gap));
        let t = k as f64 * DT;
        let step = ctrl.step(t, &x).unwrap();
        let r = step.report;
        assert!(
            matches!(r.status, Status::NonFiniteModel(_)) && r.fallback,
            "{label}: {r}"
        );
        assert_eq!(r.input_source, InputSource::HeldInput, "{label}: {r}");
        assert_eq!(step.input, plan[0], "{label}");
        x = plant.advance(t, &x, &step.input, DT);
        // The one after starts from p0 held, now not predicted either: the
        // last finite plan's input for this sample, its third.
        ctrl.model()
            .nan_window
            .set((p0 - 0.5 * gap, p0 + 0.5 * gap));
        let step = ctrl.step(t + DT, &x).unwrap();
        let r = step.report;
        assert!(r.cold_start && r.fallback, "{label}: {r}");
        assert_eq!(r.input_source, InputSource::LastFinitePlan, "{label}: {r}");
        assert_eq!(step.input, plan[2], "{label}");
        assert!(r.to_string().contains("last finite plan"), "{r}");
    }
}
