//! The OCP QP solver against Clarabel on a QP shaped like one multiple-shooting
//! SQP iteration of the arm: the shipped scenario's prediction model
//! linearised along a perturbed rollout (so the dynamics rows carry defects),
//! a tracking cost, the voltage box as step bounds, the velocity limits as
//! state bounds, one linearised clearance-like row per stage with a shared
//! soft slack, and an epigraph variable over three max terms per stage.

#[path = "../../nmpc-core/tests/ocp_qp_support/mod.rs"]
mod ocp_qp_support;

use std::path::Path;

use clarabel::solver::SolverStatus;
use nmpc_core::Model;
use nmpc_core::nalgebra::SVector;
use nmpc_core::ocp_qp::{IpmSettings, OcpQp, OcpQpSolver, OcpQpStatus, StageDims};
use ocp_qp_support::{Rng, clarabel_solve, dual_error, primal_error};
use robot_arm::{Scenario, prediction_model};

#[test]
fn arm_linearisation_matches_clarabel() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/obstacles-near-path.toml");
    let scenario = Scenario::load(file).expect("the shipped scenario loads");
    let c = &scenario.controller;
    let params = scenario.robot.clone();
    let model =
        prediction_model(params.clone(), c.sample_time, c.prediction_substeps).expect("model");
    let mut rng = Rng::new(5);
    for n in [10usize, 40] {
        // A rollout under a slowly varying input, then perturbed states.
        let mut xs = vec![scenario.initial_state(); n + 1];
        let mut us = vec![SVector::<f64, 4>::zeros(); n];
        for k in 0..n {
            us[k] =
                SVector::from_fn(|i, _| 0.3 * params.voltage_limit * ((k + i) as f64 * 0.3).sin());
            xs[k + 1] = model.predict(&xs[k], &us[k]);
        }
        for x in xs.iter_mut().skip(1) {
            for i in 0..8 {
                x[i] += 1e-3 * rng.sym();
            }
        }
        // Steps dz from (xs, us): x_0's step is zero. Stage k >= 1 has one
        // clearance row and three max terms (locals: epigraph, shared slack).
        let dims = |k: usize| {
            if k == 0 {
                StageDims::default()
            } else {
                StageDims { rows: 4, locals: 2 }
            }
        };
        let mut qp = OcpQp::<8, 4>::new(n, dims);
        let target = xs[0] + SVector::from_fn(|i, _| if i < 4 { 0.2 } else { 0.0 });
        for k in 0..=n {
            let st = &mut qp.stages[k];
            let (x, u) = (xs[k], if k < n { us[k] } else { SVector::zeros() });
            for i in 0..8 {
                let w = if i < 4 { 100.0 } else { 1.0 };
                st.q_xx[(i, i)] = w;
                st.q_x[i] = w * (x[i] - target[i]);
            }
            if k < n {
                let lin = model.linearize(&x, &u);
                st.a = lin.a;
                st.b = lin.b;
                st.b_offset = lin.next - xs[k + 1];
                for i in 0..4 {
                    st.r_uu[(i, i)] = 1e-2;
                    st.r_u[i] = 1e-2 * u[i];
                    st.u_bounds.lower[i] = -params.voltage_limit - u[i];
                    st.u_bounds.upper[i] = params.voltage_limit - u[i];
                }
            }
            if k > 0 {
                for i in 4..8 {
                    st.x_bounds.lower[i] = -params.velocity_limit - x[i];
                    st.x_bounds.upper[i] = params.velocity_limit - x[i];
                }
                // Clearance-like row: rows_x dz - s <= margin, s >= 0 costs 50.
                st.rows_x[0] = SVector::from_fn(|i, _| if i < 4 { rng.sym() } else { 0.0 });
                st.rows_e[1] = -1.0;
                st.row_bounds.upper[0] = 0.01 * rng.sym();
                st.local_cost[1] = 50.0;
                st.local_bounds.lower[1] = 0.0;
                // Max terms c_i'dz + d_i <= e, cost e.
                st.local_cost[0] = 1.0;
                for r in 1..4 {
                    st.rows_x[r] = SVector::from_fn(|i, _| if i < 4 { rng.sym() } else { 0.0 });
                    st.rows_u[r] = SVector::from_fn(|_, _| 0.1 * rng.sym());
                    st.rows_e[r * 2] = -1.0;
                    st.row_bounds.upper[r] = -0.05 * rng.sym();
                }
            }
        }
        let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
        let status = solver.solve(&qp).expect("valid data");
        let ours = solver.solution();
        let (ref_status, reference) = clarabel_solve(&qp, ours);
        assert!(
            matches!(
                ref_status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            ),
            "N = {n}: Clarabel {ref_status:?}"
        );
        assert_eq!(
            status,
            OcpQpStatus::Solved,
            "N = {n}: {} iterations",
            ours.iterations
        );
        let ep = primal_error(ours, &reference);
        let eo = (ours.objective - reference.objective).abs() / reference.objective.abs().max(1.0);
        let ed = dual_error(ours, &reference);
        eprintln!(
            "arm N = {n}: {} iterations, primal {ep:.1e}, objective {eo:.1e}, duals {ed:.1e}",
            ours.iterations
        );
        // The objective agrees to rounding, but the steps are ill determined
        // along the Hessian's weak directions on the dynamics' null space
        // (loosening Clarabel's tolerances from 1e-12 to 1e-9 moves its
        // solution by about 3e-7 at N = 10), so the primal and dual
        // tolerances are looser at N = 40.
        let (tp, td) = if n <= 10 { (1e-8, 1e-6) } else { (1e-5, 1e-5) };
        assert!(eo <= 1e-10, "N = {n}: objective {eo:e}");
        assert!(ep <= tp, "N = {n}: primal {ep:e}");
        assert!(ed <= td, "N = {n}: duals {ed:e}");
    }
}
