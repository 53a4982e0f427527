//! Run reports for the arm example: trace CSV files, `summary.json`, SVG
//! plots, a self-contained `index.html` and a fixed-width terminal table.
//!
//! The module depends only on `std`, `plotters` (SVG backend, no font files
//! needed: text is written as SVG `<text>` elements), `serde` and
//! `serde_json`.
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
//! ```
//!
//! where `<slug>` is made of the scenario's and the scheduler's names
//! (lower case, every run of characters other than ASCII letters and digits
//! replaced by one `-`), e.g. `obstacle-on-path-fuzzy`.

use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::{Deserialize, Serialize};

/// One control step of a closed-loop run, as recorded by the simulation.
///
/// All values are SI: angles in rad, angular velocities in rad/s, voltages in
/// V, positions and distances in m, times in s (solve time in µs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    /// Time of the sample, s.
    pub t: f64,
    /// Joint angles q1..q4 at the sample, rad.
    pub q: [f64; 4],
    /// Joint velocities q'1..q'4 at the sample, rad/s.
    pub qd: [f64; 4],
    /// Input voltages V1..V4 applied (zero-order hold) from this sample to
    /// the next, V.
    pub v: [f64; 4],
    /// End-effector position at the sample, m.
    pub ee: [f64; 3],
    /// Reference point of the path at the sample's time, m.
    pub reference: [f64; 3],
    /// Euclidean distance between end-effector and reference point, m.
    pub tracking_error: f64,
    /// Minimum distance between the links and the obstacles' surfaces, m
    /// (negative: penetration; `+inf` when there are no obstacles).
    pub clearance: f64,
    /// Tracking weight Q used at this step.
    pub weight_q: f64,
    /// Obstacle weight R used at this step.
    pub weight_r: f64,
    /// Optimal value of the NMPC objective at this step.
    pub objective: f64,
    /// Number of SQP iterations of this step's solve.
    pub sqp_iterations: usize,
    /// Wall-clock time of this step's solve, µs.
    pub solve_us: f64,
    /// Solver status of this step (free text, e.g. `"converged"`).
    pub status: String,
}

/// A spherical obstacle as drawn in the plots.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObstacleTrace {
    /// Centre at t = 0, m.
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
    /// Constant velocity of the centre, m/s (zero for a fixed obstacle).
    pub velocity: [f64; 3],
}

impl ObstacleTrace {
    /// Whether the obstacle moves (any velocity component is non-zero).
    pub fn is_moving(&self) -> bool {
        self.velocity.iter().any(|&v| v != 0.0)
    }

    /// Centre at time `t` (s), m: `center + velocity * t`.
    pub fn center_at(&self, t: f64) -> [f64; 3] {
        [
            self.center[0] + self.velocity[0] * t,
            self.center[1] + self.velocity[1] * t,
            self.center[2] + self.velocity[2] * t,
        ]
    }
}

/// Everything recorded about one closed-loop run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTrace {
    /// Scenario name (e.g. `"obstacle-on-path"`).
    pub scenario: String,
    /// Weight scheduler name (e.g. `"fixed"` or `"fuzzy"`).
    pub scheduler: String,
    /// Controller sampling time T, s.
    pub sample_time: f64,
    /// The reference path, densely sampled, for drawing (m).
    pub path: Vec<[f64; 3]>,
    /// The obstacles of the scenario.
    pub obstacles: Vec<ObstacleTrace>,
    /// One row per control step, in time order.
    pub rows: Vec<TraceRow>,
    /// Number of steps on which the controller fell back to a backup input
    /// (e.g. because the solver failed).
    pub fallbacks: usize,
}

/// Statistics of the solve times of a run, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SolveTimeSummary {
    /// Median: the middle value of the sorted times, or the mean of the two
    /// middle values for an even count.
    pub median: f64,
    /// 95th percentile by the nearest-rank method: the `ceil(0.95 n)`-th
    /// smallest value (1-based).
    pub p95: f64,
    /// Largest (worst) solve time.
    pub max: f64,
}

/// Summary of one run: one entry of `summary.json`'s `"runs"` array.
///
/// Serialises to exactly these JSON fields: `scenario`, `scheduler`,
/// `steps`, `rms_tracking_error_m`, `max_tracking_error_m`,
/// `min_clearance_m`, `contact`, `solve_time_us` (`median`, `p95`, `max`),
/// `sqp_iterations_mean`, `fallbacks`. Non-finite numbers (e.g. the
/// statistics of an empty run, or the clearance without obstacles) are
/// written as JSON `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Weight scheduler name.
    pub scheduler: String,
    /// Number of control steps (trace rows).
    pub steps: usize,
    /// Root mean square of the tracking error over all rows,
    /// `sqrt(sum(e_k^2) / n)`, m.
    pub rms_tracking_error_m: f64,
    /// Largest tracking error over all rows, m.
    pub max_tracking_error_m: f64,
    /// Smallest clearance over all rows, m (negative: penetration).
    pub min_clearance_m: f64,
    /// Whether the arm touched an obstacle: `min_clearance_m <= 0`.
    pub contact: bool,
    /// Solve time statistics, µs.
    pub solve_time_us: SolveTimeSummary,
    /// Mean number of SQP iterations per step.
    pub sqp_iterations_mean: f64,
    /// Number of fallback steps (copied from [`RunTrace::fallbacks`]).
    pub fallbacks: usize,
}

impl RunSummary {
    /// Computes the summary of a run.
    ///
    /// Definitions (n = number of rows):
    /// - RMS tracking error: `sqrt(sum(e_k^2) / n)` over all rows;
    /// - max tracking error, min clearance, max solve time: over all rows;
    /// - `contact`: `min_clearance_m <= 0`;
    /// - median solve time: the middle value of the sorted times (n odd), or
    ///   the mean of the two middle values (n even);
    /// - p95 solve time: nearest rank, the `ceil(0.95 n)`-th smallest value;
    /// - SQP iterations mean: `sum(iterations) / n`.
    ///
    /// For an empty trace every statistic is NaN and `contact` is false.
    pub fn from_trace(trace: &RunTrace) -> RunSummary {
        let rows = &trace.rows;
        let n = rows.len();
        let (rms, max_err, min_clear, iters_mean) = if n == 0 {
            (f64::NAN, f64::NAN, f64::NAN, f64::NAN)
        } else {
            let sum_sq: f64 = rows
                .iter()
                .map(|r| r.tracking_error * r.tracking_error)
                .sum();
            let max_err = rows
                .iter()
                .map(|r| r.tracking_error)
                .fold(f64::NEG_INFINITY, f64::max);
            let min_clear = rows
                .iter()
                .map(|r| r.clearance)
                .fold(f64::INFINITY, f64::min);
            let iters: usize = rows.iter().map(|r| r.sqp_iterations).sum();
            (
                (sum_sq / n as f64).sqrt(),
                max_err,
                min_clear,
                iters as f64 / n as f64,
            )
        };
        let mut times: Vec<f64> = rows.iter().map(|r| r.solve_us).collect();
        times.sort_by(f64::total_cmp);
        RunSummary {
            scenario: trace.scenario.clone(),
            scheduler: trace.scheduler.clone(),
            steps: n,
            rms_tracking_error_m: rms,
            max_tracking_error_m: max_err,
            min_clearance_m: min_clear,
            contact: min_clear <= 0.0,
            solve_time_us: SolveTimeSummary {
                median: median_sorted(&times),
                p95: nearest_rank_sorted(&times, 95),
                max: times.last().copied().unwrap_or(f64::NAN),
            },
            sqp_iterations_mean: iters_mean,
            fallbacks: trace.fallbacks,
        }
    }
}

