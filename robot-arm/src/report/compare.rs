//! Per scenario, every scheduler that ran: one SVG with their tracking
//! errors, clearances and weights on the same axes, and a table of the
//! differences of their statistics.

use std::io;
use std::path::Path;

use plotters::prelude::RGBColor;

use super::svg::{Series, draw_time_panel, legend_width, render_svg, staircase, time_range};
use crate::trace::{RunSummary, RunTrace};

/// Line colours of the schedulers in a comparison (cycled beyond eight).
const SCHEDULER_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The runs of each scenario: (scenario name, indices of its runs), in the
/// order in which each scenario first appears.
pub fn scenario_groups<'a>(
    scenarios: impl IntoIterator<Item = &'a str>,
) -> Vec<(String, Vec<usize>)> {
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, name) in scenarios.into_iter().enumerate() {
        match groups.iter_mut().find(|(n, _)| n == name) {
            Some((_, runs)) => runs.push(i),
            None => groups.push((name.to_string(), vec![i])),
        }
    }
    groups
}

/// Labels of the runs of one scenario: the scheduler's name, with ` #2`,
/// ` #3`, ... for a scheduler that ran more than once.
fn run_labels<'a>(schedulers: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let mut labels: Vec<String> = Vec::new();
    let mut seen: Vec<&str> = Vec::new();
    for name in schedulers {
        let count = seen.iter().filter(|&&s| s == name).count();
        seen.push(name);
        labels.push(if count == 0 {
            name.to_string()
        } else {
            format!("{name} #{}", count + 1)
        });
    }
    labels
}

/// One statistic of a comparison: its value for each run and each run's
/// difference from the first (the baseline).
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    /// What is compared, with its unit (e.g. `"RMS tracking error [mm]"`).
    pub name: &'static str,
    /// Decimals the page shows.
    pub decimals: usize,
    /// The value of each run, in the order of [`ScenarioComparison::schedulers`].
    pub values: Vec<f64>,
    /// `values[i + 1] - values[0]` for every run after the first.
    pub differences: Vec<f64>,
}

/// The statistics of every run of one scenario side by side.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioComparison {
    /// The scenario's name.
    pub scenario: String,
    /// The runs' labels (scheduler names; the first is the baseline of the
    /// differences).
    pub schedulers: Vec<String>,
    /// The compared statistics: RMS and max tracking error (mm), min
    /// clearance (mm), median and p95 solve time (µs), mean SQP iterations
    /// and fallbacks.
    pub metrics: Vec<Metric>,
}

impl ScenarioComparison {
    /// The comparison of the runs of one scenario (all `runs` should share
    /// it; the first run's scenario names the comparison).
    pub fn new(runs: &[&RunSummary]) -> ScenarioComparison {
        type Get = fn(&RunSummary) -> f64;
        let stats: [(&'static str, usize, Get); 7] = [
            ("RMS tracking error [mm]", 2, |s| {
                s.rms_tracking_error_m * 1e3
            }),
            ("max tracking error [mm]", 2, |s| {
                s.max_tracking_error_m * 1e3
            }),
            ("min clearance [mm]", 1, |s| s.min_clearance_m * 1e3),
            ("median solve time [µs]", 0, |s| s.solve_time_us.median),
            ("p95 solve time [µs]", 0, |s| s.solve_time_us.p95),
            ("mean SQP iterations", 2, |s| s.sqp_iterations_mean),
            ("fallbacks", 0, |s| s.fallbacks as f64),
        ];
        let metrics = stats
            .iter()
            .map(|&(name, decimals, get)| {
                let values: Vec<f64> = runs.iter().map(|s| get(s)).collect();
                let differences = values.iter().skip(1).map(|v| v - values[0]).collect();
                Metric {
                    name,
                    decimals,
                    values,
                    differences,
                }
            })
            .collect();
        ScenarioComparison {
            scenario: runs
                .first()
                .map_or_else(String::new, |s| s.scenario.clone()),
            schedulers: run_labels(runs.iter().map(|s| s.scheduler.as_str())),
            metrics,
        }
    }

    /// One comparison per scenario that ran with two or more schedulers, in
    /// the order of [`scenario_groups`].
    pub fn of_runs(runs: &[RunSummary]) -> Vec<ScenarioComparison> {
        scenario_groups(runs.iter().map(|s| s.scenario.as_str()))
            .into_iter()
            .filter(|(_, idx)| idx.len() >= 2)
            .map(|(_, idx)| {
                ScenarioComparison::new(&idx.iter().map(|&i| &runs[i]).collect::<Vec<_>>())
            })
            .collect()
    }
}

/// Writes the comparison plot of the runs of one scenario: four panels on a
/// common time axis (tracking error in mm, clearance in m with the contact
/// line, weight Q, weight R), one line per run, labelled by scheduler.
pub fn write_comparison_plot(path: &Path, runs: &[&RunTrace]) -> io::Result<()> {
    let labels = run_labels(runs.iter().map(|r| r.scheduler.as_str()));
    let t_range = runs
        .iter()
        .map(|r| time_range(r))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (lo, hi)| {
            (a.min(lo), b.max(hi))
        });
    let t_range = if t_range.0 < t_range.1 {
        t_range
    } else {
        (0.0, 1.0)
    };
    let series = |value: &dyn Fn(&RunTrace) -> Vec<(f64, f64)>| -> Vec<Series> {
        runs.iter()
            .zip(&labels)
            .enumerate()
            .map(|(i, (run, label))| Series {
                label: label.clone(),
                color: SCHEDULER_COLORS[i % SCHEDULER_COLORS.len()],
                points: value(run),
            })
            .collect()
    };
    let error = series(&|r| {
        r.rows
            .iter()
            .map(|row| (row.t, row.tracking_error * 1e3))
            .collect()
    });
    let clearance = series(&|r| r.rows.iter().map(|row| (row.t, row.clearance)).collect());
    let end = t_range.1;
    let weight_q = series(&|r| staircase(&r.rows, end, |row| row.weight_q));
    let weight_r = series(&|r| staircase(&r.rows, end, |row| row.weight_r));
    let scenario = runs.first().map_or("", |r| r.scenario.as_str());
    let lw = legend_width(labels.iter().map(String::as_str).chain(["contact (0)"]));
    render_svg(path, (1100, 1500), |root| {
        let panels = root.split_evenly((4, 1));
        draw_time_panel(
            &panels[0],
            &format!("Tracking error: {scenario}"),
            "tracking error [mm]",
            t_range,
            &error,
            false,
            lw,
        )?;
        draw_time_panel(
            &panels[1],
            &format!("Clearance to obstacles: {scenario}"),
            "clearance [m]",
            t_range,
            &clearance,
            true,
            lw,
        )?;
        draw_time_panel(
            &panels[2],
            &format!("Tracking weight Q: {scenario}"),
            "weight Q",
            t_range,
            &weight_q,
            false,
            lw,
        )?;
        draw_time_panel(
            &panels[3],
            &format!("Obstacle weight R: {scenario}"),
            "weight R",
            t_range,
            &weight_r,
            false,
            lw,
        )
    })
}
