//! Scenario families: reproducible draws, exact shards, distributions kept
//! within their bounds, and sweep shards that merge into the whole sweep.
// The sweep and tuning modules need the `report` feature (on by default).
#![cfg(feature = "report")]

use std::path::{Path, PathBuf};

use robot_arm::family::{Family, Shard};
use robot_arm::sweep::{
    Aggregate, SweepCase, SweepScheduler, merge_files, read_rows, run_all, write_rows,
};
use robot_arm::{Scenario, SchedulerKind};

fn family(name: &str) -> Family {
    let file: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/families")
        .join(name);
    Family::load(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()))
}

#[test]
fn every_shipped_family_draws() {
    for name in [
        "near-path.toml",
        "on-path.toml",
        "moving.toml",
        "mismatch.toml",
        "mixed.toml",
    ] {
        let f = family(name);
        let samples = f.samples(6, Shard::ALL).unwrap();
        assert_eq!(samples.len(), 6, "{name}");
        for s in &samples {
            // The TOML loads into the same scenario: the draw is a scenario file.
            let again = Scenario::from_str(&s.toml, "again").unwrap();
            assert_eq!(again.obstacles, s.scenario.obstacles, "{name}");
            assert_eq!(again.path, s.scenario.path, "{name}");
            assert_eq!(again.plant, s.scenario.plant, "{name}");
            assert_eq!(s.scenario.name, format!("{}-{:04}", f.name, s.index));
        }
    }
}

#[test]
fn the_same_seed_draws_the_same_scenarios() {
    let f = family("mixed.toml");
    let a = f.samples(8, Shard::ALL).unwrap();
    let b = f.samples(8, Shard::ALL).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.scenario, y.scenario);
        assert_eq!(x.toml, y.toml);
    }
    let mut other = f.clone();
    other.seed += 1;
    let c = other.samples(8, Shard::ALL).unwrap();
    assert!(
        a.iter()
            .zip(&c)
            .all(|(x, y)| x.scenario.obstacles != y.scenario.obstacles),
        "another seed draws other obstacles"
    );
}

#[test]
fn shards_partition_the_sample_exactly() {
    let f = family("on-path.toml");
    let all = f.samples(11, Shard::ALL).unwrap();
    for count in 1..=4 {
        let mut seen = Vec::new();
        for index in 0..count {
            for s in f.samples(11, Shard { index, count }).unwrap() {
                assert_eq!(s.scenario, all[s.index].scenario, "shard {index}/{count}");
                seen.push(s.index);
            }
        }
        seen.sort_unstable();
        assert_eq!(seen, (0..11).collect::<Vec<_>>(), "{count} shards");
    }
    assert_eq!(Shard::parse("2/5"), Ok(Shard { index: 2, count: 5 }));
    assert!(Shard::parse("5/5").is_err() && Shard::parse("1").is_err());
}

