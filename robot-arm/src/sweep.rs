//! Sweeps: many scenarios times several schedulers, run in parallel, one
//! row per closed loop, and the statistics people compare schedulers by.
//!
//! Rows are written as CSV ([`write_rows`]) and read back exactly
//! ([`read_rows`]: numbers in shortest round-trip form), so the aggregate of
//! merged shards ([`Aggregate::from_rows`] sorts its rows first) equals the
//! aggregate of the whole sweep. [`write_page`] draws the plots: the RMS
//! distribution per scheduler, RMS against minimum clearance, and contact
//! rate and RMS against the model mismatch.

use std::collections::BTreeSet;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::family::Shard;
use crate::report::RunSummary;
use crate::run::run_scenario;
use crate::scenario::{Scenario, SchedulerKind};

/// A scheduler of a sweep: a kind, and for fixed weights optionally an `R`
/// other than the scenario's.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepScheduler {
    /// The name in rows and plots.
    pub label: String,
    /// The scheduler.
    pub kind: SchedulerKind,
    /// Fixed weights: this `R` instead of the scenario's.
    pub fixed_r: Option<f64>,
}

impl SweepScheduler {
    /// The kind as it is, named by its kind.
    pub fn new(kind: SchedulerKind) -> Self {
        Self {
            label: kind.to_string(),
            kind,
            fixed_r: None,
        }
    }

    /// Fixed weights with `R = r` (and the scenario's `Q`), named `fixed R=r`.
    pub fn fixed_r(r: f64) -> Self {
        Self {
            label: format!("fixed R={r}"),
            kind: SchedulerKind::Fixed,
            fixed_r: Some(r),
        }
    }

    /// The scenario as this scheduler runs it.
    pub fn apply(&self, scenario: &Scenario) -> Scenario {
        let mut s = scenario.clone();
        if let Some(r) = self.fixed_r {
            s.controller.weights.r = r;
        }
        s.controller.scheduler = Some(self.kind.clone());
        s
    }
}

/// A scenario of a sweep with its place in the sample.
#[derive(Clone, Debug)]
pub struct SweepCase {
    /// The sample's index in its family (or the file's position).
    pub sample: usize,
    /// The scenario.
    pub scenario: Scenario,
    /// Its model mismatch (see [`crate::family::Sample::mismatch`]).
    pub mismatch: f64,
}

/// One closed loop of a sweep. Lengths in m, times in µs; a failed run has
/// its error and NaN statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// The family (or `files`).
    pub family: String,
    /// The sample's index.
    pub sample: usize,
    /// The scenario's name.
    pub scenario: String,
    /// The scheduler's label.
    pub scheduler: String,
    /// The model mismatch.
    pub mismatch: f64,
    /// The number of obstacles.
    pub obstacles: usize,
    /// Control steps run.
    pub steps: usize,
    /// RMS tracking error, m.
    pub rms_m: f64,
    /// Largest tracking error, m.
    pub max_error_m: f64,
    /// Smallest clearance, m (`inf` without obstacles).
    pub min_clearance_m: f64,
    /// Whether a link touched an obstacle (`min_clearance_m <= 0`).
    pub contact: bool,
    /// Median solve time of the run's steps, µs.
    pub solve_median_us: f64,
    /// Largest solve time, µs.
    pub solve_max_us: f64,
    /// Mean SQP iterations per step.
    pub sqp_iterations_mean: f64,
    /// Fallback steps.
    pub fallbacks: usize,
    /// Why the run failed (empty when it ran).
    pub error: String,
}

impl RunRow {
    /// Whether the run finished.
    pub fn ok(&self) -> bool {
        self.error.is_empty()
    }
}

