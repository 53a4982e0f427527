//! Tunes the arm's fuzzy rule base over a scenario family: the paper's 15
//! rules with their membership functions and output sets moved (within the
//! paper's limits, see `robot_arm::tuning`) by Nelder-Mead (argmin) for the
//! least mean RMS tracking error with no run closer to an obstacle than a
//! margin; and the fixed-weight baseline by the same criterion over a grid
//! of R. Both are then run on a held-out sample drawn with another seed.
//!
//! ```text
//! cargo run --release --example tune -- --train scenarios/families/mixed.toml
//! ```
//!
//! Writes the tuned system as FCL (default `out/arm_weights_tuned.fcl`) and
//! prints the figures; `--help` lists the budget's flags.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use robot_arm::family::{Family, Shard};
use robot_arm::sweep::{RunRow, SweepCase, SweepScheduler, run_all};
use robot_arm::tuning::{PARAMETERS, feasible, objective, paper_parameters, rule_base};
use robot_arm::{FuzzySource, RuleBase, SchedulerKind};

/// Tunes the fuzzy rule base (and the best fixed R) over a scenario family.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// The training family (TOML, see scenarios/families/README.md).
    #[arg(long, value_name = "FAMILY.toml")]
    train: PathBuf,

    /// Training scenarios drawn from the family.
    #[arg(long, default_value_t = 16)]
    samples: usize,

    /// Held-out scenarios, drawn from the same family with --held-out-seed.
    #[arg(long, default_value_t = 32)]
    held_out: usize,

    /// The held-out sample's seed (default: the family's seed + 1).
    #[arg(long)]
    held_out_seed: Option<u64>,

    /// Closed-loop evaluations of the training sample by Nelder-Mead (each
    /// runs every training scenario once).
    #[arg(long, default_value_t = 150)]
    evaluations: usize,

    /// The smallest clearance (m) every training run must keep (0: no
    /// contact).
    #[arg(long, default_value_t = 0.01)]
    margin: f64,

    /// The fixed-weight baseline's grid: R = 0, step, 2 step, ... up to this.
    #[arg(long, default_value_t = 3.0)]
    fixed_r_max: f64,

    /// The grid's step.
    #[arg(long, default_value_t = 0.1)]
    fixed_r_step: f64,

    /// Nelder-Mead's initial simplex: each parameter (on [0, 1]) moved by this.
    #[arg(long, default_value_t = 0.15)]
    step: f64,

    /// Where the tuned rule base is written (FCL).
    #[arg(
        long,
        value_name = "FILE.fcl",
        default_value = "out/arm_weights_tuned.fcl"
    )]
    out: PathBuf,

    /// Also write the figures as JSON here.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,

    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn cases(family: &Family, samples: usize) -> Result<Vec<SweepCase>, robot_arm::Error> {
    Ok(family
        .samples(samples, Shard::ALL)?
        .into_iter()
        .map(|s| SweepCase {
            sample: s.index,
            scenario: s.scenario,
            mismatch: s.mismatch,
        })
        .collect())
}

/// The training problem: mean RMS plus penalties over the training cases.
struct Training<'a> {
    name: &'a str,
    cases: &'a [SweepCase],
    margin: f64,
    budget: usize,
    evaluations: AtomicUsize,
    best: Mutex<(f64, [f64; PARAMETERS])>,
    bar: &'a ProgressBar,
}

impl CostFunction for Training<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        // Past the budget nothing runs: the simplex collapses onto the
        // worst value and the solver stops.
        if self.evaluations.fetch_add(1, Ordering::Relaxed) >= self.budget {
            return Ok(f64::MAX);
        }
        let p: [f64; PARAMETERS] = x
            .as_slice()
            .try_into()
            .map_err(|_| argmin::core::Error::msg("wrong parameter count"))?;
        let base = rule_base("fuzzy-candidate", &p)?;
        let scheduler =
            SweepScheduler::new(SchedulerKind::Fuzzy(FuzzySource::Custom(Arc::new(base))));
        let rows = run_all(self.name, self.cases, &[scheduler], || {});
        let j = objective(&rows, self.margin);
        let mut best = self.best.lock().expect("no evaluation panicked");
        if j < best.0 {
            *best = (j, p);
        }
        self.bar.inc(1);
        self.bar.set_message(format!("best {:.2} mm", best.0 * 1e3));
        Ok(j)
    }
}

