//! Where a prediction went non-finite: re-evaluates the model, the cost and
//! the constraints stage by stage along a plan and names the first value
//! that is NaN or infinite. Runs only after a solve found something
//! non-finite, so it may repeat work the solver did. Also: which hard state
//! bound an infeasible step's plan violates.

use nalgebra::SVector;

use crate::ad::fwd::{self, Fwd64};
use crate::problem::cost::Objective;
use crate::report::{BoundViolation, NonFinite, NonFiniteCause, StageInput};
use crate::sqp::Problem;
use crate::{Bounds, Constraint, HessianApproximation, Model, Softening, Stage};

/// The first non-finite value along the plan whose stage inputs are
/// `input(0..Np)`: stage `j` (from 1) is the model's step from `x_{j-1}`
/// with `u_{j-1}` (its next state, then its Jacobians), then the cost and
/// the constraints at `x_j`. `nodes` are multiple shooting's states `x_0..x_Np`
/// (the model is then evaluated at each node); without them the plan is
/// rolled out from `x0`. [`NonFinite::Unlocated`] when every value and
/// first derivative checked is finite (a second derivative, say).
///
/// A model's step that is not finite is put down to the integrator
/// ([`NonFiniteCause::Integration`]) when the model's continuous dynamics
/// are finite where the step starts or the state had grown by [`GROWTH`]
/// over `x0`, to the model's domain otherwise; its Jacobians' only to the
/// growth. The input named is in the solver's units (the controller maps
/// it back).
pub(crate) fn locate<const NX: usize, const NU: usize, M, C, G>(
    p: &Problem<'_, NX, NU, M, C, G>,
    x0: &SVector<f64, NX>,
    input: impl Fn(usize) -> SVector<f64, NU>,
    nodes: Option<&[SVector<f64, NX>]>,
    (nh, nr): (usize, usize),
) -> NonFinite
where
    M: Model<NX, NU>,
    C: Objective<NX, NU>,
    G: Constraint<NX, NU>,
{
    let np = p.settings.prediction_horizon;
    let gauss_newton = p.settings.hessian == HessianApproximation::GaussNewton;
    let mut x = *x0;
    let mut g = vec![0.0; p.constraints.count()];
    for i in 0..np {
        let stage = i + 1;
        let from = nodes.map_or(x, |n| n[i]);
        let u = input(i);
        let u_prev = if i == 0 { *p.last_input } else { input(i - 1) };
        let lin = p.model.linearize(&from, &u);
        let input = StageInput::new(u.as_slice());
        let grown = grown(&from, x0);
        if let Some(component) = lin.next.iter().position(|v| !v.is_finite()) {
            // The dynamics finite where the step starts: the integration
            // over the sample is what failed.
            let integration = grown
                || p.model
                    .continuous_dynamics(&from, &u)
                    .is_some_and(|f| f.iter().all(|v| v.is_finite()));
            return NonFinite::State {
                stage,
                component,
                input,
                cause: cause(integration),
            };
        }
        let jac_row = (0..NX).find(|&r| {
            !(lin.a.row(r).iter().all(|v| v.is_finite())
                && lin.b.row(r).iter().all(|v| v.is_finite()))
        });
        if let Some(component) = jac_row {
            return NonFinite::Jacobian {
                stage,
                component,
                input,
                cause: cause(grown),
            };
        }
        x = nodes.map_or(lin.next, |n| n[stage]);
        let t = p.t0 + stage as f64 * p.dt;
        if !cost_finite(
            p,
            stage,
            t,
            (&x, &u, &u_prev),
            (nh, if gauss_newton { nr } else { 0 }),
            stage == np,
        ) {
            return NonFinite::Cost { stage };
        }
        p.constraints
            .evaluate(&Stage::new(stage, t, &x, &u, &u_prev), &mut g);
        let gx = constraint_x_derivatives(p, stage, t, (&x, &u, &u_prev));
        let gu = constraint_u_derivatives(p, stage, t, (&x, &u, &u_prev));
        let bad_row = (0..g.len()).find(|&r| {
            !(g[r].is_finite()
                && gx[r].iter().all(|v| v.is_finite())
                && gu[r].iter().all(|v| v.is_finite()))
        });
        if let Some(row) = bad_row {
            return NonFinite::Constraint { stage, row };
        }
    }
    NonFinite::Unlocated
}

/// The growth of a prediction, relative to the measured state (or to 1),
/// beyond which a non-finite step is put down to the integrator: an
/// integrator unstable at its step size multiplies the prediction sample
/// by sample until it overflows, while a model evaluated outside its domain
/// fails at states of ordinary size.
const GROWTH: f64 = 1e6;

/// Whether the state `x` a step starts from has grown by more than
/// [`GROWTH`] over the measured state `x0`.
fn grown<const NX: usize>(x: &SVector<f64, NX>, x0: &SVector<f64, NX>) -> bool {
    x.amax() > GROWTH * x0.amax().max(1.0)
}

fn cause(integration: bool) -> NonFiniteCause {
    if integration {
        NonFiniteCause::Integration
    } else {
        NonFiniteCause::Domain
    }
}

