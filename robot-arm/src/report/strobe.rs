//! The stroboscopic still of a run: the arm drawn every few seconds along
//! its path, as the paper's figures show it, in an oblique view and from
//! above.

use std::io;
use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::svg::{
    Area, CAPTION_SIZE, DESC_SIZE, DrawResult, FONT, LEGEND_SIZE, OBSTACLE_COLOR, PATH_COLOR,
    Symbol, TRACK_COLOR, draw_legend, render_svg,
};
use crate::trace::RunTrace;

/// The arm's colour at the first and at the last pose drawn (the poses in
/// between blend from one to the other, so time reads as lightness).
const EARLY: RGBColor = RGBColor(170, 190, 215);
const LATE: RGBColor = RGBColor(20, 50, 110);
const HIGHLIGHT: RGBColor = RGBColor(230, 0, 40);

/// An orthographic camera: azimuth about the vertical axis and elevation
/// above the x-y plane, rad.
#[derive(Clone, Copy, Debug)]
pub(super) struct Camera {
    azimuth: f64,
    elevation: f64,
}

impl Camera {
    /// The oblique view of the still (and the 3-D view's start).
    pub(super) const OBLIQUE: Camera = Camera {
        azimuth: -0.61,
        elevation: 0.44,
    };
    /// Looking down the z axis, x to the right and y up.
    pub(super) const TOP: Camera = Camera {
        azimuth: -std::f64::consts::FRAC_PI_2,
        elevation: std::f64::consts::FRAC_PI_2,
    };

    /// Screen coordinates (right, up) and depth (larger is farther) of a
    /// world point, m.
    pub(super) fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let (sa, ca) = self.azimuth.sin_cos();
        let (se, ce) = self.elevation.sin_cos();
        let right = -sa * p[0] + ca * p[1];
        let up = -se * ca * p[0] - se * sa * p[1] + ce * p[2];
        let toward_camera = ce * ca * p[0] + ce * sa * p[1] + se * p[2];
        (right, up, -toward_camera)
    }
}

/// The times of the poses drawn: every `interval` seconds from the first
/// row, where the interval is the round step (1, 2 or 5 times a power of
/// ten) that gives about eight poses; the last row is added when it is not
/// close to the last pose.
pub(super) fn strobe_rows(trace: &RunTrace) -> (f64, Vec<usize>) {
    let (Some(first), Some(last)) = (trace.rows.first(), trace.rows.last()) else {
        return (0.0, Vec::new());
    };
    let span = last.t - first.t;
    if span <= 0.0 {
        return (0.0, vec![0]);
    }
    let raw = span / 8.0;
    let magnitude = 10f64.powf(raw.log10().floor());
    let interval = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * magnitude);
    let mut rows = Vec::new();
    let mut next = first.t;
    for (i, r) in trace.rows.iter().enumerate() {
        if r.t + 1e-9 >= next {
            rows.push(i);
            next += interval;
        }
    }
    let n = trace.rows.len() - 1;
    if rows
        .last()
        .is_some_and(|&i| last.t - trace.rows[i].t > 0.4 * interval)
    {
        rows.push(n);
    }
    (interval, rows)
}

