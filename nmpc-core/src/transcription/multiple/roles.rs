//! Multiple shooting's roles in the SQP driver.

use std::time::{Duration, Instant};

use nalgebra::SVector;

use super::{MAX_REGULARIZATION, MultipleShooting, Point, adapted_regularization, merit_value};
use crate::problem::cost::Objective;
use crate::report::{NonFinite, Report, Status};
use crate::sqp::Problem;
use crate::sqp::driver::{Direction, LineSearch, Plan, Transcription};
use crate::transcription::Prediction;
use crate::{Constraint, Model, Settings};

impl<const NX: usize, const NU: usize> Plan<NX, NU> for MultipleShooting<NX, NU> {
    fn prediction(&self) -> &Prediction<NX, NU> {
        &self.pred
    }

    fn first_input(&self) -> SVector<f64, NU> {
        SVector::from_column_slice(&self.u[..NU])
    }

    fn reset(&mut self, input: SVector<f64, NU>) {
        for blk in 0..self.lay.nc {
            self.u[blk * NU..(blk + 1) * NU].copy_from_slice(input.as_slice());
        }
        self.pred.valid = false;
        self.has_states = false;
        self.shift_pending = false;
        self.prepared = None;
        self.eq_needed.fill(0.0);
    }

    fn qp_pattern_sizes(&self) -> (usize, usize) {
        self.solver.pattern_sizes()
    }
}

