//! Multiple shooting's per-stage work on several threads gives the one-thread
//! results bit for bit: each stage's Jacobians, cost model and prediction
//! read that stage's point alone, and the sums over stages stay in order.
//! The loops below exercise every per-stage part: a cost that reads the
//! previous input (its coupling blocks and gradients), a max term, a
//! constraint row, soft state bounds, blocked inputs (several stages adding
//! into one input's gradient), scaling, SQP and real-time iteration with a
//! separate preparation.

use crate::common::CartPole;
use nmpc_core::nalgebra::SVector;
use nmpc_core::{
    Bounds, Constraint, Controller, Cost, Error, Fixed, Formulation, IterationMode, MaxTerms,
    Number, Settings, Softening, Stage,
};

/// The swing-up with a move penalty (reads `u_prev`) and, as a max term,
/// the larger of two cart-position ramps.
#[derive(Clone, Copy, Debug)]
struct MovingSwingUp;

impl Cost<4, 1> for MovingSwingUp {
    type Weights = f64;

    fn stage<D: Number>(&self, s: &Stage<'_, D, 4, 1>, w: &f64) -> D {
        let (x, u) = (s.x, s.u);
        let upright = x[1].cos() + 1.0;
        let du = u[0] - s.u_prev[0];
        x[0] * x[0]
            + upright * upright * 10.0
            + x[2] * x[2] * 0.1
            + x[3] * x[3] * 0.1
            + u[0] * u[0] * 1e-3
            + du * du * *w
    }

    fn terminal<D: Number>(&self, _t: f64, x: &SVector<D, 4>, _w: &f64) -> D {
        let upright = x[1].cos() + 1.0;
        (x[0] * x[0] + upright * upright * 10.0 + x[2] * x[2] + x[3] * x[3]) * 10.0
    }
}

impl MaxTerms<4, 1> for MovingSwingUp {
    fn max_term_count(&self) -> usize {
        2
    }

    fn max_terms<D: Number>(&self, s: &Stage<'_, D, 4, 1>, _w: &f64, out: &mut [D]) {
        out[0] = (s.x[0] - 0.3) * 2.0;
        out[1] = (-s.x[0] - 0.3) * 2.0 + s.x[2] * s.x[2] * 0.1;
    }
}

/// The pole's tip kept below a height (a nonlinear row in the angle).
struct TipBelow(f64);

impl Constraint<4, 1> for TipBelow {
    fn count(&self) -> usize {
        1
    }

    fn evaluate<D: Number>(&self, s: &Stage<'_, D, 4, 1>, out: &mut [D]) {
        out[0] = -(s.x[1].cos() * 0.5) - self.0;
    }

    fn uses_previous_input(&self) -> Option<bool> {
        Some(false)
    }
}

type Loop = Vec<(Vec<f64>, Vec<f64>, [f64; 3], usize)>;

/// `steps` closed-loop steps on the model itself; per step the plan's
/// inputs and states, the objective, KKT residual and constraint
/// violation, and the SQP iterations.
fn closed_loop(threads: usize, mode: IterationMode, nc: usize, prepare: bool) -> Loop {
    let settings = Settings::builder()
        .prediction_horizon(16)
        .control_horizon(nc)
        .formulation(Formulation::MultipleShooting)
        .mode(mode)
        .max_iterations(6)
        .state_bound_softening(Softening::Soft { penalty: 1.0e4 })
        .build()
        .expect("valid settings");
    let mut c = Controller::builder(CartPole::EXAMPLE, MovingSwingUp, Fixed(0.01))
        .settings(settings)
        .input_bounds(Bounds::symmetric("input", SVector::from([8.0])).unwrap())
        .state_bounds(
            Bounds::new(
                "state",
                SVector::from([-0.6, f64::NEG_INFINITY, -3.0, f64::NEG_INFINITY]),
                SVector::from([0.6, f64::INFINITY, 3.0, f64::INFINITY]),
            )
            .unwrap(),
        )
        .constraints(TipBelow(0.45))
        .scaling(SVector::from([0.5, 1.0, 0.5, 4.0]), SVector::from([4.0]))
        .max_terms()
        .build()
        .unwrap();
    c.set_threads(threads).unwrap();
    assert_eq!(c.threads(), threads);
    let mut x = SVector::from([0.1, 0.2, 0.0, 0.0]);
    let mut out = Vec::new();
    for k in 0..6 {
        let t = k as f64 * 0.05;
        if prepare && k > 0 {
            c.prepare(t).unwrap();
        }
        let step = c.step(t, &x).unwrap();
        let r = step.report;
        out.push((
            step.predicted_inputs.iter().map(|u| u[0]).collect(),
            step.predicted_states
                .iter()
                .flat_map(|s| s.iter().copied())
                .collect(),
            [r.objective, r.kkt_residual, r.constraint_violation],
            r.sqp_iterations,
        ));
        x = nmpc_core::Model::predict(&CartPole::EXAMPLE, &x, &step.input);
    }
    out
}

