//! One linearisation of the arm's prediction model (RK4, 5 substeps over
//! T = 0.5 s): the structured continuous Jacobian carried through the RK4
//! stages (what the model's `linearize` does), against dual numbers over all
//! 12 state and input directions through the whole step, and the plain
//! prediction for scale.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nmpc_core::Model;
use nmpc_core::dual::{jacobian, seed_at};
use nmpc_core::nalgebra::SVector;
use robot_arm::ArmParams;
use robot_arm::dynamics::prediction_model;

fn bench(c: &mut Criterion) {
    let model = prediction_model(ArmParams::default(), 0.5, 5).expect("model");
    let x = SVector::<f64, 8>::from([-0.46, 1.24, -1.22, -1.22, 0.05, -0.1, 0.2, 0.1]);
    let u = SVector::<f64, 4>::new(10.0, -5.0, 3.0, -2.0);
    let mut group = c.benchmark_group("arm_linearize");
    group.bench_function("structured jacobian through rk4", |b| {
        b.iter(|| black_box(model.linearize(black_box(&x), black_box(&u))))
    });
    group.bench_function("dual numbers over 12 directions", |b| {
        b.iter(|| {
            let next = model.predict(
                &seed_at::<8, 12>(black_box(&x), 0),
                &seed_at::<4, 12>(black_box(&u), 8),
            );
            black_box(jacobian(&next))
        })
    });
    group.bench_function("prediction (f64)", |b| {
        b.iter(|| black_box(model.predict(black_box(&x), black_box(&u))))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
