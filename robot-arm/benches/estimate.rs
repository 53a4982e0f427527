//! One extended-Kalman-filter sample on the arm's prediction model (RK4, 5
//! substeps over T = 0.5 s) with the four joint angles measured: the
//! prediction with its exact state Jacobian, then the Joseph-form update.
//! Each iteration starts from the same filter (cloned outside the timing).
//!
//! Run with `cargo bench -p robot-arm --bench estimate`.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nmpc_core::estimate::{ExtendedKalmanFilter, StateSelection};
use nmpc_core::nalgebra::{SMatrix, SVector};
use robot_arm::ArmParams;
use robot_arm::dynamics::prediction_model;

fn bench(c: &mut Criterion) {
    let model = prediction_model(ArmParams::default(), 0.5, 5).expect("model");
    let x = SVector::<f64, 8>::from([-0.46, 1.24, -1.22, -1.22, 0.05, -0.1, 0.2, 0.1]);
    let u = SVector::<f64, 4>::new(10.0, -5.0, 3.0, -2.0);
    let encoders = StateSelection::<8, 4>::leading().expect("selection");
    let filter = ExtendedKalmanFilter::builder(model, encoders)
        .initial_state(x)
        .initial_covariance(SMatrix::<f64, 8, 8>::identity() * 1e-2)
        .process_noise(SMatrix::<f64, 8, 8>::from_diagonal(&SVector::from([
            1e-8, 1e-8, 1e-8, 1e-8, 1e-4, 1e-4, 1e-4, 1e-4,
        ])))
        .measurement_noise(SMatrix::<f64, 4, 4>::identity() * 1e-6)
        .build()
        .expect("filter");
    // Angles near the prediction's, off by a few encoder counts.
    let y = SVector::<f64, 4>::new(-0.43, 1.20, -1.15, -1.19);
    let mut group = c.benchmark_group("arm_estimate");
    group.bench_function("ekf step (predict + update), angles measured", |b| {
        b.iter_batched_ref(
            || filter.clone(),
            |f| black_box(f.step(black_box(&u), black_box(&y)).expect("step")),
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