/// Median of sorted values (mean of the two middle ones for an even count);
/// NaN when empty.
fn median_sorted(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Nearest-rank percentile `pct` (0 < pct <= 100) of sorted values: the
/// `ceil(pct/100 * n)`-th smallest (1-based); NaN when empty.
fn nearest_rank_sorted(sorted: &[f64], pct: usize) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let rank = (pct * n).div_ceil(100).clamp(1, n);
    sorted[rank - 1]
}

/// The header line of the trace CSV (without the line break).
pub const TRACE_CSV_HEADER: &str = "t,q1,q2,q3,q4,qd1,qd2,qd3,qd4,v1,v2,v3,v4,ee_x,ee_y,ee_z,\
ref_x,ref_y,ref_z,tracking_error,clearance,weight_q,weight_r,objective,sqp_iterations,solve_us,status";

/// Writes a run's trace as CSV, one row per control step, after the header
/// [`TRACE_CSV_HEADER`]:
///
/// `t` (s), `q1..q4` (rad), `qd1..qd4` (rad/s), `v1..v4` (V),
/// `ee_x, ee_y, ee_z` (m), `ref_x, ref_y, ref_z` (m), `tracking_error` (m),
/// `clearance` (m), `weight_q`, `weight_r`, `objective`, `sqp_iterations`,
/// `solve_us` (µs), `status`.
///
/// Numbers are written in Rust's shortest round-trip form (`inf`, `-inf`,
/// `NaN` for non-finite values); the status is quoted (RFC 4180) only if it
/// contains a comma, a quote or a line break. Lines end with `\n`.
pub fn write_trace_csv(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let mut s = String::with_capacity(64 + trace.rows.len() * 400);
    s.push_str(TRACE_CSV_HEADER);
    s.push('\n');
    for r in &trace.rows {
        let _ = write!(s, "{}", r.t);
        for x in
            r.q.iter()
                .chain(&r.qd)
                .chain(&r.v)
                .chain(&r.ee)
                .chain(&r.reference)
        {
            let _ = write!(s, ",{x}");
        }
        let _ = write!(
            s,
            ",{},{},{},{},{},{},{},",
            r.tracking_error,
            r.clearance,
            r.weight_q,
            r.weight_r,
            r.objective,
            r.sqp_iterations,
            r.solve_us
        );
        push_csv_field(&mut s, &r.status);
        s.push('\n');
    }
    fs::write(path, s)
}

/// Appends a CSV field, quoting it if needed.
fn push_csv_field(s: &mut String, field: &str) {
    if field.contains([',', '"', '\n', '\r']) {
        s.push('"');
        s.push_str(&field.replace('"', "\"\""));
        s.push('"');
    } else {
        s.push_str(field);
    }
}

/// The document written by [`write_summary_json`].
#[derive(Serialize)]
struct SummaryFile<'a> {
    runs: &'a [RunSummary],
}

/// Writes `{"runs": [...]}` (pretty-printed, with a final line break) with
/// one [`RunSummary`] per run.
pub fn write_summary_json(path: &Path, runs: &[RunSummary]) -> io::Result<()> {
    let mut text = serde_json::to_string_pretty(&SummaryFile { runs })?;
    text.push('\n');
    fs::write(path, text)
}

// ---------------------------------------------------------------------------
// Plots
// ---------------------------------------------------------------------------

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawResult<T> = Result<T, DrawingAreaErrorKind<io::Error>>;

const FONT: &str = "sans-serif";
const CAPTION_SIZE: u32 = 30;
const DESC_SIZE: u32 = 22;
const LABEL_SIZE: u32 = 19;
const LEGEND_SIZE: u32 = 19;

/// Four distinguishable line colours (one per joint).
const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];
const PATH_COLOR: RGBColor = RGBColor(90, 90, 90);
const TRACK_COLOR: RGBColor = RGBColor(31, 119, 180);
const OBSTACLE_COLOR: RGBColor = RGBColor(214, 39, 40);
const ZERO_COLOR: RGBColor = RGBColor(200, 0, 0);
const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);
const GRID_LIGHT: RGBColor = RGBColor(240, 240, 240);

/// File-name slug of a run: scenario and scheduler, lower case, every run of
/// characters other than ASCII letters and digits replaced by one `-`.
fn slug(scenario: &str, scheduler: &str) -> String {
    let mut out = String::new();
    let mut dash = false;
    for c in scenario.chars().chain(['-']).chain(scheduler.chars()) {
        if c.is_ascii_alphanumeric() {
            if dash && !out.is_empty() {
                out.push('-');
            }
            dash = false;
            out.push(c.to_ascii_lowercase());
        } else {
            dash = true;
        }
    }
    if out.is_empty() {
        out.push_str("run");
    }
    out
}

fn plot_error(e: DrawingAreaErrorKind<io::Error>) -> io::Error {
    io::Error::other(e.to_string())
}

/// Renders an SVG of the given size into memory with `draw` and writes it to
/// `path`.
fn render_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult<()>,
) -> io::Result<()> {
    let mut buf = String::with_capacity(64 * 1024);
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        draw(&root).map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    fs::write(path, buf)
}

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Symbol {
    /// A solid line of the given colour and width.
    Line(RGBColor, u32),
    /// A dashed line.
    Dashed(RGBColor),
    /// A circle outline with a light fill.
    Ring(RGBColor),
    /// A filled dot.
    Dot(RGBColor),
}

