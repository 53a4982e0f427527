//! `summary.json`: the statistics of every run.

use std::fs;
use std::io;
use std::path::Path;

use serde::Serialize;

use crate::trace::RunSummary;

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
