//! `index.html`: the summary table, the schedulers compared per scenario,
//! and per run its 3-D view, its stroboscopic still and its plots.
//!
//! The page is rendered by minijinja from `assets/index.html` (with HTML
//! auto-escaping of every value) and is self-contained: inline CSS, the
//! inline script of the 3-D view (`assets/view3d.js`, a 2-D canvas with its
//! own projection) and each run's scene as inline JSON; nothing is loaded
//! from the network.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use minijinja::Environment;
use serde::Serialize;

use super::compare::ScenarioComparison;
use super::naming::href;
use super::scene::Scene;
use super::table::{COLUMNS, fmt_num, row_cells};
use crate::trace::RunSummary;

const TEMPLATE: &str = include_str!("assets/index.html");
const SCRIPT: &str = include_str!("assets/view3d.js");

const CSS: &str = "\
body { font-family: system-ui, -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif;
       margin: 2em auto; max-width: 1400px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.3em; margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
h3 { font-size: 1.1em; margin-top: 1.5em; }
p.note { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 1em 0; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #ccc; padding: 0.35em 0.7em; }
th { background: #f2f2f2; text-align: center; }
td.num { text-align: right; }
td.delta { background: #f6f9ff; }
td.contact-yes { background: #fbdada; color: #900; font-weight: bold; text-align: center; }
td.contact-no { text-align: center; }
tr:nth-child(even) td { background-color: #fafafa; }
figure { margin: 1em 0; }
figure img { width: 100%; max-width: 1400px; border: 1px solid #e4e4e4; background: #fff; }
figure.wide { grid-column: 1 / -1; }
figure.compare img { max-width: 880px; }
.pair { display: grid; grid-template-columns: repeat(auto-fit, minmax(560px, 1fr)); gap: 1em; }
.view3d canvas { border: 1px solid #d0d0d0; max-width: 100%; cursor: grab; background: #fff; }
.view3d-controls { display: flex; gap: 0.6em; align-items: center; margin: 0.4em 0; }
.view3d-controls input[type=range] { flex: 1; max-width: 640px; }
.view3d-time { font-variant-numeric: tabular-nums; color: #333; }
";

/// One run as the page shows it.
#[derive(Debug, Clone)]
pub struct PageRun {
    /// The run's statistics.
    pub summary: RunSummary,
    /// Its 3-D view.
    pub scene: Scene,
    /// The CSV trace.
    pub csv: PathBuf,
    /// The stroboscopic still.
    pub strobe: PathBuf,
    /// The plots, in the order of [`super::write_plots`].
    pub plots: Vec<PathBuf>,
}

/// One scenario's comparison as the page shows it.
#[derive(Debug, Clone)]
pub struct PageComparison {
    /// The statistics side by side.
    pub comparison: ScenarioComparison,
    /// The comparison plot.
    pub plot: PathBuf,
}

#[derive(Serialize)]
struct PlotView {
    src: String,
    alt: String,
    wide: bool,
}

#[derive(Serialize)]
struct RunView<'a> {
    anchor: String,
    title: String,
    cells: Vec<String>,
    csv_href: String,
    csv_name: String,
    strobe_href: String,
    plots: Vec<PlotView>,
    steps: usize,
    rms: String,
    max: String,
    min_clearance: String,
    median: String,
    p95: String,
    solve_max: String,
    scene_id: String,
    scene: &'a Scene,
}

#[derive(Serialize)]
struct MetricView {
    name: &'static str,
    values: Vec<String>,
    differences: Vec<String>,
}

#[derive(Serialize)]
struct ComparisonView {
    anchor: String,
    scenario: String,
    schedulers: Vec<String>,
    baseline: String,
    others: Vec<String>,
    metrics: Vec<MetricView>,
    plot_href: String,
}

#[derive(Serialize)]
struct Page<'a> {
    css: &'static str,
    script: &'static str,
    columns: &'static [&'static str],
    has_summary_json: bool,
    runs: Vec<RunView<'a>>,
    comparisons: Vec<ComparisonView>,
}

fn file_name(path: &Path, fallback: &str) -> String {
    path.file_name().map_or_else(
        || fallback.to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// A difference with its sign (`+1.25`, `-0.40`, `0.00`).
fn signed(x: f64, decimals: usize) -> String {
    let s = fmt_num(x, decimals);
    if x > 0.0 && s.bytes().any(|b| (b'1'..=b'9').contains(&b)) {
        format!("+{s}")
    } else {
        s
    }
}

/// Renders the page for the runs and comparisons whose files are in `dir`
/// (links are made relative to it; `summary.json` is linked when it exists).
///
/// # Errors
/// When the template fails to render (a bug, reported as an I/O error of
/// kind `Other`).
pub fn render_index_html(
    dir: &Path,
    runs: &[PageRun],
    comparisons: &[PageComparison],
) -> io::Result<String> {
    let run_views = runs
        .iter()
        .enumerate()
        .map(|(i, run)| {
            let s = &run.summary;
            RunView {
                anchor: format!("run-{i}"),
                title: format!("{} ({})", s.scenario, s.scheduler),
                cells: row_cells(s).to_vec(),
                csv_href: href(dir, &run.csv),
                csv_name: file_name(&run.csv, "CSV"),
                strobe_href: href(dir, &run.strobe),
                plots: run
                    .plots
                    .iter()
                    .map(|p| {
                        let stem = p.file_stem().map_or_else(
                            || "plot".to_string(),
                            |n| n.to_string_lossy().into_owned(),
                        );
                        PlotView {
                            src: href(dir, p),
                            // The three-panel path figure gets the full width.
                            wide: stem.ends_with("-path"),
                            alt: stem,
                        }
                    })
                    .collect(),
                steps: s.steps,
                rms: fmt_num(s.rms_tracking_error_m * 1e3, 2),
                max: fmt_num(s.max_tracking_error_m * 1e3, 2),
                min_clearance: fmt_num(s.min_clearance_m * 1e3, 1),
                median: fmt_num(s.solve_time_us.median, 0),
                p95: fmt_num(s.solve_time_us.p95, 0),
                solve_max: fmt_num(s.solve_time_us.max, 0),
                scene_id: format!("scene-{i}"),
                scene: &run.scene,
            }
        })
        .collect();
    let comparison_views = comparisons
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let cmp = &c.comparison;
            ComparisonView {
                anchor: format!("compare-{i}"),
                scenario: cmp.scenario.clone(),
                schedulers: cmp.schedulers.clone(),
                baseline: cmp.schedulers.first().cloned().unwrap_or_default(),
                others: cmp.schedulers.iter().skip(1).cloned().collect(),
                metrics: cmp
                    .metrics
                    .iter()
                    .map(|m| MetricView {
                        name: m.name,
                        values: m.values.iter().map(|&v| fmt_num(v, m.decimals)).collect(),
                        differences: m
                            .differences
                            .iter()
                            .map(|&d| signed(d, m.decimals))
                            .collect(),
                    })
                    .collect(),
                plot_href: href(dir, &c.plot),
            }
        })
        .collect();
    let page = Page {
        css: CSS,
        script: SCRIPT,
        columns: &COLUMNS,
        has_summary_json: dir.join("summary.json").is_file(),
        runs: run_views,
        comparisons: comparison_views,
    };
    let mut env = Environment::new();
    env.add_template("index.html", TEMPLATE)
        .map_err(io::Error::other)?;
    env.get_template("index.html")
        .and_then(|t| t.render(minijinja::value::Serde(&page)))
        .map_err(io::Error::other)
}

/// Writes `dir/index.html` (creating `dir` if needed) with
/// [`render_index_html`] and returns its path.
pub fn write_index_html(
    dir: &Path,
    runs: &[PageRun],
    comparisons: &[PageComparison],
) -> io::Result<PathBuf> {
    fs::create_dir_all(dir)?;
    let html = render_index_html(dir, runs, comparisons)?;
    let path = dir.join("index.html");
    fs::write(&path, html)?;
    Ok(path)
}
