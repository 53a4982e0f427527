//! The trace of one run as CSV.

use std::io;
use std::path::Path;

use crate::trace::RunTrace;

/// The header line of the trace CSV (without the line break).
pub const TRACE_CSV_HEADER: &str = "t,q1,q2,q3,q4,qd1,qd2,qd3,qd4,v1,v2,v3,v4,ee_x,ee_y,ee_z,\
ref_x,ref_y,ref_z,tracking_error,clearance,weight_q,weight_r,objective,sqp_iterations,qp_iterations,\
line_search_trials,step_length,solve_us,status";

/// Writes a run's trace as CSV, one row per control step, after the header
/// [`TRACE_CSV_HEADER`]:
///
/// `t` (s), `q1..q4` (rad), `qd1..qd4` (rad/s), `v1..v4` (V),
/// `ee_x, ee_y, ee_z` (m), `ref_x, ref_y, ref_z` (m), `tracking_error` (m),
/// `clearance` (m), `weight_q`, `weight_r`, `objective`, `sqp_iterations`,
/// `qp_iterations` (interior-point), `line_search_trials`, `step_length`,
/// `solve_us` (µs), `status`.
///
/// The rows are [`crate::trace::TraceRow`]s serialised by the `csv` crate:
/// numbers in their shortest round-trip form (`1.0`, `0.25`, `inf`, `-inf`,
/// `NaN`), fields quoted (RFC 4180) only when they contain a comma, a quote
/// or a line break, lines ending with `\n`.
pub fn write_trace_csv(path: &Path, trace: &RunTrace) -> io::Result<()> {
    // The header is written by hand: the row's arrays (`q`, `ee`, ...) are
    // flattened into several columns, which serde's field names cannot name.
    let mut writer = ::csv::WriterBuilder::new()
        .has_headers(false)
        .from_path(path)?;
    writer.write_record(TRACE_CSV_HEADER.split(','))?;
    for row in &trace.rows {
        writer.serialize(row)?;
    }
    writer.flush()
}
