//! How the SQP converges on the arm's long horizons: the bench's closed loop
//! (obstacles-near, Np = Nc, T = 0.5 s, fixed weights, from the start pose)
//! with a raised iteration cap, against the Hessian model, the
//! regularisation and the horizon.
//!
//! Per configuration: SQP iterations per step until convergence (mean and
//! largest), steps converged within 10 iterations, the mean objective, and
//! for multiple shooting the line search (mean accepted step, share of full
//! steps, trials per iteration, penalty raises), the largest-max-term
//! switches and the QP's active-set changes per iteration.
//! `--history N` prints every iteration of the first step at Np = N;
//! `--convexification clip|mirror` sets `Settings::convexification`.
//!
//! Run with `cargo run --release --example study`.

use std::path::Path;

use clap::Parser;
use nmpc_core::simulate::{IntegratedPlant, Plant};
use nmpc_core::{Convexification, Formulation, HessianApproximation, IterationRecord, Report};
use robot_arm::{Scenario, SchedulerKind, build_controller};

#[path = "support/convexification.rs"]
mod convexification;

/// Convergence study of the arm's long-horizon SQP.
#[derive(Parser, Debug)]
#[command(about, long_about = None)]
struct Args {
    /// Closed-loop steps per multiple-shooting configuration.
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Closed-loop steps per single-shooting configuration (slow at Np = 40).
    #[arg(long, default_value_t = 2)]
    single_steps: usize,
    /// The iteration cap.
    #[arg(long, default_value_t = 100)]
    cap: usize,
    /// Print every iteration of the first step at this horizon (multiple
    /// shooting, default settings) and stop.
    #[arg(long, value_name = "NP")]
    history: Option<usize>,
    /// Only the multiple-shooting part.
    #[arg(long)]
    multiple_only: bool,
    /// How the Hessian model is made convex: auto, clip or mirror
    /// (`Settings::convexification`; under SQP `auto` clips).
    #[arg(long, value_name = "HOW", default_value = "auto", value_parser = convexification::parse)]
    convexification: Convexification,
}

struct Config {
    horizon: usize,
    formulation: Formulation,
    hessian: HessianApproximation,
    regularization: f64,
    convexification: Convexification,
    steps: usize,
}

struct Outcome {
    reports: Vec<Report>,
    logs: Vec<IterationRecord>,
}

fn scenario(c: &Config, cap: usize) -> Result<Scenario, Box<dyn std::error::Error>> {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/obstacles-near-path.toml");
    let mut s = Scenario::load(file)?;
    s.controller.prediction_horizon = c.horizon;
    s.controller.control_horizon = c.horizon;
    s.controller.solver.max_iterations = cap;
    s.controller.solver.formulation = c.formulation;
    s.controller.solver.hessian = Some(c.hessian);
    s.controller.solver.regularization = c.regularization;
    s.controller.solver.convexification = c.convexification;
    Ok(s)
}

fn run(c: &Config, cap: usize) -> Result<Outcome, Box<dyn std::error::Error>> {
    let s = scenario(c, cap)?;
    let mut controller = build_controller(&s, &SchedulerKind::Fixed)?;
    let mut plant = IntegratedPlant::new(s.plant_dynamics(), s.simulation.plant_substeps)?;
    let dt = s.controller.sample_time;
    let mut x = s.initial_state();
    let mut out = Outcome {
        reports: Vec::new(),
        logs: Vec::new(),
    };
    for k in 0..c.steps {
        let t = k as f64 * dt;
        let step = controller.step(t, &x)?;
        let (u, report) = (step.input, step.report);
        out.reports.push(report);
        out.logs.extend_from_slice(controller.iteration_log());
        x = plant.advance(t, &x, &u, dt);
    }
    Ok(out)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn hessian_name(f: Formulation, h: HessianApproximation) -> &'static str {
    match h {
        HessianApproximation::Exact if f == Formulation::MultipleShooting => {
            "exact (per-stage PSD)"
        }
        HessianApproximation::Exact => "exact (condensed)",
        HessianApproximation::GaussNewton => "Gauss-Newton",
        HessianApproximation::DampedBfgs => "damped BFGS",
        _ => "other",
    }
}

