//! Evaluation: a [`System`] compiled to indices, with preallocated buffers.

use crate::defuzz::{self, Act, Work};
use crate::error::{Error, Result};
use crate::limits::{MAX_RULE_DEPTH, MAX_RULES};
use crate::norm::{Hedge, SNorm, TNorm};
use crate::rule::Antecedent;
use crate::system::System;
use crate::term::{Shape, Term};
use crate::variable::{Defuzzifier, NoFire};

/// How a Mamdani output's fuzzy set is integrated (centroid, bisector) or
/// searched (smallest/middle/largest of maximum).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integration {
    /// Exact where the aggregated set is piecewise linear (piecewise-linear
    /// terms, min or product implication, max / bounded sum / unbounded sum
    /// aggregation): the set's breakpoints, clipping points and the
    /// crossings of the max are found and each linear piece is integrated in
    /// closed form. Elsewhere, the pieces between those breakpoints are
    /// first split where a curved term meets its clipping level or two
    /// activated terms cross (found by scanning 16 cells per piece, then
    /// bisection), then integrated by adaptive Gauss-Kronrod (7/15)
    /// quadrature with an error estimate below `1e-11` per unit length on the
    /// area (and `1e-11 max(|min|, |max|)` on the moment), so the centroid's
    /// error is about `1e-11 (max - min)` divided by the area. For the
    /// maximum-based defuzzifiers, curved pieces are searched on 256 samples
    /// each.
    ///
    /// Mean of maximum here is the middle of the set of maximal points:
    /// the length-weighted mean of the plateaus' midpoints, or the middle
    /// of the smallest and largest maximum if there are no plateaus.
    #[default]
    Exact,
    /// fuzzylite 6.0's sampling: `resolution` midpoints
    /// `x_i = min + (i + 1/2) (max - min) / resolution`; centroid
    /// `Σ x mu / Σ mu`, fuzzylite's bisector, and its maxima rules
    /// (memberships within 1e-6 count as equal; mean of maximum is the
    /// middle of the first plateau).
    Sampled {
        /// The number of samples.
        resolution: usize,
    },
}

/// How hedges in a consequent (`THEN q IS very small`) act on the rule's degree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ConsequentHedges {
    /// Each conclusion's hedges act on the rule's degree alone.
    #[default]
    PerConclusion,
    /// As fuzzylite 6.0 does: the degree modified by one conclusion's hedges
    /// carries over to the next conclusions of the same rule.
    Cumulative,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum VarRef {
    Input(usize),
    Output(usize),
}

#[derive(Debug, Clone)]
enum Node {
    Is {
        var: VarRef,
        term: Option<usize>,
        hedges: Vec<Hedge>,
    },
    And(Box<Node>, Box<Node>),
    Or(Box<Node>, Box<Node>),
    Not(Box<Node>),
}

#[derive(Debug, Clone)]
struct CRule {
    antecedent: Node,
    conclusions: Vec<(usize, usize, Vec<Hedge>)>,
    weight: f64,
    and: TNorm,
    or: SNorm,
    implication: TNorm,
}

/// A compiled term.
#[derive(Debug, Clone)]
pub(crate) struct CTerm {
    pub term: Term,
    /// Height-scaled points if piecewise linear.
    pub pl: Option<Vec<(f64, f64)>>,
    /// Abscissae where the formula changes (PL points included).
    pub kinks: Vec<f64>,
    ts: TsValue,
}

#[derive(Debug, Clone)]
enum TsValue {
    None,
    Constant(f64),
    Linear(Vec<f64>),
    Function(Vec<VarRef>),
}

impl CTerm {
    #[inline]
    pub fn membership(&self, x: f64) -> f64 {
        self.term.membership(x)
    }
}

#[derive(Debug, Clone)]
pub(crate) struct OutputDef {
    pub lo: f64,
    pub hi: f64,
    pub terms: Vec<CTerm>,
    pub defuzzifier: Defuzzifier,
    pub aggregation: SNorm,
    pub chain_aggregation: SNorm,
    pub no_fire: NoFire,
    pub integration: Integration,
}