fn blend(a: RGBColor, b: RGBColor, s: f64) -> RGBColor {
    let mix = |x: u8, y: u8| (f64::from(x) + s * (f64::from(y) - f64::from(x))).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Something to draw, at its depth (painter's algorithm: farthest first).
enum Shape {
    /// A link: its ends on screen (m), colour, stroke width (px).
    Link([(f64, f64); 2], RGBColor, u32),
    /// A joint: centre on screen (m), colour, radius (px).
    Joint((f64, f64), RGBColor, u32),
    /// An obstacle: centre on screen and radius (m), opacity (0..1), and
    /// whether it is the one of least clearance (drawn as a red ring).
    Sphere((f64, f64), f64, f64, bool),
}

/// Draws one view of the still into `area`.
fn draw_view(area: &Area<'_>, trace: &RunTrace, camera: Camera, title: &str) -> DrawResult<()> {
    let area = area.titled(title, (FONT, DESC_SIZE + 2))?;
    let (_, rows) = strobe_rows(trace);
    let least = trace.least_clearance();
    let proj = |p: [f64; 3]| camera.project(p);

    // Fit everything into the area with equal scaling.
    let mut points: Vec<(f64, f64, f64)> = Vec::new();
    points.extend(trace.path.iter().map(|&p| {
        let q = proj(p);
        (q.0, q.1, 0.0)
    }));
    for &i in &rows {
        for p in trace.joint_positions(&trace.rows[i]) {
            let q = proj(p);
            points.push((q.0, q.1, 0.0));
        }
    }
    for o in &trace.obstacles {
        for &i in &rows {
            let q = proj(o.center_at(trace.rows[i].t));
            points.push((q.0, q.1, o.radius));
        }
    }
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y, r) in &points {
        x0 = x0.min(x - r);
        x1 = x1.max(x + r);
        y0 = y0.min(y - r);
        y1 = y1.max(y + r);
    }
    if !(x0 < x1 && y0 < y1) {
        return Ok(());
    }
    let (w, h) = area.dim_in_pixel();
    let margin = 30.0;
    let scale =
        ((f64::from(w) - 2.0 * margin) / (x1 - x0)).min((f64::from(h) - 2.0 * margin) / (y1 - y0));
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let px = |x: f64, y: f64| -> (i32, i32) {
        (
            (f64::from(w) / 2.0 + (x - cx) * scale).round() as i32,
            (f64::from(h) / 2.0 - (y - cy) * scale).round() as i32,
        )
    };

    // The path and the end-effector's track lie beneath everything else.
    let path: Vec<(i32, i32)> = trace
        .path
        .iter()
        .map(|&p| {
            let q = proj(p);
            px(q.0, q.1)
        })
        .collect();
    area.draw(&PathElement::new(path, PATH_COLOR.stroke_width(2)))?;
    let track: Vec<(i32, i32)> = trace
        .rows
        .iter()
        .map(|r| {
            let q = proj(r.ee);
            px(q.0, q.1)
        })
        .collect();
    area.draw(&PathElement::new(
        track,
        TRACK_COLOR.mix(0.8).stroke_width(2),
    ))?;

    let mut shapes: Vec<(f64, Shape)> = Vec::new();
    for o in &trace.obstacles {
        let times: Vec<f64> = if o.is_moving() {
            rows.iter().map(|&i| trace.rows[i].t).collect()
        } else {
            vec![0.0]
        };
        for (k, &t) in times.iter().enumerate() {
            let q = proj(o.center_at(t));
            let fade = if times.len() > 1 {
                0.25 + 0.75 * k as f64 / (times.len() - 1) as f64
            } else {
                1.0
            };
            shapes.push((q.2, Shape::Sphere((q.0, q.1), o.radius, fade, false)));
        }
    }
    if let Some(l) = least {
        let o = &trace.obstacles[l.clearance.obstacle];
        let q = proj(o.center_at(l.t));
        shapes.push((q.2 - 1e-6, Shape::Sphere((q.0, q.1), o.radius, 1.0, true)));
    }
    let mut poses: Vec<(usize, bool)> = rows.iter().map(|&i| (i, false)).collect();
    if let Some(l) = least {
        poses.push((l.row, true));
    }
    for (k, &(i, is_least)) in poses.iter().enumerate() {
        let s = if rows.len() > 1 {
            k.min(rows.len() - 1) as f64 / (rows.len() - 1) as f64
        } else {
            1.0
        };
        let color = if is_least {
            LATE
        } else {
            blend(EARLY, LATE, s)
        };
        let joints = trace.joint_positions(&trace.rows[i]).map(proj);
        for link in 0..4 {
            let (a, b) = (joints[link], joints[link + 1]);
            let hot = is_least && least.is_some_and(|l| l.clearance.link == link + 1);
            let (c, width) = if hot { (HIGHLIGHT, 6) } else { (color, 4) };
            shapes.push((
                0.5 * (a.2 + b.2),
                Shape::Link([(a.0, a.1), (b.0, b.1)], c, width),
            ));
        }
        for j in &joints[1..] {
            shapes.push((j.2 - 1e-4, Shape::Joint((j.0, j.1), color, 4)));
        }
    }
    shapes.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (_, shape) in &shapes {
        match shape {
            Shape::Link([a, b], c, width) => {
                area.draw(&PathElement::new(
                    [px(a.0, a.1), px(b.0, b.1)],
                    c.stroke_width(*width),
                ))?;
            }
            Shape::Joint(p, c, r) => {
                area.draw(&Circle::new(px(p.0, p.1), *r, c.filled()))?;
            }
            Shape::Sphere(p, radius, fade, hot) => {
                let r = (radius * scale).round() as i32;
                let centre = px(p.0, p.1);
                if *hot {
                    area.draw(&Circle::new(centre, r, HIGHLIGHT.stroke_width(3)))?;
                } else {
                    area.draw(&Circle::new(
                        centre,
                        r,
                        OBSTACLE_COLOR.mix(0.22 * fade).filled(),
                    ))?;
                    area.draw(&Circle::new(
                        centre,
                        r,
                        OBSTACLE_COLOR.mix(*fade).stroke_width(2),
                    ))?;
                }
            }
        }
    }

    // Label the tips of the first and the last pose with their times, the
    // first above and the last below (on a closed path both tips meet).
    let label = |vpos: VPos| {
        TextStyle::from((FONT, LEGEND_SIZE - 2).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, vpos))
    };
    let ends = [
        (rows.first(), VPos::Bottom, -6),
        (rows.last(), VPos::Top, 6),
    ];
    for (row, vpos, dy) in ends {
        let Some(&i) = row else { continue };
        let tip = proj(trace.rows[i].ee);
        let (x, y) = px(tip.0, tip.1);
        area.draw(&Text::new(
            format!("t = {:.0} s", trace.rows[i].t),
            (x + 6, y + dy),
            label(vpos),
        ))?;
        if rows.len() < 2 {
            break;
        }
    }
    Ok(())
}