/// Whether the stage's cost (with its max terms, its residuals under
/// Gauss-Newton and, on the last stage, the terminal cost) and its first
/// derivatives in `x` and `u` are finite.
fn cost_finite<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G>(
    p: &Problem<'_, NX, NU, M, C, G>,
    stage: usize,
    t: f64,
    (x, u, u_prev): (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NU>),
    (nh, nr): (usize, usize),
    last: bool,
) -> bool {
    let (pd, pc) = (u_prev.map(Fwd64::<NX>::from), u_prev.map(Fwd64::<NU>::from));
    let xd = fwd::seed_at::<NX, NX>(x, 0);
    let ud = u.map(Fwd64::<NX>::from);
    let xc = x.map(Fwd64::<NU>::from);
    let uc = fwd::seed_at::<NU, NU>(u, 0);
    let finite_x = |v: &Fwd64<NX>| v.re.is_finite() && v.eps.0.iter().all(|e| e.is_finite());
    let finite_u = |v: &Fwd64<NU>| v.re.is_finite() && v.eps.0.iter().all(|e| e.is_finite());
    let (cost, w) = (p.cost, p.w);
    let (sd, sc) = (
        Stage::new(stage, t, &xd, &ud, &pd),
        Stage::new(stage, t, &xc, &uc, &pc),
    );
    if !(finite_x(&cost.stage(&sd, w)) && finite_u(&cost.stage(&sc, w))) {
        return false;
    }
    if last && !finite_x(&cost.terminal(t, &xd, w)) {
        return false;
    }
    if nh > 0 {
        let mut hx = vec![Fwd64::<NX>::from(0.0); nh];
        let mut hu = vec![Fwd64::<NU>::from(0.0); nh];
        cost.max_terms(&sd, w, &mut hx);
        cost.max_terms(&sc, w, &mut hu);
        if !(hx.iter().all(finite_x) && hu.iter().all(finite_u)) {
            return false;
        }
    }
    if nr > 0 {
        let mut rx = vec![Fwd64::<NX>::from(0.0); nr];
        let mut ru = vec![Fwd64::<NU>::from(0.0); nr];
        cost.residuals(&sd, w, &mut rx);
        cost.residuals(&sc, w, &mut ru);
        if !(rx.iter().all(finite_x) && ru.iter().all(finite_u)) {
            return false;
        }
    }
    true
}

/// The constraint rows' derivatives in `x`, one vector per row.
fn constraint_x_derivatives<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G>(
    p: &Problem<'_, NX, NU, M, C, G>,
    stage: usize,
    t: f64,
    (x, u, u_prev): (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NU>),
) -> Vec<SVector<f64, NX>>
where
    G: Constraint<NX, NU>,
{
    let mut out = vec![Fwd64::<NX>::from(0.0); p.constraints.count()];
    let u_prev = u_prev.map(Fwd64::<NX>::from);
    p.constraints.evaluate(
        &Stage::new(
            stage,
            t,
            &fwd::seed_at::<NX, NX>(x, 0),
            &u.map(Fwd64::<NX>::from),
            &u_prev,
        ),
        &mut out,
    );
    out.iter()
        .map(|v| fwd::jacobian(&SVector::<_, 1>::from([*v])).transpose())
        .collect()
}

/// The constraint rows' derivatives in `u`, one vector per row.
fn constraint_u_derivatives<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G>(
    p: &Problem<'_, NX, NU, M, C, G>,
    stage: usize,
    t: f64,
    (x, u, u_prev): (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NU>),
) -> Vec<SVector<f64, NU>>
where
    G: Constraint<NX, NU>,
{
    let mut out = vec![Fwd64::<NU>::from(0.0); p.constraints.count()];
    let u_prev = u_prev.map(Fwd64::<NU>::from);
    p.constraints.evaluate(
        &Stage::new(
            stage,
            t,
            &x.map(Fwd64::<NU>::from),
            &fwd::seed_at::<NU, NU>(u, 0),
            &u_prev,
        ),
        &mut out,
    );
    out.iter()
        .map(|v| fwd::jacobian(&SVector::<_, 1>::from([*v])).transpose())
        .collect()
}

/// The hard state bound the predicted states `x_1..x_Np` violate most
/// ([`BoundViolation`]), or `None` when they keep every hard side. A side is
/// hard when its own softening, or `default` for a side without one, is
/// [`Softening::Hard`]. One pass over the stages: it runs only on a step
/// whose QP was infeasible.
pub(crate) fn hard_bound_violation<const NX: usize>(
    states: &[SVector<f64, NX>],
    bounds: &Bounds<NX>,
    default: Softening,
) -> Option<BoundViolation> {
    let mut worst: Option<BoundViolation> = None;
    for (component, upper) in bounds.finite_sides() {
        if bounds.side_softening(component, upper, default) != Softening::Hard {
            continue;
        }
        let bound = if upper {
            bounds.upper()[component]
        } else {
            bounds.lower()[component]
        };
        let mut side: Option<BoundViolation> = None;
        for (i, x) in states.iter().enumerate() {
            let value = x[component];
            let violation = if upper { value - bound } else { bound - value };
            if !(violation > 0.0 && violation.is_finite()) {
                continue;
            }
            let first_stage = side.map_or(i + 1, |s| s.first_stage);
            if side.is_none_or(|s| violation > s.violation) {
                side = Some(BoundViolation {
                    component,
                    upper,
                    bound,
                    stage: i + 1,
                    value,
                    violation,
                    first_stage,
                });
            }
        }
        // Sides come by component; the earlier stage wins a tie.
        if let Some(s) = side
            && worst.is_none_or(|w| {
                s.violation > w.violation || (s.violation == w.violation && s.stage < w.stage)
            })
        {
            worst = Some(s);
        }
    }
    worst
}