/// The distance from `p` to the path, sampled every millimetre of arc.
fn distance_to_path(s: &Scenario, p: &nalgebra::Vector3<f64>) -> f64 {
    let n = (s.path.length() / 0.001).ceil() as usize;
    (0..=n)
        .map(|i| (s.path.reference(s.path.duration() * i as f64 / n as f64) - p).norm())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn draws_stay_within_the_distributions_bounds() {
    let f = family("mismatch.toml");
    let (c0, c1) = f.obstacles().count.bounds();
    let (r0, r1) = f.obstacles().radius.bounds();
    let (_, off1) = f.obstacles().offset.bounds();
    let (m0, m1) = f.plant().mass_scale.bounds();
    let (f0, f1) = f.plant().friction_scale.bounds();
    let mut counts = std::collections::BTreeSet::new();
    for s in f.samples(30, Shard::ALL).unwrap() {
        let sc = &s.scenario;
        let n = sc.obstacles.len();
        counts.insert(n);
        assert!((c0..=c1).contains(&n));
        for o in &sc.obstacles {
            assert!((r0..=r1).contains(&o.radius), "{}", o.radius);
            let d = distance_to_path(sc, &o.center);
            // sampled path: at most half a millimetre too far
            assert!(d <= off1 + 5e-4, "{}: {d}", sc.name);
        }
        let mass = sc.plant.link_masses[0] / sc.robot.link_masses[0];
        let friction = sc.plant.viscous_friction / sc.robot.viscous_friction;
        assert!((m0 - 1e-12..=m1 + 1e-12).contains(&mass), "{mass}");
        assert!((f0 - 1e-12..=f1 + 1e-12).contains(&friction), "{friction}");
        for k in 1..4 {
            let ratio = sc.plant.link_masses[k] / sc.robot.link_masses[k];
            assert!((ratio - mass).abs() < 1e-9);
        }
        let expected = (mass - 1.0).abs().max((friction - 1.0).abs());
        assert!((s.mismatch - expected).abs() < 1e-9);
        // rectangles of the family's size around the family's centre
        let robot_arm::Path::Polyline(p) = &sc.path else {
            panic!("{}: a rectangle", sc.name)
        };
        let pts = p.points();
        let width = (pts[1] - pts[0]).norm();
        let height = (pts[2] - pts[1]).norm();
        assert!((0.55 - 1e-9..=0.6 + 1e-9).contains(&width), "{width}");
        assert!((0.35 - 1e-9..=0.4 + 1e-9).contains(&height), "{height}");
    }
    assert_eq!(counts.len(), 2, "both counts are drawn in 30 samples");

    let f = family("moving.toml");
    let (v0, v1) = f.obstacles().speed.bounds();
    for s in f.samples(12, Shard::ALL).unwrap() {
        for o in &s.scenario.obstacles {
            let v = o.velocity.norm();
            assert!((v0 - 1e-12..=v1 + 1e-12).contains(&v), "{v}");
        }
    }
}

#[test]
fn a_malformed_family_is_refused_with_the_field() {
    let base = r#"
        name = "x"
        seed = 1
        [base]
        name = "b"
        [base.path]
        kind = "polyline"
        closed = true
        points = [[0.6, -0.3, 0.2], [0.6, 0.3, 0.2], [0.6, 0.3, 0.6], [0.6, -0.3, 0.6]]
        speed = 0.04
    "#;
    for (extra, field) in [
        (
            "[obstacles]\nplacement = \"path\"\nradius = [0.05, 0.01]",
            "obstacles.radius",
        ),
        (
            "[obstacles]\nplacement = \"path\"\nradius = -0.02",
            "obstacles.radius",
        ),
        ("[obstacles]\nplacement = \"box\"", "obstacles.placement"),
        (
            "[plant]\nmass_scale = { normal = [1.0, -0.1], range = [0.5, 1.5] }",
            "plant.mass_scale",
        ),
        ("[path]\nkinds = []", "path.kinds"),
        ("[obstacles]\nalong = [0.5, 1.5]", "obstacles.along"),
    ] {
        let text = format!("{base}\n{extra}\n");
        let e = Family::from_str(&text, "bad.toml").unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(field), "{extra}: {e}");
    }
    let e = Family::from_str(&format!("{base}\n[path]\nsize = 1\n"), "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("size"), "{e}");
    // Every draw refused: obstacles in a box around the shoulder touch the arm.
    let text = format!(
        "max_draws = 5\n{base}\n[obstacles]\nplacement = \"box\"\nbox_min = [0.0, 0.0, 0.05]\nbox_max = [0.0, 0.0, 0.05]\n"
    );
    let e = Family::from_str(&text, "box.toml")
        .unwrap()
        .sample(0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no valid scenario in 5 draws") && e.contains("obstacles[]"),
        "{e}"
    );
}

#[test]
fn merged_shards_give_the_whole_sweeps_aggregate() {
    // Short loops (3 s, six steps) keep the test quick; the merge does not
    // depend on their length.
    let mut f = family("mixed.toml");
    f.name = "merge-test".into();
    let cases: Vec<SweepCase> = f
        .samples(5, Shard::ALL)
        .unwrap()
        .into_iter()
        .map(|mut s| {
            s.scenario.simulation.duration = 3.0;
            SweepCase {
                sample: s.index,
                scenario: s.scenario,
                mismatch: s.mismatch,
            }
        })
        .collect();
    let schedulers = [
        SweepScheduler::new(SchedulerKind::Fixed),
        SweepScheduler::new(SchedulerKind::FUZZY),
    ];
    // Solve times are the only columns that differ between two runs of the
    // same loop: compare without them.
    let untimed = |mut rows: Vec<robot_arm::sweep::RunRow>| {
        for r in &mut rows {
            r.solve_median_us = 0.0;
            r.solve_max_us = 0.0;
        }
        rows
    };
    let whole = untimed(run_all(&f.name, &cases, &schedulers, || {}));
    assert!(whole.iter().all(|r| r.ok() && r.steps == 6), "{whole:?}");
    let dir = std::env::temp_dir().join(format!("sweep-merge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut files = Vec::new();
    for index in (0..3).rev() {
        let shard = Shard { index, count: 3 };
        let part: Vec<SweepCase> = cases
            .iter()
            .filter(|c| shard.contains(c.sample))
            .cloned()
            .collect();
        let rows = untimed(run_all(&f.name, &part, &schedulers, || {}));
        let expected: Vec<_> = whole
            .iter()
            .filter(|r| shard.contains(r.sample))
            .cloned()
            .collect();
        assert_eq!(rows, expected, "shard {index}/3 runs its own samples alike");
        let file = dir.join(format!("runs-{index}-of-3.csv"));
        write_rows(&file, &rows).unwrap();
        files.push(file);
    }
    let merged = merge_files(&files).unwrap();
    assert_eq!(merged.len(), whole.len());
    assert_eq!(Aggregate::from_rows(&merged), Aggregate::from_rows(&whole));
    let aggregate = Aggregate::from_rows(&whole);
    assert_eq!((aggregate.samples, aggregate.runs), (5, 10));
    // the rows read back exactly
    let file = dir.join("whole.csv");
    write_rows(&file, &whole).unwrap();
    assert_eq!(read_rows(&file).unwrap(), whole);
    // a shard given twice is refused
    let twice = [files[0].clone(), files[0].clone()];
    let e = merge_files(&twice).unwrap_err().to_string();
    assert!(e.contains("more than one file"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
