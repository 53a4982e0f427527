//! Run reports for the arm example: trace CSV files, `summary.json`, SVG
//! plots, stroboscopic stills, per-scenario comparisons, a self-contained
//! `index.html` with a 3-D view of every run, and a terminal table.
//!
//! Built with the `report` feature (on by default). The run's data types
//! live in [`crate::trace`] and are re-exported here.
//!
//! Units follow the project's convention: SI inside the data
//! ([`TraceRow`], [`RunTrace`], [`RunSummary`]: rad, rad/s, V, m, s, µs for
//! solve times); degrees and millimetres appear only at the edges (plots,
//! tables), and are always labelled.
//!
//! The usual entry point is [`write_report`], which writes everything for a
//! set of runs into one directory:
//!
//! ```text
//! out/
//!   summary.json                       write_summary_json
//!   index.html                         write_index_html
//!   <slug>.csv                         write_trace_csv
//!   <slug>-joints.svg ...              write_plots
//!   <slug>-strobe.svg                  write_strobe
//!   <scenario>-compare.svg             write_comparison_plot
//! ```
//!
//! where `<slug>` is made of the scenario's and the scheduler's names
//! (lower case, every run of characters other than ASCII letters and digits
//! replaced by one `-`), e.g. `obstacle-on-path-fuzzy`.

mod compare;
mod csv;
mod html;
mod json;
mod naming;
mod plots;
mod scene;
mod strobe;
mod svg;
mod table;

#[cfg(test)]
mod tests;

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

pub use self::compare::{Metric, ScenarioComparison, scenario_groups, write_comparison_plot};
pub use self::csv::{TRACE_CSV_HEADER, write_trace_csv};
pub use self::html::{PageComparison, PageRun, render_index_html, write_index_html};
pub use self::json::write_summary_json;
pub use self::plots::write_plots;
pub use self::scene::{Scene, SceneLeast, SceneObstacle};
pub use self::strobe::write_strobe;
pub use self::table::{COLUMNS, NUM_COLUMNS, fmt_num, format_table, row_cells};
pub use crate::trace::{ObstacleTrace, RunSummary, RunTrace, SolveTimeSummary, TraceRow};

use self::naming::slug;

/// The files written by [`write_report`] for one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFiles {
    /// The run's summary.
    pub summary: RunSummary,
    /// The CSV trace.
    pub csv: PathBuf,
    /// The SVG plots, in the order of [`write_plots`].
    pub plots: Vec<PathBuf>,
    /// The stroboscopic still ([`write_strobe`]).
    pub strobe: PathBuf,
}

/// The comparison of one scenario's runs written by [`write_report`].
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonFiles {
    /// The statistics side by side.
    pub comparison: ScenarioComparison,
    /// The comparison plot ([`write_comparison_plot`]).
    pub plot: PathBuf,
}

/// Everything written by [`write_report`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    /// The report's `index.html`.
    pub index_html: PathBuf,
    /// The report's `summary.json`.
    pub summary_json: PathBuf,
    /// Per run (in the order given): summary, CSV, plots and still.
    pub runs: Vec<RunFiles>,
    /// One per scenario that ran with two or more schedulers.
    pub comparisons: Vec<ComparisonFiles>,
}

impl ReportFiles {
    /// The runs' summaries, in order (e.g. for [`format_table`]).
    pub fn summaries(&self) -> Vec<RunSummary> {
        self.runs.iter().map(|r| r.summary.clone()).collect()
    }
}

/// A name from `base` that is not in `used` (`base`, `base-2`, `base-3`,
/// ...), recorded in `used`.
fn unique_name(used: &mut Vec<String>, base: String) -> String {
    let mut name = base.clone();
    let mut k = 2;
    while used.contains(&name) {
        name = format!("{base}-{k}");
        k += 1;
    }
    used.push(name.clone());
    name
}

/// Writes the whole report for several runs into `dir` (created if needed):
/// per run `<slug>.csv` ([`write_trace_csv`]), its plots ([`write_plots`])
/// and its still ([`write_strobe`]); per scenario that ran with two or more
/// schedulers (runs grouped by scenario name) `<scenario>-compare.svg`
/// ([`write_comparison_plot`]); then `summary.json`
/// ([`write_summary_json`]) and `index.html` ([`write_index_html`]). Runs
/// with the same scenario and scheduler get the suffixes `-2`, `-3`, ... so
/// no file is overwritten.
pub fn write_report(dir: &Path, traces: &[RunTrace]) -> io::Result<ReportFiles> {
    fs::create_dir_all(dir)?;
    let mut used: Vec<String> = Vec::with_capacity(traces.len());
    let mut runs = Vec::with_capacity(traces.len());
    for trace in traces {
        let name = unique_name(&mut used, slug(&trace.scenario, &trace.scheduler));
        let csv = dir.join(format!("{name}.csv"));
        write_trace_csv(&csv, trace)?;
        let plots = plots::write_plots_as(dir, &name, trace)?;
        let strobe = dir.join(format!("{name}-strobe.svg"));
        write_strobe(&strobe, trace)?;
        runs.push(RunFiles {
            summary: RunSummary::from_trace(trace),
            csv,
            plots,
            strobe,
        });
    }
    let mut comparisons = Vec::new();
    for (scenario, members) in scenario_groups(traces.iter().map(|t| t.scenario.as_str())) {
        if members.len() < 2 {
            continue;
        }
        let name = unique_name(&mut used, format!("{}-compare", slug(&scenario, "")));
        let plot = dir.join(format!("{name}.svg"));
        let group: Vec<&RunTrace> = members.iter().map(|&i| &traces[i]).collect();
        write_comparison_plot(&plot, &group)?;
        let summaries: Vec<&RunSummary> = members.iter().map(|&i| &runs[i].summary).collect();
        comparisons.push(ComparisonFiles {
            comparison: ScenarioComparison::new(&summaries),
            plot,
        });
    }
    let summaries: Vec<RunSummary> = runs.iter().map(|r| r.summary.clone()).collect();
    let summary_json = dir.join("summary.json");
    write_summary_json(&summary_json, &summaries)?;
    let page_runs: Vec<PageRun> = runs
        .iter()
        .zip(traces)
        .map(|(r, trace)| PageRun {
            summary: r.summary.clone(),
            scene: Scene::from_trace(trace),
            csv: r.csv.clone(),
            strobe: r.strobe.clone(),
            plots: r.plots.clone(),
        })
        .collect();
    let page_comparisons: Vec<PageComparison> = comparisons
        .iter()
        .map(|c| PageComparison {
            comparison: c.comparison.clone(),
            plot: c.plot.clone(),
        })
        .collect();
    let index_html = write_index_html(dir, &page_runs, &page_comparisons)?;
    Ok(ReportFiles {
        index_html,
        summary_json,
        runs,
        comparisons,
    })
}
