//! One evaluation of the arm's 15-rule Mamdani system (min / min / max,
//! exact centroid), inside the boundary region where the rules are used.

use criterion::{Criterion, criterion_group, criterion_main};
use fuzzy::{Engine, Integration, fcl};
use robot_arm::weights::ArmWeights;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut engine =
        Engine::new(fcl::load(ArmWeights::FCL).expect("the arm's FCL")).expect("engine");
    // a point where four rules fire with different strengths
    let x = [0.07, -0.03];
    c.bench_function("arm_rules exact centroid", |b| {
        b.iter(|| engine.evaluate(black_box(&x)).expect("evaluates")[0])
    });
    let mut arm = ArmWeights::new().expect("arm");
    c.bench_function("ArmWeights::weights (gate + exact)", |b| {
        b.iter(|| {
            arm.weights(black_box(0.07), black_box(-0.03))
                .expect("weights")
        })
    });
    let mut sampled =
        Engine::new(fcl::load(ArmWeights::FCL).expect("the arm's FCL")).expect("engine");
    sampled
        .set_integration_all(Integration::Sampled { resolution: 1000 })
        .expect("resolution");
    c.bench_function("arm_rules sampled centroid (1000 points)", |b| {
        b.iter(|| sampled.evaluate(black_box(&x)).expect("evaluates")[0])
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
