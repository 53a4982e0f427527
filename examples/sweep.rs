//! Sweeps of the servo arm: every scenario of a family sample (or of given
//! files) with every scheduler, in parallel on all cores; per-run rows
//! (CSV), the aggregate (table, JSON) and a page of plots.
//!
//! ```text
//! cargo run --release --example sweep -- scenarios/families/on-path.toml --samples 40
//! cargo run --release --example sweep -- --scenario scenarios/circle.toml scenarios/obstacle-on-path.toml
//! cargo run --release --example sweep -- FAMILY.toml --samples 1000 --shard 3/16 --out out/shards
//! cargo run --release --example sweep -- --merge out/shards --out out/merged
//! ```
//!
//! `--help` lists the options. A shard records the command that reruns it
//! in `OUT/shards-of-N.json`: the environment variable `SWEEP_RERUN` when
//! set (a job script's command, `{indices}` standing for the shards' K
//! separated by commas, or `{index}` for one K), else its own command line.
//! `cluster/` runs shards as a Slurm job array and a Kubernetes Indexed Job.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use robot_arm::family::{Family, Shard, format_reasons};
use robot_arm::sweep::{
    Aggregate, RunRow, ShardPlan, ShardSet, SweepCase, SweepScheduler, merge_files, merge_inputs,
    partial_path, run_all, shard_rows_name, short_shards, write_complete, write_page,
    write_rows_complete,
};
use robot_arm::{FuzzySource, RuleBase, Scenario, SchedulerKind};

/// Runs many closed loops of the servo arm and compares weight schedulers.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// A scenario family (TOML, see scenarios/families/README.md).
    #[arg(value_name = "FAMILY.toml")]
    family: Option<PathBuf>,

    /// How many scenarios to draw from the family.
    #[arg(long, default_value_t = 20)]
    samples: usize,

    /// Draw with this seed instead of the family's (a held-out sample).
    #[arg(long)]
    seed: Option<u64>,

    /// Scenario files to run instead of a family.
    #[arg(long = "scenario", value_name = "FILE", num_args = 1.., conflicts_with = "family")]
    scenarios: Vec<PathBuf>,

    /// Merge the rows of shards instead of running anything: CSV files of
    /// earlier runs, or directories of shards (their runs-K-of-N.csv). A
    /// shard of N that is missing or incomplete stops the merge with the
    /// command that reruns it.
    #[arg(long, value_name = "CSV", num_args = 1.., conflicts_with_all = ["family", "scenarios"])]
    merge: Vec<PathBuf>,

    /// The schedulers, comma separated: fixed (the scenario's R), fuzzy,
    /// fuzzy-tuned.
    #[arg(long, value_delimiter = ',', default_value = "fixed,fuzzy,fuzzy-tuned")]
    schedulers: Vec<String>,

    /// Also fixed weights with each of these R (comma separated).
    #[arg(long, value_delimiter = ',', value_name = "R")]
    fixed_r: Vec<f64>,

    /// Also each of these FCL rule bases (inputs Do, dDo; outputs Q, R).
    #[arg(long, value_name = "FILE.fcl", num_args = 1..)]
    fuzzy_system: Vec<PathBuf>,

    /// Run only the slice K/N of the sample (0 <= K < N): the samples i with
    /// i % N == K. Its rows go to OUT/runs-K-of-N.csv, written under
    /// runs-K-of-N.csv.part until the last row; merge the slices with
    /// --merge OUT.
    #[arg(long, value_name = "K/N", value_parser = Shard::parse)]
    shard: Option<Shard>,

    /// Output directory: rows, aggregate JSON and (without --shard) the page.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,

    /// Print the aggregate as JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,

    /// Also write each drawn scenario's TOML into DIR.
    #[arg(long, value_name = "DIR")]
    write_scenarios: Option<PathBuf>,

    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,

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

