//! How the L1 merit function prices the rows of the softenable groups.

use crate::{Bounds, Constraint, Settings, Softening};

/// The prices of both softenable groups, as the controller is built.
#[derive(Clone, Debug)]
pub(crate) struct RowPrices {
    /// The nonlinear constraints' rows.
    pub constraints: Pricing,
    /// The finite sides of the state bounds.
    pub state_bounds: Pricing,
}

impl RowPrices {
    /// Each row's and side's own softening, else the settings' default.
    pub fn new<const NX: usize, const NU: usize, G: Constraint<NX, NU>>(
        settings: &Settings,
        state_bounds: &Bounds<NX>,
        constraints: &G,
    ) -> Self {
        Self {
            constraints: Pricing::of_constraints(constraints, settings.constraint_softening),
            state_bounds: Pricing::of_state_bounds(state_bounds, settings.state_bound_softening),
        }
    }

    /// Slacks per stage.
    pub fn classes(&self) -> usize {
        self.constraints.classes() + self.state_bounds.classes()
    }
}

/// How the rows of one softenable group (the nonlinear constraints' rows, or
/// the finite sides of the state bounds) are priced, the same at every
/// stage: hard rows, and soft rows in classes of equal penalty. Each class
/// has one slack per stage, charged `penalty * (the class's largest
/// violation at the stage)`; hard rows share the group's merit penalty,
/// which grows with their multipliers.
#[derive(Clone, Debug)]
pub(crate) struct Pricing {
    /// Per row of a stage: its soft class, or `None` when hard.
    class: Vec<Option<usize>>,
    /// Per soft class: its penalty.
    penalties: Vec<f64>,
}

impl Pricing {
    /// The pricing of rows softened as `rows` say, in order.
    pub fn new(rows: impl IntoIterator<Item = Softening>) -> Self {
        let mut penalties: Vec<f64> = Vec::new();
        let class = rows
            .into_iter()
            .map(|s| {
                let penalty = s.penalty()?;
                Some(match penalties.iter().position(|&p| p == penalty) {
                    Some(c) => c,
                    None => {
                        penalties.push(penalty);
                        penalties.len() - 1
                    }
                })
            })
            .collect();
        Self { class, penalties }
    }

    /// The pricing of a constraint's rows: each row's own softening, else
    /// `default`.
    pub fn of_constraints<const NX: usize, const NU: usize, G: Constraint<NX, NU>>(
        constraints: &G,
        default: Softening,
    ) -> Self {
        Self::new((0..constraints.count()).map(|r| constraints.softening(r).unwrap_or(default)))
    }

    /// The pricing of the finite sides of state bounds (in the order of
    /// their QP rows): each side's own softening, else `default`.
    pub fn of_state_bounds<const N: usize>(bounds: &Bounds<N>, default: Softening) -> Self {
        Self::new(
            bounds
                .finite_sides()
                .into_iter()
                .map(|(i, upper)| bounds.side_softening(i, upper, default)),
        )
    }

    /// The rows per stage.
    pub fn rows(&self) -> usize {
        self.class.len()
    }

    /// The soft classes (slacks per stage).
    pub fn classes(&self) -> usize {
        self.penalties.len()
    }

    /// Row `row`'s soft class, or `None` when hard.
    pub fn class(&self, row: usize) -> Option<usize> {
        self.class[row]
    }

    /// Soft class `class`'s penalty.
    pub fn penalty(&self, class: usize) -> f64 {
        self.penalties[class]
    }

    /// Whether row `row` is hard.
    pub fn is_hard(&self, row: usize) -> bool {
        self.class[row].is_none()
    }

    /// Whether any row is hard.
    pub fn any_hard(&self) -> bool {
        self.class.iter().any(Option::is_none)
    }

    /// One stage's violation, from the rows' values `value(r)` (positive
    /// when violated): the largest violation of its hard rows (0 when none
    /// is violated), and its soft rows' price (each class's penalty times
    /// its largest violation).
    pub fn stage_violation(&self, value: impl Fn(usize) -> f64) -> (f64, f64) {
        let mut hard: f64 = 0.0;
        for (r, c) in self.class.iter().enumerate() {
            if c.is_none() {
                hard = hard.max(value(r));
            }
        }
        let mut soft = 0.0;
        for (c, &penalty) in self.penalties.iter().enumerate() {
            let mut worst: f64 = 0.0;
            for (r, rc) in self.class.iter().enumerate() {
                if *rc == Some(c) {
                    worst = worst.max(value(r));
                }
            }
            soft += penalty * worst;
        }
        (hard, soft)
    }

    /// The largest per-stage sum, over `stages` stages, of the hard rows'
    /// multipliers `z` (stage-major, [`Pricing::rows`] per stage).
    pub fn hard_multiplier_sum(&self, z: &[f64], stages: usize) -> f64 {
        let per = self.rows();
        (0..stages)
            .map(|j| {
                (0..per)
                    .filter(|&r| self.is_hard(r))
                    .map(|r| z[j * per + r])
                    .sum::<f64>()
            })
            .fold(0.0, f64::max)
    }
}
