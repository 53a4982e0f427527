//! File names and links of the report's files.

use std::fmt::Write as _;
use std::path::Path;

/// File-name slug of a run: scenario and scheduler, lower case, every run of
/// characters other than ASCII letters and digits replaced by one `-`.
pub(super) fn slug(scenario: &str, scheduler: &str) -> String {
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

/// percent-encoding of unsafe bytes.
pub(super) fn href(dir: &Path, path: &Path) -> String {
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
