//! fuzzylite's example systems as golden tests.
//!
//! The files (GPL-3.0) are read at test time from
//! `../../shared/testdata/fuzzylite` relative to this crate and never copied
//! into the repository; if that folder is absent the test says so and passes.
//!
//! Each `.fcl` is loaded with [`fuzzy::fcl::load`]. The centroid resolution
//! is not in FCL, so it is taken from the `.fll` file next to it: this test
//! has a minimal FLL reader that extracts only `OutputVariable:` names and
//! their `defuzzifier: <Name> <resolution>` lines. Inputs are regenerated from
//! the grid the README describes (the `.fld` prints them rounded to 9
//! decimals) and checked against the printed ones.
//!
//! Two comparisons per system:
//! 1. fuzzylite conventions + [`Integration::Sampled`] at the `.fll`
//!    resolution: within 1e-8 (the README's tolerance), NaN equal to NaN;
//! 2. [`Integration::Exact`]: within the README's looser bound for exact
//!    integration, 1e-4 x range for continuous terms, range / N for
//!    discontinuous shapes (`Rectangle`). Mean of maximum is reported but
//!    not asserted in exact mode: fuzzylite returns the middle of the *first*
//!    plateau of maximal samples, while the exact mode returns the mean of
//!    the whole maximal set (as MATLAB and scikit-fuzzy do), so Laundry's
//!    `Detergent` differs where two terms are clipped at the same height.
//!
//! Where fuzzylite computes NaN (`takagi-sugeno/approximation` at
//! `inputX = 0`: `sin(0)/0`), this crate refuses the evaluation with
//! [`fuzzy::Error::NonFinite`] naming the output: such a row counts as
//! agreeing when fuzzylite's value of that output is NaN.
//!
//! Expected not to load: `takagi-sugeno/matlab/juggler`, whose output has
//! the empty range `(0 .. 0)` and nine terms all named `out1mf` (fuzzylite
//! silently uses the first); this crate rejects both.

use fuzzy::{Defuzzifier, Engine, Error, Integration, Shape};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/testdata/fuzzylite")
}

fn fcl_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            fcl_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "fcl") {
            out.push(p);
        }
    }
}

/// Minimal FLL reading: `(output name, resolution)` for each output whose
/// defuzzifier line carries an integer resolution.
fn fll_resolutions(text: &str) -> Vec<(String, usize)> {
    let mut out = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        let l = line.trim();
        if let Some(name) = l.strip_prefix("OutputVariable:") {
            current = Some(name.trim().to_string());
        } else if l.starts_with("InputVariable:") || l.starts_with("RuleBlock:") {
            current = None;
        } else if let (Some(name), Some(d)) = (&current, l.strip_prefix("defuzzifier:")) {
            let mut parts = d.split_whitespace();
            let _kind = parts.next();
            if let Some(Ok(n)) = parts.next().map(str::parse::<usize>) {
                out.push((name.clone(), n));
            }
        }
    }
    out
}

struct Fld {
    names: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn read_fld(text: &str) -> Fld {
    let mut lines = text.lines();
    let names = lines
        .next()
        .expect("header")
        .split(' ')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(' ')
                .map(|v| {
                    if v == "nan" {
                        f64::NAN
                    } else {
                        v.parse().expect("a number")
                    }
                })
                .collect()
        })
        .collect();
    Fld { names, rows }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() <= tol
}

struct Outcome {
    name: String,
    rows: usize,
    sampled_max: f64,
    sampled_bad: usize,
    exact_max_rel: f64,
    exact_bad: usize,
    exact_mom_differs: usize,
    refused_where_nan: usize,
}

/// Whether `e` refuses a value that is NaN in fuzzylite's row: a
/// [`Error::NonFinite`] naming an output whose expected value is NaN.
fn refused_where_nan(e: &Error, names: &[String], want: &[f64]) -> bool {
    let Error::NonFinite { what, .. } = e else {
        return false;
    };
    names
        .iter()
        .zip(want)
        .any(|(n, w)| w.is_nan() && what.contains(&format!("output `{n}`")))
}

