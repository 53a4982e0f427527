//! `--convexification auto|clip|mirror` for the examples' command lines.

use nmpc_core::Convexification;

/// Parses a `Settings::convexification` by its scenario-file name.
pub fn parse(s: &str) -> Result<Convexification, String> {
    match s {
        "auto" => Ok(Convexification::Auto),
        "clip" => Ok(Convexification::Clip),
        "mirror" => Ok(Convexification::Mirror),
        _ => Err(format!("{s:?}: give auto, clip or mirror")),
    }
}

/// The scenario-file name of `c`.
pub fn name(c: Convexification) -> &'static str {
    match c {
        Convexification::Clip => "clip",
        Convexification::Mirror => "mirror",
        _ => "auto",
    }
}