/// A fuzzy system ready to evaluate. Built once from a [`System`]; every
/// buffer evaluation needs is allocated then, so [`Engine::evaluate`]
/// allocates nothing.
///
/// Rules are evaluated in order (over all rule blocks). A rule fires when
/// its degree (weight x antecedent) exceeds the firing threshold (0 by
/// default; fuzzylite uses 1e-6). Then the outputs are computed in order.
#[derive(Debug, Clone)]
pub struct Engine {
    system: System,
    input_terms: Vec<Vec<Term>>,
    /// Offsets of each input's terms in `memberships`.
    offsets: Vec<usize>,
    memberships: Vec<f64>,
    rules: Vec<CRule>,
    outputs: Vec<OutputDef>,
    /// The order in which outputs are computed: each after the outputs its
    /// `Function` terms read.
    order: Vec<usize>,
    work: Vec<Work>,
    acts: Vec<Vec<Act>>,
    inputs: Vec<f64>,
    values: Vec<f64>,
    previous: Vec<f64>,
    defaulted: Vec<bool>,
    strengths: Vec<f64>,
    threshold: f64,
    consequent_hedges: ConsequentHedges,
}

fn invalid(msg: String) -> Error {
    Error::InvalidSystem(msg)
}

impl Engine {
    /// Compiles a system.
    ///
    /// # Errors
    /// [`Error::InvalidSystem`] (or the validation errors of terms and rules)
    /// if the system is inconsistent: an unknown name in a rule, a
    /// Takagi-Sugeno term on a Mamdani output or the reverse, a `Linear`
    /// term with the wrong number of coefficients, a `Function` naming an
    /// unknown variable, `Function` terms that read their own output or
    /// outputs that read each other, more than
    /// [`MAX_RULES`](crate::limits::MAX_RULES) rules, and ([`Error::Rule`])
    /// a condition deeper than [`MAX_RULE_DEPTH`](crate::limits::MAX_RULE_DEPTH).
    ///
    /// Outputs are computed in the system's order, except that an output
    /// whose `Function` terms read other outputs comes after them.
    pub fn new(system: System) -> Result<Engine> {
        let n_in = system.inputs().len();
        let n_rules = system.rule_count();
        if n_rules > MAX_RULES {
            return Err(invalid(format!(
                "the system has {n_rules} rules, more than MAX_RULES ({MAX_RULES})"
            )));
        }
        let find = |name: &str| -> Option<VarRef> {
            system
                .input_index(name)
                .map(VarRef::Input)
                .or_else(|| system.output_index(name).map(VarRef::Output))
        };
        let mut input_terms = Vec::new();
        for v in system.inputs() {
            for t in v.terms() {
                t.shape().validate()?;
                if t.shape().is_takagi_sugeno() {
                    return Err(invalid(format!(
                        "input `{}`: term `{}` is a Takagi-Sugeno term ({}), not a membership function",
                        v.name(),
                        t.name(),
                        t.shape().name()
                    )));
                }
            }
            input_terms.push(v.terms().to_vec());
        }
        let mut outputs = Vec::new();
        for v in system.outputs() {
            let ts = v.defuzzifier().is_takagi_sugeno();
            let mut terms = Vec::new();
            for t in v.terms() {
                t.shape().validate()?;
                if ts != t.shape().is_takagi_sugeno() {
                    return Err(invalid(format!(
                        "output `{}`: term `{}` ({}) does not suit the defuzzifier {:?}",
                        v.name(),
                        t.name(),
                        t.shape().name(),
                        v.defuzzifier()
                    )));
                }
                let ts_value = match t.shape() {
                    Shape::Constant(c) => TsValue::Constant(*c),
                    Shape::Linear(c) => {
                        if c.len() != n_in && c.len() != n_in + 1 {
                            return Err(invalid(format!(
                                "output `{}`: Linear term `{}` has {} coefficients; the system has {} inputs",
                                v.name(),
                                t.name(),
                                c.len(),
                                n_in
                            )));
                        }
                        TsValue::Linear(c.clone())
                    }
                    Shape::Function(e) => {
                        let mut b = Vec::new();
                        for name in e.variables() {
                            b.push(find(name).ok_or_else(|| {
                                invalid(format!(
                                    "output `{}`: Function term `{}` names unknown variable `{name}`",
                                    v.name(),
                                    t.name()
                                ))
                            })?);
                        }
                        TsValue::Function(b)
                    }
                    _ => TsValue::None,
                };
                let pl = t
                    .shape()
                    .piecewise_linear()
                    .map(|p| p.into_iter().map(|(x, y)| (x, y * t.height())).collect());
                terms.push(CTerm {
                    term: t.clone(),
                    pl,
                    kinks: t.shape().kinks(),
                    ts: ts_value,
                });
            }
            if let NoFire::Default(d) | NoFire::HoldPrevious(d) = v.no_fire()
                && d.is_infinite()
            {
                return Err(invalid(format!(
                    "output `{}`: the default value {d} is infinite (NaN or a finite value only)",
                    v.name()
                )));
            }
            let (lo, hi) = v.range();
            let aggregation = v.aggregation().unwrap_or(SNorm::Maximum);
            outputs.push(OutputDef {
                lo,
                hi,
                terms,
                defuzzifier: v.defuzzifier(),
                aggregation,
                chain_aggregation: v.aggregation().unwrap_or(if ts {
                    SNorm::UnboundedSum
                } else {
                    SNorm::Maximum
                }),
                no_fire: v.no_fire(),
                integration: Integration::Exact,
            });
        }
        let order = output_order(&system, &outputs)?;
        // rules
        let mut rules = Vec::new();
        let mut n_concl = vec![0usize; outputs.len()];
        for block in system.rule_blocks() {
            for rule in &block.rules {
                let number = rules.len() + 1;
                let depth = rule.antecedent.depth();
                if depth > MAX_RULE_DEPTH {
                    return Err(Error::Rule {
                        rule: number,
                        column: 1,
                        message: format!(
                            "the condition nests {depth} levels deep, deeper than MAX_RULE_DEPTH ({MAX_RULE_DEPTH})"
                        ),
                    });
                }
                let antecedent = compile(&rule.antecedent, &system, number)?;
                let mut conclusions = Vec::new();
                for c in &rule.conclusions {
                    let o = system
                        .output_index(&c.variable)
                        .ok_or_else(|| Error::Rule {
                            rule: number,
                            column: 1,
                            message: format!("unknown output variable `{}`", c.variable),
                        })?;
                    let t = system.outputs()[o]
                        .term_index(&c.term)
                        .ok_or_else(|| Error::Rule {
                            rule: number,
                            column: 1,
                            message: format!(
                                "unknown term `{}` of variable `{}`",
                                c.term, c.variable
                            ),
                        })?;
                    n_concl[o] += 1;
                    conclusions.push((o, t, c.hedges.clone()));
                }
                if !(0.0..=1.0).contains(&rule.weight) {
                    return Err(Error::Rule {
                        rule: number,
                        column: 1,
                        message: format!("weight {} is not within [0, 1]", rule.weight),
                    });
                }
                rules.push(CRule {
                    antecedent,
                    conclusions,
                    weight: rule.weight,
                    and: block.conjunction.unwrap_or(TNorm::Minimum),
                    or: block.disjunction.unwrap_or(SNorm::Maximum),
                    implication: block.implication.unwrap_or(TNorm::Minimum),
                });
            }
        }
        let work = outputs
            .iter()
            .zip(&n_concl)
            .map(|(o, &n)| Work::new(o, n))
            .collect();
        let acts = n_concl.iter().map(|&n| Vec::with_capacity(n)).collect();
        let n_out = outputs.len();
        let n_rules = rules.len();
        let mut offsets = Vec::new();
        let mut total = 0;
        for t in &input_terms {
            offsets.push(total);
            total += t.len();
        }
        Ok(Engine {
            system,
            input_terms,
            offsets,
            memberships: vec![0.0; total],
            rules,
            outputs,
            order,
            work,
            acts,
            inputs: vec![f64::NAN; n_in],
            values: vec![f64::NAN; n_out],
            previous: vec![f64::NAN; n_out],
            defaulted: vec![false; n_out],
            strengths: vec![0.0; n_rules],
            threshold: 0.0,
            consequent_hedges: ConsequentHedges::PerConclusion,
        })
    }

