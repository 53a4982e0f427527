//! The five SVG plots of one run: joints, voltages, path projections,
//! weights, error and clearance.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::naming::slug;
use super::svg::{
    Area, CAPTION_SIZE, DESC_SIZE, DrawResult, FONT, GRID_BOLD, GRID_LIGHT, LABEL_SIZE,
    OBSTACLE_COLOR, PALETTE, PATH_COLOR, Series, Symbol, TRACK_COLOR, draw_legend, draw_time_panel,
    legend_width, padded_range, render_svg, staircase, tick_formatter, time_range,
};
use crate::trace::{ObstacleTrace, RunTrace};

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
pub(super) fn write_plots_as(
    dir: &Path,
    prefix: &str,
    trace: &RunTrace,
) -> io::Result<Vec<PathBuf>> {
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
