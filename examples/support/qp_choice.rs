//! `--qp auto|clarabel|riccati` and `--qp-accuracy full|adaptive` for the
//! examples' command lines.

// The benchmark reads only the solver's choice.
#![allow(dead_code)]

use nmpc_core::{QpAccuracy, QpMethod};

/// Parses a `Settings::qp_method` by its scenario-file name.
pub fn parse_method(s: &str) -> Result<QpMethod, String> {
    match s {
        "auto" => Ok(QpMethod::Auto),
        "clarabel" => Ok(QpMethod::Clarabel),
        "riccati" => Ok(QpMethod::Riccati),
        _ => Err(format!("{s:?}: give auto, clarabel or riccati")),
    }
}

/// Parses a `Settings::qp_accuracy` by its scenario-file name.
pub fn parse_accuracy(s: &str) -> Result<QpAccuracy, String> {
    match s {
        "full" => Ok(QpAccuracy::Full),
        "adaptive" => Ok(QpAccuracy::Adaptive),
        _ => Err(format!("{s:?}: give full or adaptive")),
    }
}
