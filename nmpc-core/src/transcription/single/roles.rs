//! Single shooting's roles in the SQP driver.

use nalgebra::SVector;

use super::{Merit, SingleShooting};
use crate::problem::cost::Objective;
use crate::report::{NonFinite, Report, Status};
use crate::sqp::Problem;
use crate::sqp::driver::{Direction, LineSearch, Plan, Transcription};
use crate::transcription::Prediction;
use crate::{Constraint, HessianApproximation, Model, Settings};

impl<const NX: usize, const NU: usize> Plan<NX, NU> for SingleShooting<NX, NU> {
    fn prediction(&self) -> &Prediction<NX, NU> {
        &self.st.pred
    }

    fn first_input(&self) -> SVector<f64, NU> {
        SVector::from_column_slice(&self.st.u[..NU])
    }

    fn reset(&mut self, input: SVector<f64, NU>) {
        for blk in 0..self.lay.nc {
            self.st.u[blk * NU..(blk + 1) * NU].copy_from_slice(input.as_slice());
        }
        self.st.pred.valid = false;
        self.st.shift_pending = false;
        self.st.last_w.clear();
    }

    fn qp_pattern_sizes(&self) -> (usize, usize) {
        self.ws.solver.pattern_sizes()
    }
}

impl<const NX: usize, const NU: usize> Transcription<NX, NU> for SingleShooting<NX, NU> {
    fn start<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> Result<(), Status>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        let input_bounds = p.input_bounds;
        // Warm start: the last plan shifted by one sample, clamped.
        if self.st.shift_pending && self.lay.nc > 1 {
            self.st.u.copy_within(NU.., 0);
        }
        self.st.shift_pending = true;
        for blk in 0..self.lay.nc {
            for i in 0..NU {
                let k = blk * NU + i;
                self.st.u[k] = self.st.u[k].clamp(input_bounds.lower()[i], input_bounds.upper()[i]);
            }
        }
        // The hard rows' merit penalties, grown with their multipliers.
        self.st.g_pen = 0.0;
        self.st.x_pen = 0.0;
        self.st.linearized = false;
        self.st.last_full = false;
        self.st.merit = Merit::NONE;
        // The few-inputs path rolls the plan out inside its first dual pass
        // (the real parts), so the start needs no separate rollout there.
        if !self.ws.direct.is_general() {
            self.set_stage_inputs(x0, false);
            return Ok(());
        }
        if self.rollout(p.model, x0, false) {
            self.st.merit = self.merit(p);
        }
        if !self.st.merit.objective.is_finite() {
            return Err(self.non_finite(p, x0));
        }
        Ok(())
    }

    fn linearize_qp<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        iter: usize,
    ) -> Result<(), Status>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        // A full step taken through the dual pass left its linearisation.
        let ok = std::mem::take(&mut self.st.linearized) || self.linearize_any(p);
        if !ok {
            return Err(self.non_finite(p, x0));
        }
        if iter == 0 && !self.ws.direct.is_general() {
            // The first pass left the plan's rollout in `xs`.
            self.st.xs_current = true;
            self.st.merit = self.merit(p);
            if !self.st.merit.objective.is_finite() {
                return Err(self.non_finite(p, x0));
            }
        }
        // The QP's rows first: the BFGS update needs the new constraint
        // Jacobian with the old multipliers.
        self.build_qp(p.input_bounds, p.state_bounds);
        self.hessian_model(p.settings, iter);
        self.fill_qp_hessian();
        Ok(())
    }

    fn solve_qp(&mut self) -> Result<usize, Status> {
        if self.solve_by_active_set() {
            // The active-set method reached the QP's KKT point: the
            // interior-point solve is not needed.
            return Ok(0);
        }
        self.ws
            .solver
            .solve(&self.ws.qp)
            .map_err(Status::QpFailed)?;
        Ok(self.ws.solver.iterations as usize)
    }

    fn residual(&mut self) -> f64 {
        self.kkt_residual()
    }

    fn direction(&mut self, settings: &Settings) -> Direction {
        if settings.hessian == HessianApproximation::DampedBfgs {
            self.store_lagrangian_gradient();
        }
        let before = (self.st.g_pen, self.st.x_pen);
        // Exact penalties for hard constraints: above the multipliers' sums.
        let z = &self.ws.solver.z;
        if self.lay.ng > 0 && self.lay.g_price.any_hard() {
            let sum = self
                .lay
                .g_price
                .hard_multiplier_sum(&z[self.lay.row_g..self.lay.row_x], self.lay.np);
            self.st.g_pen = self.st.g_pen.max(1.1 * sum + 1e-6);
        }
        if !self.lay.state_rows.is_empty() && self.lay.x_price.any_hard() {
            let sum = self
                .lay
                .x_price
                .hard_multiplier_sum(&z[self.lay.row_x..self.lay.row_h], self.lay.np);
            self.st.x_pen = self.st.x_pen.max(1.1 * sum + 1e-6);
        }
        let (g_pen, x_pen) = (self.st.g_pen, self.st.x_pen);
        let merit = self.st.merit;
        // Directional derivative of the L1 merit along the QP step.
        // The violation terms use the linearised constraints at the step
        // (not the QP's slack variables, which an interior-point method
        // leaves slightly positive and would spoil the slope near a
        // solution).
        let slope = self
            .ws
            .grad
            .iter()
            .zip(&self.ws.solver.x)
            .map(|(g, d)| g * d)
            .sum::<f64>()
            + self.linearised_max_change()
            + self.linearised_violation(g_pen, x_pen)
            - (Self::merit_value(&merit, g_pen, x_pen) - merit.objective);
        let phi0 = Self::merit_value(&merit, g_pen, x_pen);
        Direction {
            phi0,
            slope,
            raised: before != (g_pen, x_pen),
        }
    }

    fn trial<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        alpha: f64,
        successor: bool,
    ) -> Option<f64>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        let input_bounds = p.input_bounds;
        for k in 0..self.lay.nuf {
            let lo = input_bounds.lower()[k % NU];
            let hi = input_bounds.upper()[k % NU];
            self.st.u_trial[k] = (self.st.u[k] + alpha * self.ws.solver.x[k]).clamp(lo, hi);
        }
        // The full step of an iteration that has a successor is tried
        // through the few-inputs dual pass when the last full step was
        // accepted (then most are: on the arm's paper loop, 626 of the 656
        // so tried): its real parts are the trial's rollout, and when the
        // step is accepted its derivatives are the next iteration's
        // linearisation, so that iteration needs no pass of its own. A
        // refused trial costs a dual pass instead of a rollout (about four
        // times as much), which is why the first iteration, whose full steps
        // are refused more often, does not speculate.
        let speculate = self.st.speculate
            && !self.ws.direct.is_general()
            && alpha == 1.0
            && successor
            && self.st.last_full;
        self.st.trial_speculated = speculate;
        let rolled = if speculate {
            self.set_stage_inputs(x0, true);
            self.linearize_any(p)
        } else {
            self.rollout(p.model, x0, true)
        };
        if !rolled {
            return None;
        }
        let m = self.merit(p);
        self.st.trial_merit = m;
        Some(Self::merit_value(&m, self.st.g_pen, self.st.x_pen))
    }

    fn locate_trial<M, C, G>(
        &self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
    ) -> NonFinite
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        self.locate(p, x0, true)
    }

    fn accept<M, C, G>(&mut self, p: &Problem<'_, NX, NU, M, C, G>, search: &LineSearch) -> bool
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        let speculated = self.st.trial_speculated;
        self.st.linearized = speculated;
        self.st.speculated += usize::from(speculated);
        if p.settings.hessian == HessianApproximation::DampedBfgs {
            self.st.u_prev.copy_from_slice(&self.st.u);
        }
        self.st.last_full = search.alpha == 1.0;
        std::mem::swap(&mut self.st.u, &mut self.st.u_trial);
        // The accepted trial's rollout is the plan's now.
        self.st.xs_current = true;
        self.st.merit = self.st.trial_merit;
        // No defects: the states follow from the inputs.
        true
    }

    fn finish<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        mut report: Report,
    ) -> Report
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        // The states of the plan are at hand unless a rejected trial
        // overwrote them or no rollout of the plan succeeded.
        let finite = self.st.xs_current || self.rollout(p.model, x0, false);
        let m = self.merit(p);
        report.objective = if finite { m.objective } else { f64::NAN };
        report.constraint_violation = m.max_violation;
        if finite {
            self.st.pred.states.copy_from_slice(&self.st.xs[1..]);
        } else {
            // No prediction: the rollout stopped where it went non-finite.
            self.st.pred.states.fill(SVector::repeat(f64::NAN));
        }
        // From the plan itself: a rollout that stopped early left later
        // stage inputs of an earlier trial.
        for i in 0..self.lay.np {
            let off = self.block(i) * NU;
            self.st.pred.inputs[i] =
                SVector::<f64, NU>::from_column_slice(&self.st.u[off..off + NU]);
        }
        self.st.pred.valid = finite;
        report
    }
}
