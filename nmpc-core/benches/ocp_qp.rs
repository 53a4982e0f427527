//! The Riccati interior-point OCP QP solver against Clarabel on the same
//! arm-sized QP (NX = 8, NU = 4, boxes on the inputs, up to three general
//! rows per stage) for N = 10, 40, 80. Clarabel is set up once; each
//! iteration is one full solve (as the SQP's QP path, which only updates
//! values between solves).
//!
//! Run with `cargo bench -p nmpc-core --bench ocp_qp`.

#[path = "../tests/ocp_qp_support/mod.rs"]
mod ocp_qp_support;

use std::hint::black_box;
use std::time::Duration;

use clarabel::solver::IPSolver;
use criterion::{Criterion, criterion_group, criterion_main};
use nmpc_core::ocp_qp::{IpmSettings, OcpQpSolver, OcpQpStatus};
use ocp_qp_support::{Options, Rng, clarabel_setup, random_qp};

fn ocp_qp(c: &mut Criterion) {
    let o = Options {
        input_boxes: true,
        rows: 3,
        ..Options::default()
    };
    let mut group = c.benchmark_group("ocp_qp_nx8_nu4");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    for n in [10, 40, 80] {
        let mut rng = Rng::new(1000 + n as u64);
        let qp = random_qp::<8, 4>(&mut rng, n, o);
        let mut riccati = OcpQpSolver::new(&qp, IpmSettings::default());
        assert_eq!(riccati.solve(&qp), Ok(OcpQpStatus::Solved));
        let mut clarabel = clarabel_setup(&qp);
        group.bench_function(format!("riccati_n{n}"), |b| {
            b.iter(|| black_box(riccati.solve(black_box(&qp))))
        });
        group.bench_function(format!("clarabel_n{n}"), |b| {
            b.iter(|| {
                clarabel.solver.solve();
                black_box(clarabel.solver.solution.obj_val)
            })
        });
        eprintln!(
            "N = {n}: {} interior-point iterations (Riccati), {} (Clarabel)",
            riccati.solution().iterations,
            clarabel.solver.solution.iterations
        );
    }
    group.finish();
}

criterion_group!(benches, ocp_qp);
criterion_main!(benches);
