//! Sweeps of the servo arm: every scenario of a family sample (or of given
//! files) with every scheduler, in parallel on all cores; per-run rows
//! (CSV), the aggregate (table, JSON) and a page of plots.
//!
//! ```text
//! cargo run --release --example sweep -- scenarios/families/on-path.toml --samples 40
//! cargo run --release --example sweep -- --scenario scenarios/circle.toml scenarios/obstacle-on-path.toml
//! cargo run --release --example sweep -- FAMILY.toml --samples 1000 --shard 3/16 --out out/shards
//! cargo run --release --example sweep -- --merge out/shards/*.csv --out out/merged
//! ```
//!
//! `--help` lists the options.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use robot_arm::family::{Family, Shard, format_reasons};
use robot_arm::sweep::{
    Aggregate, RunRow, SweepCase, SweepScheduler, merge_files, run_all, write_page, write_rows,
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

    /// Merge the rows of shards (CSV files of earlier runs) instead of
    /// running anything.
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
    /// i % N == K. Merge the slices' CSV files with --merge.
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
        let rows = merge_files(&args.merge)?;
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
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/sweep").join(&name));
    let sharded = shard != Shard::ALL;
    finish(args, &out, rows, !sharded, sharded.then_some(shard))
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
            out.join(format!("runs-{}-of-{}.csv", s.index, s.count)),
            out.join(format!("aggregate-{}-of-{}.json", s.index, s.count)),
        ),
        None => (out.join("runs.csv"), out.join("aggregate.json")),
    };
    write_rows(&csv, &rows)?;
    let aggregate = Aggregate::from_rows(&rows);
    let text = serde_json::to_string_pretty(&aggregate)?;
    std::fs::write(&json, &text)?;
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