    /// The system this engine evaluates.
    pub fn system(&self) -> &System {
        &self.system
    }

    /// Sets how an output is integrated.
    ///
    /// # Errors
    /// [`Error::Unknown`] for a bad index, [`Error::InvalidSystem`] for a zero resolution.
    pub fn set_integration(&mut self, output: usize, integration: Integration) -> Result<()> {
        if let Integration::Sampled { resolution: 0 } = integration {
            return Err(invalid("resolution must be at least 1".into()));
        }
        let o = self.outputs.get_mut(output).ok_or(Error::Unknown {
            kind: "output variable",
            name: output.to_string(),
        })?;
        o.integration = integration;
        Ok(())
    }

    /// Sets how every output is integrated.
    ///
    /// # Errors
    /// [`Error::InvalidSystem`] for a zero resolution.
    pub fn set_integration_all(&mut self, integration: Integration) -> Result<()> {
        for i in 0..self.outputs.len() {
            self.set_integration(i, integration)?;
        }
        Ok(())
    }

    /// The integration of an output.
    pub fn integration(&self, output: usize) -> Option<Integration> {
        self.outputs.get(output).map(|o| o.integration)
    }

    /// A rule fires only when its degree exceeds this (default 0).
    pub fn set_firing_threshold(&mut self, threshold: f64) {
        self.threshold = threshold;
    }

