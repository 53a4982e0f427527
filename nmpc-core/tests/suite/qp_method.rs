//! The choice of multiple shooting's QP solver: where the Riccati QP
//! applies, settings and controllers that demand it elsewhere are refused
//! by name, and the automatic choice falls back to Clarabel.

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

#[test]
fn riccati_with_a_cost_that_reads_the_previous_input_is_refused() {
    let built = Controller::builder(CartPole::EXAMPLE, Smooth, Fixed(()))
        .settings(settings(20, QpMethod::Riccati))
        .build();
    let err = built.err().expect("refused").to_string();
    assert!(
        err.contains("qp_method") && err.contains("previous input"),
        "{err}"
    );
}

#[test]
fn riccati_with_rate_bounds_is_refused() {
    let built = Controller::builder(CartPole::EXAMPLE, SwingUpCost, Fixed(()))
        .settings(settings(20, QpMethod::Riccati))
        .input_rate_bounds(SVector::from([50.0]), Softening::Hard)
        .expect("valid rate bounds")
        .build();
    let err = built.err().expect("refused").to_string();
    assert!(err.contains("qp_method") && err.contains("rate"), "{err}");
}

/// Where the Riccati QP does not apply, the automatic choice runs Clarabel:
/// its steps equal those of a controller that chose Clarabel.
#[test]
fn automatic_choice_falls_back_to_clarabel() {
    let run = |qp: QpMethod| {
        let mut c = Controller::builder(CartPole::EXAMPLE, Smooth, Fixed(()))
            .settings(settings(20, qp))
            .input_bounds(Bounds::symmetric("input", SVector::from([8.0])).expect("bounds"))
            .build()
            .expect("a controller");
        let mut x = SVector::<f64, 4>::zeros();
        let mut inputs = Vec::new();
        for k in 0..5 {
            let step = c.step(k as f64 * 0.05, &x).expect("a step");
            inputs.push(step.input[0]);
            x = step.predicted_states[0];
        }
        inputs
    };
    assert_eq!(run(QpMethod::Auto), run(QpMethod::Clarabel));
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
