//! What every SVG plot of the report shares: the backend, fonts, colours,
//! legends, axis ranges and the time-series panel.

use std::fs;
use std::io;
use std::path::Path;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::trace::{RunTrace, TraceRow};

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
pub(super) type DrawResult<T> = Result<T, DrawingAreaErrorKind<io::Error>>;

pub(super) const FONT: &str = "sans-serif";
pub(super) const CAPTION_SIZE: u32 = 30;
pub(super) const DESC_SIZE: u32 = 22;
pub(super) const LABEL_SIZE: u32 = 19;
pub(super) const LEGEND_SIZE: u32 = 19;

/// Four distinguishable line colours (one per joint).
pub(super) const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];
pub(super) const PATH_COLOR: RGBColor = RGBColor(90, 90, 90);
pub(super) const TRACK_COLOR: RGBColor = RGBColor(31, 119, 180);
pub(super) const OBSTACLE_COLOR: RGBColor = RGBColor(214, 39, 40);
pub(super) const ZERO_COLOR: RGBColor = RGBColor(200, 0, 0);
pub(super) const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);
pub(super) const GRID_LIGHT: RGBColor = RGBColor(240, 240, 240);

pub(super) fn plot_error(e: DrawingAreaErrorKind<io::Error>) -> io::Error {
    io::Error::other(e.to_string())
}

/// Renders an SVG of the given size into memory with `draw` and writes it to
/// `path`.
pub(super) fn render_svg(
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
pub(super) enum Symbol {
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
pub(super) struct Series {
    pub(super) label: String,
    pub(super) color: RGBColor,
    pub(super) points: Vec<(f64, f64)>,
}

/// Estimated width of a text in pixels (the SVG backend has no font
/// metrics; this matches a typical sans-serif face).
pub(super) fn text_width(text: &str, size: u32) -> i32 {
    (f64::from(size) / 1.24 * 0.56 * text.chars().count() as f64).round() as i32
}

/// Draws a legend entry's symbol centred vertically at `y`, starting at `x`
/// and 24 px wide.
pub(super) fn draw_symbol(area: &Area<'_>, symbol: Symbol, x: i32, y: i32) -> DrawResult<()> {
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
pub(super) fn draw_legend(
    area: &Area<'_>,
    items: &[(String, Symbol)],
    row: bool,
) -> DrawResult<()> {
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
pub(super) fn legend_width<'a>(labels: impl IntoIterator<Item = &'a str>) -> u32 {
    let widest = labels
        .into_iter()
        .map(|l| text_width(l, LEGEND_SIZE))
        .max()
        .unwrap_or(0);
    (widest + 56).max(0) as u32
}

/// Tick label formatter for an axis spanning `span`: enough decimals for
/// about ten ticks, and never a "-0".
pub(super) fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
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
pub(super) fn padded_range(values: impl Iterator<Item = f64>, fallback: (f64, f64)) -> (f64, f64) {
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
pub(super) fn time_range(trace: &RunTrace) -> (f64, f64) {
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
pub(super) fn staircase(
    rows: &[TraceRow],
    t_end: f64,
    value: impl Fn(&TraceRow) -> f64,
) -> Vec<(f64, f64)> {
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
pub(super) fn draw_time_panel(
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