/// Runs one case with one scheduler.
pub fn run_case(family: &str, case: &SweepCase, scheduler: &SweepScheduler) -> RunRow {
    let scenario = scheduler.apply(&case.scenario);
    let mut row = RunRow {
        family: family.to_string(),
        sample: case.sample,
        scenario: scenario.name.clone(),
        scheduler: scheduler.label.clone(),
        mismatch: case.mismatch,
        obstacles: scenario.obstacles.len(),
        steps: 0,
        rms_m: f64::NAN,
        max_error_m: f64::NAN,
        min_clearance_m: f64::NAN,
        contact: false,
        solve_median_us: f64::NAN,
        solve_max_us: f64::NAN,
        sqp_iterations_mean: f64::NAN,
        fallbacks: 0,
        error: String::new(),
    };
    match run_scenario(&scenario, &scheduler.kind, |_, _| {}) {
        Ok(trace) => {
            let s = RunSummary::from_trace(&trace);
            row.steps = s.steps;
            row.rms_m = s.rms_tracking_error_m;
            row.max_error_m = s.max_tracking_error_m;
            row.min_clearance_m = s.min_clearance_m;
            row.contact = s.contact;
            row.solve_median_us = s.solve_time_us.median;
            row.solve_max_us = s.solve_time_us.max;
            row.sqp_iterations_mean = s.sqp_iterations_mean;
            row.fallbacks = s.fallbacks;
        }
        Err(e) => row.error = e.to_string(),
    }
    row
}

/// Every case with every scheduler, in parallel on rayon's pool; `done` is
/// called after each closed loop. Rows come back in (case, scheduler) order.
pub fn run_all(
    family: &str,
    cases: &[SweepCase],
    schedulers: &[SweepScheduler],
    done: impl Fn() + Sync,
) -> Vec<RunRow> {
    let jobs: Vec<(&SweepCase, &SweepScheduler)> = cases
        .iter()
        .flat_map(|c| schedulers.iter().map(move |s| (c, s)))
        .collect();
    jobs.par_iter()
        .map(|(c, s)| {
            let row = run_case(family, c, s);
            done();
            row
        })
        .collect()
}

/// Writes rows as CSV (a header, then one line per row).
///
/// # Errors
/// [`Error::Report`] when the file cannot be written.
pub fn write_rows(path: &Path, rows: &[RunRow]) -> Result<(), Error> {
    let mut w = csv::Writer::from_path(path).map_err(csv_error)?;
    for r in rows {
        w.serialize(r).map_err(csv_error)?;
    }
    w.flush()?;
    Ok(())
}

/// Reads rows written by [`write_rows`].
///
/// # Errors
/// [`Error::Io`] when the file cannot be read, [`Error::TooLarge`] above
/// [`crate::input::MAX_ROWS_BYTES`] (checked before reading); [`Error::Rows`]
/// naming the file (and the line of a malformed row).
pub fn read_rows(path: &Path) -> Result<Vec<RunRow>, Error> {
    let rows_error = |e: csv::Error| Error::Rows {
        file: path.display().to_string(),
        problem: e.to_string(),
    };
    let text = crate::input::read_text(path, crate::input::MAX_ROWS_BYTES, "rows")?;
    let mut r = csv::Reader::from_reader(text.as_bytes());
    r.deserialize().map(|row| row.map_err(rows_error)).collect()
}

fn csv_error(e: csv::Error) -> Error {
    Error::Report(io::Error::other(e.to_string()))
}

/// Rows of several shards as one sweep, refusing a (sample, scheduler)
/// pair that appears twice.
///
/// # Errors
/// As [`read_rows`]; [`Error::Rows`] naming the file where a pair appears
/// the second time, or when the files hold no rows.
pub fn merge_files(paths: &[PathBuf]) -> Result<Vec<RunRow>, Error> {
    let mut rows = Vec::new();
    let mut seen = BTreeSet::new();
    for p in paths {
        for r in read_rows(p)? {
            if !seen.insert((r.family.clone(), r.sample, r.scheduler.clone())) {
                return Err(Error::Rows {
                    file: p.display().to_string(),
                    problem: format!(
                        "sample {} of {} with {} is in more than one file: shards must not overlap",
                        r.sample, r.family, r.scheduler
                    ),
                });
            }
            rows.push(r);
        }
    }
    if rows.is_empty() {
        return Err(Error::Rows {
            file: paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            problem: "no rows to merge".into(),
        });
    }
    Ok(rows)
}

/// The name of shard K/N's rows in its output directory: `runs-K-of-N.csv`.
pub fn shard_rows_name(shard: Shard) -> String {
    format!("runs-{}-of-{}.csv", shard.index, shard.count)
}

