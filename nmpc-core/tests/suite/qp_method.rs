//! The choice of multiple shooting's QP solver: the Riccati QP takes terms
//! of the previous input, settings that demand it where it does not apply
//! are refused by name, and the automatic choice falls back to Clarabel.

use crate::common::{CartPole, SwingUpCost};
use nmpc_core::nalgebra::SVector;
use nmpc_core::{
    Bounds, Controller, Cost, Fixed, Formulation, Number, QpMethod, Settings, Softening, Stage,
};

/// The swing-up cost plus a penalty on input moves (it reads `u_prev`).
#[derive(Clone, Copy)]
struct Smooth;

impl Cost<4, 1> for Smooth {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 1>, w: &()) -> D {
        let du = s.u[0] - s.u_prev[0];
        SwingUpCost.stage(s, w) + du * du * 1e-2
    }
}

fn settings(nc: usize, qp: QpMethod) -> Settings {
    Settings::builder()
        .prediction_horizon(20)
        .control_horizon(nc)
        .formulation(Formulation::MultipleShooting)
        .qp_method(qp)
        .build()
        .expect("valid settings")
}

#[test]
fn riccati_with_single_shooting_is_refused() {
    let err = Settings::builder()
        .qp_method(QpMethod::Riccati)
        .build()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("qp_method") && err.contains("SingleShooting"),
        "{err}"
    );
}

#[test]
fn riccati_with_held_inputs_is_refused() {
    let err = Settings::builder()
        .prediction_horizon(20)
        .control_horizon(5)
        .formulation(Formulation::MultipleShooting)
        .qp_method(QpMethod::Riccati)
        .build()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("qp_method") && err.contains("control_horizon = 5"),
        "{err}"
    );
}

/// Five closed-loop steps of the cart-pole with a move penalty and a hard
/// rate bound, from the given QP method: the inputs and the reports.
fn moves_loop(nc: usize, qp: QpMethod) -> (Vec<f64>, Vec<nmpc_core::Report>) {
    // The swing-up under a rate bound converges slowly: room to converge.
    let mut long = settings(nc, qp);
    long.max_iterations = 100;
    let mut c = Controller::builder(CartPole::EXAMPLE, Smooth, Fixed(()))
        .settings(long)
        .input_bounds(Bounds::symmetric("input", SVector::from([8.0])).expect("bounds"))
        .input_rate_bounds(SVector::from([1.5]), Softening::Hard)
        .expect("valid rate bounds")
        .build()
        .expect("a controller");
    // Off the hanging equilibrium, where the swing-up cost is stationary.
    let mut x = SVector::from([0.5, 0.3, 0.0, 0.0]);
    let (mut inputs, mut reports) = (Vec::new(), Vec::new());
    for k in 0..5 {
        let step = c.step(k as f64 * 0.05, &x).expect("a step");
        inputs.push(step.input[0]);
        reports.push(step.report);
        x = step.predicted_states[0];
    }
    (inputs, reports)
}

/// Input-move penalties and rate bounds keep the stage structure: the
/// Riccati QP solves them (no rescue) and the loop's inputs equal
/// Clarabel's to the SQP's tolerance; the automatic choice takes it.
#[test]
fn previous_input_terms_run_on_the_riccati_qp() {
    let (riccati, reports) = moves_loop(20, QpMethod::Riccati);
    let (clarabel, _) = moves_loop(20, QpMethod::Clarabel);
    for (k, r) in reports.iter().enumerate() {
        assert_eq!(r.qp_rescues, 0, "step {k}: {r:?}");
        assert!(r.status.is_converged(), "step {k}: {r:?}");
    }
    for (k, (a, b)) in riccati.iter().zip(&clarabel).enumerate() {
        assert!((a - b).abs() <= 1e-5, "step {k}: {a} against {b}");
    }
    // The rate bound holds and was in play: the applied inputs move by at
    // most 1.5, and by exactly that at some step.
    let moves: Vec<f64> = riccati.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    assert!(moves.iter().all(|m| *m <= 1.5 + 1e-6), "{riccati:?}");
    assert!(moves.iter().any(|m| (m - 1.5).abs() <= 1e-6), "{riccati:?}");
    assert_eq!(moves_loop(20, QpMethod::Auto).0, riccati);
}

/// Where the Riccati QP does not apply (held inputs), the automatic choice
/// runs Clarabel: its steps equal those of a controller that chose Clarabel.
#[test]
fn automatic_choice_falls_back_to_clarabel() {
    assert_eq!(
        moves_loop(5, QpMethod::Auto).0,
        moves_loop(5, QpMethod::Clarabel).0
    );
}

/// A QP the Riccati interior point gives up on is solved again by Clarabel,
/// and the report counts it: hard cart bounds of +-0.2 m that a start at
/// 1 m cannot meet within the horizon make every QP infeasible.
#[test]
fn riccati_qps_rescued_by_clarabel_are_reported() {
    let inf = f64::INFINITY;
    let run = |qp: QpMethod| {
        let mut hard = settings(20, qp);
        hard.state_bound_softening = Softening::Hard;
        let mut c = Controller::builder(CartPole::EXAMPLE, SwingUpCost, Fixed(()))
            .settings(hard)
            .input_bounds(Bounds::symmetric("input", SVector::from([8.0])).expect("bounds"))
            .state_bounds(
                Bounds::symmetric("state", SVector::from([0.2, inf, inf, inf])).expect("bounds"),
            )
            .build()
            .expect("a controller");
        let step = c
            .step(0.0, &SVector::from([1.0, 0.0, 0.0, 0.0]))
            .expect("a finite state is never an error");
        step.report
    };
    let riccati = run(QpMethod::Riccati);
    assert!(riccati.qp_rescues >= 1, "{riccati:?}");
    assert!(riccati.qp_rescues <= riccati.sqp_iterations, "{riccati:?}");
    let clarabel = run(QpMethod::Clarabel);
    assert_eq!(clarabel.qp_rescues, 0, "{clarabel:?}");
    // Clarabel confirms the verdict: both end the same way.
    assert_eq!(riccati.status, clarabel.status);
}
