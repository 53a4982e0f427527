//! Linguistic variables: a range and named terms.

use crate::error::{Error, Result};
use crate::limits::MAX_TERMS;
use crate::norm::SNorm;
use crate::term::{Term, check_name};

/// How a Mamdani output's fuzzy set becomes a crisp value, or how a
/// Takagi-Sugeno output combines its rules' values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Defuzzifier {
    /// Centre of gravity `∫ x mu / ∫ mu` over the output's range (FCL `COG`).
    Centroid,
    /// The `x` that splits the area under `mu` in two halves (FCL `COA`, also read as `BOA`).
    Bisector,
    /// The smallest `x` of maximal membership (FCL `LM`).
    SmallestOfMaximum,
    /// The middle of the maximal memberships (FCL `MM`); see [`crate::Integration`].
    MeanOfMaximum,
    /// The largest `x` of maximal membership (FCL `RM`).
    LargestOfMaximum,
    /// Takagi-Sugeno `Σ w z / Σ w` over fired (rule, term) pairs (FCL `COGS`).
    WeightedAverage,
    /// Takagi-Sugeno `Σ w z` (FCL `COGSS`).
    WeightedSum,
}

impl Defuzzifier {
    /// True for the Takagi-Sugeno methods.
    pub fn is_takagi_sugeno(self) -> bool {
        matches!(
            self,
            Defuzzifier::WeightedAverage | Defuzzifier::WeightedSum
        )
    }

    /// The FCL keyword.
    pub fn fcl_name(self) -> &'static str {
        match self {
            Defuzzifier::Centroid => "COG",
            Defuzzifier::Bisector => "COA",
            Defuzzifier::SmallestOfMaximum => "LM",
            Defuzzifier::MeanOfMaximum => "MM",
            Defuzzifier::LargestOfMaximum => "RM",
            Defuzzifier::WeightedAverage => "COGS",
            Defuzzifier::WeightedSum => "COGSS",
        }
    }

    /// Parses an FCL keyword or fuzzylite class name (case-insensitive).
    pub fn from_name(name: &str) -> Option<Defuzzifier> {
        Some(match name.to_ascii_lowercase().as_str() {
            "cog" | "centroid" => Defuzzifier::Centroid,
            "coa" | "boa" | "bisector" => Defuzzifier::Bisector,
            "lm" | "som" | "smallestofmaximum" => Defuzzifier::SmallestOfMaximum,
            "mm" | "mom" | "meanofmaximum" => Defuzzifier::MeanOfMaximum,
            "rm" | "lom" | "largestofmaximum" => Defuzzifier::LargestOfMaximum,
            "cogs" | "weightedaverage" => Defuzzifier::WeightedAverage,
            "cogss" | "weightedsum" => Defuzzifier::WeightedSum,
            _ => return None,
        })
    }
}

/// What an output does when no rule fires for it (or when its fuzzy set
/// has no area, or its weights sum to zero).
///
/// fuzzylite's files say `DEFAULT := nan`: that maps to `Default(f64::NAN)`,
/// an explicit choice of NaN; `DEFAULT := nan | NC` maps to
/// `HoldPrevious(f64::NAN)`. Nothing else makes an output NaN (except a
/// Takagi-Sugeno `Function` term that computes NaN itself).
#[derive(Debug, Clone, Copy, Default)]
pub enum NoFire {
    /// Return this value.
    Default(f64),
    /// Return the last value computed (by rules) since the engine was built
    /// or reset; before there is one, the given default.
    HoldPrevious(f64),
    /// Fail with [`Error::NoRuleFired`] (the default).
    #[default]
    Error,
}

impl PartialEq for NoFire {
    fn eq(&self, other: &Self) -> bool {
        let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
        match (self, other) {
            (NoFire::Default(a), NoFire::Default(b))
            | (NoFire::HoldPrevious(a), NoFire::HoldPrevious(b)) => same(*a, *b),
            (NoFire::Error, NoFire::Error) => true,
            _ => false,
        }
    }
}

fn check_range(name: &str, range: (f64, f64)) -> Result<()> {
    // The width must be finite too: integration and sampling divide it.
    if !((range.1 - range.0).is_finite() && range.0 < range.1) {
        return Err(Error::InvalidVariable {
            variable: name.to_string(),
            reason: format!(
                "range must be finite with min < max and a finite width max - min, got ({}, {})",
                range.0, range.1
            ),
        });
    }
    Ok(())
}

