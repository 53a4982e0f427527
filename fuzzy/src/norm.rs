//! Fuzzy operators: t-norms (AND, implication), s-norms (OR, aggregation) and hedges.
//!
//! The formulas are those of fuzzylite 6.0, so that systems written for it
//! give the same results. Comparisons with 0 and 1 inside the drastic and
//! nilpotent operators are exact here.

/// A triangular norm: fuzzy AND, and the implication of Mamdani rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum TNorm {
    /// `min(a, b)` (FCL `MIN`).
    Minimum,
    /// `a * b` (FCL `PROD`).
    AlgebraicProduct,
    /// `max(0, a + b - 1)` (FCL `BDIF`).
    BoundedDifference,
    /// `min(a, b)` if `max(a, b) == 1`, else 0 (FCL `DPROD`).
    DrasticProduct,
    /// `a b / (2 - (a + b - a b))` (FCL `EPROD`).
    EinsteinProduct,
    /// `a b / (a + b - a b)`, 0 when `a + b == 0` (FCL `HPROD`).
    HamacherProduct,
    /// `min(a, b)` if `a + b > 1`, else 0 (FCL `NMIN`).
    NilpotentMinimum,
}

impl TNorm {
    /// All t-norms.
    pub const ALL: [TNorm; 7] = [
        TNorm::Minimum,
        TNorm::AlgebraicProduct,
        TNorm::BoundedDifference,
        TNorm::DrasticProduct,
        TNorm::EinsteinProduct,
        TNorm::HamacherProduct,
        TNorm::NilpotentMinimum,
    ];

    /// Applies the t-norm.
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            TNorm::Minimum => a.min(b),
            TNorm::AlgebraicProduct => a * b,
            TNorm::BoundedDifference => (a + b - 1.0).max(0.0),
            TNorm::DrasticProduct => {
                if a.max(b) == 1.0 {
                    a.min(b)
                } else {
                    0.0
                }
            }
            TNorm::EinsteinProduct => (a * b) / (2.0 - (a + b - a * b)),
            TNorm::HamacherProduct => {
                if a + b == 0.0 {
                    0.0
                } else {
                    (a * b) / (a + b - a * b)
                }
            }
            TNorm::NilpotentMinimum => {
                if a + b > 1.0 {
                    a.min(b)
                } else {
                    0.0
                }
            }
        }
    }

    /// The FCL keyword (`MIN`, `PROD`, ...).
    pub fn fcl_name(self) -> &'static str {
        match self {
            TNorm::Minimum => "MIN",
            TNorm::AlgebraicProduct => "PROD",
            TNorm::BoundedDifference => "BDIF",
            TNorm::DrasticProduct => "DPROD",
            TNorm::EinsteinProduct => "EPROD",
            TNorm::HamacherProduct => "HPROD",
            TNorm::NilpotentMinimum => "NMIN",
        }
    }

    /// Parses an FCL keyword or a fuzzylite class name (case-insensitive).
    pub fn from_name(name: &str) -> Option<TNorm> {
        let n = name.to_ascii_lowercase();
        Some(match n.as_str() {
            "min" | "minimum" => TNorm::Minimum,
            "prod" | "algebraicproduct" | "product" => TNorm::AlgebraicProduct,
            "bdif" | "boundeddifference" => TNorm::BoundedDifference,
            "dprod" | "drasticproduct" => TNorm::DrasticProduct,
            "eprod" | "einsteinproduct" => TNorm::EinsteinProduct,
            "hprod" | "hamacherproduct" => TNorm::HamacherProduct,
            "nmin" | "nilpotentminimum" => TNorm::NilpotentMinimum,
            _ => return None,
        })
    }
}

/// A triangular conorm: fuzzy OR, and the aggregation of Mamdani outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SNorm {
    /// `max(a, b)` (FCL `MAX`).
    Maximum,
    /// Probabilistic sum `a + b - a b` (FCL `ASUM`).
    AlgebraicSum,
    /// `min(1, a + b)` (FCL `BSUM`).
    BoundedSum,
    /// `max(a, b)` if `min(a, b) == 0`, else 1 (FCL `DSUM`).
    DrasticSum,
    /// `(a + b) / (1 + a b)` (FCL `ESUM`).
    EinsteinSum,
    /// `(a + b - 2 a b) / (1 - a b)`, 1 when `a b == 1` (FCL `HSUM`).
    HamacherSum,
    /// `max(a, b)` if `a + b < 1`, else 1 (FCL `NMAX`).
    NilpotentMaximum,
    /// `(a + b) / max(1, max(a, b))` as fuzzylite defines it (FCL `NSUM`);
    /// not bounded by 1, so only meaningful as an aggregation.
    NormalizedSum,
    /// `a + b` (FCL `USUM`); not bounded by 1, only meaningful as an aggregation.
    UnboundedSum,
}