    /// Sets how consequent hedges act (default [`ConsequentHedges::PerConclusion`]).
    pub fn set_consequent_hedges(&mut self, c: ConsequentHedges) {
        self.consequent_hedges = c;
    }

    /// fuzzylite 6.0's conventions: firing threshold 1e-6 and cumulative
    /// consequent hedges. (Resolutions are per output: [`Engine::set_integration`].)
    pub fn set_fuzzylite_conventions(&mut self) {
        self.threshold = 1e-6;
        self.consequent_hedges = ConsequentHedges::Cumulative;
    }

    /// Forgets the previous outputs held by [`NoFire::HoldPrevious`].
    pub fn reset(&mut self) {
        self.previous.fill(f64::NAN);
        self.values.fill(f64::NAN);
    }

    /// The index of an input variable.
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.system.input_index(name)
    }

    /// The index of an output variable.
    pub fn output_index(&self, name: &str) -> Option<usize> {
        self.system.output_index(name)
    }

    /// The outputs of the last evaluation.
    pub fn outputs(&self) -> &[f64] {
        &self.values
    }

    /// Each rule's degree (weight x antecedent) in the last evaluation,
    /// numbered over all rule blocks; also those that did not fire.
    pub fn rule_strengths(&self) -> &[f64] {
        &self.strengths
    }

    /// The rules that fired in the last evaluation: `(index, degree)`.
    pub fn fired_rules(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        let t = self.threshold;
        self.strengths
            .iter()
            .copied()
            .enumerate()
            .filter(move |&(_, d)| d > t)
    }

    /// For each output, whether the last evaluation used its [`NoFire`] policy.
    pub fn used_no_fire_policy(&self) -> &[bool] {
        &self.defaulted
    }

    /// Evaluates the system. `inputs` are in the system's input order; the
    /// result is in its output order.
    ///
    /// # Errors
    /// [`Error::InputCount`], [`Error::NanInput`], [`Error::InfiniteInput`]
    /// (inputs must be finite), [`Error::NoRuleFired`] for an output whose
    /// policy is [`NoFire::Error`], or [`Error::NonFinite`] naming a
    /// membership, a rule's degree, a term or an output whose value is not
    /// finite. Outputs are then finite, except an explicit
    /// `NoFire::Default(f64::NAN)` (fuzzylite's `DEFAULT := nan`).
    pub fn evaluate(&mut self, inputs: &[f64]) -> Result<&[f64]> {
        if inputs.len() != self.inputs.len() {
            return Err(Error::InputCount {
                expected: self.inputs.len(),
                got: inputs.len(),
            });
        }
        if let Some(i) = inputs.iter().position(|x| !x.is_finite()) {
            let variable = self.system.inputs()[i].name().to_string();
            return Err(if inputs[i].is_nan() {
                Error::NanInput { variable }
            } else {
                Error::InfiniteInput {
                    variable,
                    value: inputs[i],
                }
            });
        }
        self.inputs.copy_from_slice(inputs);
        for a in &mut self.acts {
            a.clear();
        }
        for (i, terms) in self.input_terms.iter().enumerate() {
            let x = self.inputs[i];
            let base = self.offsets[i];
            for (t, term) in terms.iter().enumerate() {
                let m = term.membership(x);
                if !m.is_finite() {
                    return Err(Error::NonFinite {
                        what: format!(
                            "the membership of term `{}` of input `{}` at {x}",
                            term.name(),
                            self.system.inputs()[i].name()
                        ),
                        value: m,
                    });
                }
                self.memberships[base + t] = m;
            }
        }
        let env = Env {
            memberships: &self.memberships,
            offsets: &self.offsets,
            outputs: &self.outputs,
        };
        for (r, rule) in self.rules.iter().enumerate() {
            let d = rule.weight * degree(&rule.antecedent, rule, &env, &self.acts);
            if !d.is_finite() {
                return Err(Error::NonFinite {
                    what: format!("the degree of rule {}", r + 1),
                    value: d,
                });
            }
            self.strengths[r] = d;
            if d > self.threshold {
                let mut carried = d;
                for (o, t, hedges) in &rule.conclusions {
                    let base = match self.consequent_hedges {
                        ConsequentHedges::PerConclusion => d,
                        ConsequentHedges::Cumulative => carried,
                    };
                    let deg = hedges.iter().rev().fold(base, |v, h| h.apply(v));
                    if !deg.is_finite() {
                        return Err(Error::NonFinite {
                            what: format!(
                                "the degree of rule {} for its conclusion on output `{}` (after its hedges)",
                                r + 1,
                                self.system.outputs()[*o].name()
                            ),
                            value: deg,
                        });
                    }
                    carried = deg;
                    self.acts[*o].push(Act {
                        term: *t,
                        degree: deg,
                        implication: rule.implication,
                    });
                }
            }
        }
        for &o in &self.order {
            let def = &self.outputs[o];
            let acts = &self.acts[o];
            let computed = if acts.is_empty() {
                None
            } else if def.defuzzifier.is_takagi_sugeno() {
                let (mut sum, mut weights) = (0.0, 0.0);
                for a in acts {
                    let z = match &def.terms[a.term].ts {
                        TsValue::Constant(c) => *c,
                        TsValue::Linear(c) => {
                            let mut z: f64 = c.iter().zip(&self.inputs).map(|(c, x)| c * x).sum();
                            if c.len() > self.inputs.len() {
                                z += c[c.len() - 1];
                            }
                            z
                        }
                        TsValue::Function(b) => {
                            let Shape::Function(e) = def.terms[a.term].term.shape() else {
                                unreachable!("bound as a function")
                            };
                            e.eval(|i| match b[i] {
                                VarRef::Input(k) => self.inputs[k],
                                VarRef::Output(k) => self.values[k],
                            })
                        }
                        TsValue::None => f64::NAN,
                    };
                    if !z.is_finite() {
                        return Err(Error::NonFinite {
                            what: format!(
                                "the value of term `{}` of output `{}`",
                                def.terms[a.term].term.name(),
                                self.system.outputs()[o].name()
                            ),
                            value: z,
                        });
                    }
                    sum += a.degree * z;
                    weights += a.degree;
                }
                match def.defuzzifier {
                    Defuzzifier::WeightedSum => Some(sum),
                    _ if weights > 0.0 => Some(sum / weights),
                    _ => None,
                }
            } else {
                defuzz::defuzzify(def, acts, &mut self.work[o])
            };
            if let Some(v) = computed
                && !v.is_finite()
            {
                let name = self.system.outputs()[o].name();
                let what = if def.defuzzifier.is_takagi_sugeno() {
                    format!("output `{name}` (the weighted sum of its terms' values)")
                } else if let Some((t, x, value)) = defuzz::non_finite_term(def, acts) {
                    return Err(Error::NonFinite {
                        what: format!(
                            "the implied membership of term `{}` of output `{name}` at {x}",
                            def.terms[t].term.name()
                        ),
                        value,
                    });
                } else {
                    format!(
                        "output `{name}` (its fuzzy set, aggregated with {})",
                        def.aggregation.fcl_name()
                    )
                };
                return Err(Error::NonFinite { what, value: v });
            }
            let value = match computed {
                Some(v) => {
                    self.defaulted[o] = false;
                    v
                }
                None => {
                    self.defaulted[o] = true;
                    match def.no_fire {
                        NoFire::Default(v) => v,
                        NoFire::HoldPrevious(v) => {
                            if self.previous[o].is_nan() {
                                v
                            } else {
                                self.previous[o]
                            }
                        }
                        NoFire::Error => {
                            return Err(Error::NoRuleFired {
                                output: self.system.outputs()[o].name().to_string(),
                            });
                        }
                    }
                }
            };
            if value.is_finite() {
                self.previous[o] = value;
            }
            self.values[o] = value;
        }
        Ok(&self.values)
    }
}

