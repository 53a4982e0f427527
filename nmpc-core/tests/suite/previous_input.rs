//! Whether a cost or constraint reads the previous input is found out at
//! the first step when it is not declared: a controller whose parts do not
//! declare it takes the same steps, on the same QP pattern, as one whose
//! parts declare the truth.

use crate::common::{CartPole, SwingUpCost};
use nmpc_core::nalgebra::SVector;
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Fixed, Formulation, Number, Settings, Stage,
};

/// The swing-up cost, with an optional move penalty, declaring whether it
/// reads the previous input as `declared` says.
#[derive(Clone, Copy)]
struct Swing {
    moves: bool,
    declared: Option<bool>,
}

impl Cost<4, 1> for Swing {
    type Weights = ();

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 1>, w: &()) -> D {
        let l = SwingUpCost.stage(s, w);
        if self.moves {
            let du = s.du()[0];
            l + du * du * 1e-2
        } else {
            l
        }
    }

    fn terminal<D: Number>(&self, t: f64, x: &SVector<D, 4>, w: &()) -> D {
        SwingUpCost.terminal(t, x, w)
    }

    fn uses_previous_input(&self) -> Option<bool> {
        self.declared
    }
}

/// A track limit on the cart, optionally widened by the input move.
#[derive(Clone, Copy)]
struct Track {
    moves: bool,
    declared: Option<bool>,
}

impl Constraint<4, 1> for Track {
    fn count(&self) -> usize {
        1
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 1>, out: &mut [D]) {
        out[0] = s.x[0] * s.x[0] - 4.0;
        if self.moves {
            out[0] += s.du()[0] * 0.01;
        }
    }

    fn uses_previous_input(&self) -> Option<bool> {
        self.declared
    }
}

/// Four steps of the loop: the inputs, and the QP pattern sizes after the
/// first step.
fn run(cost: Swing, track: Track, formulation: Formulation) -> (Vec<f64>, (usize, usize)) {
    let settings = Settings::builder()
        .prediction_horizon(15)
        .control_horizon(15)
        .formulation(formulation)
        .build()
        .expect("valid settings");
    let mut c = Controller::builder(CartPole::EXAMPLE, cost, Fixed(()))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([8.0])).expect("bounds"))
        .constraints(track)
        .build()
        .expect("a controller");
    let mut x = SVector::from([0.5, 0.3, 0.0, 0.0]);
    let mut inputs = Vec::new();
    let mut sizes = (0, 0);
    for k in 0..4 {
        let step = c.step(k as f64 * 0.05, &x).expect("a step");
        inputs.push(step.input[0]);
        x = step.predicted_states[0];
        if k == 0 {
            sizes = c.qp_pattern_sizes();
        }
    }
    (inputs, sizes)
}

#[test]
fn undeclared_parts_are_found_out() {
    for formulation in [Formulation::SingleShooting, Formulation::MultipleShooting] {
        for (cost_moves, track_moves) in [(false, false), (true, false), (false, true)] {
            let truth = run(
                Swing {
                    moves: cost_moves,
                    declared: Some(cost_moves),
                },
                Track {
                    moves: track_moves,
                    declared: Some(track_moves),
                },
                formulation,
            );
            let found = run(
                Swing {
                    moves: cost_moves,
                    declared: None,
                },
                Track {
                    moves: track_moves,
                    declared: None,
                },
                formulation,
            );
            assert_eq!(
                found, truth,
                "{formulation:?}, cost moves {cost_moves}, track moves {track_moves}"
            );
        }
    }
}

/// The probe makes a difference where it should: multiple shooting's QP
/// without the previous input's blocks is smaller than one with them.
#[test]
fn a_part_that_ignores_the_previous_input_gets_the_smaller_pattern() {
    let track = Track {
        moves: false,
        declared: Some(false),
    };
    let (_, found) = run(
        Swing {
            moves: false,
            declared: None,
        },
        track,
        Formulation::MultipleShooting,
    );
    let (_, assumed) = run(
        Swing {
            moves: false,
            declared: Some(true),
        },
        track,
        Formulation::MultipleShooting,
    );
    assert!(found.0 < assumed.0, "{found:?} against {assumed:?}");
}