/// Writes the stroboscopic still of a run as SVG: the arm's links and
/// joints every few seconds (the round interval, 1, 2 or 5 times a power of
/// ten, that gives about eight poses, plus the last row; lighter early,
/// darker late), the
/// reference path, the end-effector's track and the obstacles (moving ones
/// at each pose's time), in an oblique view and from above. The pose of
/// least clearance is added, its closest link and obstacle in red.
pub fn write_strobe(path: &Path, trace: &RunTrace) -> io::Result<()> {
    let (interval, rows) = strobe_rows(trace);
    let title = format!(
        "The arm every {} s: {} ({})",
        super::table::fmt_num(interval, if interval >= 1.0 { 0 } else { 1 }),
        trace.scenario,
        trace.scheduler
    );
    let mut legend = vec![
        ("reference path".to_string(), Symbol::Line(PATH_COLOR, 2)),
        ("end-effector".to_string(), Symbol::Line(TRACK_COLOR, 2)),
        (format!("arm, {} poses", rows.len()), Symbol::Line(LATE, 4)),
    ];
    if !trace.obstacles.is_empty() {
        legend.push(("obstacle".to_string(), Symbol::Ring(OBSTACLE_COLOR)));
        if let Some(l) = trace.least_clearance() {
            legend.push((
                format!(
                    "least clearance {:.1} mm at t = {:.1} s (link {})",
                    l.clearance.distance * 1e3,
                    l.t,
                    l.clearance.link
                ),
                Symbol::Line(HIGHLIGHT, 4),
            ));
        }
    }
    render_svg(path, (1500, 720), |root| {
        let body = root.titled(&title, (FONT, CAPTION_SIZE))?;
        let (legend_area, body) = body.split_vertically(40);
        draw_legend(&legend_area, &legend, true)?;
        let (left, right) = body.split_horizontally(900);
        draw_view(&left, trace, Camera::OBLIQUE, "oblique view")?;
        draw_view(&right, trace, Camera::TOP, "top view (x-y)")
    })
}