/// One line of a time plot.
struct Series {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

/// Estimated width of a text in pixels (the SVG backend has no font
/// metrics; this matches a typical sans-serif face).
fn text_width(text: &str, size: u32) -> i32 {
    (f64::from(size) / 1.24 * 0.56 * text.chars().count() as f64).round() as i32
}

/// Draws a legend entry's symbol centred vertically at `y`, starting at `x`
/// and 24 px wide.
fn draw_symbol(area: &Area<'_>, symbol: Symbol, x: i32, y: i32) -> DrawResult<()> {
    match symbol {
        Symbol::Line(c, w) => {
            area.draw(&PathElement::new([(x, y), (x + 24, y)], c.stroke_width(w)))
        }
        Symbol::Dashed(c) => area.draw(&DashedPathElement::new(
            [(x, y), (x + 24, y)],
            6,
            4,
            c.stroke_width(2),
        )),
        Symbol::Ring(c) => {
            area.draw(&Circle::new((x + 12, y), 8, c.mix(0.18).filled()))?;
            area.draw(&Circle::new((x + 12, y), 8, c.stroke_width(2)))
        }
        Symbol::Dot(c) => area.draw(&Circle::new((x + 12, y), 6, c.filled())),
    }
}

/// Draws a legend outside the plots: a column (entries stacked from the
/// top) or a centred row.
fn draw_legend(area: &Area<'_>, items: &[(String, Symbol)], row: bool) -> DrawResult<()> {
    let style = TextStyle::from((FONT, LEGEND_SIZE).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let (w, h) = area.dim_in_pixel();
    if row {
        let widths: Vec<i32> = items
            .iter()
            .map(|(l, _)| 32 + text_width(l, LEGEND_SIZE))
            .collect();
        let total: i32 = widths.iter().sum::<i32>() + 28 * (items.len() as i32 - 1).max(0);
        let mut x = ((w as i32 - total) / 2).max(4);
        let y = h as i32 / 2;
        for ((label, symbol), width) in items.iter().zip(widths) {
            draw_symbol(area, *symbol, x, y)?;
            area.draw(&Text::new(label.clone(), (x + 32, y), style.clone()))?;
            x += width + 28;
        }
    } else {
        for (i, (label, symbol)) in items.iter().enumerate() {
            let y = 34 + 30 * i as i32;
            draw_symbol(area, *symbol, 6, y)?;
            area.draw(&Text::new(label.clone(), (38, y), style.clone()))?;
        }
    }
    Ok(())
}

/// Width of a legend column holding `labels`.
fn legend_width<'a>(labels: impl IntoIterator<Item = &'a str>) -> u32 {
    let widest = labels
        .into_iter()
        .map(|l| text_width(l, LEGEND_SIZE))
        .max()
        .unwrap_or(0);
    (widest + 56).max(0) as u32
}

/// Tick label formatter for an axis spanning `span`: enough decimals for
/// about ten ticks, and never a "-0".
fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
    let decimals = if span.is_finite() && span > 0.0 {
        (-(span / 10.0).log10()).ceil().clamp(0.0, 6.0) as usize
    } else {
        1
    };
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        match s.strip_prefix('-') {
            Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
            _ => s,
        }
    }
}

/// Range of the finite values, padded by 6 % (at least a small absolute
/// amount so that constant data gets a visible band).
fn padded_range(values: impl Iterator<Item = f64>, fallback: (f64, f64)) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return fallback;
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.06 * span
    } else {
        0.05 * lo.abs().max(1e-3)
    };
    (lo - pad, hi + pad)
}

/// Time axis of every time plot: from the first sample to one sample time
/// after the last one (the last input is held over that interval).
fn time_range(trace: &RunTrace) -> (f64, f64) {
    let t0 = trace.rows.first().map_or(0.0, |r| r.t);
    let t1 = trace.rows.last().map_or(1.0, |r| r.t)
        + if trace.sample_time.is_finite() && trace.sample_time > 0.0 {
            trace.sample_time
        } else {
            0.0
        };
    if t1 > t0 { (t0, t1) } else { (t0, t0 + 1.0) }
}

/// Points of a zero-order-hold staircase: each value held from its sample
/// to the next (the last one until `t_end`).
fn staircase(rows: &[TraceRow], t_end: f64, value: impl Fn(&TraceRow) -> f64) -> Vec<(f64, f64)> {
    let mut pts = Vec::with_capacity(rows.len() * 2);
    for (i, r) in rows.iter().enumerate() {
        let next = rows.get(i + 1).map_or(t_end, |n| n.t);
        let y = value(r);
        pts.push((r.t, y));
        pts.push((next, y));
    }
    pts
}

/// Draws one time-series panel: caption on top, the chart, and a legend
/// column of `legend_w` pixels on the right.
fn draw_time_panel(
    area: &Area<'_>,
    caption: &str,
    y_desc: &str,
    t_range: (f64, f64),
    series: &[Series],
    zero_line: bool,
    legend_w: u32,
) -> DrawResult<()> {
    let fallback = if zero_line { (-1.0, 1.0) } else { (0.0, 1.0) };
    let extra = if zero_line { Some(0.0) } else { None };
    let (y0, y1) = padded_range(
        series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(extra),
        fallback,
    );
    let body = area.titled(caption, (FONT, CAPTION_SIZE))?;
    let (w, _) = body.dim_in_pixel();
    let (plot_area, legend_area) = body.split_horizontally(w.saturating_sub(legend_w));
    let mut chart = ChartBuilder::on(&plot_area)
        .margin(14)
        .x_label_area_size(56)
        .y_label_area_size(86)
        .build_cartesian_2d(t_range.0..t_range.1, y0..y1)?;
    let (xf, yf) = (
        tick_formatter(t_range.1 - t_range.0),
        tick_formatter(y1 - y0),
    );
    chart
        .configure_mesh()
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .x_desc("time t [s]")
        .y_desc(y_desc)
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, DESC_SIZE))
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .max_light_lines(4)
        .draw()?;
    let mut legend = Vec::new();
    if zero_line {
        chart.draw_series(DashedLineSeries::new(
            [(t_range.0, 0.0), (t_range.1, 0.0)],
            10,
            6,
            ZERO_COLOR.stroke_width(2),
        ))?;
    }
    for s in series {
        let pts = s.points.iter().copied().filter(|p| p.1.is_finite());
        chart.draw_series(LineSeries::new(pts, s.color.stroke_width(2)))?;
        legend.push((s.label.clone(), Symbol::Line(s.color, 3)));
    }
    if zero_line {
        legend.push(("contact (0)".to_string(), Symbol::Dashed(ZERO_COLOR)));
    }
    draw_legend(&legend_area, &legend, false)
}

/// Run title used in the plots' captions.
fn run_title(trace: &RunTrace) -> String {
    format!("{} ({})", trace.scenario, trace.scheduler)
}

fn plot_joints(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let series: Vec<Series> = (0..4)
        .map(|j| Series {
            label: format!("q{}", j + 1),
            color: PALETTE[j],
            points: trace
                .rows
                .iter()
                .map(|r| (r.t, r.q[j].to_degrees()))
                .collect(),
        })
        .collect();
    let title = format!("Joint angles: {}", run_title(trace));
    let tr = time_range(trace);
    let lw = legend_width(["q1"]);
    render_svg(path, (960, 540), |root| {
        draw_time_panel(root, &title, "joint angle q [deg]", tr, &series, false, lw)
    })
}

fn plot_voltages(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let tr = time_range(trace);
    let series: Vec<Series> = (0..4)
        .map(|j| Series {
            label: format!("V{}", j + 1),
            color: PALETTE[j],
            points: staircase(&trace.rows, tr.1, |r| r.v[j]),
        })
        .collect();
    let title = format!("Input voltages: {}", run_title(trace));
    let lw = legend_width(["V1"]);
    render_svg(path, (960, 540), |root| {
        draw_time_panel(root, &title, "input voltage V [V]", tr, &series, false, lw)
    })
}