/// The shard a file name of [`shard_rows_name`]'s form names.
pub fn parse_shard_rows_name(name: &str) -> Option<Shard> {
    let (k, n) = name
        .strip_prefix("runs-")?
        .strip_suffix(".csv")?
        .split_once("-of-")?;
    // Digits only: `runs-1-of-4.csv` and not `runs-+1-of-4.csv`.
    let number = |s: &str| {
        (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
            .then(|| s.parse::<usize>().ok())
            .flatten()
    };
    Shard::parse(&format!("{}/{}", number(k)?, number(n)?)).ok()
}

/// The name a file is written under until it is complete: `NAME.part`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".part");
    PathBuf::from(name)
}

/// Writes a file under its [`partial_path`] and renames it when written, so
/// that `path` either holds all of `contents` or does not exist.
///
/// # Errors
/// [`Error::Report`] when the file cannot be written or renamed.
pub fn write_complete(path: &Path, contents: &[u8]) -> Result<(), Error> {
    let part = partial_path(path);
    fs::write(&part, contents)?;
    fs::rename(&part, path)?;
    Ok(())
}

/// Writes rows as [`write_rows`] does, under the file's [`partial_path`]
/// until the last row is written: a run stopped on the way leaves no file
/// at `path` that a merge would take for complete.
///
/// # Errors
/// [`Error::Report`] when the file cannot be written or renamed.
pub fn write_rows_complete(path: &Path, rows: &[RunRow]) -> Result<(), Error> {
    let part = partial_path(path);
    write_rows(&part, rows)?;
    fs::rename(&part, path)?;
    Ok(())
}

/// What every shard of a sharded sweep records in its output directory
/// when it starts (`shards-of-N.json`): how many rows each shard owes the
/// merge, and the command that reruns shards.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardPlan {
    /// The number of shards, N.
    pub shards: usize,
    /// The samples of the whole sweep (of all shards together).
    pub samples: usize,
    /// The schedulers each sample runs with (a row per sample and
    /// scheduler).
    pub schedulers: usize,
    /// The command that reruns shards: `{index}` stands for one shard's K
    /// (one command per shard), `{indices}` for the comma-separated K of
    /// all shards to rerun (one command for all).
    pub rerun: String,
    /// The directory the command runs in.
    pub workdir: PathBuf,
}

impl ShardPlan {
    /// The plan's file name for `shards` shards: `shards-of-N.json`.
    pub fn file_name(shards: usize) -> String {
        format!("shards-of-{shards}.json")
    }

    /// The rerun command of a shard started as `args` (a program and its
    /// arguments, `--shard K/N` among them): the arguments shell-quoted,
    /// with `{index}` for K.
    pub fn rerun_of_args(args: &[String], shard: Shard) -> String {
        let value = format!("{{index}}/{}", shard.count);
        let mut words = Vec::with_capacity(args.len());
        let mut next_is_shard = false;
        for a in args {
            if next_is_shard {
                words.push(value.clone());
                next_is_shard = false;
            } else if a == "--shard" {
                words.push(a.clone());
                next_is_shard = true;
            } else if a.starts_with("--shard=") {
                words.push(format!("--shard={value}"));
            } else {
                words.push(shell_word(a));
            }
        }
        words.join(" ")
    }

    /// The rows shard `index` writes.
    pub fn rows_of(&self, index: usize) -> usize {
        Shard {
            index,
            count: self.shards,
        }
        .indices(self.samples)
        .count()
            * self.schedulers
    }

    /// The commands that rerun the shards `indices` (each run in
    /// [`ShardPlan::workdir`], which they `cd` into).
    pub fn rerun_commands(&self, indices: &[usize]) -> Vec<String> {
        let cd = format!("cd {} && ", shell_word(&self.workdir.display().to_string()));
        let list = |k: &[usize]| {
            k.iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        if self.rerun.contains("{indices}") {
            vec![format!(
                "{cd}{}",
                self.rerun.replace("{indices}", &list(indices))
            )]
        } else {
            indices
                .iter()
                .map(|i| format!("{cd}{}", self.rerun.replace("{index}", &i.to_string())))
                .collect()
        }
    }

    /// Writes the plan into `dir` for shard `index`: whole, under a name of
    /// the shard's own until written, as every shard writes it at once.
    ///
    /// # Errors
    /// [`Error::Report`] when the file cannot be written.
    pub fn write(&self, dir: &Path, index: usize) -> Result<(), Error> {
        let path = dir.join(Self::file_name(self.shards));
        // Pods of one Job can share a process id; their shard index differs.
        let tmp = dir.join(format!(
            ".{}.{index}.{}",
            Self::file_name(self.shards),
            std::process::id()
        ));
        let text = serde_json::to_string_pretty(self).map_err(io::Error::other)?;
        fs::write(&tmp, text)?;
        fs::rename(&tmp, &path)?;
        Ok(())
    }

    /// The plan of `shards` shards in `dir`, if one is there.
    ///
    /// # Errors
    /// [`Error::Rows`] naming the file when it is there but unreadable.
    pub fn read(dir: &Path, shards: usize) -> Result<Option<ShardPlan>, Error> {
        let path = dir.join(Self::file_name(shards));
        let text = match fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => {
                return Err(Error::Rows {
                    file: path.display().to_string(),
                    problem: e.to_string(),
                });
            }
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| Error::Rows {
                file: path.display().to_string(),
                problem: format!("not a shard plan: {e}"),
            })
    }
}

