//! One controller step of the arm in the paper's configuration (T = 0.5 s,
//! Np = 5, Nc = 1), on the obstacles-near-path scenario, fixed and fuzzy
//! weights, warm-started as in a closed loop.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use robot_arm::{Scenario, SchedulerKind, build_controller};

fn scenario() -> Scenario {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/obstacles-near-path.toml");
    Scenario::load(file).expect("the shipped scenario loads")
}

fn bench(c: &mut Criterion) {
    let scenario = scenario();
    let x0 = scenario.initial_state();
    for kind in [SchedulerKind::Fixed, SchedulerKind::FUZZY] {
        let mut controller = build_controller(&scenario, &kind).expect("controller");
        // Warm up the plan the way a closed loop would.
        let _ = controller.step(0.0, &x0).expect("step");
        c.bench_function(&format!("arm step, paper configuration, {kind}"), |b| {
            b.iter(|| {
                let step = controller
                    .step(black_box(0.5), black_box(&x0))
                    .expect("step");
                black_box(step.input)
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
