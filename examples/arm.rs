//! The main job: the servo arm of Jasour & Farrokhi tracking a path among
//! obstacles, with fixed and with fuzzy-tuned weights.
//!
//! With no arguments, runs both paper scenarios with fixed weights, the
//! paper's fuzzy system and the tuned one, prints
//! a comparison table and writes a report (CSV traces, SVG plots,
//! stroboscopic stills, comparisons, `summary.json`, `index.html` with a 3-D
//! view of each run) to `out/`. `--help` lists the options.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::{Parser, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use robot_arm::report::{self, RunSummary, RunTrace};
use robot_arm::{FuzzySource, RuleBase, Scenario, SchedulerKind, run_scenario};

/// Path tracking and obstacle avoidance of a 4-DOF redundant servo arm by
/// (fuzzy) NMPC.
///
/// What runs: every scenario file with the scheduler its `scheduler` key
/// names; a file without that key runs with fixed weights, the paper's fuzzy
/// system and the tuned one, side by side. `--scheduler` (or
/// `--fuzzy-system`) overrides the files. The paper's two scenarios name no
/// scheduler, so the default runs six closed loops.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Scenario files (TOML, see scenarios/README.md); default: the paper's
    /// two scenarios, scenarios/obstacles-near-path.toml and
    /// scenarios/obstacle-on-path.toml.
    #[arg(long = "scenario", value_name = "FILE", num_args = 1..)]
    scenarios: Vec<PathBuf>,

    /// Run these schedulers on every scenario, whatever the files say
    /// (repeat the option for several); default: each file's `scheduler`,
    /// or fixed, fuzzy and fuzzy-tuned for a file that names none.
    #[arg(long, value_enum, value_name = "KIND")]
    scheduler: Vec<Scheduler>,

    /// Also run this FCL rule base (inputs Do, dDo; outputs Q, R; used inside
    /// the 0.2 m region like the paper's); alone with `--scheduler fuzzy`.
    #[arg(long, value_name = "FILE.fcl")]
    fuzzy_system: Option<PathBuf>,

    /// Directory of the report (created if missing).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,

    /// Also write the summary JSON here.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,

    /// Also write the trace CSV here (only with exactly one run).
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,

    /// No progress output (the table is still printed).
    #[arg(long)]
    quiet: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Scheduler {
    /// Fixed weights Q, R from the scenario file.
    Fixed,
    /// The fuzzy system of the paper (robot-arm/docs/model.md#fuzzy-weights).
    Fuzzy,
    /// The paper's rules with membership functions tuned over a scenario
    /// family (robot-arm/systems/arm_weights_tuned.fcl).
    FuzzyTuned,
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

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let started = Instant::now();
    let files: Vec<PathBuf> = if args.scenarios.is_empty() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        vec![
            dir.join("obstacles-near-path.toml"),
            dir.join("obstacle-on-path.toml"),
        ]
    } else {
        args.scenarios.clone()
    };
    let scenarios = files
        .iter()
        .map(Scenario::load)
        .collect::<Result<Vec<_>, _>>()?;
    let custom = match &args.fuzzy_system {
        Some(file) => Some(SchedulerKind::Fuzzy(FuzzySource::Custom(Arc::new(
            RuleBase::load(file)?,
        )))),
        None => None,
    };
    if let Some(other) = args
        .scheduler
        .iter()
        .find(|s| custom.is_some() && **s != Scheduler::Fuzzy)
    {
        return Err(format!(
            "--fuzzy-system runs a fuzzy rule base, but --scheduler {} was given: use --scheduler fuzzy or leave it out",
            other.to_possible_value().expect("no skipped variants").get_name()
        )
        .into());
    }
    // The command line's choice: `--fuzzy-system` alone runs that rule base.
    let mut chosen: Vec<SchedulerKind> = Vec::new();
    for s in &args.scheduler {
        let kind = match (s, &custom) {
            (Scheduler::Fuzzy, Some(custom)) => custom.clone(),
            (Scheduler::Fixed, _) => SchedulerKind::Fixed,
            (Scheduler::Fuzzy, None) => SchedulerKind::FUZZY,
            (Scheduler::FuzzyTuned, _) => SchedulerKind::FUZZY_TUNED,
        };
        if !chosen.contains(&kind) {
            chosen.push(kind);
        }
    }
    if let (true, Some(custom)) = (chosen.is_empty(), &custom) {
        chosen.push(custom.clone());
    }
    let unnamed = [
        SchedulerKind::Fixed,
        SchedulerKind::FUZZY,
        SchedulerKind::FUZZY_TUNED,
    ];
    let jobs: Vec<(&Scenario, SchedulerKind)> = scenarios
        .iter()
        .flat_map(|s| {
            s.schedulers_to_run(&chosen, &unnamed)
                .into_iter()
                .map(move |k| (s, k))
        })
        .collect();
    // A report directory that cannot be made fails before the runs, not after.
    std::fs::create_dir_all(&args.out).map_err(|e| {
        format!(
            "cannot create the report directory {}: {e}",
            args.out.display()
        )
    })?;
    let runs = jobs.len();
    if args.trace.is_some() && runs != 1 {
        return Err(format!(
            "--trace writes one run's trace, but {runs} runs were asked for: give one --scenario and one --scheduler"
        )
        .into());
    }
    // The runs are independent: rayon gives each a core of its own (one
    // thread per core), so each closed loop's solve times stay those of a
    // single run, and the report is written after all have finished.
    let total_steps: usize = jobs.iter().map(|(s, _)| s.steps()).sum();
    let progress = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total_steps as u64)
    };
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] step {pos}/{len}")
            .expect("the template is valid")
            .progress_chars("=> "),
    );
    progress.set_message(format!(
        "{runs} closed loops on {} cores",
        rayon::current_num_threads().min(runs.max(1))
    ));
    let traces: Vec<RunTrace> = jobs
        .par_iter()
        .map(|(scenario, kind)| {
            run_scenario(scenario, kind, |_, _| progress.inc(1))
                .map_err(|e| format!("{} / {kind}: {e}", scenario.name))
        })
        .collect::<Result<_, _>>()?;
    progress.finish_and_clear();
    let files = report::write_report(&args.out, &traces)?;
    let summaries: Vec<RunSummary> = files.summaries();
    if let Some(path) = &args.summary_json {
        report::write_summary_json(path, &summaries)?;
    }
    if let Some(path) = &args.trace {
        report::write_trace_csv(path, &traces[0])?;
    }
    println!("{}", report::format_table(&summaries));
    if !args.quiet {
        println!(
            "report: {} ({} runs in {:.2} s)",
            files.index_html.display(),
            runs,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
