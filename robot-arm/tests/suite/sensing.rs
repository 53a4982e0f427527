//! Obstacles the controller knows only through measurements
//! (`[obstacle_sensing]`): an exact, immediate sensor of a fixed obstacle
//! changes nothing; the shipped measured scenario keeps clear and tracks
//! close to the run that knows the obstacle's motion; bad sections are
//! refused naming the field.

use std::path::{Path, PathBuf};

use robot_arm::{RunSummary, Scenario, SchedulerKind, run_scenario};

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

fn text(name: &str) -> String {
    std::fs::read_to_string(shipped(name)).expect("a shipped scenario")
}

fn run(s: &Scenario, kind: &SchedulerKind) -> RunSummary {
    let trace = run_scenario(s, kind, |_, _| {}).unwrap_or_else(|e| panic!("{}: {e}", s.name));
    RunSummary::from_trace(&trace)
}

#[test]
fn an_exact_immediate_sensor_of_fixed_obstacles_changes_nothing() {
    // The paper's fixed obstacles, measured without noise or delay: the
    // belief is the truth at every step, so the loop is the known one, step
    // for step.
    let base = text("obstacles-near-path.toml");
    let known = Scenario::from_str(&base, "known").unwrap();
    let measured = Scenario::from_str(
        &format!(
            "{base}\n[obstacle_sensing]\nposition_noise = 0.0\ndelay_samples = 0\nvelocity_window = 1\n"
        ),
        "measured",
    )
    .unwrap();
    assert!(measured.obstacle_sensing.is_some());
    for kind in [
        SchedulerKind::Fixed,
        SchedulerKind::from_name("fuzzy").unwrap(),
    ] {
        let a = run_scenario(&known, &kind, |_, _| {}).unwrap();
        let b = run_scenario(&measured, &kind, |_, _| {}).unwrap();
        assert_eq!(a.rows.len(), b.rows.len());
        for (ra, rb) in a.rows.iter().zip(&b.rows) {
            assert_eq!(ra.q, rb.q, "{kind}, t = {}", ra.t);
            assert_eq!(ra.v, rb.v, "{kind}, t = {}", ra.t);
        }
    }
}

#[test]
fn a_measured_moving_obstacle_is_avoided_about_as_well_as_a_known_one() {
    let known = Scenario::load(shipped("moving-obstacle.toml")).unwrap();
    let measured = Scenario::load(shipped("moving-obstacle-measured.toml")).unwrap();
    let sensing = measured
        .obstacle_sensing
        .expect("the shipped file measures");
    assert!(sensing.position_noise > 0.0 && sensing.delay_samples >= 1);
    for kind in [
        SchedulerKind::Fixed,
        SchedulerKind::from_name("fuzzy").unwrap(),
    ] {
        let k = run(&known, &kind);
        let m = run(&measured, &kind);
        assert!(!m.contact, "{kind}: {m:?}");
        assert_eq!(m.fallbacks, 0, "{kind}: {m:?}");
        // Within 15 % of the tracking error with the motion known.
        assert!(
            m.rms_tracking_error_m <= 1.15 * k.rms_tracking_error_m,
            "{kind}: {} against {}",
            m.rms_tracking_error_m,
            k.rms_tracking_error_m
        );
        // Noise reached the controller: the loops differ.
        assert_ne!(m.rms_tracking_error_m, k.rms_tracking_error_m, "{kind}");
    }
}

#[test]
fn bad_sensing_sections_are_refused_naming_the_field() {
    let base = text("moving-obstacle.toml");
    for (section, field) in [
        (
            "position_noise = -0.001\ndelay_samples = 1\nvelocity_window = 4",
            "obstacle_sensing.position_noise",
        ),
        (
            "position_noise = 0.001\ndelay_samples = 1000\nvelocity_window = 4",
            "obstacle_sensing.delay_samples",
        ),
        (
            "position_noise = 0.001\ndelay_samples = 1\nvelocity_window = 0",
            "obstacle_sensing.velocity_window",
        ),
    ] {
        let err = Scenario::from_str(&format!("{base}\n[obstacle_sensing]\n{section}\n"), "bad")
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{err}");
    }
    // An unknown key, with its line.
    let err = Scenario::from_str(
        &format!("{base}\n[obstacle_sensing]\nposition_noise = 0.0\ndelay_samples = 0\nvelocity_window = 1\nlatency = 2\n"),
        "bad",
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("latency") && err.contains("line"), "{err}");
    // Nothing to measure.
    let no_obstacles: String = base
        .lines()
        .filter(|l| {
            !(l.starts_with("[[obstacles]]")
                || l.starts_with("center")
                || l.starts_with("radius =")
                || l.starts_with("velocity"))
        })
        .collect::<Vec<_>>()
        .join("\n");
    let err = Scenario::from_str(
        &format!("{no_obstacles}\n[obstacle_sensing]\nposition_noise = 0.0\ndelay_samples = 0\nvelocity_window = 1\n"),
        "bad",
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("obstacle_sensing") && err.contains("no obstacles"),
        "{err}"
    );
}
