//! The arm's rule bases behind the gate: outputs within the paper's limits
//! (Q = 10, R = 0 outside the 0.2 m region; 5 <= Q < 10, 0 < R <= 5 inside).
// The sweep and tuning modules need the `report` feature (on by default).
#![cfg(feature = "report")]

use proptest::prelude::*;
use robot_arm::weights::{ArmWeights, FuzzySource};

proptest! {
    #[test]
    fn arm_outputs_within_ranges(d in -0.1f64..0.5, r in -1.0f64..1.0) {
        for source in [FuzzySource::Paper, FuzzySource::Tuned] {
            let mut arm = source.scheduler().unwrap();
            let (q, rr) = arm.weights(d, r).unwrap();
            prop_assert!((5.0..=10.0).contains(&q));
            prop_assert!((0.0..=5.0).contains(&rr));
            if d < ArmWeights::BOUNDARY {
                prop_assert!(q < 10.0 && rr > 0.0, "{source:?} {d} {r}: {q} {rr}");
            } else {
                prop_assert_eq!((q, rr), ArmWeights::OUTSIDE);
            }
        }
    }
}

proptest! {
    /// Any parameters (clamped to [0, 1] by the construction) give a rule
    /// base within the paper's limits; checked on a grid of the region.
    #[test]
    fn tuned_form_stays_within_the_limits(x in proptest::array::uniform10(-0.5f64..1.5)) {
        let base = robot_arm::tuning::rule_base("t", &x).unwrap();
        let mut a = base.scheduler().unwrap();
        for i in 0..=20 {
            for j in 0..=8 {
                let d = 0.2 * i as f64 / 20.0 - 1e-9;
                let v = -0.4 + 0.1 * j as f64;
                let (q, r) = a.weights(d, v).unwrap();
                prop_assert!((5.0..10.0).contains(&q) && r > 0.0 && r <= 5.0, "{x:?} {d} {v}: {q} {r}");
            }
        }
        prop_assert_eq!(a.weights(0.2, 0.0).unwrap(), ArmWeights::OUTSIDE);
    }
}

/// The shipped tuned file, read from disk as a user would.
fn tuned_file() -> String {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("systems/arm_weights_tuned.fcl");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_tuned_file_respects_the_papers_limits() {
    let base = robot_arm::RuleBase::from_fcl("tuned", &tuned_file()).unwrap();
    let system = base.system();
    assert_eq!(system.rule_count(), 15);
    assert_eq!(
        system
            .output_index("Q")
            .map(|i| system.outputs()[i].range()),
        Some((5.0, 10.0))
    );
    assert_eq!(
        system
            .output_index("R")
            .map(|i| system.outputs()[i].range()),
        Some((0.0, 5.0))
    );
    let mut a = base.scheduler().unwrap();
    for i in 0..=200 {
        for j in 0..=30 {
            let d = -0.05 + 0.25 * i as f64 / 200.0;
            let v = -0.3 + 0.6 * j as f64 / 30.0;
            let (q, r) = a.weights(d, v).unwrap();
            if d < 0.2 {
                assert!(
                    (5.0..10.0).contains(&q) && r > 0.0 && r <= 5.0,
                    "{d} {v}: {q} {r}"
                );
            } else {
                assert_eq!((q, r), (10.0, 0.0), "{d} {v}");
            }
        }
    }
}

#[test]
fn the_tuned_system_round_trips_through_the_fcl_writer() {
    let system = fuzzy::fcl::load(&tuned_file()).unwrap();
    let written = fuzzy::fcl::write(&system);
    assert_eq!(fuzzy::fcl::load(&written).unwrap(), system);
    // and it is the file the crate embeds
    assert_eq!(
        fuzzy::fcl::load(robot_arm::weights::TUNED_FCL).unwrap(),
        system
    );
}

#[test]
fn a_scenario_names_its_fuzzy_system() {
    let dir = std::env::temp_dir().join(format!("fuzzy-system-field-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("rules")).unwrap();
    std::fs::write(dir.join("rules/mine.fcl"), robot_arm::weights::PAPER_FCL).unwrap();
    let scenario = |controller: &str| {
        format!(
            "name = \"s\"\n[controller]\n{controller}\n[path]\nkind = \"polyline\"\nclosed = true\n\
             points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2], [0.6, 0.3, 0.6], [0.6, -0.3, 0.6]]\nspeed = 0.04\n"
        )
    };
    let file = dir.join("s.toml");
    std::fs::write(&file, scenario("fuzzy_system = \"rules/mine.fcl\"")).unwrap();
    let s = robot_arm::Scenario::load(&file).unwrap();
    assert_eq!(
        s.controller.scheduler.expect("named").to_string(),
        "fuzzy:mine"
    );
    std::fs::write(&file, scenario("scheduler = \"fuzzy-tuned\"")).unwrap();
    assert_eq!(
        robot_arm::Scenario::load(&file)
            .unwrap()
            .controller
            .scheduler,
        Some(robot_arm::SchedulerKind::FUZZY_TUNED)
    );
    std::fs::write(
        &file,
        scenario("scheduler = \"fixed\"\nfuzzy_system = \"rules/mine.fcl\""),
    )
    .unwrap();
    let e = robot_arm::Scenario::load(&file).unwrap_err().to_string();
    assert!(
        e.contains("controller.fuzzy_system") && e.contains("\"fixed\""),
        "{e}"
    );
    std::fs::write(&file, scenario("fuzzy_system = \"rules/missing.fcl\"")).unwrap();
    let e = robot_arm::Scenario::load(&file).unwrap_err().to_string();
    assert!(
        e.contains("controller.fuzzy_system") && e.contains("missing.fcl"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
