//! acados's hanging chain of masses: mass 0 fixed at the origin, the last
//! mass moved by its velocity (the input), the masses between hanging on
//! springs; after the chain is shaken, the controller brings it back to
//! rest, keeping the masses behind the soft wall `y >= -0.05`. Multiple
//! shooting with `Np = Nc = 40` samples of 0.2 s, 25 closed-loop steps;
//! the formulation, and how acados's per-mass slacks and quadratic slack
//! price map onto the crate, are in `examples/support/chain.rs`'s docs.
//!
//! Run with `cargo run --release --example chain -- --masses 4 --mode sqp`
//! (`--mode rti` for real-time iteration, one SQP iteration a step;
//! `--qp clarabel` for Clarabel's QPs, `--qp-accuracy adaptive` for the
//! Riccati path's inexact-Newton QPs; add `--json` for one JSON object
//! with the keys `masses`, `mode`, `median_step_us`, `p95_step_us`,
//! `max_step_us`, `sqp_iterations_mean`, `closed_loop_cost`,
//! `min_wall_distance_m` and `first_inputs`, the first step's plan as an
//! `N x 3` array).

use clap::Parser;
use nmpc_core::{Formulation, IterationMode, QpAccuracy, QpMethod};

#[path = "support/chain.rs"]
mod chain;
#[path = "support/qp_choice.rs"]
mod qp_choice;

/// The chain-of-masses closed loop.
#[derive(Parser, Debug)]
#[command(about, long_about = None)]
struct Args {
    /// The number of masses, both ends included: 3 to 6.
    #[arg(long, default_value_t = 4, value_parser = parse_masses)]
    masses: usize,
    /// Full SQP (to a KKT tolerance of 1e-6, at most 50 iterations) or
    /// real-time iteration: sqp or rti.
    #[arg(long, default_value = "sqp", value_parser = parse_mode)]
    mode: IterationMode,
    /// The QP solver: auto (the Riccati interior point here), riccati or
    /// clarabel.
    #[arg(long, default_value = "auto", value_parser = qp_choice::parse_method)]
    qp: QpMethod,
    /// How accurately the Riccati interior point solves each QP: full or
    /// adaptive (`Settings::qp_accuracy`).
    #[arg(long, default_value = "full", value_parser = qp_choice::parse_accuracy)]
    qp_accuracy: QpAccuracy,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

fn parse_masses(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("{s:?}: give a whole number of masses"))?;
    if (chain::MIN_MASSES..=chain::MAX_MASSES).contains(&n) {
        Ok(n)
    } else {
        Err(format!(
            "{n} masses: the chain is built for {} to {} masses (both ends included)",
            chain::MIN_MASSES,
            chain::MAX_MASSES
        ))
    }
}

fn parse_mode(s: &str) -> Result<IterationMode, String> {
    match s {
        "sqp" => Ok(IterationMode::Sqp),
        "rti" => Ok(IterationMode::RealTimeIteration),
        _ => Err(format!("{s:?}: give sqp or rti")),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let mut settings = chain::settings(Formulation::MultipleShooting, args.mode)?;
    settings.qp_method = args.qp;
    settings.qp_accuracy = args.qp_accuracy;
    let run = chain::run(args.masses, settings)?;
    if args.json {
        println!("{}", run.json());
        return Ok(());
    }
    let (median, p95, max) = run.step_times();
    let first = &run.reports[0];
    println!(
        "chain of {} masses ({} states), multiple shooting, {}, QPs {:?}: {} steps",
        run.masses,
        chain::states(run.masses),
        run.mode_name(),
        args.qp,
        run.reports.len()
    );
    println!(
        "step time median {:.0} µs, p95 {:.0} µs, max {:.0} µs; SQP iterations mean {:.2} (first step {}, {}); QP rescues {}",
        median.as_secs_f64() * 1e6,
        p95.as_secs_f64() * 1e6,
        max.as_secs_f64() * 1e6,
        run.sqp_iterations_mean(),
        first.sqp_iterations,
        first.status,
        run.qp_rescues()
    );
    println!(
        "closed-loop cost {:.4}, smallest wall distance of the free masses {:.4} m",
        run.closed_loop_cost, run.min_wall_distance_m
    );
    Ok(())
}