fn plot_weights(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let tr = time_range(trace);
    let q = [Series {
        label: "Q".to_string(),
        color: PALETTE[0],
        points: staircase(&trace.rows, tr.1, |r| r.weight_q),
    }];
    let r = [Series {
        label: "R".to_string(),
        color: PALETTE[1],
        points: staircase(&trace.rows, tr.1, |r| r.weight_r),
    }];
    let title = run_title(trace);
    let lw = legend_width(["Q"]);
    render_svg(path, (960, 800), |root| {
        let panels = root.split_evenly((2, 1));
        draw_time_panel(
            &panels[0],
            &format!("Tracking weight Q: {title}"),
            "weight Q",
            tr,
            &q,
            false,
            lw,
        )?;
        draw_time_panel(
            &panels[1],
            &format!("Obstacle weight R: {title}"),
            "weight R",
            tr,
            &r,
            false,
            lw,
        )
    })
}

fn plot_error_clearance(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let tr = time_range(trace);
    let err = [Series {
        label: "error".to_string(),
        color: PALETTE[0],
        points: trace
            .rows
            .iter()
            .map(|r| (r.t, r.tracking_error * 1e3))
            .collect(),
    }];
    let clear = [Series {
        label: "clearance".to_string(),
        color: PALETTE[2],
        points: trace.rows.iter().map(|r| (r.t, r.clearance)).collect(),
    }];
    let title = run_title(trace);
    let lw = legend_width(["contact (0)"]);
    render_svg(path, (960, 800), |root| {
        let panels = root.split_evenly((2, 1));
        draw_time_panel(
            &panels[0],
            &format!("Tracking error: {title}"),
            "tracking error [mm]",
            tr,
            &err,
            false,
            lw,
        )?;
        draw_time_panel(
            &panels[1],
            &format!("Clearance to obstacles: {title}"),
            "clearance [m]",
            tr,
            &clear,
            true,
            lw,
        )
    })
}

/// Points of a circle (closed polyline) in a 2-D projection.
fn circle_points(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    const N: usize = 72;
    (0..=N)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / N as f64;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

type XyChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The chart of one projection panel.
fn build_xy<'a, 'b>(
    area: &'a Area<'b>,
    xr: (f64, f64),
    yr: (f64, f64),
) -> DrawResult<XyChart<'a, 'b>> {
    ChartBuilder::on(area)
        .margin(14)
        .x_label_area_size(56)
        .y_label_area_size(80)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
}

/// Draws one 2-D projection (axes `ax`, `ay` of the world frame) of the path,
/// the end-effector track and the obstacles, with equal axis scaling.
fn draw_projection(area: &Area<'_>, trace: &RunTrace, (ax, ay): (usize, usize)) -> DrawResult<()> {
    const NAMES: [&str; 3] = ["x", "y", "z"];
    let t_end = trace.rows.last().map_or(0.0, |r| r.t);
    let proj = |p: &[f64; 3]| (p[ax], p[ay]);

    // Data bounds: path, track, obstacles at t = 0 and at the end.
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for p in trace.path.iter().chain(trace.rows.iter().map(|r| &r.ee)) {
        xs.push(p[ax]);
        ys.push(p[ay]);
    }
    for o in &trace.obstacles {
        for c in [o.center, o.center_at(t_end)] {
            xs.extend([c[ax] - o.radius, c[ax] + o.radius]);
            ys.extend([c[ay] - o.radius, c[ay] + o.radius]);
        }
    }
    let (mut x0, mut x1) = padded_range(xs.into_iter(), (-1.0, 1.0));
    let (mut y0, mut y1) = padded_range(ys.into_iter(), (-1.0, 1.0));

    let title = format!("{}-{} projection", NAMES[ax], NAMES[ay]);
    let area = area.titled(&title, (FONT, DESC_SIZE + 2))?;
    // Equal scaling: widen the range whose metres-per-pixel is smaller.
    {
        let probe = build_xy(&area, (x0, x1), (y0, y1))?;
        let (px, py) = probe.plotting_area().get_pixel_range();
        let (pw, ph) = (
            f64::from((px.end - px.start).max(1)),
            f64::from((py.end - py.start).max(1)),
        );
        let (sx, sy) = ((x1 - x0) / pw, (y1 - y0) / ph);
        if sx > sy {
            let (mid, half) = (0.5 * (y0 + y1), 0.5 * sx * ph);
            (y0, y1) = (mid - half, mid + half);
        } else {
            let (mid, half) = (0.5 * (x0 + x1), 0.5 * sy * pw);
            (x0, x1) = (mid - half, mid + half);
        }
    }
    let mut chart = build_xy(&area, (x0, x1), (y0, y1))?;
    let (xf, yf) = (tick_formatter(x1 - x0), tick_formatter(y1 - y0));
    chart
        .configure_mesh()
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .x_desc(format!("{} [m]", NAMES[ax]))
        .y_desc(format!("{} [m]", NAMES[ay]))
        .x_labels(6)
        .y_labels(6)
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, DESC_SIZE))
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .max_light_lines(4)
        .draw()?;

    // Obstacles: filled circle at t = 0; moving ones also get the centre's
    // track and a dashed circle at the final time.
    for o in &trace.obstacles {
        let c0 = proj(&o.center);
        let ring = circle_points(c0, o.radius);
        chart.draw_series(std::iter::once(Polygon::new(
            ring.clone(),
            OBSTACLE_COLOR.mix(0.18).filled(),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            ring,
            OBSTACLE_COLOR.stroke_width(2),
        )))?;
        if o.is_moving() {
            let c1 = proj(&o.center_at(t_end));
            chart.draw_series(DashedLineSeries::new(
                [c0, c1],
                8,
                5,
                OBSTACLE_COLOR.mix(0.7).stroke_width(1),
            ))?;
            chart.draw_series(DashedLineSeries::new(
                circle_points(c1, o.radius),
                8,
                5,
                OBSTACLE_COLOR.mix(0.8).stroke_width(2),
            ))?;
        }
    }

    // Reference path and end-effector track.
    chart.draw_series(LineSeries::new(
        trace.path.iter().map(proj),
        PATH_COLOR.stroke_width(2),
    ))?;
    chart.draw_series(LineSeries::new(
        trace.rows.iter().map(|r| proj(&r.ee)),
        TRACK_COLOR.stroke_width(3),
    ))?;
    if let Some(first) = trace.rows.first() {
        chart.draw_series(std::iter::once(Circle::new(
            proj(&first.ee),
            6,
            TRACK_COLOR.filled(),
        )))?;
    }
    Ok(())
}

fn plot_path(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let title = format!("Path and end-effector track: {}", run_title(trace));
    let t_end = trace.rows.last().map_or(0.0, |r| r.t);
    let mut legend = vec![
        ("reference path".to_string(), Symbol::Line(PATH_COLOR, 2)),
        ("end-effector".to_string(), Symbol::Line(TRACK_COLOR, 3)),
        ("start".to_string(), Symbol::Dot(TRACK_COLOR)),
    ];
    if !trace.obstacles.is_empty() {
        legend.push(("obstacle (t = 0)".to_string(), Symbol::Ring(OBSTACLE_COLOR)));
    }
    if trace.obstacles.iter().any(ObstacleTrace::is_moving) {
        legend.push((
            format!("obstacle at t = {t_end:.1} s"),
            Symbol::Dashed(OBSTACLE_COLOR),
        ));
    }
    render_svg(path, (1680, 640), |root| {
        let body = root.titled(&title, (FONT, CAPTION_SIZE))?;
        let (legend_area, body) = body.split_vertically(40);
        draw_legend(&legend_area, &legend, true)?;
        let panels = body.split_evenly((1, 3));
        draw_projection(&panels[0], trace, (0, 1))?;
        draw_projection(&panels[1], trace, (0, 2))?;
        draw_projection(&panels[2], trace, (1, 2))
    })
}