/// A word as a POSIX shell reads it back: as it is when it holds only
/// characters without a meaning to the shell, else in single quotes.
fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-./:=,@%+".contains(&b));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// One sharded sweep among a merge's inputs: the shards of one count N.
#[derive(Clone, Debug, PartialEq)]
pub struct ShardSet {
    /// The number of shards, N.
    pub shards: usize,
    /// The directories its files are in.
    pub dirs: Vec<PathBuf>,
    /// The shards whose rows are among the inputs.
    pub present: Vec<usize>,
    /// The shards without rows whose run started (their `.part` file is
    /// there): stopped before they finished, or still running.
    pub started: Vec<usize>,
    /// The shards without rows and without a trace of a run.
    pub missing: Vec<usize>,
    /// The plan the shards recorded, if one is in their directories.
    pub plan: Option<ShardPlan>,
}

impl ShardSet {
    /// Whether every shard's rows are there.
    pub fn complete(&self) -> bool {
        self.started.is_empty() && self.missing.is_empty()
    }

    /// The shards to run again: started and missing ones, in order.
    pub fn to_rerun(&self) -> Vec<usize> {
        let mut k: Vec<usize> = self.started.iter().chain(&self.missing).copied().collect();
        k.sort_unstable();
        k
    }
}

/// A merge's inputs sorted out: the rows files, and the sharded sweeps
/// they belong to.
#[derive(Clone, Debug, PartialEq)]
pub struct MergeInputs {
    /// The rows files to merge, in order.
    pub files: Vec<PathBuf>,
    /// The sharded sweeps among them, by shard count.
    pub sets: Vec<ShardSet>,
}

