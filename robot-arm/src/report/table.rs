//! The comparison table of the runs: the same columns in the terminal
//! (comfy-table) and in `index.html`.

use comfy_table::presets::UTF8_FULL_CONDENSED;
use comfy_table::{CellAlignment, ContentArrangement, Table};

use crate::trace::RunSummary;

/// Column headers shared by the terminal table and the HTML table.
pub const COLUMNS: [&str; NUM_COLUMNS] = [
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

/// The number of [`COLUMNS`].
pub const NUM_COLUMNS: usize = 10;

/// Formats a number with `prec` decimals; `n/a` for NaN, `inf`/`-inf`.
pub fn fmt_num(x: f64, prec: usize) -> String {
    if x.is_nan() {
        "n/a".to_string()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        // Never a "-0.00": a value that rounds to zero is zero.
        let s = format!("{x:.prec$}");
        match s.strip_prefix('-') {
            Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
            _ => s,
        }
    }
}

/// The cells of one summary row, in [`COLUMNS`] order: errors and the
/// clearance in mm (2 and 1 decimals), `yes`/`no` for contact, solve times
/// in whole µs, the mean SQP iterations with 2 decimals.
pub fn row_cells(s: &RunSummary) -> [String; NUM_COLUMNS] {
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

/// Formats the runs as a table for the terminal, one line per run, with the
/// [`COLUMNS`] and the cells of [`row_cells`]: text columns left-aligned,
/// `contact` centred, numbers right-aligned, no line wider than the cells need (the table does
/// not wrap to the terminal's width). Every line ends with `\n`.
pub fn format_table(runs: &[RunSummary]) -> String {
    let mut table = Table::new();
    table
        .load_style(UTF8_FULL_CONDENSED)
        .set_content_arrangement(ContentArrangement::Disabled)
        .set_header(COLUMNS);
    for run in runs {
        table.add_row(row_cells(run));
    }
    for (i, column) in table.column_iter_mut().enumerate() {
        column.set_cell_alignment(match i {
            0 | 1 => CellAlignment::Left,
            5 => CellAlignment::Center,
            _ => CellAlignment::Right,
        });
    }
    let mut text = table.to_string();
    text.push('\n');
    text
}
