//! The Riccati interior-point OCP QP solver against Clarabel on the same QPs
//! written as one sparse problem, and against a dense KKT solve.

use crate::ocp_qp_support::{Options, Rng, clarabel_solve, dual_error, primal_error, random_qp};
use clarabel::solver::SolverStatus;
use nmpc_core::nalgebra::{DMatrix, DVector, SVector};
use nmpc_core::ocp_qp::{IpmSettings, OcpQp, OcpQpSolver, OcpQpStatus};

/// Solves `qp` with both solvers; checks primal and objective to `tol`
/// (relative) and duals to `dual_tol`; returns our iteration count.
fn compare<const NX: usize, const NU: usize>(
    qp: &OcpQp<NX, NU>,
    tol: f64,
    dual_tol: Option<f64>,
    what: &str,
) -> usize {
    let mut solver = OcpQpSolver::new(qp, IpmSettings::default());
    let status = solver.solve(qp).expect("valid data");
    let ours = solver.solution();
    let (ref_status, reference) = clarabel_solve(qp, ours);
    if matches!(ref_status, SolverStatus::PrimalInfeasible) {
        assert_eq!(
            status,
            OcpQpStatus::Infeasible,
            "{what}: Clarabel finds it infeasible"
        );
        eprintln!("{what}: infeasible, {} iterations", ours.iterations);
        return ours.iterations;
    }
    assert_eq!(
        status,
        OcpQpStatus::Solved,
        "{what}: after {} iterations (Clarabel: {ref_status:?})",
        ours.iterations
    );
    assert!(
        matches!(
            ref_status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "{what}: Clarabel {ref_status:?}"
    );
    let ep = primal_error(ours, &reference);
    let eo = (ours.objective - reference.objective).abs() / reference.objective.abs().max(1.0);
    assert!(ep <= tol, "{what}: primal differs by {ep:e}");
    assert!(
        eo <= tol,
        "{what}: objective {} vs {} ({eo:e})",
        ours.objective,
        reference.objective
    );
    if let Some(dt) = dual_tol {
        let ed = dual_error(ours, &reference);
        assert!(ed <= dt, "{what}: duals differ by {ed:e}");
    }
    eprintln!(
        "{what}: {} iterations, primal {ep:.1e}, objective {eo:.1e}",
        ours.iterations
    );
    ours.iterations
}

fn cases<const NX: usize, const NU: usize>(seed: u64, n: usize, o: Options, count: usize) {
    let mut rng = Rng::new(seed);
    // Unstable dynamics over long horizons amplify both solvers' residuals.
    let tol = if o.unstable && n >= 20 { 3e-8 } else { 1e-8 };
    for c in 0..count {
        let qp = random_qp::<NX, NU>(&mut rng, n, o);
        compare(
            &qp,
            tol,
            Some(1e-6),
            &format!("NX {NX} NU {NU} N {n} case {c} {o:?}"),
        );
    }
}

#[test]
fn unconstrained_stable_and_unstable() {
    cases::<3, 1>(1, 5, Options::default(), 3);
    cases::<4, 2>(
        2,
        20,
        Options {
            unstable: true,
            ..Options::default()
        },
        3,
    );
}

#[test]
fn input_boxes() {
    let o = Options {
        input_boxes: true,
        ..Options::default()
    };
    cases::<2, 1>(3, 1, o, 3);
    cases::<4, 2>(4, 15, o, 4);
    cases::<6, 3>(
        5,
        30,
        Options {
            unstable: true,
            ..o
        },
        3,
    );
}

#[test]
fn state_boxes_rows_and_one_sided() {
    let o = Options {
        input_boxes: true,
        state_boxes: true,
        rows: 3,
        one_sided: true,
        ..Options::default()
    };
    cases::<3, 2>(6, 8, o, 4);
    cases::<5, 2>(
        7,
        25,
        Options {
            unstable: true,
            ..o
        },
        3,
    );
    cases::<8, 4>(8, 40, o, 2);
}

/// Stages that read the previous input (cross blocks, rows on it, rate
/// bounds), with boxes, general rows, soft sides and epigraph locals.
#[test]
fn previous_input_blocks() {
    let o = Options {
        previous: true,
        ..Options::default()
    };
    cases::<3, 1>(21, 4, o, 3);
    cases::<4, 2>(22, 20, o, 3);
    let o = Options {
        previous: true,
        input_boxes: true,
        state_boxes: true,
        rows: 3,
        one_sided: true,
        soft: true,
        epigraph: true,
        ..Options::default()
    };
    cases::<3, 2>(23, 8, o, 4);
    cases::<5, 2>(
        24,
        25,
        Options {
            unstable: true,
            ..o
        },
        3,
    );
    cases::<6, 3>(25, 40, o, 2);
}

#[test]
fn epigraph_locals() {
    let o = Options {
        input_boxes: true,
        rows: 2,
        epigraph: true,
        ..Options::default()
    };
    cases::<3, 1>(9, 6, o, 4);
    cases::<8, 4>(10, 20, o, 2);
}

#[test]
fn rows_on_one_state_component() {
    // Rows on one state alone (as softened state bounds become) take a
    // scalar path through the interior point; some share locals.
    // No state boxes: a row that duplicates a box makes the QP degenerate.
    let o = Options {
        input_boxes: true,
        rows: 3,
        epigraph: true,
        unit_rows: true,
        ..Options::default()
    };
    cases::<3, 2>(21, 8, o, 4);
    cases::<8, 4>(22, 30, o, 3);
}

#[test]
fn max_terms_with_a_constant_branch() {
    // A max term's constant branch is a row on the epigraph local alone,
    // with no state or input part (as the arm's cost has).
    let o = Options {
        input_boxes: true,
        rows: 2,
        epigraph: true,
        constant_branches: true,
        ..Options::default()
    };
    cases::<3, 1>(23, 6, o, 4);
    cases::<8, 4>(24, 20, o, 2);
}

#[test]
fn soft_sides() {
    let o = Options {
        input_boxes: true,
        state_boxes: true,
        rows: 3,
        one_sided: true,
        epigraph: true,
        soft: true,
        ..Options::default()
    };
    cases::<4, 2>(11, 10, o, 4);
    cases::<8, 4>(
        12,
        30,
        Options {
            unstable: true,
            ..o
        },
        2,
    );
}

/// Cut short by the iteration limit, a solve that ends within ten times the
/// tolerances reports `AlmostSolved` and returns that iterate: a solution
/// to reduced accuracy, checked against Clarabel's.
#[test]
fn iterates_cut_short_near_the_tolerances_are_almost_solved() {
    let o = Options {
        input_boxes: true,
        state_boxes: true,
        rows: 2,
        epigraph: true,
        ..Options::default()
    };
    let mut rng = Rng::new(31);
    let mut almost = 0;
    for case in 0..6 {
        let qp = random_qp::<4, 2>(&mut rng, 12, o);
        let mut full = OcpQpSolver::new(&qp, IpmSettings::default());
        if full.solve(&qp) != Ok(OcpQpStatus::Solved) {
            continue;
        }
        let (_, reference) = clarabel_solve(&qp, full.solution());
        for limit in 1..full.solution().iterations {
            let settings = IpmSettings {
                max_iterations: limit,
                ..IpmSettings::default()
            };
            let mut short = OcpQpSolver::new(&qp, settings);
            let status = short.solve(&qp).expect("valid data");
            match status {
                OcpQpStatus::AlmostSolved => {
                    almost += 1;
                    // Ten times a stationarity tolerance of 1e-9 over
                    // curvatures of order one.
                    let ep = primal_error(short.solution(), &reference);
                    assert!(ep <= 1e-6, "case {case}, limit {limit}: primal {ep:e}");
                }
                OcpQpStatus::MaxIterations => {}
                other => panic!("case {case}, limit {limit}: {other:?}"),
            }
        }
    }
    eprintln!("{almost} solves cut short ended near the tolerances");
    assert!(almost >= 1, "no solve ended near the tolerances");
}

/// The unconstrained LQ problem against its KKT system solved densely by LU.
#[test]
fn unconstrained_lq_matches_dense_kkt() {
    const NX: usize = 4;
    const NU: usize = 2;
    let n = 12;
    let mut rng = Rng::new(42);
    let qp = random_qp::<NX, NU>(
        &mut rng,
        n,
        Options {
            unstable: true,
            ..Options::default()
        },
    );
    let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
    assert_eq!(solver.solve(&qp), Ok(OcpQpStatus::Solved));
    let ours = solver.solution();
    // Variables: x_1..x_N, then u_0..u_{N-1}; then the multipliers y_k of
    // x_{k+1} - A x_k - B u_k = b_k (+ A_0 x_0).
    let nv = n * (NX + NU);
    let m = n * NX;
    let cx = |k: usize| (k - 1) * NX;
    let cu = |k: usize| n * NX + k * NU;
    let mut kkt = DMatrix::<f64>::zeros(nv + m, nv + m);
    let mut rhs = DVector::<f64>::zeros(nv + m);
    let x0 = qp.initial_state;
    for (k, st) in qp.stages.iter().enumerate() {
        if k > 0 {
            for r in 0..NX {
                rhs[cx(k) + r] = -st.q_x[r];
                for c in 0..NX {
                    kkt[(cx(k) + r, cx(k) + c)] = st.q_xx[(r, c)];
                }
            }
        }
        if k < n {
            let lin = if k == 0 {
                st.s_ux * x0
            } else {
                SVector::zeros()
            };
            for r in 0..NU {
                rhs[cu(k) + r] = -st.r_u[r] - lin[r];
                for c in 0..NU {
                    kkt[(cu(k) + r, cu(k) + c)] = st.r_uu[(r, c)];
                }
                if k > 0 {
                    for c in 0..NX {
                        kkt[(cu(k) + r, cx(k) + c)] = st.s_ux[(r, c)];
                        kkt[(cx(k) + c, cu(k) + r)] = st.s_ux[(r, c)];
                    }
                }
            }
            let row = nv + k * NX;
            let mut b = st.b_offset;
            if k == 0 {
                b += st.a * x0;
            }
            for i in 0..NX {
                let mut put = |col: usize, v: f64| {
                    kkt[(row + i, col)] = v;
                    kkt[(col, row + i)] = v;
                };
                put(cx(k + 1) + i, 1.0);
                for c in 0..NX {
                    if k > 0 {
                        put(cx(k) + c, -st.a[(i, c)]);
                    }
                }
                for c in 0..NU {
                    put(cu(k) + c, -st.b[(i, c)]);
                }
                rhs[row + i] = b[i];
            }
        }
    }
    let sol = kkt.lu().solve(&rhs).expect("the KKT matrix is regular");
    let mut diff: f64 = 0.0;
    let mut size: f64 = 1.0;
    for k in 0..n {
        for i in 0..NX {
            diff = diff.max((ours.stages[k + 1].x[i] - sol[cx(k + 1) + i]).abs());
            size = size.max(sol[cx(k + 1) + i].abs());
            // Hz + g + E'y = 0 against stationarity with +pi'(Ax + Bu + b - x'): pi = -y.
            diff = diff.max((ours.stages[k].dynamics_multiplier[i] + sol[nv + k * NX + i]).abs());
        }
        for i in 0..NU {
            diff = diff.max((ours.stages[k].u[i] - sol[cu(k) + i]).abs());
        }
    }
    assert!(diff <= 1e-10 * size, "differs by {diff:e} (scale {size})");
    assert!(
        ours.iterations <= 2,
        "an equality-constrained QP takes one Newton step, took {}",
        ours.iterations
    );
}

/// Hard bounds that the dynamics cannot meet; then the same bounds soft.
#[test]
fn infeasible_hard_and_its_softened_version() {
    const NX: usize = 2;
    const NU: usize = 1;
    let n = 6;
    let mut rng = Rng::new(13);
    let mut qp = random_qp::<NX, NU>(
        &mut rng,
        n,
        Options {
            input_boxes: true,
            ..Options::default()
        },
    );
    // With |u| <= 1 and stable dynamics the state cannot reach 50 at stage 3.
    for st in &mut qp.stages {
        st.u_bounds.lower[0] = -1.0;
        st.u_bounds.upper[0] = 1.0;
    }
    qp.stages[3].x_bounds.lower[0] = 50.0;
    let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
    assert_eq!(solver.solve(&qp), Ok(OcpQpStatus::Infeasible));
    qp.stages[3].x_bounds.lower_penalty[0] = 5.0;
    let iterations = compare(&qp, 1e-8, Some(1e-6), "softened");
    assert!(iterations > 0);
    assert!(solver.solve(&qp).is_ok());
    assert!(solver.solution().stages[3].x_slacks.lower[0] > 40.0);
    // A violated bound on the fixed initial state.
    qp.stages[0].x_bounds.upper[1] = qp.initial_state[1] - 0.5;
    assert_eq!(solver.solve(&qp), Ok(OcpQpStatus::Infeasible));
}

#[test]
fn degenerate_duplicate_rows_and_equal_bounds() {
    const NX: usize = 3;
    const NU: usize = 2;
    let mut rng = Rng::new(21);
    let o = Options {
        input_boxes: true,
        rows: 2,
        ..Options::default()
    };
    let mut qp = random_qp::<NX, NU>(&mut rng, 8, o);
    // Duplicate every general row of stage 2 into stage 2's local copy: a
    // stage whose two rows are identical and tight.
    let base = qp.stages[2].clone();
    let mut dup = OcpQp::<NX, NU>::new(8, |k| {
        let d = qp.stages[k].dims();
        if k == 2 {
            nmpc_core::ocp_qp::StageDims { rows: 2, locals: 0 }
        } else {
            d
        }
    });
    dup.initial_state = qp.initial_state;
    for (k, st) in qp.stages.iter().enumerate() {
        if k != 2 {
            dup.stages[k] = st.clone();
        }
    }
    let s2 = &mut dup.stages[2];
    let keep_rows = (s2.rows_x.clone(), s2.rows_u.clone(), s2.row_bounds.clone());
    *s2 = base.clone();
    s2.rows_x = keep_rows.0;
    s2.rows_u = keep_rows.1;
    s2.row_bounds = keep_rows.2;
    let row_x = SVector::from([1.0, -0.5, 0.2]);
    let row_u = SVector::from([0.3, 1.0]);
    for r in 0..2 {
        s2.rows_x[r] = row_x;
        s2.rows_u[r] = row_u;
        s2.row_bounds.lower[r] = f64::NEG_INFINITY;
        s2.row_bounds.upper[r] = -0.4;
    }
    // Equal bounds on one input.
    dup.stages[4].u_bounds.lower[1] = 0.05;
    dup.stages[4].u_bounds.upper[1] = 0.05;
    compare(&dup, 1e-8, None, "duplicate rows, equal bounds");
    qp.stages[1].u_bounds.lower[0] = 0.2;
    qp.stages[1].u_bounds.upper[0] = 0.2;
    compare(&qp, 1e-8, None, "equal bounds");
}

/// A bound exactly at the unconstrained optimum: active with zero multiplier.
#[test]
fn weakly_active_bound() {
    const NX: usize = 3;
    const NU: usize = 2;
    let mut rng = Rng::new(31);
    let mut qp = random_qp::<NX, NU>(&mut rng, 10, Options::default());
    let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
    let (_, free) = clarabel_solve(&qp, solver.solution());
    qp.stages[3].u_bounds.upper[0] = free.stages[3].u[0];
    qp.stages[5].x_bounds.lower[1] = free.stages[5].x[1];
    assert_eq!(solver.solve(&qp), Ok(OcpQpStatus::Solved));
    let ours = solver.solution();
    // Degenerate: the primal error goes with the square root of the
    // complementarity, so the tolerance is looser than for the other cases.
    let e = primal_error(ours, &free);
    assert!(e <= 1e-7, "moved by {e:e}");
    let (m1, m2) = (
        ours.stages[3].u_multipliers.upper[0],
        ours.stages[5].x_multipliers.lower[1],
    );
    assert!(
        m1.abs() < 1e-6 && m2.abs() < 1e-6,
        "multipliers {m1:e}, {m2:e}"
    );
}

/// No quadratic cost at all (an LP): bounded by the boxes.
#[test]
fn singular_hessian_bounded_by_boxes() {
    const NX: usize = 3;
    const NU: usize = 2;
    let mut rng = Rng::new(41);
    let mut qp = random_qp::<NX, NU>(
        &mut rng,
        10,
        Options {
            input_boxes: true,
            ..Options::default()
        },
    );
    for st in &mut qp.stages {
        st.q_xx.fill(0.0);
        st.s_ux.fill(0.0);
        st.r_uu.fill(0.0);
        st.x_bounds.lower.fill(-20.0);
        st.x_bounds.upper.fill(20.0);
    }
    compare(&qp, 1e-8, None, "LP");
}

#[test]
fn bad_data_is_refused() {
    let mut rng = Rng::new(51);
    let mut qp = random_qp::<2, 1>(&mut rng, 4, Options::default());
    let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
    qp.stages[1].a[(0, 1)] = f64::NAN;
    assert!(matches!(
        solver.solve(&qp),
        Err(nmpc_core::ocp_qp::OcpQpError::NonFinite {
            stage: 1,
            what: "a"
        })
    ));
    qp.stages[1].a[(0, 1)] = 0.0;
    qp.stages[2].u_bounds.lower[0] = 1.0;
    qp.stages[2].u_bounds.upper[0] = 0.0;
    assert!(matches!(
        solver.solve(&qp),
        Err(nmpc_core::ocp_qp::OcpQpError::Bounds { stage: 2, .. })
    ));
    qp.stages[2].u_bounds.upper[0] = 2.0;
    qp.stages[2].u_bounds.lower_penalty[0] = -1.0;
    assert!(matches!(
        solver.solve(&qp),
        Err(nmpc_core::ocp_qp::OcpQpError::Penalty { stage: 2, .. })
    ));
    let longer = random_qp::<2, 1>(&mut rng, 5, Options::default());
    assert!(matches!(
        solver.solve(&longer),
        Err(nmpc_core::ocp_qp::OcpQpError::Shape { .. })
    ));
}

#[test]
fn invalid_settings_are_refused_by_name() {
    let mut rng = Rng::new(52);
    let qp = random_qp::<2, 1>(&mut rng, 4, Options::default());
    let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
    let base = IpmSettings::default();
    for (settings, field) in [
        (
            IpmSettings {
                tol_stationarity: 0.0,
                ..base
            },
            "tol_stationarity",
        ),
        (
            IpmSettings {
                tol_feasibility: f64::NAN,
                ..base
            },
            "tol_feasibility",
        ),
        (
            IpmSettings {
                tol_complementarity: -1e-9,
                ..base
            },
            "tol_complementarity",
        ),
        (
            IpmSettings {
                step_fraction: 1.0,
                ..base
            },
            "step_fraction",
        ),
        (
            IpmSettings {
                regularization: f64::INFINITY,
                ..base
            },
            "regularization",
        ),
    ] {
        solver.set_settings(settings);
        // By their text: a NaN setting is not equal to itself.
        assert_eq!(format!("{:?}", solver.settings()), format!("{settings:?}"));
        match solver.solve(&qp) {
            Err(nmpc_core::ocp_qp::OcpQpError::Setting { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    // Valid settings again: the same solver solves.
    solver.set_settings(base);
    assert_eq!(solver.solve(&qp), Ok(OcpQpStatus::Solved));
}

#[test]
fn warm_starts_solve_nearby_qps_to_the_same_solutions_in_fewer_iterations() {
    const NX: usize = 4;
    const NU: usize = 2;
    let o = Options {
        input_boxes: true,
        state_boxes: true,
        rows: 2,
        epigraph: true,
        soft: true,
        ..Options::default()
    };
    let mut rng = Rng::new(61);
    let (mut cold_total, mut warm_total, mut solved) = (0, 0, 0);
    for case in 0..20 {
        let mut qp = random_qp::<NX, NU>(&mut rng, 15, o);
        let mut warm = OcpQpSolver::new(&qp, IpmSettings::default());
        // Hard boxes and rows at random may leave no feasible point.
        if warm.solve(&qp) != Ok(OcpQpStatus::Solved) {
            continue;
        }
        // The next QP of a sequence: its linear costs and offsets moved by
        // about a percent.
        for st in &mut qp.stages {
            st.q_x.iter_mut().for_each(|v| *v += 0.01 * rng.sym());
            st.r_u.iter_mut().for_each(|v| *v += 0.01 * rng.sym());
            st.b_offset.iter_mut().for_each(|v| *v += 0.01 * rng.sym());
        }
        let mut cold = OcpQpSolver::new(&qp, IpmSettings::default());
        let status = cold.solve(&qp);
        assert_eq!(warm.solve_warm(&qp), status, "case {case}");
        if status != Ok(OcpQpStatus::Solved) {
            continue;
        }
        solved += 1;
        let (_, reference) = clarabel_solve(&qp, cold.solution());
        // Both starts end within the same tolerances, so the objectives
        // agree to about the complementarity tolerance (1e-13 relative to
        // the costs); the primal, where a side is weakly active, only to
        // about its square root.
        let w = warm.solution();
        let eo = (w.objective - reference.objective).abs() / reference.objective.abs().max(1.0);
        let ep = primal_error(w, &reference);
        assert!(eo <= 1e-10, "case {case}: objective differs by {eo:e}");
        assert!(ep <= 1e-6, "case {case}: primal differs by {ep:e}");
        cold_total += cold.solution().iterations;
        warm_total += warm.solution().iterations;
    }
    eprintln!("{solved} QPs, iterations: cold {cold_total}, warm {warm_total}");
    assert!(solved >= 5, "{solved} pairs solved");
    assert!(
        warm_total < cold_total,
        "cold {cold_total}, warm {warm_total}"
    );
}

#[test]
fn a_warm_start_after_an_infeasible_qp_is_a_cold_start() {
    let mut rng = Rng::new(13);
    let mut qp = random_qp::<2, 1>(
        &mut rng,
        6,
        Options {
            input_boxes: true,
            ..Options::default()
        },
    );
    for st in &mut qp.stages {
        st.u_bounds.lower[0] = -1.0;
        st.u_bounds.upper[0] = 1.0;
    }
    let feasible = qp.clone();
    // With |u| <= 1 and stable dynamics the state cannot reach 50 at stage 3.
    qp.stages[3].x_bounds.lower[0] = 50.0;
    let mut solver = OcpQpSolver::new(&qp, IpmSettings::default());
    assert_eq!(solver.solve(&qp), Ok(OcpQpStatus::Infeasible));
    assert_eq!(solver.solve_warm(&feasible), Ok(OcpQpStatus::Solved));
    let mut cold = OcpQpSolver::new(&feasible, IpmSettings::default());
    assert_eq!(cold.solve(&feasible), Ok(OcpQpStatus::Solved));
    // The same arithmetic from the same start: identical iterates.
    assert_eq!(solver.solution(), cold.solution());
}