impl SNorm {
    /// All s-norms.
    pub const ALL: [SNorm; 9] = [
        SNorm::Maximum,
        SNorm::AlgebraicSum,
        SNorm::BoundedSum,
        SNorm::DrasticSum,
        SNorm::EinsteinSum,
        SNorm::HamacherSum,
        SNorm::NilpotentMaximum,
        SNorm::NormalizedSum,
        SNorm::UnboundedSum,
    ];

    /// Applies the s-norm.
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            SNorm::Maximum => a.max(b),
            SNorm::AlgebraicSum => a + b - a * b,
            SNorm::BoundedSum => (a + b).min(1.0),
            SNorm::DrasticSum => {
                if a.min(b) == 0.0 {
                    a.max(b)
                } else {
                    1.0
                }
            }
            SNorm::EinsteinSum => (a + b) / (1.0 + a * b),
            SNorm::HamacherSum => {
                if a * b == 1.0 {
                    1.0
                } else {
                    (a + b - 2.0 * a * b) / (1.0 - a * b)
                }
            }
            SNorm::NilpotentMaximum => {
                if a + b < 1.0 {
                    a.max(b)
                } else {
                    1.0
                }
            }
            SNorm::NormalizedSum => (a + b) / a.max(b).max(1.0),
            SNorm::UnboundedSum => a + b,
        }
    }

    /// The FCL keyword (`MAX`, `ASUM`, ...).
    pub fn fcl_name(self) -> &'static str {
        match self {
            SNorm::Maximum => "MAX",
            SNorm::AlgebraicSum => "ASUM",
            SNorm::BoundedSum => "BSUM",
            SNorm::DrasticSum => "DSUM",
            SNorm::EinsteinSum => "ESUM",
            SNorm::HamacherSum => "HSUM",
            SNorm::NilpotentMaximum => "NMAX",
            SNorm::NormalizedSum => "NSUM",
            SNorm::UnboundedSum => "USUM",
        }
    }

    /// Parses an FCL keyword or a fuzzylite class name (case-insensitive).
    pub fn from_name(name: &str) -> Option<SNorm> {
        let n = name.to_ascii_lowercase();
        Some(match n.as_str() {
            "max" | "maximum" => SNorm::Maximum,
            "asum" | "algebraicsum" | "probor" | "probabilisticsum" => SNorm::AlgebraicSum,
            "bsum" | "boundedsum" => SNorm::BoundedSum,
            "dsum" | "drasticsum" => SNorm::DrasticSum,
            "esum" | "einsteinsum" => SNorm::EinsteinSum,
            "hsum" | "hamachersum" => SNorm::HamacherSum,
            "nmax" | "nilpotentmaximum" => SNorm::NilpotentMaximum,
            "nsum" | "normalizedsum" => SNorm::NormalizedSum,
            "usum" | "unboundedsum" | "sum" => SNorm::UnboundedSum,
            _ => return None,
        })
    }
}

/// A linguistic hedge, modifying a membership degree (`x IS very near`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Hedge {
    /// `1 - mu`.
    Not,
    /// `mu^2`.
    Very,
    /// `sqrt(mu)`.
    Somewhat,
    /// `2 mu^2` for `mu <= 0.5`, else `1 - 2 (1 - mu)^2`.
    Extremely,
    /// `sqrt(mu / 2)` for `mu <= 0.5`, else `1 - sqrt((1 - mu) / 2)`.
    Seldom,
    /// Always 1: `x IS any` is true whatever `x` is. It takes no term.
    Any,
}

impl Hedge {
    /// Applies the hedge to a degree.
    #[inline]
    pub fn apply(self, mu: f64) -> f64 {
        match self {
            Hedge::Not => 1.0 - mu,
            Hedge::Very => mu * mu,
            Hedge::Somewhat => mu.sqrt(),
            Hedge::Extremely => {
                if mu <= 0.5 {
                    2.0 * mu * mu
                } else {
                    1.0 - 2.0 * (1.0 - mu) * (1.0 - mu)
                }
            }
            Hedge::Seldom => {
                if mu <= 0.5 {
                    (0.5 * mu).sqrt()
                } else {
                    1.0 - (0.5 * (1.0 - mu)).sqrt()
                }
            }
            Hedge::Any => 1.0,
        }
    }

