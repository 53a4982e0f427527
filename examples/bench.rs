//! Solve-time benchmark of whole closed loops, machine-readable with `--json`
//! (one JSON object per line) or as a table.
//!
//! Cases: the arm in the paper's configuration (Np 5, Nc 1) over the
//! obstacles-near closed loop with full SQP (the default settings), with two
//! SQP iterations a step (exact Hessian) and with real-time iteration; the
//! arm with long horizons Np = Nc in {10, 20, 40, 80}; the cart-pole swing-up
//! at Np = 20 and 50; a point mass with move penalties, a rate bound and a
//! soft obstacle at Np = 30 in multiple shooting (on the automatic QP
//! choice and on Clarabel); do-mpc's CSTR at Np = 20; acados's hanging
//! chain of 3 to 6 masses at Np = Nc = 40 in multiple shooting, full SQP and
//! real-time iteration. The long horizons run with single and with multiple
//! shooting.
//!
//! Run with `cargo run --release --example bench -- --json`.

use std::path::Path;
use std::time::Instant;

use clap::Parser;
use nmpc_core::nalgebra::SVector;
use nmpc_core::simulate::{IntegratedPlant, run_closed_loop, summarize};
use nmpc_core::stats::median;
use nmpc_core::{
    Bounds, Controller, Convexification, DefectPricing, Fixed, Formulation, HessianApproximation,
    IterationMode, QpMethod, Report, Settings,
};
use robot_arm::report::RunSummary;
use robot_arm::{Scenario, SchedulerKind, build_controller, run_scenario};
use serde_json::json;

#[path = "../nmpc-core/tests/common/cart_pole.rs"]
mod cart_pole;
use cart_pole::{CART_POLE, SwingUpCost};

#[path = "support/chain.rs"]
mod chain;
#[path = "support/convexification.rs"]
mod convexification;
#[path = "support/cstr.rs"]
mod cstr;
#[path = "support/moves.rs"]
mod moves;
#[path = "support/qp_choice.rs"]
mod qp_choice;

/// Closed-loop solve-time benchmark.
#[derive(Parser, Debug)]
#[command(about, long_about = None)]
struct Args {
    /// One JSON object per line instead of a table.
    #[arg(long)]
    json: bool,
    /// Run only the cases whose name starts with this (for profiling one).
    #[arg(long, value_name = "PREFIX")]
    only: Option<String>,
    /// Multiple shooting's QP solver in the arm's rows: auto, clarabel or
    /// riccati.
    #[arg(long, value_name = "METHOD", default_value = "auto", value_parser = qp_choice::parse_method)]
    qp: QpMethod,
    /// Threads for multiple shooting's per-stage work in the arm's rows
    /// (`Controller::set_threads`).
    #[arg(long, value_name = "N", default_value_t = 1)]
    threads: usize,
    /// How multiple shooting's merit prices the defects in the arm's rows:
    /// uniform or per-stage (`Settings::defect_pricing`).
    #[arg(long, value_name = "PRICING", default_value = "uniform", value_parser = parse_pricing)]
    defect_pricing: DefectPricing,
    /// How the Hessian model is made convex in the arm's multiple-shooting
    /// rows: auto, clip or mirror (`Settings::convexification`).
    #[arg(long, value_name = "HOW", default_value = "auto", value_parser = convexification::parse)]
    convexification: Convexification,
}

fn parse_pricing(s: &str) -> Result<DefectPricing, String> {
    match s {
        "uniform" => Ok(DefectPricing::Uniform),
        "per-stage" => Ok(DefectPricing::PerStage),
        _ => Err(format!("{s:?}: give uniform or per-stage")),
    }
}

type Case = Box<dyn Fn() -> Result<Row, Box<dyn std::error::Error>>>;