fn run(path: &Path, dir: &Path) -> Result<Outcome, String> {
    let name = path
        .strip_prefix(dir)
        .unwrap_or(path)
        .with_extension("")
        .display()
        .to_string();
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let system = fuzzy::fcl::load(&text).map_err(|e| format!("cannot load: {e}"))?;
    let fll = std::fs::read_to_string(path.with_extension("fll")).map_err(|e| e.to_string())?;
    let fld =
        read_fld(&std::fs::read_to_string(path.with_extension("fld")).map_err(|e| e.to_string())?);
    let n_in = system.inputs().len();
    let n_out = system.outputs().len();
    assert_eq!(fld.names.len(), n_in + n_out, "{name}: header");
    for (i, v) in system.inputs().iter().enumerate() {
        assert_eq!(fld.names[i], v.name(), "{name}: input order");
    }
    for (j, v) in system.outputs().iter().enumerate() {
        assert_eq!(fld.names[n_in + j], v.name(), "{name}: output order");
    }
    // grid: m values per input, m^n <= 1024
    let mut m = 1usize;
    while (m + 1).pow(n_in as u32) <= 1024 {
        m += 1;
    }
    assert_eq!(fld.rows.len(), m.pow(n_in as u32), "{name}: rows");
    let grid: Vec<Vec<f64>> = (0..fld.rows.len())
        .map(|r| {
            let mut x = vec![0.0; n_in];
            let mut k = r;
            for i in (0..n_in).rev() {
                let (lo, hi) = system.inputs()[i].range();
                x[i] = lo + (k % m) as f64 * (hi - lo) / (m - 1) as f64;
                k /= m;
            }
            x
        })
        .collect();
    for (r, x) in grid.iter().enumerate() {
        for (xi, printed) in x.iter().zip(&fld.rows[r]) {
            assert!((xi - printed).abs() < 1e-9, "{name}: grid row {r}");
        }
    }
    let resolutions = fll_resolutions(&fll);
    // tolerance of the exact mode, per output (README "Expected tolerance")
    let discontinuous = system.outputs().iter().any(|o| {
        o.terms()
            .iter()
            .any(|t| matches!(t.shape(), Shape::Rectangle { .. }))
    });
    let mut exact_tol = Vec::new();
    let mut is_mom = Vec::new();
    let mut sampled = Engine::new(system.clone()).map_err(|e| format!("cannot build: {e}"))?;
    sampled.set_fuzzylite_conventions();
    for (j, o) in system.outputs().iter().enumerate() {
        let (lo, hi) = o.range();
        let res = resolutions.iter().find(|r| r.0 == o.name()).map(|r| r.1);
        if !o.defuzzifier().is_takagi_sugeno() {
            let n = res.ok_or_else(|| format!("no resolution for `{}` in the .fll", o.name()))?;
            sampled
                .set_integration(j, Integration::Sampled { resolution: n })
                .map_err(|e| e.to_string())?;
            exact_tol.push(if discontinuous {
                (hi - lo) / n as f64
            } else {
                1e-4 * (hi - lo)
            });
        } else {
            exact_tol.push(1e-8);
        }
        is_mom.push(o.defuzzifier() == Defuzzifier::MeanOfMaximum);
    }
    let mut exact = Engine::new(system.clone()).map_err(|e| format!("cannot build: {e}"))?;
    exact.set_fuzzylite_conventions();
    let mut out = Outcome {
        name,
        rows: grid.len(),
        sampled_max: 0.0,
        sampled_bad: 0,
        exact_max_rel: 0.0,
        exact_bad: 0,
        exact_mom_differs: 0,
        refused_where_nan: 0,
    };
    let out_names = &fld.names[n_in..];
    for (r, x) in grid.iter().enumerate() {
        let want = &fld.rows[r][n_in..];
        let got = match sampled.evaluate(x) {
            Ok(got) => got,
            Err(e) if refused_where_nan(&e, out_names, want) => {
                out.refused_where_nan += 1;
                continue;
            }
            Err(e) => return Err(format!("row {r}: {e}")),
        };
        for j in 0..n_out {
            if !close(got[j], want[j], 1e-8) {
                if out.sampled_bad < 3 {
                    eprintln!(
                        "  {} row {r} {}: got {} want {}",
                        out.name,
                        fld.names[n_in + j],
                        got[j],
                        want[j]
                    );
                }
                out.sampled_bad += 1;
            } else if !got[j].is_nan() {
                out.sampled_max = out.sampled_max.max((got[j] - want[j]).abs());
            }
        }
        let got = match exact.evaluate(x) {
            Ok(got) => got,
            Err(e) if refused_where_nan(&e, out_names, want) => {
                out.refused_where_nan += 1;
                continue;
            }
            Err(e) => return Err(format!("row {r}: {e}")),
        };
        for j in 0..n_out {
            if is_mom[j] {
                let (lo, hi) = system.outputs()[j].range();
                if !close(got[j], want[j], (hi - lo) / 100.0) {
                    out.exact_mom_differs += 1;
                }
                continue;
            }
            if !close(got[j], want[j], exact_tol[j]) {
                if out.exact_bad < 3 {
                    eprintln!(
                        "  {} (exact) row {r} {}: got {} want {}",
                        out.name,
                        fld.names[n_in + j],
                        got[j],
                        want[j]
                    );
                }
                out.exact_bad += 1;
            } else if !got[j].is_nan() {
                out.exact_max_rel = out
                    .exact_max_rel
                    .max((got[j] - want[j]).abs() / exact_tol[j]);
            }
        }
    }
    Ok(out)
}