/// Sorts out a merge's inputs: a directory stands for the shard files in it
/// (`runs-K-of-N.csv`, and the traces of shards that are not complete); a
/// file stands for itself. Files named as shards are grouped by their count
/// N, and each group's missing shards found.
///
/// # Errors
/// [`Error::Rows`] naming a directory that cannot be read, an input that
/// does not exist, or a directory without a trace of a shard.
pub fn merge_inputs(inputs: &[PathBuf]) -> Result<MergeInputs, Error> {
    let mut files = Vec::new();
    // N -> (directories, present K)
    let mut sets: std::collections::BTreeMap<usize, (BTreeSet<PathBuf>, BTreeSet<usize>)> =
        Default::default();
    let no_such = |p: &Path, problem: String| Error::Rows {
        file: p.display().to_string(),
        problem,
    };
    for input in inputs {
        if input.is_dir() {
            let mut found = Vec::new();
            let mut traces = false;
            let entries = fs::read_dir(input).map_err(|e| no_such(input, e.to_string()))?;
            for entry in entries {
                let entry = entry.map_err(|e| no_such(input, e.to_string()))?;
                let name = entry.file_name().to_string_lossy().into_owned();
                if let Some(s) = parse_shard_rows_name(&name) {
                    found.push((s.count, s.index, entry.path()));
                } else if let Some(s) = name.strip_suffix(".part").and_then(parse_shard_rows_name) {
                    sets.entry(s.count).or_default().0.insert(input.clone());
                    traces = true;
                } else if let Some(n) = name
                    .strip_prefix("shards-of-")
                    .and_then(|n| n.strip_suffix(".json"))
                    .and_then(|n| n.parse::<usize>().ok())
                    .filter(|&n| n > 0)
                {
                    sets.entry(n).or_default().0.insert(input.clone());
                    traces = true;
                }
            }
            if found.is_empty() && !traces {
                return Err(no_such(
                    input,
                    "no shard's rows (runs-K-of-N.csv) or trace of a shard in this directory"
                        .into(),
                ));
            }
            found.sort();
            for (count, index, path) in found {
                let set = sets.entry(count).or_default();
                set.0.insert(input.clone());
                set.1.insert(index);
                files.push(path);
            }
        } else if input.is_file() {
            let shard = input
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(parse_shard_rows_name);
            if let Some(s) = shard {
                let dir = input
                    .parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .unwrap_or(Path::new("."))
                    .to_path_buf();
                let set = sets.entry(s.count).or_default();
                set.0.insert(dir);
                set.1.insert(s.index);
            }
            files.push(input.clone());
        } else {
            return Err(no_such(input, "no such file or directory".into()));
        }
    }
    let sets = sets
        .into_iter()
        .map(|(shards, (dirs, present))| {
            let (mut started, mut missing) = (Vec::new(), Vec::new());
            for k in (0..shards).filter(|k| !present.contains(k)) {
                let name = shard_rows_name(Shard {
                    index: k,
                    count: shards,
                });
                if dirs.iter().any(|d| partial_path(&d.join(&name)).exists()) {
                    started.push(k);
                } else {
                    missing.push(k);
                }
            }
            let mut plan = None;
            for d in &dirs {
                if let Some(p) = ShardPlan::read(d, shards)? {
                    plan = Some(p);
                    break;
                }
            }
            Ok(ShardSet {
                shards,
                dirs: dirs.into_iter().collect(),
                present: present.into_iter().collect(),
                started,
                missing,
                plan,
            })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    Ok(MergeInputs { files, sets })
}

/// The shards of `set` with fewer rows among `rows` (the rows of the set's
/// files) than its plan says they owe: `(K, rows there, rows owed)`. Rows
/// are assigned to shards by their sample (`sample % N`); without a plan
/// nothing is known to be short.
pub fn short_shards(set: &ShardSet, rows: &[RunRow]) -> Vec<(usize, usize, usize)> {
    let Some(plan) = &set.plan else {
        return Vec::new();
    };
    let mut have = vec![0usize; set.shards];
    for r in rows {
        have[r.sample % set.shards] += 1;
    }
    set.present
        .iter()
        .filter_map(|&k| {
            let owed = plan.rows_of(k);
            (have[k] < owed).then_some((k, have[k], owed))
        })
        .collect()
}

/// Mean and percentiles (nearest rank) of the finite values of a column.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// The number of finite values.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// The smallest.
    pub min: f64,
    /// 10th percentile.
    pub p10: f64,
    /// Median (50th percentile, nearest rank).
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// The largest.
    pub max: f64,
}

impl Stats {
    /// The statistics of `values` (non-finite values left out; NaN
    /// statistics when none is finite).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Stats {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let rank = |pct| nmpc_core::stats::nearest_rank(&v, pct).unwrap_or(f64::NAN);
        Stats {
            n,
            mean: if n == 0 {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / n as f64
            },
            min: v.first().copied().unwrap_or(f64::NAN),
            p10: rank(10),
            p50: rank(50),
            p90: rank(90),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// Contact rate and RMS of the runs whose mismatch lies in `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MismatchBin {
    /// The bin's lower edge.
    pub lo: f64,
    /// Its upper edge (inclusive for the last bin).
    pub hi: f64,
    /// Finished runs in the bin.
    pub runs: usize,
    /// Share of them with contact.
    pub contact_rate: f64,
    /// Their mean RMS tracking error, m.
    pub rms_mean_m: f64,
}

/// One scheduler's statistics over a sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SchedulerAggregate {
    /// The scheduler's label.
    pub scheduler: String,
    /// Runs (finished or not).
    pub runs: usize,
    /// Runs that failed.
    pub failed: usize,
    /// Finished runs with contact.
    pub contacts: usize,
    /// `contacts` over finished runs.
    pub contact_rate: f64,
    /// RMS tracking error, m.
    pub rms_m: Stats,
    /// Largest tracking error per run, m.
    pub max_error_m: Stats,
    /// Smallest clearance per run, m.
    pub min_clearance_m: Stats,
    /// Median solve time per run, µs.
    pub solve_median_us: Stats,
    /// Largest solve time of all runs, µs.
    pub solve_max_us: f64,
    /// Contact rate and RMS by mismatch level.
    pub by_mismatch: Vec<MismatchBin>,
}

/// The statistics of a sweep, per scheduler (in label order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// The family (or families, comma separated).
    pub family: String,
    /// Distinct samples.
    pub samples: usize,
    /// Rows.
    pub runs: usize,
    /// Per scheduler.
    pub schedulers: Vec<SchedulerAggregate>,
}

