//! The bodies of the fuzz targets in `fuzz/fuzz_targets/`, also run by the
//! property tests (`tests/suite/fuzz_props.rs`), so that both check the same
//! things. Not part of the API.
//!
//! Each body takes any bytes and panics only when the crate breaks a
//! promise: reading never panics; what loads writes back to FCL that loads
//! to the same system; evaluation ends in an error or in outputs that are
//! finite (or an explicit NaN default, fuzzylite's `DEFAULT := nan`).

use crate::{
    Engine, Expression, InputVariable, Integration, NoFire, OutputVariable, Rule, Shape, System,
    Term, fcl,
};

/// Where the probes put each input, as fractions of its range (outside it too).
const PROBES: [f64; 6] = [0.0, 0.5, 1.0, 0.3, -0.25, 1.25];

/// FCL reader, writer and engine.
pub fn fcl_target(data: &[u8]) {
    if let Ok(text) = core::str::from_utf8(data) {
        fcl_text(text);
    }
}

/// [`fcl_target`] on text.
pub fn fcl_text(text: &str) {
    let Ok(system) = fcl::load(text) else {
        return;
    };
    let written = fcl::write(&system);
    match fcl::load(&written) {
        Ok(again) => assert_eq!(
            again, system,
            "the written FCL reads back differently:\n{written}"
        ),
        Err(e) => panic!("the written FCL does not load: {e}\n{written}"),
    }
    evaluate_probes(system);
}

/// Builds an engine (if the system is consistent) and evaluates it at the
/// probes, exactly and sampled, checking every outcome.
fn evaluate_probes(system: System) {
    let Ok(mut engine) = Engine::new(system) else {
        return;
    };
    let ranges: Vec<(f64, f64)> = engine
        .system()
        .inputs()
        .iter()
        .map(InputVariable::range)
        .collect();
    for integration in [Integration::Exact, Integration::Sampled { resolution: 101 }] {
        engine
            .set_integration_all(integration)
            .expect("a valid resolution");
        for k in 0..PROBES.len() {
            let x: Vec<f64> = ranges
                .iter()
                .enumerate()
                .map(|(i, &(lo, hi))| lo + (hi - lo) * PROBES[(k + i) % PROBES.len()])
                .collect();
            check_outcome(&mut engine, &x);
        }
    }
}

/// One evaluation: an error, or outputs that are finite unless the output
/// took an explicit NaN default.
fn check_outcome(engine: &mut Engine, x: &[f64]) {
    let Ok(y) = engine.evaluate(x) else {
        return;
    };
    let y = y.to_vec();
    for (o, v) in y.iter().enumerate() {
        if v.is_finite() {
            continue;
        }
        let out = &engine.system().outputs()[o];
        let explicit_nan = engine.used_no_fire_policy()[o]
            && matches!(out.no_fire(), NoFire::Default(d) | NoFire::HoldPrevious(d) if d.is_nan());
        assert!(
            explicit_nan,
            "output `{}` is {v} at {x:?} without an explicit NaN default",
            out.name()
        );
    }
}

/// The variables [`rule_target`] parses against: words that are also hedges
/// and keywords on purpose.
fn rule_scope() -> (Vec<InputVariable>, Vec<OutputVariable>) {
    let term = |name: &str, a: f64| {
        Term::new(
            name,
            Shape::Triangle {
                a,
                b: a + 0.5,
                c: a + 1.0,
            },
        )
        .expect("a valid term")
    };
    let input = |name: &str| {
        InputVariable::new(name, 0.0, 2.0)
            .and_then(|v| v.with_term(term("lo", 0.0)))
            .and_then(|v| v.with_term(term("hi", 1.0)))
            .and_then(|v| v.with_term(term("very", 0.5)))
            .expect("a valid input")
    };
    let output = OutputVariable::new("y", 0.0, 2.0)
        .and_then(|v| v.with_term(term("s", 0.0)))
        .and_then(|v| v.with_term(term("m", 1.0)))
        .map(|v| v.with_no_fire(NoFire::Default(0.0)))
        .expect("a valid output");
    (vec![input("a"), input("b")], vec![output])
}

/// Rule parser and printer, and the engine on the rule.
pub fn rule_target(data: &[u8]) {
    if let Ok(text) = core::str::from_utf8(data) {
        rule_text(text);
    }
}

/// [`rule_target`] on text.
pub fn rule_text(text: &str) {
    let (inputs, outputs) = rule_scope();
    let Ok(rule) = Rule::parse(text, &inputs, &outputs, 1) else {
        return;
    };
    let printed = rule.to_string();
    match Rule::parse(&printed, &inputs, &outputs, 1) {
        Ok(again) => assert_eq!(
            again, rule,
            "`{text}` prints as `{printed}`, which reads back differently"
        ),
        Err(e) => panic!("`{text}` prints as `{printed}`, which does not parse: {e}"),
    }
    let mut system = System::new("rule");
    for v in inputs {
        system.add_input(v).expect("distinct names");
    }
    for v in outputs {
        system.add_output(v).expect("distinct names");
    }
    system.add_rule(&printed).expect("parsed once already");
    evaluate_probes(system);
}

/// Expression parser, evaluation, and the engine on a `Function` term of it.
pub fn expression_target(data: &[u8]) {
    if let Ok(text) = core::str::from_utf8(data) {
        expression_text(text);
    }
}

/// [`expression_target`] on text.
pub fn expression_text(text: &str) {
    let Ok(e) = Expression::parse(text) else {
        return;
    };
    let again = Expression::parse(e.text()).expect("an expression's own text parses");
    for v in [0.0, 1.0, -1.5, 1e308, -1e-308] {
        let a = e.eval(|_| v);
        let b = again.eval(|_| v);
        assert!(
            a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
            "`{text}` and its text evaluate differently at {v}: {a} vs {b}"
        );
    }
    // A Takagi-Sugeno system whose inputs are the expression's variables.
    let mut system = System::new("expression");
    for name in e.variables().iter().take(8) {
        let Ok(v) = InputVariable::new(name.clone(), -2.0, 3.0) else {
            return;
        };
        if system.add_input(v).is_err() {
            return;
        }
    }
    if e.variables().len() > 8 || e.variables().iter().any(|v| v == "y") {
        return;
    }
    let Ok(output) = OutputVariable::new("y", 0.0, 1.0)
        .and_then(|v| v.with_term(Term::new("f", Shape::Function(e))?))
        .map(|v| v.with_defuzzifier(crate::Defuzzifier::WeightedAverage))
    else {
        return;
    };
    system.add_output(output).expect("a new name");
    let rule = match system.inputs().first() {
        Some(v) => format!("IF {} IS any THEN y IS f", v.name()),
        None => return,
    };
    if system.add_rule(&rule).is_ok() {
        evaluate_probes(system);
    }
}
