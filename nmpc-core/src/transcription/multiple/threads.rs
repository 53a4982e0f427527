//! Multiple shooting's per-stage work on a team of helper threads.
//!
//! The stages' Jacobians, cost models and merit terms are independent, so
//! they split into contiguous ranges, one per thread, each writing its own
//! stages' results; sums over stages stay sequential and in stage order, so
//! the results are those of one thread bit for bit. Sharing the model, cost
//! and constraints between threads needs them `Sync`, which the
//! transcription's generic code does not ask of every user:
//! [`run_threaded`] is instantiated where it is known, and reaches the
//! transcription as a function pointer in [`Threads`].

use super::stages::{self, DynamicsOut, fork};
use super::{MultipleShooting, Point};
use crate::problem::cost::Objective;
use crate::sqp::Problem;
use crate::team::Team;
use crate::{Constraint, Model};

/// One part of a control step's per-stage work.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Job {
    /// The dynamics' Jacobians and predictions at the iterate.
    Dynamics,
    /// The stage-wise cost models and constraint rows at the iterate.
    Stages,
    /// The merit's terms (defects, costs, violations) at a point.
    Merit { at: Point },
}

/// Runs one [`Job`] of a multiple-shooting transcription on a team; returns
/// what the job's sequential form does (whether the Jacobians are finite,
/// for [`Job::Dynamics`]; true otherwise).
pub(crate) type RunFn<const NX: usize, const NU: usize, M, C, G> =
    fn(&Team, &Problem<'_, NX, NU, M, C, G>, &mut MultipleShooting<NX, NU>, Job) -> bool;

/// The team a step's per-stage work runs on, and the function that runs it.
pub(crate) struct Threads<'a, const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G> {
    pub team: &'a Team,
    pub run: RunFn<NX, NU, M, C, G>,
}

// By hand: a derive would ask `M`, `C` and `G` to be `Copy`.
impl<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G> Clone
    for Threads<'_, NX, NU, M, C, G>
{
    fn clone(&self) -> Self {
        *self
    }
}

impl<const NX: usize, const NU: usize, M, C: Objective<NX, NU>, G> Copy
    for Threads<'_, NX, NU, M, C, G>
{
}

/// The threaded form of `job`: the stages split into as many ranges as the
/// transcription has scratch for ([`MultipleShooting::set_pieces`]),
/// claimed by the calling thread and `team`'s helpers.
pub(crate) fn run_threaded<const NX: usize, const NU: usize, M, C, G>(
    team: &Team,
    p: &Problem<'_, NX, NU, M, C, G>,
    ms: &mut MultipleShooting<NX, NU>,
    job: Job,
) -> bool
where
    M: Model<NX, NU> + Sync,
    C: Objective<NX, NU> + Sync,
    C::Weights: Sync,
    G: Constraint<NX, NU> + Sync,
{
    let np = ms.lay.np;
    let pieces = ms.scratch.len();
    match job {
        Job::Dynamics => {
            let (xs, us) = (&ms.xs, &ms.us);
            let out = DynamicsOut {
                a: &mut ms.a,
                b: &mut ms.b,
                next: &mut ms.next,
            };
            let model = p.model;
            // The dynamics need no scratch: each range ignores its own.
            fork(
                team,
                pieces,
                0,
                np,
                out,
                &mut ms.scratch,
                &|range, out, _| stages::dynamics(model, xs, us, range, out),
            )
        }
        Job::Merit { at } => {
            let (m, out, scratch) = ms.merit_parts(at);
            fork(team, pieces, 1, np, out, scratch, &|range, out, sc| {
                stages::merit(p, &m, range, out, sc);
                true
            })
        }
        Job::Stages => {
            let lay = ms.lay;
            let (out, xs, us, scratch) = ms.stage_parts();
            fork(team, pieces, 1, np, out, scratch, &|range, out, sc| {
                stages::stages(p, &lay, xs, us, range, out, sc);
                true
            })
        }
    }
}
