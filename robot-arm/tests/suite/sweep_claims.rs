//! What holds on small samples of the shipped families (closed loops; run in
//! release): on the first three scenarios of the on-path and near-path
//! families, the tuned rule base tracks better than both the paper's rule
//! base and the best fixed R of the tuning run (1.1), and none of the three
//! touches an obstacle. (On the moving and mismatch families the tuned rule
//! base touched in 2 and 1 of 24 scenarios; no claim is made there.)
// The sweep and tuning modules need the `report` feature (on by default).
#![cfg(feature = "report")]

use std::path::Path;

use robot_arm::SchedulerKind;
use robot_arm::family::{Family, Shard};
use robot_arm::sweep::{SweepCase, SweepScheduler, run_all};

fn check(file: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/families")
        .join(file);
    let family = Family::load(&path).unwrap();
    let cases: Vec<SweepCase> = family
        .samples(3, Shard::ALL)
        .unwrap()
        .into_iter()
        .map(|s| SweepCase {
            sample: s.index,
            scenario: s.scenario,
            mismatch: s.mismatch,
        })
        .collect();
    let schedulers = [
        SweepScheduler::fixed_r(1.1),
        SweepScheduler::new(SchedulerKind::FUZZY),
        SweepScheduler::new(SchedulerKind::FUZZY_TUNED),
    ];
    let rows = run_all(&family.name, &cases, &schedulers, || {});
    for case in &cases {
        let of = |label: &str| {
            rows.iter()
                .find(|r| r.sample == case.sample && r.scheduler == label)
                .unwrap()
        };
        let (fixed, paper, tuned) = (of("fixed R=1.1"), of("fuzzy"), of("fuzzy-tuned"));
        for r in [fixed, paper, tuned] {
            assert!(r.ok() && !r.contact && r.min_clearance_m > 0.0, "{r:?}");
        }
        assert!(
            tuned.rms_m < fixed.rms_m,
            "{}: {tuned:?} {fixed:?}",
            case.scenario.name
        );
        assert!(
            tuned.rms_m < paper.rms_m,
            "{}: {tuned:?} {paper:?}",
            case.scenario.name
        );
    }
}

#[test]
fn tuned_fuzzy_tracks_better_without_contact_on_path_obstacles() {
    check("on-path.toml");
}

#[test]
fn tuned_fuzzy_tracks_better_without_contact_near_path_obstacles() {
    check("near-path.toml");
}