/// Mismatch bins: five of equal width over the rows' range, one if all
/// rows have the same mismatch.
const MISMATCH_BINS: usize = 5;

impl Aggregate {
    /// The aggregate of `rows`, in any order (they are sorted by family,
    /// sample and scheduler first, so shards merged in any order give the
    /// same figures).
    pub fn from_rows(rows: &[RunRow]) -> Aggregate {
        let mut rows: Vec<&RunRow> = rows.iter().collect();
        rows.sort_by(|a, b| {
            (&a.family, a.sample, &a.scheduler).cmp(&(&b.family, b.sample, &b.scheduler))
        });
        let families: BTreeSet<&str> = rows.iter().map(|r| r.family.as_str()).collect();
        let samples: BTreeSet<(&str, usize)> =
            rows.iter().map(|r| (r.family.as_str(), r.sample)).collect();
        let labels: BTreeSet<&str> = rows.iter().map(|r| r.scheduler.as_str()).collect();
        let (mlo, mhi) = rows
            .iter()
            .map(|r| r.mismatch)
            .filter(|m| m.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), m| {
                (a.min(m), b.max(m))
            });
        let bins = if mhi - mlo > 1e-12 { MISMATCH_BINS } else { 1 };
        let schedulers = labels
            .into_iter()
            .map(|label| {
                let all: Vec<&RunRow> = rows
                    .iter()
                    .copied()
                    .filter(|r| r.scheduler == label)
                    .collect();
                let ok: Vec<&RunRow> = all.iter().copied().filter(|r| r.ok()).collect();
                let contacts = ok.iter().filter(|r| r.contact).count();
                let by_mismatch = (0..bins)
                    .filter_map(|b| {
                        let (lo, hi) = if bins == 1 {
                            (mlo, mhi)
                        } else {
                            let w = (mhi - mlo) / bins as f64;
                            (mlo + w * b as f64, mlo + w * (b + 1) as f64)
                        };
                        let inside: Vec<&RunRow> = ok
                            .iter()
                            .copied()
                            .filter(|r| {
                                let i = if bins == 1 {
                                    0
                                } else {
                                    (((r.mismatch - mlo) / (mhi - mlo) * bins as f64) as usize)
                                        .min(bins - 1)
                                };
                                i == b
                            })
                            .collect();
                        (!inside.is_empty()).then(|| MismatchBin {
                            lo,
                            hi,
                            runs: inside.len(),
                            contact_rate: inside.iter().filter(|r| r.contact).count() as f64
                                / inside.len() as f64,
                            rms_mean_m: Stats::of(inside.iter().map(|r| r.rms_m)).mean,
                        })
                    })
                    .collect();
                SchedulerAggregate {
                    scheduler: label.to_string(),
                    runs: all.len(),
                    failed: all.len() - ok.len(),
                    contacts,
                    contact_rate: if ok.is_empty() {
                        f64::NAN
                    } else {
                        contacts as f64 / ok.len() as f64
                    },
                    rms_m: Stats::of(ok.iter().map(|r| r.rms_m)),
                    max_error_m: Stats::of(ok.iter().map(|r| r.max_error_m)),
                    min_clearance_m: Stats::of(ok.iter().map(|r| r.min_clearance_m)),
                    solve_median_us: Stats::of(ok.iter().map(|r| r.solve_median_us)),
                    solve_max_us: ok.iter().map(|r| r.solve_max_us).fold(f64::NAN, f64::max),
                    by_mismatch,
                }
            })
            .collect();
        Aggregate {
            family: families.into_iter().collect::<Vec<_>>().join(","),
            samples: samples.len(),
            runs: rows.len(),
            schedulers,
        }
    }

    /// A text table: one line per scheduler.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:<22} {:>5} {:>8} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>8}\n",
            "scheduler",
            "runs",
            "contact",
            "RMS mean",
            "RMS p50",
            "RMS p90",
            "max err p90",
            "clear p10",
            "solve med",
            "failed"
        );
        out.push_str(&format!(
            "{:<22} {:>5} {:>8} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>8}\n",
            "", "", "[%]", "[mm]", "[mm]", "[mm]", "[mm]", "[mm]", "[µs]", ""
        ));
        for s in &self.schedulers {
            out.push_str(&format!(
                "{:<22} {:>5} {:>8.1} {:>9.2} {:>9.2} {:>9.2} {:>10.2} {:>10.1} {:>9.0} {:>8}\n",
                s.scheduler,
                s.runs,
                100.0 * s.contact_rate,
                1e3 * s.rms_m.mean,
                1e3 * s.rms_m.p50,
                1e3 * s.rms_m.p90,
                1e3 * s.max_error_m.p90,
                1e3 * s.min_clearance_m.p10,
                s.solve_median_us.p50,
                s.failed
            ));
        }
        out
    }
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::Report(io::Error::other(e.to_string()))
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1e-9);
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn labels_of(rows: &[RunRow]) -> Vec<String> {
    rows.iter()
        .map(|r| r.scheduler.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

/// Empirical distribution function of the RMS per scheduler.
fn plot_rms_distribution(path: &Path, rows: &[RunRow]) -> Result<(), Error> {
    let labels = labels_of(rows);
    let ok: Vec<&RunRow> = rows.iter().filter(|r| r.ok()).collect();
    let hi = ok.iter().map(|r| r.rms_m * 1e3).fold(0.0, f64::max);
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "RMS tracking error: share of runs at or below",
            ("sans-serif", 24),
        )
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..padded(0.0, hi).1, 0.0..1.02)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc("RMS tracking error [mm]")
        .y_desc("share of runs")
        .draw()
        .map_err(plot_error)?;
    for (i, label) in labels.iter().enumerate() {
        let mut v: Vec<f64> = ok
            .iter()
            .filter(|r| &r.scheduler == label)
            .map(|r| r.rms_m * 1e3)
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        let n = v.len() as f64;
        let mut pts = vec![(0.0, 0.0)];
        for (k, x) in v.iter().enumerate() {
            pts.push((*x, k as f64 / n));
            pts.push((*x, (k + 1) as f64 / n));
        }
        let color = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(plot_error)?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

/// RMS against the minimum clearance, one point per run.
fn plot_tradeoff(path: &Path, rows: &[RunRow]) -> Result<(), Error> {
    let labels = labels_of(rows);
    let ok: Vec<&RunRow> = rows
        .iter()
        .filter(|r| r.ok() && r.min_clearance_m.is_finite())
        .collect();
    let (c0, c1) = ok
        .iter()
        .map(|r| r.min_clearance_m * 1e3)
        .fold((0.0_f64, 0.0_f64), |(a, b), c| (a.min(c), b.max(c)));
    let hi = ok.iter().map(|r| r.rms_m * 1e3).fold(0.0, f64::max);
    let (c0, c1) = padded(c0, c1);
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Tracking against clearance (left of the red line: contact)",
            ("sans-serif", 24),
        )
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(c0..c1, 0.0..padded(0.0, hi).1)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc("minimum clearance [mm]")
        .y_desc("RMS tracking error [mm]")
        .draw()
        .map_err(plot_error)?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, 0.0), (0.0, padded(0.0, hi).1)],
            RED.stroke_width(1),
        ))
        .map_err(plot_error)?;
    for (i, label) in labels.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(
                ok.iter().filter(|r| &r.scheduler == label).map(|r| {
                    Circle::new((r.min_clearance_m * 1e3, r.rms_m * 1e3), 4, color.filled())
                }),
            )
            .map_err(plot_error)?
            .label(label.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

/// A per-bin quantity against the mismatch level, one line per scheduler.
fn plot_by_mismatch(
    path: &Path,
    aggregate: &Aggregate,
    caption: &str,
    y_desc: &str,
    value: impl Fn(&MismatchBin) -> f64,
) -> Result<(), Error> {
    let points: Vec<(String, Vec<(f64, f64)>)> = aggregate
        .schedulers
        .iter()
        .map(|s| {
            (
                s.scheduler.clone(),
                s.by_mismatch
                    .iter()
                    .map(|b| (100.0 * 0.5 * (b.lo + b.hi), value(b)))
                    .filter(|p| p.1.is_finite())
                    .collect(),
            )
        })
        .collect();
    let all = points.iter().flat_map(|(_, p)| p.iter());
    let (x0, x1, y1) = all.fold(
        (f64::INFINITY, f64::NEG_INFINITY, 0.0_f64),
        |(a, b, c), p| (a.min(p.0), b.max(p.0), c.max(p.1)),
    );
    let (x0, x1) = padded(x0, x1);
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, 0.0..padded(0.0, y1.max(1e-9)).1)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc("model mismatch, bin centre [%]")
        .y_desc(y_desc)
        .draw()
        .map_err(plot_error)?;
    for (i, (label, pts)) in points.into_iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(plot_error)?
            .label(label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(3)));
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))
            .map_err(plot_error)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Writes `index.html` with the aggregate's table and the sweep's plots