fn assert_same(one: &Loop, many: &Loop, what: &str) {
    assert_eq!(one.len(), many.len());
    for (k, (a, b)) in one.iter().zip(many).enumerate() {
        assert!(
            a.2[0].is_finite(),
            "{what}: step {k} has no finite objective"
        );
        // Bit for bit: compare the bits, so that NaN and -0.0 count too.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.0), bits(&b.0), "{what}: step {k}'s inputs");
        assert_eq!(bits(&a.1), bits(&b.1), "{what}: step {k}'s states");
        assert_eq!(bits(&a.2), bits(&b.2), "{what}: step {k}'s report");
        assert_eq!(a.3, b.3, "{what}: step {k}'s iterations");
    }
}

#[test]
fn sqp_on_threads_gives_the_one_thread_results_bit_for_bit() {
    let one = closed_loop(1, IterationMode::Sqp, 16, false);
    // The iterations moved the plan: the test compares solves, not starts.
    assert!(one.iter().any(|s| s.3 > 1));
    for threads in [2, 3] {
        assert_same(
            &one,
            &closed_loop(threads, IterationMode::Sqp, 16, false),
            "sqp",
        );
    }
}

#[test]
fn blocked_inputs_on_threads_give_the_one_thread_results_bit_for_bit() {
    // Nc = 5 < Np = 16: the last input's gradient sums twelve stages.
    let one = closed_loop(1, IterationMode::Sqp, 5, false);
    assert_same(
        &one,
        &closed_loop(2, IterationMode::Sqp, 5, false),
        "blocked",
    );
}

#[test]
fn real_time_iteration_on_threads_gives_the_one_thread_results_bit_for_bit() {
    let rti = IterationMode::RealTimeIteration;
    for prepare in [false, true] {
        let one = closed_loop(1, rti, 16, prepare);
        assert_same(&one, &closed_loop(2, rti, 16, prepare), "rti");
    }
}

#[test]
fn thread_counts_that_cannot_work_are_refused_by_name() {
    let build = |formulation| {
        let settings = Settings::builder()
            .prediction_horizon(8)
            .control_horizon(8)
            .formulation(formulation)
            .build()
            .unwrap();
        Controller::builder(CartPole::EXAMPLE, MovingSwingUp, Fixed(0.01))
            .settings(settings)
            .build()
            .unwrap()
    };
    let mut ms = build(Formulation::MultipleShooting);
    let refused = |e: Error| {
        matches!(
            e,
            Error::InvalidSetting {
                name: "threads",
                ..
            }
        )
    };
    assert!(refused(ms.set_threads(0).unwrap_err()));
    assert_eq!(ms.threads(), 1);
    ms.set_threads(2).unwrap();
    ms.set_threads(1).unwrap();
    assert_eq!(ms.threads(), 1);
    let mut ss = build(Formulation::SingleShooting);
    assert!(refused(ss.set_threads(2).unwrap_err()));
    ss.set_threads(1).unwrap();
    assert_eq!(ss.threads(), 1);
}