struct Row {
    case: String,
    formulation: Formulation,
    prediction_horizon: usize,
    control_horizon: usize,
    states: usize,
    inputs: usize,
    reports: Vec<Report>,
    objective_mean: f64,
    tracking: Option<(f64, f64)>,
    threads: usize,
    /// Multiple shooting's defect pricing and convexification (reported on
    /// its rows only).
    defect_pricing: DefectPricing,
    convexification: Convexification,
}

impl Row {
    fn json(&self) -> serde_json::Value {
        let s = summarize(&self.reports);
        let mut v = json!({
            "case": self.case,
            "formulation": match self.formulation {
                Formulation::MultipleShooting => "multiple_shooting",
                _ => "single_shooting",
            },
            "prediction_horizon": self.prediction_horizon,
            "control_horizon": self.control_horizon,
            "states": self.states,
            "inputs": self.inputs,
            "steps": s.steps,
            "median_step_us": s.solve_time_median.as_secs_f64() * 1e6,
            "p95_step_us": s.solve_time_p95.as_secs_f64() * 1e6,
            "sqp_iterations_mean": s.sqp_iterations_mean,
            "objective_mean": self.objective_mean,
            "qp_rescues": self.reports.iter().map(|r| r.qp_rescues).sum::<usize>(),
            "qp_iterations_mean": mean(self.reports.iter().map(|r| r.qp_iterations as f64)),
            "line_search_trials_mean": mean(self.reports.iter().map(|r| r.line_search_trials as f64)),
            "step_length_mean": mean(self.reports.iter().map(|r| r.step_length)),
            "threads": self.threads,
        });
        let mut feedback: Vec<f64> = self
            .reports
            .iter()
            .map(|r| r.feedback_time.as_secs_f64() * 1e6)
            .collect();
        feedback.sort_by(f64::total_cmp);
        if let Some(median) = median(&feedback).filter(|m| *m > 0.0) {
            v["median_feedback_us"] = json!(median);
        }
        if self.formulation == Formulation::MultipleShooting {
            v["defect_pricing"] = json!(match self.defect_pricing {
                DefectPricing::PerStage => "per-stage",
                _ => "uniform",
            });
            v["convexification"] = json!(convexification::name(self.convexification));
        }
        if let Some((rms, clearance)) = self.tracking {
            v["rms_tracking_error_m"] = json!(rms);
            v["min_clearance_m"] = json!(clearance);
        }
        v
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn obstacles_near() -> Result<Scenario, Box<dyn std::error::Error>> {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/obstacles-near-path.toml");
    Ok(Scenario::load(file)?)
}

/// The paper's closed loop, 110 steps, fixed weights; `capped`: the
/// real-time variant with the exact Hessian and two SQP iterations a step.
fn arm_paper(
    mode: IterationMode,
    capped: bool,
    case: &str,
) -> Result<Row, Box<dyn std::error::Error>> {
    let mut scenario = obstacles_near()?;
    scenario.controller.solver.mode = mode;
    if capped {
        scenario.controller.solver.hessian = Some(HessianApproximation::Exact);
        scenario.controller.solver.max_iterations = 2;
    }
    let trace = run_scenario(&scenario, &SchedulerKind::Fixed, |_, _| {})?;
    let summary = RunSummary::from_trace(&trace);
    // The trace keeps solve times in µs; rebuild reports for the statistics.
    let reports = trace
        .rows
        .iter()
        .map(|r| Report {
            solve_time: std::time::Duration::from_secs_f64(r.solve_us * 1e-6),
            sqp_iterations: r.sqp_iterations,
            qp_iterations: r.qp_iterations,
            line_search_trials: r.line_search_trials,
            step_length: r.step_length,
            ..empty_report()
        })
        .collect();
    Ok(Row {
        case: case.into(),
        formulation: Formulation::SingleShooting,
        prediction_horizon: scenario.controller.prediction_horizon,
        control_horizon: scenario.controller.control_horizon,
        states: 8,
        inputs: 4,
        reports,
        objective_mean: mean(trace.rows.iter().map(|r| r.objective)),
        tracking: Some((summary.rms_tracking_error_m, summary.min_clearance_m)),
        threads: 1,
        defect_pricing: DefectPricing::Uniform,
        convexification: Convexification::Auto,
    })
}

fn empty_report() -> Report {
    Report {
        status: nmpc_core::Status::Converged,
        sqp_iterations: 0,
        qp_iterations: 0,
        qp_rescues: 0,
        objective: f64::NAN,
        kkt_residual: f64::NAN,
        kkt_tolerance: f64::NAN,
        constraint_violation: 0.0,
        line_search_trials: 0,
        non_finite_trials: 0,
        first_non_finite_trial: None,
        step_length: 0.0,
        solve_time: std::time::Duration::ZERO,
        fallback: false,
        cold_start: false,
        input_source: nmpc_core::InputSource::Plan,
        feedback_time: std::time::Duration::ZERO,
    }
}

/// The arm with Np = Nc = `horizon` on the obstacles-near scenario, `steps`
/// closed-loop steps from the start pose (the plant is the scenario's: the
/// model's arm, robot-arm/docs/model.md#parameters).
fn arm_long(
    horizon: usize,
    steps: usize,
    formulation: Formulation,
    mode: IterationMode,
    (qp, threads, pricing, convexification): (QpMethod, usize, DefectPricing, Convexification),
) -> Result<Row, Box<dyn std::error::Error>> {
    let mut scenario = obstacles_near()?;
    // Single shooting's QP is dense: the choice is multiple shooting's.
    if formulation == Formulation::MultipleShooting {
        scenario.controller.solver.qp_method = qp;
        scenario.controller.solver.defect_pricing = pricing;
        scenario.controller.solver.convexification = convexification;
    }
    scenario.controller.prediction_horizon = horizon;
    scenario.controller.control_horizon = horizon;
    scenario.controller.solver.max_iterations = 10;
    scenario.controller.solver.formulation = formulation;
    scenario.controller.solver.mode = mode;
    let mut controller = build_controller(&scenario, &SchedulerKind::Fixed)?;
    let threads = if formulation == Formulation::MultipleShooting {
        controller.set_threads(threads)?;
        threads
    } else {
        1
    };
    let mut plant = IntegratedPlant::new(
        scenario.plant_dynamics(),
        scenario.simulation.plant_substeps,
    )?;
    let log = run_closed_loop(
        &mut controller,
        &mut plant,
        scenario.initial_state(),
        0.0,
        steps,
        |_| {},
    )?;
    let suffix = match mode {
        IterationMode::RealTimeIteration => "_rti",
        _ => "",
    };
    Ok(Row {
        case: format!("arm_np{horizon}{suffix}"),
        formulation,
        prediction_horizon: horizon,
        control_horizon: horizon,
        states: 8,
        inputs: 4,
        objective_mean: mean(log.records.iter().map(|r| r.report.objective)),
        reports: log.records.iter().map(|r| r.report).collect(),
        tracking: None,
        threads,
        defect_pricing: pricing,
        convexification,
    })
}

/// The cart-pole swing-up (as `examples/cart_pole.rs`), `steps` steps.
fn cart_pole(horizon: usize, steps: usize) -> Result<Row, Box<dyn std::error::Error>> {
    let settings = Settings::builder()
        .prediction_horizon(horizon)
        .control_horizon(horizon)
        .max_iterations(30)
        .build()?;
    let mut controller = Controller::builder(CART_POLE, SwingUpCost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([20.0]))?)
        .initial_input(SVector::from([5.0]))
        .build()?;
    let mut plant = IntegratedPlant::new(CART_POLE, 20)?;
    let log = run_closed_loop(
        &mut controller,
        &mut plant,
        SVector::zeros(),
        0.0,
        steps,
        |_| {},
    )?;
    Ok(Row {
        case: format!("cart_pole_np{horizon}"),
        formulation: Formulation::SingleShooting,
        prediction_horizon: horizon,
        control_horizon: horizon,
        states: 4,
        inputs: 1,
        objective_mean: mean(log.records.iter().map(|r| r.report.objective)),
        reports: log.records.iter().map(|r| r.report).collect(),
        tracking: None,
        threads: 1,
        defect_pricing: DefectPricing::Uniform,
        convexification: Convexification::Auto,
    })
}

/// The point mass with move penalties, a rate bound and a soft obstacle
/// (`examples/support/moves.rs`), in multiple shooting on the given QP
/// solver.
fn moves_row(
    mode: IterationMode,
    qp: QpMethod,
    case: &str,
) -> Result<Row, Box<dyn std::error::Error>> {
    let reports = moves::run(Formulation::MultipleShooting, mode, qp)?;
    Ok(Row {
        case: case.into(),
        formulation: Formulation::MultipleShooting,
        prediction_horizon: moves::HORIZON,
        control_horizon: moves::HORIZON,
        states: 4,
        inputs: 2,
        objective_mean: mean(reports.iter().map(|r| r.objective)),
        reports,
        tracking: None,
        threads: 1,
        defect_pricing: DefectPricing::Uniform,
        convexification: Convexification::Auto,
    })
}

/// do-mpc's CSTR (as `examples/cstr.rs`, with its scaling), 50 steps.
fn cstr_np20() -> Result<Row, Box<dyn std::error::Error>> {
    let run = cstr::run(true, cstr::STEPS)?;
    Ok(Row {
        case: "cstr_np20".into(),
        formulation: Formulation::SingleShooting,
        prediction_horizon: cstr::HORIZON,
        control_horizon: cstr::HORIZON,
        states: 4,
        inputs: 2,
        objective_mean: mean(run.reports.iter().map(|r| r.objective)),
        reports: run.reports,
        tracking: None,
        threads: 1,
        defect_pricing: DefectPricing::Uniform,
        convexification: Convexification::Auto,
    })
}

/// acados's hanging chain of `masses` masses (as `examples/chain.rs`), 25
/// steps in multiple shooting.
fn chain_row(masses: usize, mode: IterationMode) -> Result<Row, Box<dyn std::error::Error>> {
    let run = chain::run(
        masses,
        chain::settings(Formulation::MultipleShooting, mode)?,
    )?;
    Ok(Row {
        case: format!("chain_m{masses}_{}", run.mode_name()),
        formulation: Formulation::MultipleShooting,
        prediction_horizon: chain::HORIZON,
        control_horizon: chain::HORIZON,
        states: chain::states(masses),
        inputs: 3,
        objective_mean: mean(run.reports.iter().map(|r| r.objective)),
        reports: run.reports,
        tracking: None,
        threads: 1,
        defect_pricing: DefectPricing::Uniform,
        convexification: Convexification::Auto,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let started = Instant::now();
    let ss = Formulation::SingleShooting;
    let ms = Formulation::MultipleShooting;
    let sqp = IterationMode::Sqp;
    let rti = IterationMode::RealTimeIteration;
    // Multiple shooting's QP solver, threads, pricing and convexification,
    // for the arm's rows.
    let ms_options = (
        args.qp,
        args.threads,
        args.defect_pricing,
        args.convexification,
    );
    let mut cases: Vec<(&str, Case)> = vec![
        (
            "arm_paper_sqp",
            Box::new(|| arm_paper(IterationMode::Sqp, false, "arm_paper_sqp")),
        ),
        (
            "arm_paper_sqp_2it",
            Box::new(|| arm_paper(IterationMode::Sqp, true, "arm_paper_sqp_2it")),
        ),
        (
            "arm_paper_rti",
            Box::new(|| arm_paper(IterationMode::RealTimeIteration, false, "arm_paper_rti")),
        ),
        (
            "arm_np10_ss",
            Box::new(move || arm_long(10, 20, ss, sqp, ms_options)),
        ),
        (
            "arm_np10_ms",
            Box::new(move || arm_long(10, 20, ms, sqp, ms_options)),
        ),
        (
            "arm_np20_ss",
            Box::new(move || arm_long(20, 10, ss, sqp, ms_options)),
        ),
        (
            "arm_np20_ms",
            Box::new(move || arm_long(20, 10, ms, sqp, ms_options)),
        ),
        (
            "arm_np40_ss",
            Box::new(move || arm_long(40, 4, ss, sqp, ms_options)),
        ),
        (
            "arm_np40_ms",
            Box::new(move || arm_long(40, 10, ms, sqp, ms_options)),
        ),
        (
            "arm_np80_ss",
            Box::new(move || arm_long(80, 1, ss, sqp, ms_options)),
        ),
        (
            "arm_np80_ms",
            Box::new(move || arm_long(80, 10, ms, sqp, ms_options)),
        ),
        (
            "arm_np10_rti",
            Box::new(move || arm_long(10, 20, ms, rti, ms_options)),
        ),
        (
            "arm_np40_rti",
            Box::new(move || arm_long(40, 10, ms, rti, ms_options)),
        ),
        (
            "arm_np80_rti",
            Box::new(move || arm_long(80, 10, ms, rti, ms_options)),
        ),
        (
            "moves_np30_sqp",
            Box::new(|| moves_row(IterationMode::Sqp, QpMethod::Auto, "moves_np30_sqp")),
        ),
        (
            "moves_np30_sqp_clarabel",
            Box::new(|| {
                moves_row(
                    IterationMode::Sqp,
                    QpMethod::Clarabel,
                    "moves_np30_sqp_clarabel",
                )
            }),
        ),
        (
            "moves_np30_rti",
            Box::new(|| {
                moves_row(
                    IterationMode::RealTimeIteration,
                    QpMethod::Auto,
                    "moves_np30_rti",
                )
            }),
        ),
        (
            "moves_np30_rti_clarabel",
            Box::new(|| {
                moves_row(
                    IterationMode::RealTimeIteration,
                    QpMethod::Clarabel,
                    "moves_np30_rti_clarabel",
                )
            }),
        ),
        ("cart_pole_np20", Box::new(|| cart_pole(20, 120))),
        ("cart_pole_np50", Box::new(|| cart_pole(50, 40))),
        ("cstr_np20", Box::new(cstr_np20)),
    ];
    for (masses, names) in [
        (3, ["chain_m3_sqp", "chain_m3_rti"]),
        (4, ["chain_m4_sqp", "chain_m4_rti"]),
        (5, ["chain_m5_sqp", "chain_m5_rti"]),
        (6, ["chain_m6_sqp", "chain_m6_rti"]),
    ] {
        cases.push((names[0], Box::new(move || chain_row(masses, sqp))));
        cases.push((names[1], Box::new(move || chain_row(masses, rti))));
    }
    if !args.json {
        println!(
            "{:<18} {:<17} {:>4} {:>4} {:>6} {:>14} {:>14} {:>9} {:>12} {:>10}",
            "case",
            "formulation",
            "Np",
            "Nc",
            "steps",
            "median [µs]",
            "p95 [µs]",
            "SQP it",
            "RMS [mm]",
            "clear [mm]"
        );
    }
    for (name, case) in cases {
        if args.only.as_deref().is_some_and(|p| !name.starts_with(p)) {
            continue;
        }
        let row = case()?;
        let v = row.json();
        if args.json {
            println!("{v}");
        } else {
            let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            println!(
                "{:<18} {:<17} {:>4} {:>4} {:>6} {:>14.0} {:>14.0} {:>9.2} {:>12.2} {:>10.1}",
                row.case,
                v["formulation"].as_str().unwrap_or(""),
                row.prediction_horizon,
                row.control_horizon,
                v["steps"],
                f("median_step_us"),
                f("p95_step_us"),
                f("sqp_iterations_mean"),
                f("rms_tracking_error_m") * 1e3,
                f("min_clearance_m") * 1e3,
            );
        }
    }
    if !args.json {
        println!("({:.1} s)", started.elapsed().as_secs_f64());
    }
    Ok(())
}