/// (SVG files beside it) into `dir`; returns the page's path.
///
/// # Errors
/// [`Error::Report`] when a file cannot be written.
pub fn write_page(dir: &Path, rows: &[RunRow], aggregate: &Aggregate) -> Result<PathBuf, Error> {
    fs::create_dir_all(dir)?;
    plot_rms_distribution(&dir.join("rms-distribution.svg"), rows)?;
    plot_tradeoff(&dir.join("rms-vs-clearance.svg"), rows)?;
    plot_by_mismatch(
        &dir.join("contact-vs-mismatch.svg"),
        aggregate,
        "Contact rate against model mismatch",
        "contact rate",
        |b| b.contact_rate,
    )?;
    plot_by_mismatch(
        &dir.join("rms-vs-mismatch.svg"),
        aggregate,
        "Mean RMS tracking error against model mismatch",
        "mean RMS tracking error [mm]",
        |b| 1e3 * b.rms_mean_m,
    )?;
    let mut html = String::new();
    html.push_str(&format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>Sweep: {f}</title>\n\
         <style>body{{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em}}\
         td,th{{padding:2px 10px;text-align:right}}th{{border-bottom:1px solid #999}}\
         img{{max-width:49%}}</style></head><body>\n<h1>Sweep: {f}</h1>\n\
         <p>{s} samples, {r} closed loops. Per-run rows: <a href=\"runs.csv\">runs.csv</a>; \
         the aggregate: <a href=\"aggregate.json\">aggregate.json</a>.</p>\n<table>\n\
         <tr><th>scheduler</th><th>runs</th><th>failed</th><th>contact rate</th>\
         <th>RMS mean [mm]</th><th>RMS p50</th><th>RMS p90</th><th>max err p90 [mm]</th>\
         <th>min clearance p10 [mm]</th><th>min clearance min [mm]</th><th>solve median [µs]</th></tr>\n",
        f = html_escape(&aggregate.family),
        s = aggregate.samples,
        r = aggregate.runs
    ));
    for s in &aggregate.schedulers {
        html.push_str(&format!(
            "<tr><td style=\"text-align:left\">{}</td><td>{}</td><td>{}</td><td>{:.1} %</td>\
             <td>{:.2}</td><td>{:.2}</td><td>{:.2}</td><td>{:.2}</td><td>{:.1}</td><td>{:.1}</td><td>{:.0}</td></tr>\n",
            html_escape(&s.scheduler),
            s.runs,
            s.failed,
            100.0 * s.contact_rate,
            1e3 * s.rms_m.mean,
            1e3 * s.rms_m.p50,
            1e3 * s.rms_m.p90,
            1e3 * s.max_error_m.p90,
            1e3 * s.min_clearance_m.p10,
            1e3 * s.min_clearance_m.min,
            s.solve_median_us.p50
        ));
    }
    html.push_str(
        "</table>\n<p>\n<img src=\"rms-distribution.svg\" alt=\"RMS distribution per scheduler\">\n\
         <img src=\"rms-vs-clearance.svg\" alt=\"RMS against minimum clearance\">\n\
         <img src=\"contact-vs-mismatch.svg\" alt=\"contact rate against mismatch\">\n\
         <img src=\"rms-vs-mismatch.svg\" alt=\"RMS against mismatch\">\n</p>\n</body></html>\n",
    );
    let page = dir.join("index.html");
    fs::write(&page, html)?;
    Ok(page)
}