#[test]
fn fuzzylite_examples() {
    let dir = data_dir();
    if !dir.is_dir() {
        println!(
            "SKIPPED: fuzzylite golden data not found at {}",
            dir.display()
        );
        return;
    }
    let mut files = Vec::new();
    fcl_files(&dir, &mut files);
    assert!(!files.is_empty(), "no .fcl files under {}", dir.display());
    let mut failed = Vec::new();
    let mut unloadable = Vec::new();
    println!("system: rows, max |sampled - fuzzylite|, max |exact - fuzzylite| / tolerance");
    for f in &files {
        match run(f, &dir) {
            Ok(o) => {
                println!(
                    "{:45} {:5} rows  sampled {:.1e} ({} bad)  exact {:.2} of tol ({} bad)",
                    o.name, o.rows, o.sampled_max, o.sampled_bad, o.exact_max_rel, o.exact_bad
                );
                if o.refused_where_nan > 0 {
                    println!(
                        "{:45} note: {} evaluations refused as not finite where fuzzylite prints nan",
                        "", o.refused_where_nan
                    );
                }
                if o.exact_mom_differs > 0 {
                    println!(
                        "{:45} note: exact mean of maximum (whole maximal set) differs from fuzzylite's \
                         first plateau by > 1% of range in {} row-outputs",
                        "", o.exact_mom_differs
                    );
                }
                if o.sampled_bad > 0 || o.exact_bad > 0 {
                    failed.push(o.name);
                }
            }
            Err(e) => {
                println!("{:45} NOT LOADED: {e}", f.display());
                unloadable.push((f.display().to_string(), e));
            }
        }
    }
    println!(
        "{} systems, {} failed, {} not loaded",
        files.len(),
        failed.len(),
        unloadable.len()
    );
    assert!(failed.is_empty(), "failed: {failed:?}");
    let unexpected: Vec<_> = unloadable
        .iter()
        .filter(|(f, _)| !f.ends_with("juggler.fcl"))
        .collect();
    assert!(unexpected.is_empty(), "not loaded: {unexpected:?}");
}