fn add_term(name: &str, terms: &mut Vec<Term>, term: Term) -> Result<()> {
    if terms.len() >= MAX_TERMS {
        return Err(Error::InvalidVariable {
            variable: name.to_string(),
            reason: format!(
                "term `{}` would be one more than MAX_TERMS ({MAX_TERMS})",
                term.name()
            ),
        });
    }
    if terms.iter().any(|t| t.name() == term.name()) {
        return Err(Error::InvalidVariable {
            variable: name.to_string(),
            reason: format!("term `{}` defined twice", term.name()),
        });
    }
    terms.push(term);
    Ok(())
}

/// An input variable: a name, a range and terms.
#[derive(Debug, Clone, PartialEq)]
pub struct InputVariable {
    name: String,
    range: (f64, f64),
    terms: Vec<Term>,
}

impl InputVariable {
    /// A variable without terms.
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] for a bad name or range.
    pub fn new(name: impl Into<String>, min: f64, max: f64) -> Result<Self> {
        let name = name.into();
        check_name(&name)?;
        check_range(&name, (min, max))?;
        Ok(InputVariable {
            name,
            range: (min, max),
            terms: Vec::new(),
        })
    }

    /// Adds a term (builder style).
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] if a term of that name exists.
    pub fn with_term(mut self, term: Term) -> Result<Self> {
        add_term(&self.name, &mut self.terms, term)?;
        Ok(self)
    }

    /// Adds a term.
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] if a term of that name exists.
    pub fn add_term(&mut self, term: Term) -> Result<()> {
        add_term(&self.name, &mut self.terms, term)
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The range `(min, max)`. Finite inputs outside it are used as given
    /// (not clamped); infinite ones are refused by [`crate::Engine::evaluate`].
    pub fn range(&self) -> (f64, f64) {
        self.range
    }
    /// The terms.
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }
    /// The index of a term.
    pub fn term_index(&self, name: &str) -> Option<usize> {
        self.terms.iter().position(|t| t.name() == name)
    }
}

/// An output variable: a name, a range, terms, and how it is computed.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputVariable {
    name: String,
    range: (f64, f64),
    terms: Vec<Term>,
    defuzzifier: Defuzzifier,
    aggregation: Option<SNorm>,
    no_fire: NoFire,
}

impl OutputVariable {
    /// A variable without terms; centroid, no explicit aggregation (maximum
    /// is used for Mamdani), and [`NoFire::Error`].
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] for a bad name or range.
    pub fn new(name: impl Into<String>, min: f64, max: f64) -> Result<Self> {
        let name = name.into();
        check_name(&name)?;
        check_range(&name, (min, max))?;
        Ok(OutputVariable {
            name,
            range: (min, max),
            terms: Vec::new(),
            defuzzifier: Defuzzifier::Centroid,
            aggregation: None,
            no_fire: NoFire::Error,
        })
    }

    /// Adds a term (builder style).
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] if a term of that name exists.
    pub fn with_term(mut self, term: Term) -> Result<Self> {
        add_term(&self.name, &mut self.terms, term)?;
        Ok(self)
    }

    /// Adds a term.
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] if a term of that name exists.
    pub fn add_term(&mut self, term: Term) -> Result<()> {
        add_term(&self.name, &mut self.terms, term)
    }

    /// Sets the defuzzifier (builder style).
    pub fn with_defuzzifier(mut self, d: Defuzzifier) -> Self {
        self.defuzzifier = d;
        self
    }
    /// Sets the aggregation (builder style); `None` means maximum for Mamdani
    /// outputs and is ignored by Takagi-Sugeno ones.
    pub fn with_aggregation(mut self, a: Option<SNorm>) -> Self {
        self.aggregation = a;
        self
    }
    /// Sets the no-rule-fired policy (builder style).
    pub fn with_no_fire(mut self, p: NoFire) -> Self {
        self.no_fire = p;
        self
    }
    /// Sets the defuzzifier.
    pub fn set_defuzzifier(&mut self, d: Defuzzifier) {
        self.defuzzifier = d;
    }
    /// Sets the aggregation.
    pub fn set_aggregation(&mut self, a: Option<SNorm>) {
        self.aggregation = a;
    }
    /// Sets the no-rule-fired policy.
    pub fn set_no_fire(&mut self, p: NoFire) {
        self.no_fire = p;
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The range `(min, max)` over which the fuzzy set is defuzzified.
    pub fn range(&self) -> (f64, f64) {
        self.range
    }
    /// The terms.
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }
    /// The index of a term.
    pub fn term_index(&self, name: &str) -> Option<usize> {
        self.terms.iter().position(|t| t.name() == name)
    }
    /// The defuzzifier.
    pub fn defuzzifier(&self) -> Defuzzifier {
        self.defuzzifier
    }
    /// The aggregation, if set.
    pub fn aggregation(&self) -> Option<SNorm> {
        self.aggregation
    }
    /// The no-rule-fired policy.
    pub fn no_fire(&self) -> NoFire {
        self.no_fire
    }
}
