//! Real-time iteration with multiple shooting on the shipped scenarios:
//! closed loops on the simulated plant, one QP per step, measured against
//! the converged multiple-shooting SQP on the same loop.

use std::path::{Path, PathBuf};

use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, Plant};
use nmpc_core::{Convexification, DefectPricing, Formulation, IterationMode, Model};
use robot_arm::{
    RunSummary, Scenario, SchedulerKind, build_controller, end_effector, min_clearance,
    run_scenario,
};

const SHIPPED: [&str; 4] = [
    "obstacles-near-path.toml",
    "obstacle-on-path.toml",
    "circle.toml",
    "moving-obstacle.toml",
];

fn scenario(name: &str, mode: IterationMode) -> Scenario {
    let file: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    let mut s = Scenario::load(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    s.controller.solver.formulation = Formulation::MultipleShooting;
    s.controller.solver.mode = mode;
    s
}

fn summary(name: &str, mode: IterationMode, kind: &SchedulerKind) -> RunSummary {
    let trace = run_scenario(&scenario(name, mode), kind, |_, _| {})
        .unwrap_or_else(|e| panic!("{name} / {kind} / {mode:?}: {e}"));
    RunSummary::from_trace(&trace)
}

/// No contact, no fallback, and a tracking error bounded by the converged
/// SQP's on the same loop: one SQP iteration per sample from the shifted
/// plan lags the converged solution where the plan changes fast (corners,
/// detours around an obstacle), which may cost up to as much error again as
/// SQP's own (twice its RMS, plus a millimetre for the nearly exact paths);
/// a loop that lost the path or oscillated would be off by the path's size,
/// tenths of a metre.
#[test]
fn multiple_shooting_rti_keeps_clear_and_tracks_like_sqp() {
    for name in SHIPPED {
        for kind in [SchedulerKind::Fixed, SchedulerKind::FUZZY] {
            let sqp = summary(name, IterationMode::Sqp, &kind);
            let rti = summary(name, IterationMode::RealTimeIteration, &kind);
            println!(
                "{name} / {kind}: RMS {:.2} mm (SQP {:.2} mm), max {:.1} mm, clearance {:.1} mm (SQP {:.1} mm), fallbacks {}",
                rti.rms_tracking_error_m * 1e3,
                sqp.rms_tracking_error_m * 1e3,
                rti.max_tracking_error_m * 1e3,
                rti.min_clearance_m * 1e3,
                sqp.min_clearance_m * 1e3,
                rti.fallbacks,
            );
            assert!(
                !rti.contact && rti.min_clearance_m > 0.0,
                "{name} / {kind}: minimum clearance {} m",
                rti.min_clearance_m
            );
            assert_eq!(rti.fallbacks, 0, "{name} / {kind}");
            assert!(
                rti.rms_tracking_error_m <= 2.0 * sqp.rms_tracking_error_m + 1e-3,
                "{name} / {kind}: RMS {} m, SQP {} m",
                rti.rms_tracking_error_m,
                sqp.rms_tracking_error_m
            );
        }
    }
}

/// The plant the controller predicts with: the measurement then equals the
/// state the preparation assumed, so a prepared step must return exactly
/// what a step preparing from the measurement returns.
struct ModelPlant<M>(M);

impl<M: Model<8, 4>> Plant<8, 4> for ModelPlant<M> {
    fn advance(
        &mut self,
        _t: f64,
        x: &SVector<f64, 8>,
        u: &SVector<f64, 4>,
        _dt: f64,
    ) -> SVector<f64, 8> {
        self.0.predict(x, u)
    }
}

#[test]
fn a_prepared_step_equals_a_self_prepared_one_when_the_prediction_is_exact() {
    let s = scenario("obstacles-near-path.toml", IterationMode::RealTimeIteration);
    let dt = s.controller.sample_time;
    let mut inputs = [Vec::new(), Vec::new()];
    for (prepare, inputs) in [false, true].into_iter().zip(&mut inputs) {
        let mut controller = build_controller(&s, &SchedulerKind::FUZZY).unwrap();
        let mut plant = ModelPlant(s.model().unwrap());
        let mut x = s.initial_state();
        for k in 0..40 {
            let t = k as f64 * dt;
            let step = controller.step(t, &x).unwrap();
            assert!(!step.report.fallback, "step {k}: {}", step.report.status);
            inputs.push(step.input);
            x = plant.advance(t, &x, &step.input, dt);
            if prepare {
                controller.prepare(t + dt).unwrap();
            }
        }
    }
    for (k, (a, b)) in inputs[0].iter().zip(&inputs[1]).enumerate() {
        assert!((a - b).amax() <= 1e-9, "step {k}: {a} against {b}");
    }
}

/// Prepared from the predicted state, on the scenario's own plant (other
/// masses than the model's, finer integration): the loop stays clear of the
/// obstacles and tracks as closely as the loop that prepares from each
/// measurement (a quarter more RMS error plus a millimetre: the prediction
/// error of one sample enters the QP through the first stage only).
#[test]
fn prepared_steps_on_the_plant_keep_clear_and_track() {
    let s = scenario("obstacles-near-path.toml", IterationMode::RealTimeIteration);
    let reference = summary(
        "obstacles-near-path.toml",
        IterationMode::RealTimeIteration,
        &SchedulerKind::Fixed,
    );
    let dt = s.controller.sample_time;
    let mut controller = build_controller(&s, &SchedulerKind::Fixed).unwrap();
    let mut plant = IntegratedPlant::new(s.plant_dynamics(), s.simulation.plant_substeps).unwrap();
    let mut x = s.initial_state();
    let mut squared = 0.0;
    let mut clearance = f64::INFINITY;
    let mut feedback_shorter = 0;
    let steps = s.steps();
    for k in 0..steps {
        let t = k as f64 * dt;
        let q = x.fixed_rows::<4>(0).into_owned();
        squared += (end_effector(&s.plant, &q) - s.path.reference(t)).norm_squared();
        if let Some(c) = min_clearance(&s.plant, &q, &s.obstacles, t) {
            clearance = clearance.min(c.distance);
        }
        let step = controller.step(t, &x).unwrap();
        assert!(!step.report.fallback, "step {k}: {}", step.report.status);
        feedback_shorter += usize::from(step.report.feedback_time <= step.report.solve_time);
        let u = step.input;
        x = plant.advance(t, &x, &u, dt);
        controller.prepare(t + dt).unwrap();
    }
    let rms = (squared / steps as f64).sqrt();
    println!(
        "prepared: RMS {:.2} mm, clearance {:.1} mm; self-prepared: RMS {:.2} mm",
        rms * 1e3,
        clearance * 1e3,
        reference.rms_tracking_error_m * 1e3
    );
    assert_eq!(feedback_shorter, steps);
    assert!(clearance > 0.0, "minimum clearance {clearance} m");
    assert!(
        rms <= 1.25 * reference.rms_tracking_error_m + 1e-3,
        "RMS {rms} m against {} m",
        reference.rms_tracking_error_m
    );
}

/// The iteration log of multiple shooting's SQP agrees with the step's
/// report: one record per iteration, the last one's KKT residual the
/// report's, step lengths halvings of the full step (SQP's backtracking
/// halves), phase times within the step's time.
#[test]
fn the_iteration_log_agrees_with_the_report() {
    let mut s = scenario("obstacles-near-path.toml", IterationMode::Sqp);
    s.controller.prediction_horizon = 10;
    s.controller.control_horizon = 10;
    let mut controller = build_controller(&s, &SchedulerKind::Fixed).unwrap();
    let mut plant = IntegratedPlant::new(s.plant_dynamics(), s.simulation.plant_substeps).unwrap();
    let dt = s.controller.sample_time;
    let mut x = s.initial_state();
    for k in 0..3 {
        let t = k as f64 * dt;
        let step = controller.step(t, &x).unwrap();
        let (u, report) = (step.input, step.report);
        let log = controller.iteration_log();
        assert_eq!(log.len(), report.sqp_iterations, "step {k}");
        let last = log.last().expect("at least one iteration");
        assert_eq!(last.kkt_residual, report.kkt_residual, "step {k}");
        let mut phases = std::time::Duration::ZERO;
        for r in log {
            let halvings = -r.step_length.log2();
            assert!(
                r.step_length == 0.0 || (halvings >= 0.0 && halvings.fract() == 0.0),
                "step {k}: step length {}",
                r.step_length
            );
            assert!(r.trials >= 1);
            phases += r.linearization_time + r.qp_time + r.line_search_time;
        }
        assert!(phases <= report.solve_time, "step {k}");
        x = plant.advance(t, &x, &u, dt);
    }
}

/// The arm's multiple shooting on two threads (`Controller::set_threads`)
/// follows the one-thread loop bit for bit, with the Riccati QP, the fuzzy
/// weights and the max terms, under SQP and under real-time iteration on
/// the scenario's plant.
#[test]
fn two_threads_follow_the_one_thread_loop_bit_for_bit() {
    for mode in [IterationMode::Sqp, IterationMode::RealTimeIteration] {
        let mut s = scenario("obstacles-near-path.toml", mode);
        s.controller.prediction_horizon = 20;
        s.controller.control_horizon = 20;
        s.controller.solver.max_iterations = 6;
        let dt = s.controller.sample_time;
        let run = |threads: usize| {
            let mut controller = build_controller(&s, &SchedulerKind::FUZZY).unwrap();
            controller.set_threads(threads).unwrap();
            let mut plant =
                IntegratedPlant::new(s.plant_dynamics(), s.simulation.plant_substeps).unwrap();
            let mut x = s.initial_state();
            let mut out = Vec::new();
            for k in 0..8 {
                let t = k as f64 * dt;
                let step = controller.step(t, &x).unwrap();
                let r = step.report;
                let mut bits: Vec<u64> = step.input.iter().map(|v| v.to_bits()).collect();
                bits.extend(step.predicted_states.iter().flatten().map(|v| v.to_bits()));
                bits.extend([r.objective, r.kkt_residual].map(f64::to_bits));
                out.push((bits, r.sqp_iterations, r.qp_iterations));
                x = plant.advance(t, &x, &step.input, dt);
            }
            out
        };
        let one = run(1);
        let two = run(2);
        for (k, (a, b)) in one.iter().zip(&two).enumerate() {
            assert_eq!(a, b, "{mode:?}: step {k}");
        }
    }
}

/// Ten real-time steps at Np = Nc = 80 from the start pose of
/// obstacles-near: the mean step length and the mean objective.
fn long_horizon_real_time_steps(
    pricing: DefectPricing,
    convexification: Convexification,
) -> (f64, f64) {
    let mut s = scenario("obstacles-near-path.toml", IterationMode::RealTimeIteration);
    s.controller.prediction_horizon = 80;
    s.controller.control_horizon = 80;
    s.controller.solver.defect_pricing = pricing;
    s.controller.solver.convexification = convexification;
    s.simulation.duration = 10.0 * s.controller.sample_time;
    let label = format!("{pricing:?}, {convexification:?}");
    let trace = run_scenario(&s, &SchedulerKind::Fixed, |_, _| {})
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let n = trace.rows.len() as f64;
    assert!(n >= 10.0, "{label}: {n} steps");
    let step = trace.rows.iter().map(|r| r.step_length).sum::<f64>() / n;
    let objective = trace.rows.iter().map(|r| r.objective).sum::<f64>() / n;
    (step, objective)
}

/// Over a long horizon the dynamics' multipliers vary by a factor of ten:
/// every stage's defects priced at the horizon's largest multiplier cut
/// each real-time step to a few per cent; priced at their own stage's, the
/// steps are longer and the plans better. With the stage Hessians clipped
/// (measured: mean step 0.049 against 0.22, mean objective 113.9 against
/// 92.2).
#[test]
fn per_stage_defect_prices_lengthen_the_long_horizon_real_time_steps() {
    let run = |pricing| long_horizon_real_time_steps(pricing, Convexification::Clip);
    let (uniform_step, uniform_objective) = run(DefectPricing::Uniform);
    let (staged_step, staged_objective) = run(DefectPricing::PerStage);
    println!(
        "mean step {uniform_step:.3} against {staged_step:.3}, mean objective \
         {uniform_objective:.2} against {staged_objective:.2}"
    );
    assert!(
        staged_step > 2.0 * uniform_step,
        "mean step {staged_step} per stage, {uniform_step} uniform"
    );
    assert!(
        staged_objective < uniform_objective,
        "mean objective {staged_objective} per stage, {uniform_objective} uniform"
    );
}

/// The stage Hessians' negative curvature (the arm's tracking and clearance
/// terms along its self-motion) clipped to zero leaves the QP's model flat
/// there: over a long horizon the real-time step runs far along it and the
/// line search cuts it to a few per cent. Mirrored (the default under
/// real-time iteration), the steps are longer and the plans better
/// (measured: mean step 0.049 against 0.66, mean objective 113.9 against
/// 106.3).
#[test]
fn mirrored_curvature_lengthens_the_long_horizon_real_time_steps() {
    let run =
        |convexification| long_horizon_real_time_steps(DefectPricing::Uniform, convexification);
    let (clip_step, clip_objective) = run(Convexification::Clip);
    let (mirror_step, mirror_objective) = run(Convexification::Mirror);
    assert_eq!(
        run(Convexification::Auto),
        (mirror_step, mirror_objective),
        "Auto mirrors under real-time iteration"
    );
    println!(
        "mean step {clip_step:.3} against {mirror_step:.3}, mean objective \
         {clip_objective:.2} against {mirror_objective:.2}"
    );
    assert!(
        mirror_step > 4.0 * clip_step,
        "mean step {mirror_step} mirrored, {clip_step} clipped"
    );
    assert!(
        mirror_objective < clip_objective,
        "mean objective {mirror_objective} mirrored, {clip_objective} clipped"
    );
}
