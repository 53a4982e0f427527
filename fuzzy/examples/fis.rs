//! A command-line evaluator of FCL systems.
//!
//! ```text
//! cargo run --release -p nmpc-fuzzy --example fis -- SYSTEM.fcl < inputs.csv > outputs.csv
//! ```
//!
//! Standard input is CSV: a header naming the system's input variables (in
//! any order, each once), then one row of numbers per evaluation. Standard
//! output is CSV: a header naming the output variables, then one row per
//! input row. Blank lines are skipped. The rows are evaluated in order by
//! one engine (so `DEFAULT := ... | NC` holds values from row to row).
//!
//! On malformed input (a NaN or infinite value included), or an evaluation
//! error (such as no rule firing for an output without a default, or a
//! value that is not finite, named by the engine), a message naming the
//! row goes to standard error, nothing is written to standard output, and
//! the exit status is 1.
//! A usage error or an unreadable system gives status 2.
//!
//! Sizes are bounded before anything is read: the system file by
//! [`fuzzy::limits::MAX_FCL_BYTES`], standard input by [`MAX_INPUT_BYTES`]
//! (read no further than one byte past it, so a pipe is bounded too); above
//! either the message names the limit.

use fuzzy::{Engine, fcl};
use std::fmt::Write as _;
use std::io::{Read, Write};
use std::process::ExitCode;

/// The most bytes of CSV read from standard input: 256 MiB, some ten million
/// rows of two numbers. The input and the output are held whole (nothing is
/// written when a row fails).
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

fn run(path: &str, input: &str) -> Result<String, (u8, String)> {
    // The errors of `read_file` name the file.
    let text = fcl::read_file(path).map_err(|e| (2, e.to_string()))?;
    let system = fcl::load(&text).map_err(|e| (2, format!("{path}: {e}")))?;
    let mut engine = Engine::new(system).map_err(|e| (2, format!("{path}: {e}")))?;
    let inputs: Vec<String> = engine
        .system()
        .inputs()
        .iter()
        .map(|v| v.name().to_string())
        .collect();
    let outputs: Vec<String> = engine
        .system()
        .outputs()
        .iter()
        .map(|v| v.name().to_string())
        .collect();

    let mut lines = input
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((header_line, header)) = lines.next() else {
        return Err((
            1,
            "input: empty, expected a header naming the input variables".into(),
        ));
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut column_of = vec![usize::MAX; inputs.len()];
    for (c, name) in names.iter().enumerate() {
        let Some(i) = inputs.iter().position(|v| v == name) else {
            return Err((
                1,
                format!(
                    "header (line {}), column {}: `{name}` is not an input variable (inputs: {})",
                    header_line + 1,
                    c + 1,
                    inputs.join(", ")
                ),
            ));
        };
        if column_of[i] != usize::MAX {
            return Err((
                1,
                format!("header (line {}): `{name}` appears twice", header_line + 1),
            ));
        }
        column_of[i] = c;
    }
    if let Some(i) = column_of.iter().position(|&c| c == usize::MAX) {
        return Err((
            1,
            format!(
                "header (line {}): input `{}` is missing",
                header_line + 1,
                inputs[i]
            ),
        ));
    }

    let mut out = outputs.join(",");
    out.push('\n');
    let mut x = vec![0.0; inputs.len()];
    let mut fields: Vec<f64> = Vec::with_capacity(names.len());
    for (row, (line_no, line)) in lines.enumerate() {
        let row = row + 1;
        let line_no = line_no + 1;
        fields.clear();
        let parts: Vec<&str> = line.split(',').map(str::trim).collect();
        if parts.len() != names.len() {
            return Err((
                1,
                format!(
                    "row {row} (line {line_no}): expected {} fields, found {}",
                    names.len(),
                    parts.len()
                ),
            ));
        }
        for (c, p) in parts.iter().enumerate() {
            let v: f64 = p.parse().map_err(|_| {
                (
                    1,
                    format!(
                        "row {row} (line {line_no}), column {} (`{}`): `{p}` is not a number",
                        c + 1,
                        names[c]
                    ),
                )
            })?;
            fields.push(v);
        }
        for (i, &c) in column_of.iter().enumerate() {
            x[i] = fields[c];
        }
        let y = engine
            .evaluate(&x)
            .map_err(|e| (1, format!("row {row} (line {line_no}): {e}")))?;
        for (j, v) in y.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    Ok(out)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 1 || args[0].starts_with('-') {
        eprintln!("usage: fis SYSTEM.fcl < inputs.csv > outputs.csv");
        return ExitCode::from(2);
    }
    let mut input = String::new();
    if let Err(e) = std::io::stdin()
        .take(MAX_INPUT_BYTES + 1)
        .read_to_string(&mut input)
    {
        eprintln!("fis: standard input: {e}");
        return ExitCode::from(1);
    }
    if input.len() as u64 > MAX_INPUT_BYTES {
        eprintln!(
            "fis: standard input: more than the limit of {MAX_INPUT_BYTES} bytes (MAX_INPUT_BYTES)"
        );
        return ExitCode::from(1);
    }
    match run(&args[0], &input) {
        Ok(out) => {
            let mut stdout = std::io::stdout().lock();
            if stdout
                .write_all(out.as_bytes())
                .and_then(|()| stdout.flush())
                .is_err()
            {
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err((code, msg)) => {
            eprintln!("fis: {msg}");
            ExitCode::from(code)
        }
    }
}