/// The order in which to compute the outputs: the system's order, except
/// that an output comes after the outputs its `Function` terms read (Kahn's
/// algorithm, taking the first ready output each time).
///
/// # Errors
/// [`Error::InvalidSystem`] naming the term when an output reads itself, or
/// the outputs and terms of a cycle.
fn output_order(system: &System, outputs: &[OutputDef]) -> Result<Vec<usize>> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let n = outputs.len();
    let name = |o: usize| system.outputs()[o].name();
    // reads[o]: (output read, the term of `o` that reads it)
    let mut reads: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    let mut readers: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (o, def) in outputs.iter().enumerate() {
        for (t, term) in def.terms.iter().enumerate() {
            let TsValue::Function(vars) = &term.ts else {
                continue;
            };
            for v in vars {
                if let VarRef::Output(k) = *v {
                    if k == o {
                        return Err(invalid(format!(
                            "output `{}`: Function term `{}` reads its own output",
                            name(o),
                            term.term.name()
                        )));
                    }
                    reads[o].push((k, t));
                    readers[k].push(o);
                }
            }
        }
    }
    let mut waiting: Vec<usize> = reads.iter().map(Vec::len).collect();
    let mut ready: BinaryHeap<Reverse<usize>> =
        (0..n).filter(|&o| waiting[o] == 0).map(Reverse).collect();
    let mut done = vec![false; n];
    let mut order = Vec::with_capacity(n);
    while let Some(Reverse(o)) = ready.pop() {
        done[o] = true;
        order.push(o);
        for &r in &readers[o] {
            waiting[r] -= 1;
            if waiting[r] == 0 {
                ready.push(Reverse(r));
            }
        }
    }
    if order.len() == n {
        return Ok(order);
    }
    // Every output left reads another one left: follow the reads to a cycle.
    let mut path: Vec<(usize, usize)> = Vec::new();
    let mut at = (0..n).find(|&o| !done[o]).unwrap_or(0);
    loop {
        if let Some(p) = path.iter().position(|&(o, _)| o == at) {
            path.drain(..p);
            break;
        }
        let Some(&(next, t)) = reads[at].iter().find(|&&(k, _)| !done[k]) else {
            break;
        };
        path.push((at, t));
        at = next;
    }
    let cycle: Vec<String> = path
        .iter()
        .enumerate()
        .map(|(i, &(o, t))| {
            let next = path[(i + 1) % path.len()].0;
            format!(
                "output `{}` (Function term `{}`) reads `{}`",
                name(o),
                outputs[o].terms[t].term.name(),
                name(next)
            )
        })
        .collect();
    Err(invalid(format!(
        "outputs read each other through Function terms: {}",
        cycle.join(", ")
    )))
}