impl<const NX: usize, const NU: usize> Transcription<NX, NU> for MultipleShooting<NX, NU> {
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
        self.shift_warm_start(p.model, p.input_bounds, x0);
        self.rescues = 0;
        // The merit's penalties start afresh at every step: raises kept
        // from earlier steps (from their transients, or from multipliers
        // of QPs solved coarsely) would weigh the defects' second-order
        // growth along this step's QP steps out of all proportion and
        // stall the line search.
        self.committed_eq.fill(0.0);
        self.committed = [0.0; 2];
        self.current = self.merit(p, Point::Current);
        if !(self.current.objective.is_finite() && self.current.defect.is_finite()) {
            let status = self.non_finite(p, x0);
            self.has_states = false;
            return Err(status);
        }
        self.reg = p.settings.regularization;
        self.trial_merit = None;
        self.log.clear();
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
        if let Some(st) = self.structured.as_mut() {
            st.warm = iter > 0;
        }
        if !self.linearize(p) {
            return Err(self.non_finite(p, x0));
        }
        self.assemble_qp(p.input_bounds, p.state_bounds);
        Ok(())
    }

    /// The one place the QP is solved, for the SQP iterations and for
    /// real-time iteration's feedback phase.
    fn solve_qp(&mut self) -> Result<usize, Status> {
        self.solve_assembled_qp().map_err(Status::QpFailed)?;
        Ok(self.solver.iterations as usize)
    }

    fn residual(&mut self) -> f64 {
        let merit = self.current;
        let r = self.kkt_residual(&merit);
        if let Some(st) = self.structured.as_mut() {
            st.follow(r);
        }
        r
    }

    fn tighten_qp(&mut self) -> bool {
        self.structured.as_mut().is_some_and(|st| st.tighten())
    }

    fn solve_qps_fully(&mut self, fully: bool) {
        if let Some(st) = self.structured.as_mut() {
            st.fully = fully;
        }
    }

    fn direction(&mut self, _settings: &Settings) -> Direction {
        let lay = self.lay;
        // Raised from the penalties of the last accepted iteration, so that a
        // QP solved again to full accuracy replaces the coarse one's raise.
        let [g_merit, x_merit] = self.committed;
        let z = &self.solver.z;
        // Above the horizon's largest multiplier, or above each stage's own
        // (`DefectPricing`): either makes the L1 merit exact. A stage's own
        // price takes twice its multipliers: a coarsely solved QP's step
        // must still descend the merit, and a tenth above them left too
        // little margin (at `arm_np40`, 58 of 100 coarse QPs were solved
        // again).
        let largest = |z: &[f64]| z.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if self.uniform_prices {
            self.eq_needed
                .fill(1.1 * largest(&z[..self.rows_eq]) + 1e-6);
        } else {
            for (need, zj) in self.eq_needed.iter_mut().zip(z.chunks_exact(NX)) {
                *need = 2.0 * largest(zj) + 1e-6;
            }
        }
        let mut raised = false;
        for ((pen, &committed), &need) in self
            .eq_pen
            .iter_mut()
            .zip(&self.committed_eq)
            .zip(&self.eq_needed)
        {
            *pen = committed.max(need);
            raised |= *pen != committed;
        }
        self.g_merit = g_merit;
        if lay.ng > 0 && self.g_price.any_hard() {
            let sum = self
                .g_price
                .hard_multiplier_sum(&z[self.row_g..self.row_x], lay.np);
            self.g_merit = self.g_merit.max(1.1 * sum + 1e-6);
        }
        self.x_merit = x_merit;
        if !self.state_rows.is_empty() && self.x_price.any_hard() {
            let sum = self
                .x_price
                .hard_multiplier_sum(&z[self.row_x..self.row_h], lay.np);
            self.x_merit = self.x_merit.max(1.1 * sum + 1e-6);
        }
        let (g_merit, x_merit) = (self.g_merit, self.x_merit);
        let raised = raised || self.committed != [g_merit, x_merit];
        self.row_activities();
        let merit = self.current;
        let slope = self.slope(&merit, g_merit, x_merit);
        let phi0 = merit_value(&merit, self.priced_defects(&merit, false), g_merit, x_merit);
        Direction {
            phi0,
            slope,
            raised,
        }
    }

    fn trial<M, C, G>(
        &mut self,
        p: &Problem<'_, NX, NU, M, C, G>,
        x0: &SVector<f64, NX>,
        alpha: f64,
        _successor: bool,
    ) -> Option<f64>
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        let lay = self.lay;
        let input_bounds = p.input_bounds;
        let d = &self.solver.x;
        for k in 0..lay.nuf {
            let (lo, hi) = (input_bounds.lower()[k % NU], input_bounds.upper()[k % NU]);
            self.u_trial[k] = (self.u[k] + alpha * d[k]).clamp(lo, hi);
        }
        self.xs_trial[0] = *x0;
        for j in 1..=lay.np {
            let xc = lay.x_col::<NX>(j);
            self.xs_trial[j] =
                self.xs[j] + SVector::<f64, NX>::from_column_slice(&d[xc..xc + NX]) * alpha;
        }
        let m = self.merit(p, Point::Trial);
        self.trial_merit = Some(m);
        // A non-finite trial is refused by the acceptance test.
        Some(merit_value(
            &m,
            self.priced_defects(&m, true),
            self.g_merit,
            self.x_merit,
        ))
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

    fn searched(
        &mut self,
        settings: &Settings,
        iter: usize,
        search: &LineSearch,
        kkt: f64,
        times: [Duration; 3],
    ) {
        let merit = self.current;
        self.record_iteration(iter, &merit, search, kkt, times);
        // A shortened step says the model overshoots (the arm's flat
        // self-motion, the dynamics' curvature the stage Hessians omit):
        // damp the next step, and undamp after full ones.
        self.reg = adapted_regularization(
            self.reg,
            settings.regularization,
            MAX_REGULARIZATION,
            search.accepted.is_some() && search.alpha == 1.0,
        );
    }

    fn accept<M, C, G>(&mut self, p: &Problem<'_, NX, NU, M, C, G>, _search: &LineSearch) -> bool
    where
        M: Model<NX, NU>,
        C: Objective<NX, NU>,
        G: Constraint<NX, NU>,
    {
        self.commit_penalties();
        if !self.take_trial() {
            let refresh = Instant::now();
            self.current = self.merit(p, Point::Current);
            if let Some(last) = self.log.last_mut() {
                last.line_search_time += refresh.elapsed();
            }
        }
        // With the dynamics met: a flat merit with defects left is not a
        // solution.
        self.current.defect <= p.settings.kkt_tolerance
    }

    /// The prediction and report for the returned plan: the plan simulated
    /// from the measured state (at a solution it coincides with the states
    /// the QP carried).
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
        let model = p.model;
        let lay = self.lay;
        self.xs_trial[0] = *x0;
        self.u_trial.copy_from_slice(&self.u);
        let mut finite = true;
        for i in 0..lay.np {
            let ui = Self::stage_input(&self.u, self.block(i) * NU);
            self.pred.inputs[i] = ui;
            self.xs_trial[i + 1] = model.predict(&self.xs_trial[i], &ui);
            finite &= self.xs_trial[i + 1].iter().all(|v| v.is_finite());
        }
        let m = self.merit(p, Point::Simulated);
        report.objective = if finite { m.objective } else { f64::NAN };
        report.qp_rescues = self.rescues;
        report.constraint_violation = m.max_violation;
        if finite {
            self.pred.states.copy_from_slice(&self.xs_trial[1..]);
        } else {
            self.pred.states.fill(SVector::repeat(f64::NAN));
        }
        self.pred.valid = finite;
        report
    }
}