fn schedulers(args: &Args) -> Result<Vec<SweepScheduler>, Box<dyn std::error::Error>> {
    let mut out = Vec::new();
    for name in &args.schedulers {
        let name = name.trim();
        if name.is_empty() {
            continue;
        }
        let kind = SchedulerKind::from_name(name).ok_or_else(|| {
            format!("--schedulers: unknown scheduler `{name}` (fixed, fuzzy, fuzzy-tuned)")
        })?;
        out.push(SweepScheduler::new(kind));
    }
    for &r in &args.fixed_r {
        if !(r.is_finite() && r >= 0.0) {
            return Err(format!("--fixed-r: {r}: R must be non-negative and finite").into());
        }
        out.push(SweepScheduler::fixed_r(r));
    }
    for file in &args.fuzzy_system {
        let base = RuleBase::load(file)?;
        out.push(SweepScheduler::new(SchedulerKind::Fuzzy(
            FuzzySource::Custom(Arc::new(base)),
        )));
    }
    if out.is_empty() {
        return Err("no scheduler to run: give --schedulers, --fixed-r or --fuzzy-system".into());
    }
    Ok(out)
}

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()?;
    }
    if !args.merge.is_empty() {
        let inputs = merge_inputs(&args.merge)?;
        let gaps: Vec<String> = inputs
            .sets
            .iter()
            .filter(|s| !s.complete())
            .map(|s| gaps_report(s, &[]))
            .collect();
        if !gaps.is_empty() {
            return Err(gaps.join("\n").into());
        }
        let rows = merge_files(&inputs.files)?;
        // Rows are told apart by shard only when they come from one sharding.
        if let [set] = inputs.sets.as_slice() {
            let short = short_shards(set, &rows);
            if !short.is_empty() {
                return Err(gaps_report(set, &short).into());
            }
        }
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out/sweep/merged"));
        return finish(args, &out, rows, true, None);
    }
    let schedulers = schedulers(args)?;
    let shard = args.shard.unwrap_or(Shard::ALL);
    let (name, cases) = if let Some(file) = &args.family {
        let mut family = Family::load(file)?;
        if let Some(seed) = args.seed {
            family.seed = seed;
        }
        let samples = family.samples(args.samples, shard)?;
        let mut rejected: BTreeMap<String, usize> = BTreeMap::new();
        for s in &samples {
            for (k, n) in &s.rejected {
                *rejected.entry(k.clone()).or_insert(0) += n;
            }
        }
        if !args.quiet {
            eprintln!(
                "{} (seed {}): {} samples (shard {shard}), draws refused: {}",
                family.name,
                family.seed,
                samples.len(),
                format_reasons(&rejected)
            );
        }
        if let Some(dir) = &args.write_scenarios {
            std::fs::create_dir_all(dir)?;
            for s in &samples {
                std::fs::write(dir.join(format!("{}.toml", s.scenario.name)), &s.toml)?;
            }
        }
        let cases = samples
            .into_iter()
            .map(|s| SweepCase {
                sample: s.index,
                scenario: s.scenario,
                mismatch: s.mismatch,
            })
            .collect::<Vec<_>>();
        (family.name, cases)
    } else if !args.scenarios.is_empty() {
        let cases = args
            .scenarios
            .iter()
            .enumerate()
            .filter(|(i, _)| shard.contains(*i))
            .map(|(i, f)| {
                Scenario::load(f).map(|scenario| SweepCase {
                    sample: i,
                    mismatch: mismatch_of(&scenario),
                    scenario,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        ("files".to_string(), cases)
    } else {
        return Err(
            "give a family file, --scenario FILES or --merge CSV files (see --help)".into(),
        );
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/sweep").join(&name));
    if shard != Shard::ALL {
        let samples = if args.family.is_some() {
            args.samples
        } else {
            args.scenarios.len()
        };
        start_shard(&out, shard, samples, schedulers.len())?;
    }
    let runs = cases.len() * schedulers.len();
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(runs as u64)
    };
    bar.set_style(ProgressStyle::with_template(
        "{bar:40} {pos}/{len} closed loops, {per_sec}, {elapsed_precise} (eta {eta})",
    )?);
    let started = Instant::now();
    let rows = run_all(&name, &cases, &schedulers, || bar.inc(1));
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let steps: usize = rows.iter().map(|r| r.steps).sum();
    if !args.quiet {
        eprintln!(
            "{runs} closed loops ({steps} control steps) in {seconds:.1} s on {} threads: {:.1} loops/s",
            rayon::current_num_threads(),
            runs as f64 / seconds
        );
    }
    let sharded = shard != Shard::ALL;
    finish(args, &out, rows, !sharded, sharded.then_some(shard))
}

/// Records a shard's start in its output directory: the sweep's plan (the
/// rows each shard owes and the command that reruns shards) and the shard's
/// rows file under its temporary name, until the rows replace it.
///
/// The rerun command is `SWEEP_RERUN` when set (a job script's own command,
/// with `{indices}` or `{index}`), else this process's command line.
fn start_shard(
    out: &std::path::Path,
    shard: Shard,
    samples: usize,
    schedulers: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(out)?;
    let rerun = match std::env::var("SWEEP_RERUN") {
        Ok(cmd) if !cmd.trim().is_empty() => cmd,
        _ => {
            let argv: Vec<String> = std::env::args_os()
                .map(|a| a.to_string_lossy().into_owned())
                .collect();
            ShardPlan::rerun_of_args(&argv, shard)
        }
    };
    let plan = ShardPlan {
        shards: shard.count,
        samples,
        schedulers,
        rerun,
        workdir: std::env::current_dir()?,
    };
    plan.write(out, shard.index)?;
    std::fs::write(partial_path(&out.join(shard_rows_name(shard))), "")?;
    Ok(())
}

/// What a merge lacks of a sharded sweep, and the commands that run it.
fn gaps_report(set: &ShardSet, short: &[(usize, usize, usize)]) -> String {
    let name = |k: usize| {
        shard_rows_name(Shard {
            index: k,
            count: set.shards,
        })
    };
    // (K, what is wrong), listed in shard order.
    let mut lines: Vec<(usize, String)> = Vec::new();
    for &k in &set.started {
        lines.push((
            k,
            format!(
                "incomplete: it started and has not finished (stopped, or still running): {} and no {}",
                partial_path(std::path::Path::new(&name(k))).display(),
                name(k)
            ),
        ));
    }
    for &k in &set.missing {
        lines.push((k, format!("missing: no {} and no trace of a run", name(k))));
    }
    for &(k, have, owed) in short {
        lines.push((
            k,
            format!("incomplete: {} has {have} rows of {owed}", name(k)),
        ));
    }
    lines.sort_by_key(|l| l.0);
    const LISTED: usize = 20;
    let mut listed: Vec<String> = lines
        .iter()
        .take(LISTED)
        .map(|(k, what)| format!("  shard {k}/{}: {what}", set.shards))
        .collect();
    if lines.len() > LISTED {
        listed.push(format!("  and {} more", lines.len() - LISTED));
    }
    let mut rerun: Vec<usize> = set.to_rerun();
    rerun.extend(short.iter().map(|s| s.0));
    rerun.sort_unstable();
    let dirs = set
        .dirs
        .iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let mut text = format!(
        "{dirs}: {} of {} shards not complete:\n{}\n",
        rerun.len(),
        set.shards,
        listed.join("\n")
    );
    match &set.plan {
        Some(plan) => {
            text.push_str("rerun with:\n");
            for c in plan.rerun_commands(&rerun) {
                text.push_str(&format!("  {c}\n"));
            }
        }
        None => text.push_str(&format!(
            "rerun each with the other shards' options and --shard K/{} ({} is not there to name the command)\n",
            set.shards,
            ShardPlan::file_name(set.shards)
        )),
    }
    text.push_str("then merge again");
    text
}

/// The largest relative difference of the plant's link masses and friction
/// from the model's (a scenario file's own mismatch).
fn mismatch_of(s: &Scenario) -> f64 {
    let rel = |a: f64, b: f64| if b == 0.0 { 0.0 } else { (a / b - 1.0).abs() };
    s.plant
        .link_masses
        .iter()
        .zip(&s.robot.link_masses)
        .map(|(a, b)| rel(*a, *b))
        .chain([
            rel(s.plant.viscous_friction, s.robot.viscous_friction),
            rel(s.plant.coulomb_friction, s.robot.coulomb_friction),
        ])
        .fold(0.0, f64::max)
}

fn finish(
    args: &Args,
    out: &std::path::Path,
    rows: Vec<RunRow>,
    page: bool,
    shard: Option<Shard>,
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(out)?;
    let (csv, json) = match shard {
        Some(s) => (
            out.join(shard_rows_name(s)),
            out.join(format!("aggregate-{}-of-{}.json", s.index, s.count)),
        ),
        None => (out.join("runs.csv"), out.join("aggregate.json")),
    };
    let aggregate = Aggregate::from_rows(&rows);
    let text = serde_json::to_string_pretty(&aggregate)?;
    write_complete(&json, text.as_bytes())?;
    // The rows go last: their file is what tells a merge the shard is done.
    write_rows_complete(&csv, &rows)?;
    for r in rows.iter().filter(|r| !r.ok()) {
        eprintln!("failed: {} / {}: {}", r.scenario, r.scheduler, r.error);
    }
    if args.json {
        println!("{text}");
    } else {
        print!("{}", aggregate.table());
    }
    if page {
        let index = write_page(out, &rows, &aggregate)?;
        if !args.quiet {
            eprintln!("page: {}", index.display());
        }
    } else if !args.quiet {
        eprintln!("rows: {}", csv.display());
    }
    Ok(())
}