fn compile(a: &Antecedent, system: &System, number: usize) -> Result<Node> {
    Ok(match a {
        Antecedent::Is {
            variable,
            hedges,
            term,
        } => {
            let unknown = |msg: String| Error::Rule {
                rule: number,
                column: 1,
                message: msg,
            };
            let (var, terms) = if let Some(i) = system.input_index(variable) {
                (VarRef::Input(i), system.inputs()[i].terms())
            } else if let Some(o) = system.output_index(variable) {
                (VarRef::Output(o), system.outputs()[o].terms())
            } else {
                return Err(unknown(format!("unknown variable `{variable}`")));
            };
            let term = match term {
                Some(t) => Some(terms.iter().position(|x| x.name() == t).ok_or_else(|| {
                    unknown(format!("unknown term `{t}` of variable `{variable}`"))
                })?),
                None => {
                    if hedges.last() != Some(&Hedge::Any) {
                        return Err(unknown(format!(
                            "a proposition on `{variable}` has no term"
                        )));
                    }
                    None
                }
            };
            Node::Is {
                var,
                term,
                hedges: hedges.clone(),
            }
        }
        Antecedent::And(l, r) => Node::And(
            Box::new(compile(l, system, number)?),
            Box::new(compile(r, system, number)?),
        ),
        Antecedent::Or(l, r) => Node::Or(
            Box::new(compile(l, system, number)?),
            Box::new(compile(r, system, number)?),
        ),
        Antecedent::Not(x) => Node::Not(Box::new(compile(x, system, number)?)),
    })
}