/// Mean RMS (m), contact rate, smallest clearance (m) of one scheduler's rows.
fn figures(rows: &[RunRow], label: &str) -> (f64, f64, f64, usize) {
    let r: Vec<&RunRow> = rows.iter().filter(|r| r.scheduler == label).collect();
    let ok: Vec<&&RunRow> = r.iter().filter(|r| r.ok()).collect();
    let n = ok.len().max(1) as f64;
    (
        ok.iter().map(|r| r.rms_m).sum::<f64>() / n,
        ok.iter().filter(|r| r.contact).count() as f64 / n,
        ok.iter()
            .map(|r| r.min_clearance_m)
            .fold(f64::INFINITY, f64::min),
        r.len() - ok.len(),
    )
}

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let started = Instant::now();
    if !(args.fixed_r_step > 0.0 && args.fixed_r_max >= 0.0) {
        return Err("--fixed-r-step must be positive and --fixed-r-max non-negative".into());
    }
    if args.samples == 0 || args.evaluations <= PARAMETERS + 1 {
        return Err(format!(
            "need --samples >= 1 and --evaluations > {} (the initial simplex)",
            PARAMETERS + 1
        )
        .into());
    }
    let family = Family::load(&args.train)?;
    let train = cases(&family, args.samples)?;
    let mut held_family = family.clone();
    held_family.seed = args.held_out_seed.unwrap_or(family.seed.wrapping_add(1));
    let held = cases(&held_family, args.held_out)?;
    let grid: Vec<f64> = (0..)
        .map(|i| (i as f64 * args.fixed_r_step * 1e9).round() / 1e9)
        .take_while(|r| *r <= args.fixed_r_max + 1e-9)
        .collect();
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((args.evaluations + grid.len()) as u64)
    };
    bar.set_style(ProgressStyle::with_template(
        "{bar:40} {pos}/{len} evaluations, {elapsed_precise} (eta {eta}) {msg}",
    )?);

    // The fixed baseline: the best R of the grid with every run clear.
    let grid_schedulers: Vec<SweepScheduler> =
        grid.iter().map(|&r| SweepScheduler::fixed_r(r)).collect();
    let grid_rows = run_all(&family.name, &train, &grid_schedulers, || {});
    bar.inc(grid.len() as u64);
    let mut best_fixed: Option<(f64, f64)> = None;
    for s in &grid_schedulers {
        let rows: Vec<RunRow> = grid_rows
            .iter()
            .filter(|r| r.scheduler == s.label)
            .cloned()
            .collect();
        if feasible(&rows, args.margin) {
            let (rms, ..) = figures(&rows, &s.label);
            if best_fixed.is_none_or(|(_, b)| rms < b) {
                best_fixed = Some((s.fixed_r.expect("grid of fixed R"), rms));
            }
        }
    }

    // The fuzzy system: Nelder-Mead from the paper's rule base.
    let x0 = paper_parameters();
    let mut simplex = vec![x0.to_vec()];
    for i in 0..PARAMETERS {
        let mut v = x0.to_vec();
        v[i] = if v[i] + args.step <= 1.0 {
            v[i] + args.step
        } else {
            v[i] - args.step
        };
        simplex.push(v);
    }
    let problem = Training {
        name: &family.name,
        cases: &train,
        margin: args.margin,
        budget: args.evaluations,
        evaluations: AtomicUsize::new(0),
        best: Mutex::new((f64::INFINITY, x0)),
        bar: &bar,
    };
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-7)?;
    let result = Executor::new(problem, solver)
        .configure(|s| s.max_iters(args.evaluations as u64))
        .run()?;
    bar.finish_and_clear();
    let status = result.state().get_termination_status().to_string();
    let problem = result
        .problem
        .problem
        .as_ref()
        .expect("the problem is kept");
    let (train_objective, best) = *problem.best.lock().expect("no evaluation panicked");
    let evaluations = problem
        .evaluations
        .load(Ordering::Relaxed)
        .min(args.evaluations);
    let tuning_seconds = started.elapsed().as_secs_f64();

    let tuned = rule_base("fuzzy-tuned (this run)", &best)?;
    let header = format!(
        "(* The arm's weight rule base: the paper's 15 rules (Table 4), membership\n   \
         functions and output sets tuned by Nelder-Mead for the least mean RMS\n   \
         tracking error with no run closer than {margin} m to an obstacle, over\n   \
         {n} scenarios of the family `{fam}` (seed {seed}), {evaluations} evaluations:\n   \
         `cargo run --release --example tune -- --train {file} --samples {n} --evaluations {ev}`.\n   \
         Inside the 0.2 m region 5 < Q < 10 and 0 < R < 5; outside it the gate\n   \
         gives Q = 10, R = 0 (see robot_arm::weights). *)\n\n",
        margin = args.margin,
        n = args.samples,
        fam = family.name,
        seed = family.seed,
        file = args.train.display(),
        ev = args.evaluations,
    );
    let text = format!("{header}{}", fuzzy::fcl::write(tuned.system()));
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&args.out, &text)?;
    // The file as written is what the held-out sample runs.
    let written = RuleBase::from_fcl("fuzzy-tuned (this run)", &text)?;

    let mut schedulers = vec![
        SweepScheduler::new(SchedulerKind::Fixed),
        SweepScheduler::new(SchedulerKind::FUZZY),
        SweepScheduler::new(SchedulerKind::Fuzzy(FuzzySource::Custom(Arc::new(written)))),
    ];
    if let Some((r, _)) = best_fixed {
        schedulers.insert(1, SweepScheduler::fixed_r(r));
    }
    let train_rows = run_all(&family.name, &train, &schedulers, || {});
    let held_rows = run_all(&held_family.name, &held, &schedulers, || {});
    let seconds = started.elapsed().as_secs_f64();

    println!(
        "training: {} scenarios of {} (seed {}); held out: {} (seed {}); margin {} m",
        train.len(),
        family.name,
        family.seed,
        held.len(),
        held_family.seed,
        args.margin
    );
    println!(
        "Nelder-Mead: {evaluations} evaluations ({status}); best training objective {:.2} mm; \
         fixed R grid 0..={} step {}: best R {}",
        train_objective * 1e3,
        args.fixed_r_max,
        args.fixed_r_step,
        best_fixed.map_or("none (every R touched)".into(), |(r, _)| r.to_string())
    );
    println!(
        "{:<26} {:>14} {:>10} {:>14} {:>14} {:>10} {:>14}",
        "scheduler",
        "train RMS [mm]",
        "contact",
        "clear min [mm]",
        "held RMS [mm]",
        "contact",
        "clear min [mm]"
    );
    let mut json = Vec::new();
    for s in &schedulers {
        let (tr, tc, tm, tf) = figures(&train_rows, &s.label);
        let (hr, hc, hm, hf) = figures(&held_rows, &s.label);
        println!(
            "{:<26} {:>14.2} {:>9.0}% {:>14.1} {:>14.2} {:>9.0}% {:>14.1}{}",
            s.label,
            tr * 1e3,
            tc * 100.0,
            tm * 1e3,
            hr * 1e3,
            hc * 100.0,
            hm * 1e3,
            if tf + hf > 0 {
                format!("  ({} failed)", tf + hf)
            } else {
                String::new()
            }
        );
        json.push(serde_json::json!({
            "scheduler": s.label,
            "train": { "rms_mean_m": tr, "contact_rate": tc, "min_clearance_m": tm, "failed": tf },
            "held_out": { "rms_mean_m": hr, "contact_rate": hc, "min_clearance_m": hm, "failed": hf },
        }));
    }
    println!(
        "tuning {tuning_seconds:.0} s, with the evaluation {seconds:.0} s; written: {}",
        args.out.display()
    );
    if let Some(path) = &args.json {
        let doc = serde_json::json!({
            "family": family.name,
            "train_seed": family.seed,
            "train_samples": train.len(),
            "held_out_seed": held_family.seed,
            "held_out_samples": held.len(),
            "margin_m": args.margin,
            "evaluations": evaluations,
            "best_fixed_r": best_fixed.map(|(r, _)| r),
            "parameters": best,
            "tuning_seconds": tuning_seconds,
            "total_seconds": seconds,
            "schedulers": json,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)?;
    }
    Ok(())
}
