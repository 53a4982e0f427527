//! A fuzzy system as data: variables and rule blocks. Build one in code or
//! read one from FCL ([`crate::fcl`]), then make an [`crate::Engine`] of it.

use crate::error::{Error, Result};
use crate::limits::MAX_VARIABLES;
use crate::norm::{SNorm, TNorm};
use crate::rule::Rule;
use crate::term::check_name;
use crate::variable::{InputVariable, OutputVariable};

/// A group of rules sharing their operators.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RuleBlock {
    /// The block's name, if any.
    pub name: Option<String>,
    /// The t-norm for AND; minimum if `None`.
    pub conjunction: Option<TNorm>,
    /// The s-norm for OR; maximum if `None`.
    pub disjunction: Option<SNorm>,
    /// The Mamdani implication (FCL `ACT`); minimum if `None`.
    pub implication: Option<TNorm>,
    /// The rules.
    pub rules: Vec<Rule>,
}

impl RuleBlock {
    /// An empty block with default operators (min, max, min).
    pub fn new() -> Self {
        RuleBlock::default()
    }
    /// Sets the name (builder style).
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = Some(name.into());
        self
    }
    /// Sets the AND t-norm (builder style).
    pub fn with_and(mut self, t: TNorm) -> Self {
        self.conjunction = Some(t);
        self
    }
    /// Sets the OR s-norm (builder style).
    pub fn with_or(mut self, s: SNorm) -> Self {
        self.disjunction = Some(s);
        self
    }
    /// Sets the implication (builder style).
    pub fn with_implication(mut self, t: TNorm) -> Self {
        self.implication = Some(t);
        self
    }
}

/// A fuzzy inference system: inputs, outputs and rule blocks.
///
/// ```
/// use fuzzy::{System, InputVariable, OutputVariable, Term, Shape, NoFire, Engine};
/// let mut sys = System::new("tipper");
/// sys.add_input(InputVariable::new("service", 0.0, 10.0)?
///     .with_term(Term::new("poor", Shape::triangle(0.0, 0.0, 5.0)?)?)?
///     .with_term(Term::new("good", Shape::triangle(5.0, 10.0, 10.0)?)?)?)?;
/// sys.add_output(OutputVariable::new("tip", 0.0, 30.0)?
///     .with_term(Term::new("cheap", Shape::triangle(0.0, 5.0, 10.0)?)?)?
///     .with_term(Term::new("generous", Shape::triangle(20.0, 25.0, 30.0)?)?)?
///     .with_no_fire(NoFire::Default(15.0)))?;
/// sys.add_rule("IF service IS poor THEN tip IS cheap")?;
/// sys.add_rule("IF service IS good THEN tip IS generous")?;
/// let mut engine = Engine::new(sys)?;
/// let tip = engine.evaluate(&[5.0])?[0];
/// assert_eq!(tip, 15.0); // no rule fires at 5: the default
/// # Ok::<(), fuzzy::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct System {
    name: String,
    inputs: Vec<InputVariable>,
    outputs: Vec<OutputVariable>,
    rule_blocks: Vec<RuleBlock>,
}

impl System {
    /// An empty system.
    pub fn new(name: impl Into<String>) -> Self {
        System {
            name: name.into(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            rule_blocks: Vec::new(),
        }
    }

    fn check_new_name(&self, name: &str) -> Result<()> {
        check_name(name)?;
        if self.inputs.len() + self.outputs.len() >= MAX_VARIABLES {
            return Err(Error::InvalidVariable {
                variable: name.to_string(),
                reason: format!("one more than MAX_VARIABLES ({MAX_VARIABLES}) inputs and outputs"),
            });
        }
        if self.inputs.iter().any(|v| v.name() == name)
            || self.outputs.iter().any(|v| v.name() == name)
        {
            return Err(Error::InvalidVariable {
                variable: name.to_string(),
                reason: "a variable of that name exists".into(),
            });
        }
        Ok(())
    }

    /// Adds an input variable.
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] if the name is taken.
    pub fn add_input(&mut self, v: InputVariable) -> Result<()> {
        self.check_new_name(v.name())?;
        self.inputs.push(v);
        Ok(())
    }

    /// Adds an output variable.
    ///
    /// # Errors
    /// [`Error::InvalidVariable`] if the name is taken.
    pub fn add_output(&mut self, v: OutputVariable) -> Result<()> {
        self.check_new_name(v.name())?;
        self.outputs.push(v);
        Ok(())
    }

    /// Adds a rule block (its rules must name this system's variables).
    pub fn add_rule_block(&mut self, block: RuleBlock) {
        self.rule_blocks.push(block);
    }

    /// Parses a rule and adds it to the last rule block (creating one with
    /// default operators if there is none).
    ///
    /// # Errors
    /// [`Error::Rule`], numbered over all the system's rules.
    pub fn add_rule(&mut self, text: &str) -> Result<()> {
        let number = self.rule_count() + 1;
        let rule = Rule::parse(text, &self.inputs, &self.outputs, number)?;
        if self.rule_blocks.is_empty() {
            self.rule_blocks.push(RuleBlock::new());
        }
        self.rule_blocks
            .last_mut()
            .expect("a block exists")
            .rules
            .push(rule);
        Ok(())
    }

    /// The system's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The input variables, in order.
    pub fn inputs(&self) -> &[InputVariable] {
        &self.inputs
    }
    /// The output variables, in order.
    pub fn outputs(&self) -> &[OutputVariable] {
        &self.outputs
    }
    /// Mutable access to the output variables (to change a defuzzifier or policy).
    pub fn outputs_mut(&mut self) -> &mut [OutputVariable] {
        &mut self.outputs
    }
    /// The rule blocks.
    pub fn rule_blocks(&self) -> &[RuleBlock] {
        &self.rule_blocks
    }
    /// Mutable access to the rule blocks.
    pub fn rule_blocks_mut(&mut self) -> &mut [RuleBlock] {
        &mut self.rule_blocks
    }
    /// The number of rules over all blocks.
    pub fn rule_count(&self) -> usize {
        self.rule_blocks.iter().map(|b| b.rules.len()).sum()
    }
    /// The index of an input variable.
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|v| v.name() == name)
    }
    /// The index of an output variable.
    pub fn output_index(&self, name: &str) -> Option<usize> {
        self.outputs.iter().position(|v| v.name() == name)
    }
}