struct Env<'a> {
    memberships: &'a [f64],
    offsets: &'a [usize],
    outputs: &'a [OutputDef],
}

fn degree(node: &Node, rule: &CRule, env: &Env<'_>, acts: &[Vec<Act>]) -> f64 {
    match node {
        Node::Is { var, term, hedges } => match term {
            None => hedges[..hedges.len() - 1]
                .iter()
                .rev()
                .fold(1.0, |v, h| h.apply(v)),
            Some(t) => {
                let mu = match *var {
                    VarRef::Input(i) => env.memberships[env.offsets[i] + *t],
                    VarRef::Output(o) => {
                        let s = env.outputs[o].chain_aggregation;
                        acts[o]
                            .iter()
                            .filter(|a| a.term == *t)
                            .fold(0.0, |m, a| s.apply(m, a.degree))
                    }
                };
                hedges.iter().rev().fold(mu, |v, h| h.apply(v))
            }
        },
        Node::And(l, r) => rule
            .and
            .apply(degree(l, rule, env, acts), degree(r, rule, env, acts)),
        Node::Or(l, r) => rule
            .or
            .apply(degree(l, rule, env, acts), degree(r, rule, env, acts)),
        Node::Not(x) => 1.0 - degree(x, rule, env, acts),
    }
}