/// Writes the SVG plots of one run into `dir` (created if needed) and returns
/// their paths, in this order (`<slug>` as in the module docs):
///
/// 1. `<slug>-joints.svg`: joint angles q1..q4 (deg) over time (s);
/// 2. `<slug>-voltages.svg`: input voltages V1..V4 (V) over time, drawn as
///    the held (zero-order hold) staircase;
/// 3. `<slug>-path.svg`: reference path and end-effector track in the x-y,
///    x-z and y-z projections (m, equal axis scaling), obstacles as circles at
///    their t = 0 position; moving obstacles also show their centre's track
///    and a dashed circle at the final time;
/// 4. `<slug>-weights.svg`: weights Q and R over time;
/// 5. `<slug>-error-clearance.svg`: tracking error (mm) and clearance (m)
///    over time, with a dashed zero (contact) line on the clearance.
pub fn write_plots(dir: &Path, trace: &RunTrace) -> io::Result<Vec<PathBuf>> {
    write_plots_as(dir, &slug(&trace.scenario, &trace.scheduler), trace)
}

/// [`write_plots`] with an explicit file-name prefix.
fn write_plots_as(dir: &Path, prefix: &str, trace: &RunTrace) -> io::Result<Vec<PathBuf>> {
    type PlotFn = fn(&Path, &RunTrace) -> io::Result<()>;
    let plots: [(&str, PlotFn); 5] = [
        ("joints", plot_joints),
        ("voltages", plot_voltages),
        ("path", plot_path),
        ("weights", plot_weights),
        ("error-clearance", plot_error_clearance),
    ];
    fs::create_dir_all(dir)?;
    let mut out = Vec::with_capacity(plots.len());
    for (name, plot) in plots {
        let path = dir.join(format!("{prefix}-{name}.svg"));
        plot(&path, trace)?;
        out.push(path);
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// Tables and HTML
// ---------------------------------------------------------------------------

/// Column headers shared by the terminal table and the HTML table.
const COLUMNS: [&str; NUM_COLUMNS] = [
    "scenario",
    "scheduler",
    "RMS err [mm]",
    "max err [mm]",
    "min clear [mm]",
    "contact",
    "solve med [µs]",
    "solve max [µs]",
    "SQP iters",
    "fallbacks",
];
const NUM_COLUMNS: usize = 10;

/// Formats a number with `prec` decimals; `n/a` for NaN, `inf`/`-inf`.
fn fmt_num(x: f64, prec: usize) -> String {
    if x.is_nan() {
        "n/a".to_string()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{x:.prec$}")
    }
}

/// The cells of one summary row, in [`COLUMNS`] order.
fn row_cells(s: &RunSummary) -> [String; NUM_COLUMNS] {
    [
        s.scenario.clone(),
        s.scheduler.clone(),
        fmt_num(s.rms_tracking_error_m * 1e3, 2),
        fmt_num(s.max_tracking_error_m * 1e3, 2),
        fmt_num(s.min_clearance_m * 1e3, 1),
        if s.contact { "yes" } else { "no" }.to_string(),
        fmt_num(s.solve_time_us.median, 0),
        fmt_num(s.solve_time_us.max, 0),
        fmt_num(s.sqp_iterations_mean, 2),
        s.fallbacks.to_string(),
    ]
}

/// Formats the runs as a fixed-width text table for the terminal: a header
/// line, a rule and one line per run, with the columns scenario, scheduler,
/// RMS and max tracking error (mm), min clearance (mm), contact (yes/no),
/// median and worst solve time (µs), mean SQP iterations and fallbacks
/// (headers `RMS err [mm]`, `max err [mm]`, `min clear [mm]`, `contact`,
/// `solve med [µs]`, `solve max [µs]`, `SQP iters`, `fallbacks`).
/// Non-finite numbers are shown as `n/a`, `inf` or `-inf`. Text columns are left-aligned, numbers right-aligned; every line ends with
/// `\n`.
pub fn format_table(runs: &[RunSummary]) -> String {
    let cells: Vec<[String; NUM_COLUMNS]> = runs.iter().map(row_cells).collect();
    let mut widths = [0usize; NUM_COLUMNS];
    for (i, w) in widths.iter_mut().enumerate() {
        *w = cells
            .iter()
            .map(|r| r[i].chars().count())
            .chain([COLUMNS[i].chars().count()])
            .max()
            .unwrap_or(0);
    }
    let line = |row: &[&str]| {
        let mut s = String::new();
        for (i, cell) in row.iter().enumerate() {
            if i > 0 {
                s.push_str("  ");
            }
            let w = widths[i];
            if i < 2 {
                let _ = write!(s, "{cell:<w$}");
            } else {
                let _ = write!(s, "{cell:>w$}");
            }
        }
        s.truncate(s.trim_end().len());
        s.push('\n');
        s
    };
    let mut out = line(&COLUMNS[..NUM_COLUMNS]);
    let total: usize = widths.iter().sum::<usize>() + 2 * (NUM_COLUMNS - 1);
    out.push_str(&"-".repeat(total));
    out.push('\n');
    for r in &cells {
        let refs: Vec<&str> = r.iter().map(String::as_str).collect();
        out.push_str(&line(&refs));
    }
    out
}

/// Escapes text for HTML content and attribute values.
fn html_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// URL of `path` as seen from an HTML file in `dir`: relative when `path` is
/// inside `dir` (or relative already), with `/` separators and
/// percent-encoding of unsafe bytes.
fn href(dir: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(dir).unwrap_or(path);
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let joined = if rel.is_absolute() {
        // Keep the root: components() yields it as the first part.
        format!("file://{}", rel.to_string_lossy().replace('\\', "/"))
    } else {
        parts.join("/")
    };
    let mut out = String::with_capacity(joined.len());
    for b in joined.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/:".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

const INDEX_CSS: &str = "\
body { font-family: system-ui, -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif;
       margin: 2em auto; max-width: 1400px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.3em; margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
p.note { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 1em 0; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #ccc; padding: 0.35em 0.7em; }
th { background: #f2f2f2; text-align: center; }
td.num { text-align: right; }
td.contact-yes { background: #fbdada; color: #900; font-weight: bold; text-align: center; }
td.contact-no { text-align: center; }
tr:nth-child(even) td { background-color: #fafafa; }
figure { margin: 1em 0; }
figure img { width: 100%; max-width: 1400px; border: 1px solid #e4e4e4; background: #fff; }
figure.wide { grid-column: 1 / -1; }
.pair { display: grid; grid-template-columns: repeat(auto-fit, minmax(560px, 1fr)); gap: 1em; }
";

/// Writes `dir/index.html` (creating `dir` if needed) and returns its path.
///
/// The page is self-contained (inline CSS, no script): a comparison table
/// with the columns of [`format_table`], then for every run its plots as
/// `<img>` elements and a link to its CSV trace. Paths inside `dir` are
/// referenced relatively, so the directory can be moved as a whole. If
/// `dir/summary.json` exists, the page links to it.
///
/// Each entry of `runs` is (summary, plot files, CSV file).
pub fn write_index_html(
    dir: &Path,
    runs: &[(RunSummary, Vec<PathBuf>, PathBuf)],
) -> io::Result<PathBuf> {
    fs::create_dir_all(dir)?;
    let mut h = String::with_capacity(16 * 1024);
    h.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>Robot arm NMPC report</title>\n<style>\n",
    );
    h.push_str(INDEX_CSS);
    h.push_str("</style>\n</head>\n<body>\n<h1>Robot arm NMPC report</h1>\n");
    let _ = write!(
        h,
        "<p class=\"note\">{} run(s). Tracking error: distance from the end-effector to the \
         reference point; clearance: minimum distance between the links and the obstacles' \
         surfaces (contact when &le; 0).",
        runs.len()
    );
    if dir.join("summary.json").is_file() {
        h.push_str(" Machine-readable summary: <a href=\"summary.json\">summary.json</a>.");
    }
    h.push_str("</p>\n");

    // Comparison table.
    h.push_str("<table>\n<thead><tr>");
    for c in &COLUMNS[..NUM_COLUMNS] {
        let _ = write!(h, "<th>{}</th>", html_escape(c));
    }
    h.push_str("<th>trace</th></tr></thead>\n<tbody>\n");
    for (i, (summary, _, csv)) in runs.iter().enumerate() {
        let cells = row_cells(summary);
        h.push_str("<tr>");
        for (j, cell) in cells.iter().enumerate() {
            let text = html_escape(cell);
            match j {
                0 => {
                    let _ = write!(h, "<td><a href=\"#run-{i}\">{text}</a></td>");
                }
                1 => {
                    let _ = write!(h, "<td>{text}</td>");
                }
                5 => {
                    let class = if summary.contact {
                        "contact-yes"
                    } else {
                        "contact-no"
                    };
                    let _ = write!(h, "<td class=\"{class}\">{text}</td>");
                }
                _ => {
                    let _ = write!(h, "<td class=\"num\">{text}</td>");
                }
            }
        }
        let _ = writeln!(
            h,
            "<td><a href=\"{}\">CSV</a></td></tr>",
            html_escape(&href(dir, csv))
        );
    }
    h.push_str("</tbody>\n</table>\n");

    // Per-run sections.
    for (i, (summary, plots, csv)) in runs.iter().enumerate() {
        let name = html_escape(&format!("{} ({})", summary.scenario, summary.scheduler));
        let _ = write!(h, "<h2 id=\"run-{i}\">{name}</h2>\n<p>");
        let _ = writeln!(
            h,
            "{} steps; RMS tracking error {} mm, max {} mm; min clearance {} mm; \
             solve time median {} µs, p95 {} µs, max {} µs. Trace: \
             <a href=\"{}\">{}</a></p>",
            summary.steps,
            fmt_num(summary.rms_tracking_error_m * 1e3, 2),
            fmt_num(summary.max_tracking_error_m * 1e3, 2),
            fmt_num(summary.min_clearance_m * 1e3, 1),
            fmt_num(summary.solve_time_us.median, 0),
            fmt_num(summary.solve_time_us.p95, 0),
            fmt_num(summary.solve_time_us.max, 0),
            html_escape(&href(dir, csv)),
            html_escape(
                &csv.file_name()
                    .map_or_else(|| "CSV".into(), |n| n.to_string_lossy())
            ),
        );
        h.push_str("<div class=\"pair\">\n");
        for p in plots {
            let src = html_escape(&href(dir, p));
            let alt = html_escape(
                &p.file_stem()
                    .map_or_else(|| "plot".into(), |n| n.to_string_lossy()),
            );
            // The three-panel path figure gets the full width.
            let wide = p
                .file_stem()
                .is_some_and(|n| n.to_string_lossy().ends_with("-path"));
            let class = if wide { " class=\"wide\"" } else { "" };
            let _ = writeln!(
                h,
                "<figure{class}><a href=\"{src}\"><img src=\"{src}\" alt=\"{alt}\" loading=\"lazy\"></a></figure>"
            );
        }
        h.push_str("</div>\n");
    }
    h.push_str("</body>\n</html>\n");
    let path = dir.join("index.html");
    fs::write(&path, h)?;
    Ok(path)
}

/// The files written by [`write_report`] for one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFiles {
    /// The run's summary.
    pub summary: RunSummary,
    /// The CSV trace.
    pub csv: PathBuf,
    /// The SVG plots, in the order of [`write_plots`].
    pub plots: Vec<PathBuf>,
}

/// Everything written by [`write_report`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    /// The report's `index.html`.
    pub index_html: PathBuf,
    /// The report's `summary.json`.
    pub summary_json: PathBuf,
    /// Per run (in the order given): summary, CSV and plots.
    pub runs: Vec<RunFiles>,
}

impl ReportFiles {
    /// The runs' summaries, in order (e.g. for [`format_table`]).
    pub fn summaries(&self) -> Vec<RunSummary> {
        self.runs.iter().map(|r| r.summary.clone()).collect()
    }
}

/// Writes the whole report for several runs into `dir` (created if needed):
/// per run `<slug>.csv` ([`write_trace_csv`]) and its plots
/// ([`write_plots`]), then `summary.json` ([`write_summary_json`]) and
/// `index.html` ([`write_index_html`]). Runs with the same scenario and
/// scheduler get the suffixes `-2`, `-3`, ... so no file is overwritten.
pub fn write_report(dir: &Path, traces: &[RunTrace]) -> io::Result<ReportFiles> {
    fs::create_dir_all(dir)?;
    let mut used: Vec<String> = Vec::with_capacity(traces.len());
    let mut runs = Vec::with_capacity(traces.len());
    for trace in traces {
        let base = slug(&trace.scenario, &trace.scheduler);
        let mut name = base.clone();
        let mut k = 2;
        while used.contains(&name) {
            name = format!("{base}-{k}");
            k += 1;
        }
        used.push(name.clone());
        let csv = dir.join(format!("{name}.csv"));
        write_trace_csv(&csv, trace)?;
        let plots = write_plots_as(dir, &name, trace)?;
        runs.push(RunFiles {
            summary: RunSummary::from_trace(trace),
            csv,
            plots,
        });
    }
    let summaries: Vec<RunSummary> = runs.iter().map(|r| r.summary.clone()).collect();
    let summary_json = dir.join("summary.json");
    write_summary_json(&summary_json, &summaries)?;
    let entries: Vec<(RunSummary, Vec<PathBuf>, PathBuf)> = runs
        .iter()
        .map(|r| (r.summary.clone(), r.plots.clone(), r.csv.clone()))
        .collect();
    let index_html = write_index_html(dir, &entries)?;
    Ok(ReportFiles {
        index_html,
        summary_json,
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh, empty test directory under the system temp dir.
    fn test_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "robot-arm-report-test-{}-{name}",
            std::process::id()
        ));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// The (trimmed) contents of the SVG's `<text>` elements.
    fn svg_texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|s| {
                let body = &s[s.find('>')? + 1..];
                Some(body[..body.find("</text>")?].trim().to_string())
            })
            .collect()
    }

    fn row(t: f64, err: f64, clearance: f64, solve_us: f64, iters: usize) -> TraceRow {
        TraceRow {
            t,
            tracking_error: err,
            clearance,
            solve_us,
            sqp_iterations: iters,
            weight_q: 10.0,
            status: "converged".into(),
            ..TraceRow::default()
        }
    }

    fn hand_trace() -> RunTrace {
        // Errors 3, 4, 0, 0 -> RMS = sqrt(25 / 4) = 2.5; max 4.
        // Clearances 0.5, 0.2, 0.1, 0.3 -> min 0.1, no contact.
        // Solve times 40, 10, 30, 20 -> sorted 10 20 30 40: median 25,
        // p95 rank ceil(3.8) = 4 -> 40, max 40. Iterations 1 2 3 6 -> 3.
        RunTrace {
            scenario: "hand".into(),
            scheduler: "fixed".into(),
            sample_time: 0.5,
            rows: vec![
                row(0.0, 3.0, 0.5, 40.0, 1),
                row(0.5, 4.0, 0.2, 10.0, 2),
                row(1.0, 0.0, 0.1, 30.0, 3),
                row(1.5, 0.0, 0.3, 20.0, 6),
            ],
            fallbacks: 2,
            ..RunTrace::default()
        }
    }

    /// A realistic-looking run with `n` rows.
    fn synthetic_trace(scenario: &str, scheduler: &str, n: usize, moving: bool) -> RunTrace {
        let path: Vec<[f64; 3]> = (0..=200)
            .map(|i| {
                let a = i as f64 / 200.0 * std::f64::consts::TAU;
                [0.6 + 0.2 * a.cos(), 0.2 * a.sin(), 0.3]
            })
            .collect();
        let rows = (0..n)
            .map(|k| {
                let t = k as f64 * 0.5;
                let a = t / (n as f64 * 0.5) * std::f64::consts::TAU;
                let reference = [0.6 + 0.2 * a.cos(), 0.2 * a.sin(), 0.3];
                let ee = [
                    reference[0] + 0.01 * (3.0 * a).sin(),
                    reference[1] + 0.005,
                    reference[2] - 0.004 * a.cos(),
                ];
                let err = ((ee[0] - reference[0]).powi(2)
                    + (ee[1] - reference[1]).powi(2)
                    + (ee[2] - reference[2]).powi(2))
                .sqrt();
                TraceRow {
                    t,
                    q: [a.sin(), 0.3 + 0.2 * a.cos(), -0.6, 0.1 * a.sin()],
                    qd: [0.1, 0.0, -0.1, 0.05],
                    v: [5.0 * a.cos(), 12.0, -3.0, 0.5 * k as f64 % 7.0],
                    ee,
                    reference,
                    tracking_error: err,
                    clearance: 0.05 + 0.1 * (a - 1.0).abs(),
                    weight_q: 10.0,
                    weight_r: if (a - 1.0).abs() < 0.5 { 1.3 } else { 0.0 },
                    objective: 0.1 * k as f64,
                    sqp_iterations: 2 + k % 3,
                    solve_us: 200.0 + (k * 37 % 100) as f64,
                    status: "converged".into(),
                }
            })
            .collect();
        RunTrace {
            scenario: scenario.into(),
            scheduler: scheduler.into(),
            sample_time: 0.5,
            path,
            obstacles: vec![
                ObstacleTrace {
                    center: [0.8, 0.05, 0.3],
                    radius: 0.08,
                    velocity: [0.0; 3],
                },
                ObstacleTrace {
                    center: [0.4, -0.2, 0.25],
                    radius: 0.05,
                    velocity: if moving { [0.0, 0.004, 0.0] } else { [0.0; 3] },
                },
            ],
            rows,
            fallbacks: 0,
        }
    }

    #[test]
    fn summary_statistics_match_hand_computed_values() {
        let s = RunSummary::from_trace(&hand_trace());
        assert_eq!(s.steps, 4);
        assert!((s.rms_tracking_error_m - 2.5).abs() < 1e-12);
        assert_eq!(s.max_tracking_error_m, 4.0);
        assert_eq!(s.min_clearance_m, 0.1);
        assert!(!s.contact);
        assert_eq!(s.solve_time_us.median, 25.0);
        assert_eq!(s.solve_time_us.p95, 40.0);
        assert_eq!(s.solve_time_us.max, 40.0);
        assert_eq!(s.sqp_iterations_mean, 3.0);
        assert_eq!(s.fallbacks, 2);
    }

    #[test]
    fn contact_flag_includes_zero_clearance() {
        let mut t = hand_trace();
        t.rows[2].clearance = 0.0;
        assert!(RunSummary::from_trace(&t).contact);
        t.rows[2].clearance = -0.01;
        let s = RunSummary::from_trace(&t);
        assert!(s.contact);
        assert_eq!(s.min_clearance_m, -0.01);
    }

    #[test]
    fn median_and_nearest_rank_definitions() {
        assert_eq!(median_sorted(&[1.0, 2.0, 7.0]), 2.0);
        assert_eq!(median_sorted(&[1.0, 2.0, 7.0, 9.0]), 4.5);
        assert!(median_sorted(&[]).is_nan());
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        // ceil(0.95 * 20) = 19.
        assert_eq!(nearest_rank_sorted(&v, 95), 19.0);
        let v: Vec<f64> = (1..=21).map(f64::from).collect();
        // ceil(0.95 * 21) = ceil(19.95) = 20.
        assert_eq!(nearest_rank_sorted(&v, 95), 20.0);
        assert_eq!(nearest_rank_sorted(&[5.0], 95), 5.0);
        // Odd count through from_trace: 3 rows -> middle value.
        let mut t = hand_trace();
        t.rows.pop();
        let s = RunSummary::from_trace(&t);
        assert_eq!(s.solve_time_us.median, 30.0);
        assert_eq!(s.solve_time_us.p95, 40.0);
    }

    #[test]
    fn empty_trace_gives_nan_statistics() {
        let s = RunSummary::from_trace(&RunTrace::default());
        assert_eq!(s.steps, 0);
        assert!(s.rms_tracking_error_m.is_nan());
        assert!(s.solve_time_us.median.is_nan());
        assert!(!s.contact);
    }

    #[test]
    fn csv_has_header_and_one_line_per_row() {
        let dir = test_dir("csv");
        let mut trace = hand_trace();
        trace.rows[1].status = "max iterations, \"fallback\"".into();
        let path = dir.join("trace.csv");
        write_trace_csv(&path, &trace).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "t,q1,q2,q3,q4,qd1,qd2,qd3,qd4,v1,v2,v3,v4,ee_x,ee_y,ee_z,ref_x,ref_y,ref_z,\
             tracking_error,clearance,weight_q,weight_r,objective,sqp_iterations,solve_us,status"
        );
        assert_eq!(lines.len(), 1 + trace.rows.len());
        assert_eq!(lines[1].split(',').count(), 27);
        assert!(lines[1].starts_with("0,0,0,0,0,"));
        assert!(lines[1].ends_with(",1,40,converged"));
        assert!(lines[2].ends_with(",\"max iterations, \"\"fallback\"\"\""));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn summary_json_has_exact_fields() {
        let dir = test_dir("json");
        let path = dir.join("summary.json");
        let mut inf = hand_trace();
        inf.rows
            .iter_mut()
            .for_each(|r| r.clearance = f64::INFINITY);
        let runs = [
            RunSummary::from_trace(&hand_trace()),
            RunSummary::from_trace(&inf),
        ];
        write_summary_json(&path, &runs).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
        let obj = v.as_object().unwrap();
        assert_eq!(obj.keys().collect::<Vec<_>>(), ["runs"]);
        let list = v["runs"].as_array().unwrap();
        assert_eq!(list.len(), 2);
        let run = list[0].as_object().unwrap();
        let mut keys: Vec<&str> = run.keys().map(String::as_str).collect();
        keys.sort_unstable();
        let mut expected = [
            "scenario",
            "scheduler",
            "steps",
            "rms_tracking_error_m",
            "max_tracking_error_m",
            "min_clearance_m",
            "contact",
            "solve_time_us",
            "sqp_iterations_mean",
            "fallbacks",
        ];
        expected.sort_unstable();
        assert_eq!(keys, expected);
        let mut st: Vec<&str> = run["solve_time_us"]
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        st.sort_unstable();
        assert_eq!(st, ["max", "median", "p95"]);
        assert_eq!(run["scenario"], "hand");
        assert_eq!(run["steps"], 4);
        assert_eq!(run["contact"], false);
        assert_eq!(run["rms_tracking_error_m"], 2.5);
        assert_eq!(run["solve_time_us"]["median"], 25.0);
        assert_eq!(run["fallbacks"], 2);
        // Infinite clearance (no obstacles) becomes null.
        assert!(list[1]["min_clearance_m"].is_null());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn plots_are_written_with_axis_labels() {
        let dir = test_dir("plots");
        let trace = synthetic_trace("obstacle-on-path", "fuzzy", 40, true);
        let plots = write_plots(&dir, &trace).unwrap();
        assert_eq!(plots.len(), 5);
        let expected: [&[&str]; 5] = [
            &["joint angle q [deg]", "time t [s]", "q1", "q4"],
            &["input voltage V [V]", "time t [s]", "V1", "V4"],
            &[
                "x [m]",
                "y [m]",
                "z [m]",
                "x-y projection",
                "x-z projection",
                "y-z projection",
                "end-effector",
                "reference path",
                "obstacle (t = 0)",
                "obstacle at t = 19.5 s",
            ],
            &["weight Q", "weight R", "time t [s]"],
            &["tracking error [mm]", "clearance [m]", "time t [s]"],
        ];
        for (p, labels) in plots.iter().zip(expected) {
            let name = p.file_name().unwrap().to_str().unwrap();
            assert!(name.starts_with("obstacle-on-path-fuzzy-"), "{name}");
            assert!(name.ends_with(".svg"));
            let svg = fs::read_to_string(p).unwrap();
            assert!(svg.starts_with("<svg"), "{name}");
            let texts = svg_texts(&svg);
            for l in labels {
                assert!(texts.iter().any(|t| t == l), "{name} lacks {l:?}");
            }
        }
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn index_references_every_plot_and_csv() {
        let dir = test_dir("report");
        let traces = [
            synthetic_trace("obstacles-near-path", "fixed", 30, false),
            synthetic_trace("obstacles-near-path", "fuzzy", 30, false),
            synthetic_trace("obstacles-near-path", "fuzzy", 20, true),
        ];
        let files = write_report(&dir, &traces).unwrap();
        assert_eq!(files.runs.len(), 3);
        let html = fs::read_to_string(&files.index_html).unwrap();
        for run in &files.runs {
            assert!(run.csv.is_file());
            let csv = run.csv.file_name().unwrap().to_str().unwrap();
            assert!(html.contains(&format!("href=\"{csv}\"")), "{csv}");
            for p in &run.plots {
                assert!(p.is_file());
                let name = p.file_name().unwrap().to_str().unwrap();
                assert!(html.contains(&format!("src=\"{name}\"")), "{name}");
            }
        }
        // Duplicate scenario/scheduler got a distinct name.
        assert!(
            files.runs[2]
                .csv
                .ends_with("obstacles-near-path-fuzzy-2.csv")
        );
        assert!(html.contains("href=\"summary.json\""));
        let v: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(&files.summary_json).unwrap()).unwrap();
        assert_eq!(v["runs"].as_array().unwrap().len(), 3);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn table_has_all_columns_and_aligned_lines() {
        let runs = [
            RunSummary::from_trace(&hand_trace()),
            RunSummary::from_trace(&synthetic_trace("a-long-scenario-name", "fuzzy", 5, false)),
        ];
        let table = format_table(&runs);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines.len(), 4);
        for c in &COLUMNS[..NUM_COLUMNS] {
            assert!(lines[0].contains(c), "{c}");
        }
        assert!(lines[2].starts_with("hand "));
        assert!(lines[2].contains("2500.00")); // RMS 2.5 m in mm
        assert!(lines[2].contains(" no "));
        let width = lines[1].chars().count();
        assert!(lines.iter().all(|l| l.chars().count() <= width));
    }

    #[test]
    fn tick_labels_have_no_negative_zero() {
        let f = tick_formatter(1.2);
        assert_eq!(f(&-0.00001), "0.0");
        assert_eq!(f(&-0.2), "-0.2");
        assert_eq!(tick_formatter(50.0)(&10.0), "10");
        assert_eq!(tick_formatter(0.05)(&0.005), "0.005");
    }

    #[test]
    fn slug_and_href() {
        assert_eq!(slug("Obstacle on path", "fuzzy"), "obstacle-on-path-fuzzy");
        assert_eq!(slug("--a__b--", ""), "a-b");
        assert_eq!(slug("", ""), "run");
        let d = Path::new("/tmp/out");
        assert_eq!(href(d, &d.join("a b.svg")), "a%20b.svg");
        assert_eq!(href(d, Path::new("sub/x.csv")), "sub/x.csv");
    }

    #[test]
    fn report_for_four_runs_is_fast() {
        let dir = test_dir("speed");
        let traces: Vec<RunTrace> = [
            ("obstacles-near-path", "fixed"),
            ("obstacles-near-path", "fuzzy"),
            ("obstacle-on-path", "fixed"),
            ("obstacle-on-path", "fuzzy"),
        ]
        .iter()
        .map(|(s, k)| synthetic_trace(s, k, 110, true))
        .collect();
        let start = std::time::Instant::now();
        write_report(&dir, &traces).unwrap();
        let elapsed = start.elapsed();
        // Generous bound: debug builds on a slow CI machine.
        assert!(elapsed.as_secs_f64() < 5.0, "{elapsed:?}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
