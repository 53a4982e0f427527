//! do-mpc's CSTR example: a jacketed reactor whose concentration of B is
//! driven to 0.6 mol/l by the feed and the jacket's heat flow, with do-mpc's
//! parameters in its own units, its horizon (20 samples of 0.005 h), its
//! bounds, its soft limit `T_R <= 140` and its scaling, over 50 closed-loop
//! steps from its initial state.
//!
//! Run with `cargo run --release --example cstr` (add `-- --json` for one
//! JSON object, `-- --unscaled` to let the solver work in the natural units,
//! `-- --steps 100 --set-point 50:0.5` to change the set point at step 50,
//! fed to the controller through its cost's parameter).

use clap::Parser;

#[path = "support/cstr.rs"]
mod cstr;

/// The CSTR closed loop.
#[derive(Parser, Debug)]
#[command(about, long_about = None)]
struct Args {
    /// Print one JSON object: steps, converged_fraction, cb_final,
    /// set_point_final, tr_max, median_step_us, p95_step_us.
    #[arg(long)]
    json: bool,
    /// Solve in the natural units, without do-mpc's scaling.
    #[arg(long)]
    unscaled: bool,
    /// Closed-loop steps.
    #[arg(long, default_value_t = cstr::STEPS)]
    steps: usize,
    /// A set-point change as `STEP:VALUE` (mol/l): from that step on, the
    /// controller drives C_b to VALUE.
    #[arg(long, value_name = "STEP:VALUE", value_parser = parse_change)]
    set_point: Option<cstr::SetPointChange>,
}

/// Reads `STEP:VALUE`, naming what is wrong.
fn parse_change(text: &str) -> Result<cstr::SetPointChange, String> {
    let (step, value) = text
        .split_once(':')
        .ok_or_else(|| format!("`{text}`: expected STEP:VALUE, for example 50:0.5"))?;
    let step = step
        .trim()
        .parse()
        .map_err(|e| format!("`{step}`: the step is not a whole number ({e})"))?;
    let set_point: f64 = value
        .trim()
        .parse()
        .map_err(|e| format!("`{value}`: the set point is not a number ({e})"))?;
    if !(set_point.is_finite() && set_point > 0.0) {
        return Err(format!(
            "`{value}`: the set point must be a positive concentration"
        ));
    }
    Ok(cstr::SetPointChange { step, set_point })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let run = cstr::run_with(!args.unscaled, args.steps, args.set_point)?;
    if args.json {
        println!("{}", run.json());
        return Ok(());
    }
    for (k, ((x, u), r)) in run
        .states
        .iter()
        .zip(&run.inputs)
        .zip(&run.reports)
        .enumerate()
    {
        if k % 5 == 0 || k + 1 == run.steps() {
            println!(
                "t = {:.3} h  C_a {:.3}  C_b {:.4}  T_R {:6.2}  T_K {:6.2}  F {:6.2}  Q_dot {:8.1}  {} ({} it, KKT {:.1e})",
                k as f64 * 0.005,
                x[0],
                x[1],
                x[2],
                x[3],
                u[0],
                u[1],
                r.status,
                r.sqp_iterations,
                r.kkt_residual
            );
        }
    }
    let mut statuses: Vec<(&str, usize)> = Vec::new();
    for r in &run.reports {
        match statuses
            .iter_mut()
            .find(|(name, _)| *name == r.status.as_str())
        {
            Some((_, n)) => *n += 1,
            None => statuses.push((r.status.as_str(), 1)),
        }
    }
    let statuses: Vec<String> = statuses.iter().map(|(s, n)| format!("{s} {n}")).collect();
    println!("statuses: {}", statuses.join(", "));
    let (median, p95) = run.step_time();
    println!(
        "{} steps ({}): converged {:.0} %, final C_b {:.4} mol/l (set point {}), highest T_R {:.2} C, \
         step time median {:.0} µs, p95 {:.0} µs",
        run.steps(),
        if args.unscaled {
            "unscaled"
        } else {
            "scaled as do-mpc"
        },
        run.converged_fraction() * 100.0,
        run.cb_final(),
        run.final_set_point(),
        run.tr_max(),
        median.as_secs_f64() * 1e6,
        p95.as_secs_f64() * 1e6,
    );
    Ok(())
}
