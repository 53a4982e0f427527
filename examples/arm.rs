//! The main job: the servo arm of Jasour & Farrokhi tracking a path among
//! obstacles, with fixed and with fuzzy-tuned weights.
//!
//! With no arguments, runs both paper scenarios with fixed weights, the
//! paper's fuzzy system and the tuned one, prints
//! a comparison table and writes a report (CSV traces, SVG plots,
//! `summary.json`, `index.html`) to `out/`. `--help` lists the options.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use clap::{Parser, ValueEnum};
use robot_arm::report::{self, RunSummary, RunTrace};
use robot_arm::{FuzzySource, RuleBase, Scenario, SchedulerKind, run_scenario};

/// Path tracking and obstacle avoidance of a 4-DOF redundant servo arm by
/// (fuzzy) NMPC.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// Scenario files (TOML, see scenarios/README.md); default: the paper's
    /// two scenarios, scenarios/obstacles-near-path.toml and
    /// scenarios/obstacle-on-path.toml.
    #[arg(long = "scenario", value_name = "FILE", num_args = 1..)]
    scenarios: Vec<PathBuf>,

    /// Run only this scheduler (overrides the files); default: fixed, fuzzy
    /// and fuzzy-tuned.
    #[arg(long, value_enum)]
    scheduler: Option<Scheduler>,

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

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Scheduler {
    /// Fixed weights Q, R from the scenario file.
    Fixed,
    /// The fuzzy system of the paper (spec section 6).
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
    let kinds: Vec<SchedulerKind> = match (args.scheduler, custom) {
        (Some(Scheduler::Fuzzy), Some(custom)) => vec![custom],
        (Some(other), Some(_)) => {
            return Err(format!(
                "--fuzzy-system runs a fuzzy rule base, but --scheduler {} was given: use --scheduler fuzzy or leave it out",
                other.to_possible_value().expect("no skipped variants").get_name()
            )
            .into());
        }
        (Some(Scheduler::Fixed), None) => vec![SchedulerKind::Fixed],
        (Some(Scheduler::Fuzzy), None) => vec![SchedulerKind::FUZZY],
        (Some(Scheduler::FuzzyTuned), None) => vec![SchedulerKind::FUZZY_TUNED],
        (None, custom) => [
            SchedulerKind::Fixed,
            SchedulerKind::FUZZY,
            SchedulerKind::FUZZY_TUNED,
        ]
        .into_iter()
        .chain(custom)
        .collect(),
    };
    let runs = scenarios.len() * kinds.len();
    if args.trace.is_some() && runs != 1 {
        return Err(format!(
            "--trace writes one run's trace, but {runs} runs were asked for: give one --scenario and one --scheduler"
        )
        .into());
    }
    // The runs are independent: one worker per core takes them in order, so
    // each closed loop has a core to itself (its solve times stay those of a
    // single run) and the report is written after all have finished.
    let jobs: Vec<(&Scenario, SchedulerKind)> = scenarios
        .iter()
        .flat_map(|s| kinds.iter().map(move |k| (s, k.clone())))
        .collect();
    let total_steps: usize = jobs.iter().map(|(s, _)| s.steps()).sum();
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(jobs.len());
    let next = AtomicUsize::new(0);
    let steps_done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<RunTrace, String>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some((scenario, kind)) = jobs.get(i) else {
                        break;
                    };
                    let trace = run_scenario(scenario, kind, |_, _| {
                        let done = steps_done.fetch_add(1, Ordering::Relaxed) + 1;
                        if !args.quiet && (done.is_multiple_of(20) || done == total_steps) {
                            eprint!("\r{runs} closed loops on {workers} cores: step {done:>4}/{total_steps}");
                            let _ = std::io::stderr().flush();
                        }
                    })
                    .map_err(|e| format!("{} / {kind}: {e}", scenario.name));
                    results.lock().expect("no worker panicked")[i] = Some(trace);
                }
            });
        }
    });
    if !args.quiet {
        eprintln!();
    }
    let traces: Vec<RunTrace> = results
        .into_inner()
        .expect("no worker panicked")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect::<Result<_, _>>()?;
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
