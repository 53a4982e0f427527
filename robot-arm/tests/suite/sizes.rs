//! Every file the crate reads is refused above its size limit before it is
//! read: sparse files one byte above each limit (they take no disk space,
//! and reading one would take seconds and the limit's memory) give an error
//! naming the file, its size and the limit.

use std::path::{Path, PathBuf};

use robot_arm::family::Family;
use robot_arm::input::{MAX_ROWS_BYTES, MAX_RULE_BASE_BYTES, MAX_SCENARIO_BYTES};
use robot_arm::{Error, RuleBase, Scenario};

fn dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("robot-arm-sizes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sparse(name: &str, len: u64) -> PathBuf {
    let path = dir().join(name);
    std::fs::File::create(&path).unwrap().set_len(len).unwrap();
    path
}

/// The error is `TooLarge` for `path` with `len` bytes over `limit`, and its
/// message says so.
fn assert_too_large(err: &Error, path: &Path, len: u64, limit: u64, what: &str) {
    let text = err.to_string();
    match err {
        Error::TooLarge {
            file,
            size,
            limit: l,
            what: w,
        } => {
            assert_eq!(
                (file.as_str(), *size, *l, *w),
                (path.display().to_string().as_str(), Some(len), limit, what),
                "{text}"
            );
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
    for part in [
        path.display().to_string(),
        format!("{len} bytes"),
        format!("limit of {limit} bytes"),
        what.to_string(),
    ] {
        assert!(text.contains(&part), "`{text}` lacks `{part}`");
    }
}

#[test]
fn a_scenario_above_the_limit_is_refused() {
    let path = sparse("big-scenario.toml", MAX_SCENARIO_BYTES + 1);
    let err = Scenario::load(&path).unwrap_err();
    assert_too_large(
        &err,
        &path,
        MAX_SCENARIO_BYTES + 1,
        MAX_SCENARIO_BYTES,
        "scenario",
    );
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_family_and_its_base_above_the_limit_are_refused() {
    let path = sparse("big-family.toml", MAX_SCENARIO_BYTES + 1);
    let err = Family::load(&path).unwrap_err();
    assert_too_large(
        &err,
        &path,
        MAX_SCENARIO_BYTES + 1,
        MAX_SCENARIO_BYTES,
        "scenario family",
    );
    // A small family whose base file is too large.
    let base = sparse("big-base.toml", MAX_SCENARIO_BYTES + 1);
    let family = dir().join("small-family.toml");
    std::fs::write(
        &family,
        "name = \"f\"\nseed = 1\nbase = \"big-base.toml\"\n[path]\nkinds = [\"rectangle\"]\n",
    )
    .unwrap();
    let err = Family::load(&family).unwrap_err();
    assert_too_large(
        &err,
        &base,
        MAX_SCENARIO_BYTES + 1,
        MAX_SCENARIO_BYTES,
        "scenario",
    );
    for file in [path, base, family] {
        std::fs::remove_file(file).unwrap();
    }
}

#[test]
fn a_rule_base_above_the_limit_is_refused() {
    let path = sparse("big.fcl", MAX_RULE_BASE_BYTES + 1);
    let err = RuleBase::load(&path).unwrap_err();
    assert_too_large(
        &err,
        &path,
        MAX_RULE_BASE_BYTES + 1,
        MAX_RULE_BASE_BYTES,
        "rule base",
    );
    // Named by a scenario's `fuzzy_system`: the scenario's error carries it.
    let scenario = dir().join("with-big-system.toml");
    std::fs::write(
        &scenario,
        "name = \"s\"\n[controller]\nfuzzy_system = \"big.fcl\"\n\
         [path]\nkind = \"polyline\"\npoints = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2]]\nspeed = 0.04\n",
    )
    .unwrap();
    let text = Scenario::load(&scenario).unwrap_err().to_string();
    assert!(
        text.contains("fuzzy_system") && text.contains(&format!("limit of {MAX_RULE_BASE_BYTES}")),
        "{text}"
    );
    std::fs::remove_file(&path).unwrap();
    std::fs::remove_file(&scenario).unwrap();
}

#[cfg(feature = "report")]
#[test]
fn rows_above_the_limit_are_refused_by_a_merge() {
    let path = sparse("big-rows.csv", MAX_ROWS_BYTES + 1);
    let err = robot_arm::sweep::merge_files(std::slice::from_ref(&path)).unwrap_err();
    assert_too_large(&err, &path, MAX_ROWS_BYTES + 1, MAX_ROWS_BYTES, "rows");
    std::fs::remove_file(&path).unwrap();
}