fn print_row(c: &Config, o: &Outcome) {
    let its: Vec<usize> = o.reports.iter().map(|r| r.sqp_iterations).collect();
    let converged = o.reports.iter().filter(|r| r.status.is_converged()).count();
    let within10 = o
        .reports
        .iter()
        .filter(|r| r.status.is_converged() && r.sqp_iterations <= 10)
        .count();
    let objective = mean(o.reports.iter().map(|r| r.objective));
    let form = match c.formulation {
        Formulation::MultipleShooting => "MS",
        _ => "SS",
    };
    let mut line = format!(
        "| {form} | {:>3} | {:<21} | {:>7.0e} | {:>5.1} | {:>4} | {:>2}/{:<2} | {:>2}/{:<2} | {:>8.3} |",
        c.horizon,
        hessian_name(c.formulation, c.hessian),
        c.regularization,
        mean(its.iter().map(|&i| i as f64)),
        its.iter().max().copied().unwrap_or(0),
        converged,
        o.reports.len(),
        within10,
        o.reports.len(),
        objective,
    );
    if o.logs.is_empty() {
        line.push_str("      |      |      |      |      |      |       |          |");
    } else {
        let accepted: Vec<&IterationRecord> =
            o.logs.iter().filter(|r| r.step_length > 0.0).collect();
        line.push_str(&format!(
            " {:>4.2} | {:>4.2} | {:>4.1} | {:>4.2} | {:>4.1} | {:>4.1} |",
            mean(accepted.iter().map(|r| r.step_length)),
            accepted.iter().filter(|r| r.step_length == 1.0).count() as f64 / o.logs.len() as f64,
            mean(o.logs.iter().map(|r| r.trials as f64)),
            o.logs.iter().filter(|r| r.penalty_raised).count() as f64 / o.logs.len() as f64,
            mean(o.logs.iter().map(|r| r.max_term_switches as f64)),
            mean(o.logs.iter().map(|r| r.active_set_changes as f64)),
        ));
        let total = |f: fn(&IterationRecord) -> std::time::Duration| -> f64 {
            o.logs.iter().map(|r| f(r).as_secs_f64()).sum()
        };
        let (lin, qp, ls) = (
            total(|r| r.linearization_time),
            total(|r| r.qp_time),
            total(|r| r.line_search_time),
        );
        let all = lin + qp + ls;
        line.push_str(&format!(
            " {:>5.2} | {:.0}/{:.0}/{:.0} |",
            all / o.logs.len() as f64 * 1e3,
            100.0 * lin / all,
            100.0 * qp / all,
            100.0 * ls / all
        ));
    }
    println!("{line}");
}

fn history(
    horizon: usize,
    cap: usize,
    convexification: Convexification,
) -> Result<(), Box<dyn std::error::Error>> {
    let c = Config {
        horizon,
        formulation: Formulation::MultipleShooting,
        hessian: HessianApproximation::Exact,
        regularization: 1e-6,
        convexification,
        steps: 1,
    };
    let o = run(&c, cap)?;
    println!(
        "| it | KKT residual | objective | defect (L1) | slope | step | trials | defect penalty | max-term switches | active-set changes |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (i, r) in o.logs.iter().enumerate() {
        println!(
            "| {:>2} | {:.2e} | {:.6} | {:.2e} | {:.2e} | {:.4} | {} | {:.3e} | {} | {} |",
            i + 1,
            r.kkt_residual,
            r.objective,
            r.defect,
            r.slope,
            r.step_length,
            r.trials,
            r.defect_penalty,
            r.max_term_switches,
            r.active_set_changes
        );
    }
    if let Some(r) = o.reports.first() {
        println!("status: {}, {} iterations", r.status, r.sqp_iterations);
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    if let Some(np) = args.history {
        return history(np, args.cap, args.convexification);
    }
    let ms = Formulation::MultipleShooting;
    let ss = Formulation::SingleShooting;
    let exact = HessianApproximation::Exact;
    let mut configs = Vec::new();
    for horizon in [10, 20, 40, 80] {
        configs.push((horizon, ms, exact, 1e-6, args.steps));
    }
    for reg in [1e-8, 1e-4, 1e-2] {
        configs.push((40, ms, exact, reg, args.steps));
    }
    if !args.multiple_only {
        for hessian in [exact, HessianApproximation::DampedBfgs] {
            for horizon in [10, 40] {
                configs.push((horizon, ss, hessian, 1e-6, args.single_steps));
            }
        }
    }
    println!(
        "iteration cap {}, convexification {}; the arm's cost has no least-squares residuals, \
         so no Gauss-Newton",
        args.cap,
        convexification::name(args.convexification)
    );
    println!(
        "| form | Np | Hessian | reg | it/step | max | conv | <=10 | objective | step | full | trials | raises | switches | active changes | ms/it | lin/QP/LS % |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (horizon, formulation, hessian, regularization, steps) in configs {
        let c = Config {
            horizon,
            formulation,
            hessian,
            regularization,
            convexification: args.convexification,
            steps,
        };
        let o = run(&c, args.cap)?;
        print_row(&c, &o);
    }
    Ok(())
}