    /// The hedge's word in rules (lowercase).
    pub fn name(self) -> &'static str {
        match self {
            Hedge::Not => "not",
            Hedge::Very => "very",
            Hedge::Somewhat => "somewhat",
            Hedge::Extremely => "extremely",
            Hedge::Seldom => "seldom",
            Hedge::Any => "any",
        }
    }

    /// Parses a hedge word (case-insensitive).
    pub fn from_name(name: &str) -> Option<Hedge> {
        let n = name.to_ascii_lowercase();
        Some(match n.as_str() {
            "not" => Hedge::Not,
            "very" => Hedge::Very,
            "somewhat" => Hedge::Somewhat,
            "extremely" => Hedge::Extremely,
            "seldom" => Hedge::Seldom,
            "any" => Hedge::Any,
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn tnorms_by_hand() {
        // a = 0.6, b = 0.5
        let (a, b) = (0.6, 0.5);
        assert_abs_diff_eq!(TNorm::Minimum.apply(a, b), 0.5);
        assert_abs_diff_eq!(TNorm::AlgebraicProduct.apply(a, b), 0.3, epsilon = 1e-15);
        assert_abs_diff_eq!(TNorm::BoundedDifference.apply(a, b), 0.1, epsilon = 1e-15);
        assert_abs_diff_eq!(TNorm::BoundedDifference.apply(0.3, 0.5), 0.0);
        assert_abs_diff_eq!(TNorm::DrasticProduct.apply(a, b), 0.0);
        assert_abs_diff_eq!(TNorm::DrasticProduct.apply(1.0, b), 0.5);
        // 0.3 / (2 - 0.8) = 0.25
        assert_abs_diff_eq!(TNorm::EinsteinProduct.apply(a, b), 0.25, epsilon = 1e-15);
        // 0.3 / (1.1 - 0.3) = 0.375
        assert_abs_diff_eq!(TNorm::HamacherProduct.apply(a, b), 0.375, epsilon = 1e-15);
        assert_abs_diff_eq!(TNorm::HamacherProduct.apply(0.0, 0.0), 0.0);
        assert_abs_diff_eq!(TNorm::NilpotentMinimum.apply(a, b), 0.5);
        assert_abs_diff_eq!(TNorm::NilpotentMinimum.apply(0.4, 0.5), 0.0);
    }

    #[test]
    fn snorms_by_hand() {
        let (a, b) = (0.6, 0.5);
        assert_abs_diff_eq!(SNorm::Maximum.apply(a, b), 0.6);
        assert_abs_diff_eq!(SNorm::AlgebraicSum.apply(a, b), 0.8, epsilon = 1e-15);
        assert_abs_diff_eq!(SNorm::BoundedSum.apply(a, b), 1.0);
        assert_abs_diff_eq!(SNorm::BoundedSum.apply(0.2, 0.3), 0.5);
        assert_abs_diff_eq!(SNorm::DrasticSum.apply(a, b), 1.0);
        assert_abs_diff_eq!(SNorm::DrasticSum.apply(0.0, b), 0.5);
        // 1.1 / 1.3
        assert_abs_diff_eq!(SNorm::EinsteinSum.apply(a, b), 1.1 / 1.3, epsilon = 1e-15);
        // (1.1 - 0.6) / 0.7
        assert_abs_diff_eq!(SNorm::HamacherSum.apply(a, b), 0.5 / 0.7, epsilon = 1e-15);
        assert_abs_diff_eq!(SNorm::NilpotentMaximum.apply(a, b), 1.0);
        assert_abs_diff_eq!(SNorm::NilpotentMaximum.apply(0.2, 0.3), 0.3);
        assert_abs_diff_eq!(SNorm::NormalizedSum.apply(0.2, 0.3), 0.5, epsilon = 1e-15);
        assert_abs_diff_eq!(
            SNorm::NormalizedSum.apply(1.5, 0.5),
            2.0 / 1.5,
            epsilon = 1e-15
        );
        assert_abs_diff_eq!(SNorm::UnboundedSum.apply(a, b), 1.1, epsilon = 1e-15);
    }

    #[test]
    fn norm_boundary_laws() {
        // t(a, 1) = a and s(a, 0) = a for every proper norm.
        for t in TNorm::ALL {
            for a in [0.0, 0.25, 0.5, 0.9, 1.0] {
                assert_abs_diff_eq!(t.apply(a, 1.0), a, epsilon = 1e-15);
                assert_abs_diff_eq!(t.apply(a, 0.0), 0.0, epsilon = 1e-15);
            }
        }
        for s in SNorm::ALL {
            for a in [0.0, 0.25, 0.5, 0.9, 1.0] {
                assert_abs_diff_eq!(s.apply(a, 0.0), a, epsilon = 1e-15);
            }
        }
        for t in TNorm::ALL {
            assert_eq!(TNorm::from_name(t.fcl_name()), Some(t));
        }
        for s in SNorm::ALL {
            assert_eq!(SNorm::from_name(s.fcl_name()), Some(s));
        }
    }

    #[test]
    fn hedges_by_hand() {
        assert_abs_diff_eq!(Hedge::Not.apply(0.3), 0.7, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Very.apply(0.3), 0.09, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Somewhat.apply(0.25), 0.5, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Extremely.apply(0.25), 0.125, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Extremely.apply(0.75), 0.875, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Seldom.apply(0.32), 0.4, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Seldom.apply(0.68), 0.6, epsilon = 1e-15);
        assert_abs_diff_eq!(Hedge::Any.apply(0.0), 1.0);
    }
}
