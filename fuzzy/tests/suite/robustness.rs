//! Bad input ends in an error that names where it is and the limit broken,
//! never in a panic, an abort, a stack overflow or a hang. One test per
//! class of bad input; each says what the input used to do.

use fuzzy::limits::{
    MAX_EXPRESSION_BYTES, MAX_EXPRESSION_DEPTH, MAX_RULE_BYTES, MAX_RULE_DEPTH, MAX_RULES,
};
use fuzzy::{Antecedent, Engine, Error, Rule, System, fcl};

/// A system with input `x` (terms `a`, `b`) and Mamdani output `y` (terms
/// `g`, `h`); `rules` goes inside the rule block, `block` before the rules.
fn mamdani(block: &str, rules: &str) -> String {
    format!(
        "FUNCTION_BLOCK t
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM a := Triangle 0 0.5 1; TERM b := Gaussian 0.8 0.2; END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 10); TERM g := Triangle 0 2 4; TERM h := Gaussian 7 1;
  METHOD : COG; DEFAULT := 0; END_DEFUZZIFY
RULEBLOCK r
{block}
{rules}
END_RULEBLOCK
END_FUNCTION_BLOCK
"
    )
}

/// The line of `rules`' first line in [`mamdani`]'s text (with a one-line block).
const RULE_LINE: usize = 9;

fn fcl_error(text: &str) -> (usize, usize, String) {
    match fcl::load(text) {
        Err(Error::Fcl {
            line,
            column,
            message,
        }) => (line, column, message),
        other => panic!("expected an FCL error, got {other:?}"),
    }
}

// Used to overflow the stack (abort) at about 7,700 parentheses.
#[test]
fn deep_parentheses_in_a_rule_are_refused_with_line_and_limit() {
    let n = 7_700;
    let rule = format!(
        "RULE 1 : IF {}x IS a{} THEN y IS g;",
        "(".repeat(n),
        ")".repeat(n)
    );
    let (line, column, message) = fcl_error(&mamdani("", &rule));
    assert_eq!(line, RULE_LINE);
    // the parenthesis one past the limit, twice MAX_RULE_DEPTH: "RULE 1 : IF " is 12 characters
    assert_eq!(column, 12 + 2 * MAX_RULE_DEPTH + 1);
    assert!(
        message.contains("MAX_RULE_DEPTH") && message.contains(&(2 * MAX_RULE_DEPTH).to_string()),
        "{message}"
    );
    // at the limit it loads
    let d = 2 * MAX_RULE_DEPTH;
    let ok = format!(
        "RULE 1 : IF {}x IS a{} THEN y IS g;",
        "(".repeat(d),
        ")".repeat(d)
    );
    let mut engine = Engine::new(fcl::load(&mamdani("", &ok)).unwrap()).unwrap();
    // x = 0.5: `a` fully, so `g` unclipped: centroid of the triangle (0, 2, 4) is 2
    assert!((engine.evaluate(&[0.5]).unwrap()[0] - 2.0).abs() < 1e-9);
}

// Used to overflow the stack at about 15,900 chained NOTs.
#[test]
fn chained_nots_are_refused_with_line_and_limit() {
    let rule = format!("RULE 1 : IF {}x IS a THEN y IS g;", "NOT ".repeat(15_900));
    let (line, _, message) = fcl_error(&mamdani("", &rule));
    assert_eq!(line, RULE_LINE);
    assert!(
        message.contains("rule 1") && message.contains("MAX_RULE_DEPTH"),
        "{message}"
    );
}

// Used to overflow the stack in the rule compiler at about 15,900 chained
// ANDs or ORs (a rule that long is now refused by its length first, see
// `over_long_rules_and_expressions_are_refused_by_length`); a chain past the
// depth within the length is refused at the operator past the limit.
#[test]
fn long_and_or_chains_are_refused_with_line_and_limit() {
    for op in ["AND", "OR"] {
        let chain = vec!["x IS a"; 2 * MAX_RULE_DEPTH].join(&format!(" {op} "));
        let rule = format!("RULE 1 : IF {chain} THEN y IS g;");
        let (line, column, message) = fcl_error(&mamdani("", &rule));
        assert_eq!(line, RULE_LINE, "{op}");
        // the operator that makes the tree one level too deep: the condition
        // starts at column 13, each operand is 6 characters, each " OP " op.len() + 2
        let at = 13 + MAX_RULE_DEPTH * "x IS a".len() + (MAX_RULE_DEPTH - 1) * (op.len() + 2) + 1;
        assert_eq!(column, at, "{op}: {message}");
        assert!(message.contains("MAX_RULE_DEPTH"), "{message}");
    }
}

/// A condition built in code, `x IS a AND (x IS a AND (...))`, `depth` deep,
/// built and dropped without deep recursion in this test's own code.
fn deep_condition(depth: usize) -> Antecedent {
    let leaf = || Antecedent::Is {
        variable: "x".into(),
        hedges: Vec::new(),
        term: Some("a".into()),
    };
    let mut a = leaf();
    for _ in 1..depth {
        a = Antecedent::And(Box::new(leaf()), Box::new(a));
    }
    a
}

#[test]
fn deep_conditions_built_in_code_are_refused_by_the_engine() {
    let mut system = fcl::load(&mamdani("", "RULE 1 : IF x IS a THEN y IS g;")).unwrap();
    let depth = 1_000;
    let deep = deep_condition(depth);
    assert_eq!(deep.depth(), depth);
    // printing does not recurse: it reads back (as right-nested parentheses
    // it is too deep for the parser, which names the limit)
    let text = deep.to_string();
    assert_eq!(text.matches("x IS a").count(), depth);
    system.rule_blocks_mut()[0].rules[0].antecedent = deep;
    match Engine::new(system) {
        Err(Error::Rule { rule, message, .. }) => {
            assert_eq!(rule, 1);
            assert!(
                message.contains("1000") && message.contains("MAX_RULE_DEPTH"),
                "{message}"
            );
        }
        other => panic!("expected a rule error, got {other:?}"),
    }
}

// Used to overflow the stack at about 15,900 parentheses, before the
// expression's own depth check ran.
#[test]
fn deep_function_terms_are_refused_with_line_and_limit() {
    let n = 15_900;
    let text = format!(
        "FUNCTION_BLOCK t
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM a := Triangle 0 0.5 1; END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 1);
  TERM f := Function {}x{};
  METHOD : COGS; END_DEFUZZIFY
END_FUNCTION_BLOCK",
        "(".repeat(n),
        ")".repeat(n)
    );
    let (line, column, message) = fcl_error(&text);
    assert_eq!(line, 6);
    // `  TERM f := Function ` is 21 characters; the parenthesis past the limit
    assert_eq!(column, 22 + MAX_EXPRESSION_DEPTH);
    assert!(
        message.contains("term `f`")
            && message.contains("MAX_EXPRESSION_DEPTH")
            && message.contains(&MAX_EXPRESSION_DEPTH.to_string()),
        "{message}"
    );
    // chained signs and powers count too
    for deep in ["-".repeat(n) + "x", vec!["x"; 2_000].join("^")] {
        let Err(Error::Expression { message, .. }) = fuzzy::Expression::parse(&deep) else {
            panic!("accepted")
        };
        assert!(message.contains("MAX_EXPRESSION_DEPTH"), "{message}");
    }
    // right-nested sums deeper than the limit
    let wide = (0..100).map(|_| "(x+").collect::<String>() + "x" + &")".repeat(100);
    let Err(Error::Expression { message, .. }) = fuzzy::Expression::parse(&wide) else {
        panic!("accepted")
    };
    assert!(message.contains("MAX_EXPRESSION"), "{message}");
}

// 20,000 rules used to abort allocating 25.6 GB: the scratch of an output
// grew with the square of its rules. Duplicated rules leave a maximum
// unchanged, so the result must equal that of the two distinct rules.
#[test]
fn twenty_thousand_rules_evaluate_like_their_two_distinct_ones() {
    let two = "RULE 1 : IF x IS a THEN y IS g;\nRULE 2 : IF x IS b THEN y IS h;";
    let many: String = (0..10_000)
        .map(|i| {
            format!(
                "RULE {} : IF x IS a THEN y IS g;\nRULE {} : IF x IS b THEN y IS h;\n",
                2 * i + 1,
                2 * i + 2
            )
        })
        .collect();
    // EPROD is not merged by term: all 20,000 activations reach the integration
    let block = "ACT : EPROD;";
    let mut reference = Engine::new(fcl::load(&mamdani(block, two)).unwrap()).unwrap();
    let mut big = Engine::new(fcl::load(&mamdani(block, &many)).unwrap()).unwrap();
    for x in [0.3, 0.6, 0.9] {
        let want = reference.evaluate(&[x]).unwrap()[0];
        let got = big.evaluate(&[x]).unwrap()[0];
        assert!((got - want).abs() < 1e-9, "x = {x}: {got} vs {want}");
    }
}

#[test]
fn more_rules_than_the_limit_are_refused_at_the_rule_past_it() {
    let mut text = String::from(
        "FUNCTION_BLOCK t\nVAR_INPUT x : REAL; END_VAR\nVAR_OUTPUT y : REAL; END_VAR\nFUZZIFY x RANGE := (0 .. 1); TERM a := Triangle 0 0.5 1; END_FUZZIFY\nDEFUZZIFY y RANGE := (0 .. 1); TERM g := Triangle 0 0.5 1; END_DEFUZZIFY\nRULEBLOCK r\n",
    );
    for i in 1..=MAX_RULES + 1 {
        text.push_str(&format!("RULE {i} : IF x IS a THEN y IS g;\n"));
    }
    text.push_str("END_RULEBLOCK\nEND_FUNCTION_BLOCK\n");
    let (line, column, message) = fcl_error(&text);
    assert_eq!(line, 6 + MAX_RULES + 1);
    assert_eq!(column, 1);
    assert!(
        message.contains(&format!("rule {}", MAX_RULES + 1))
            && message.contains("MAX_RULES")
            && message.contains(&MAX_RULES.to_string()),
        "{message}"
    );
}

// Used to hang in the adaptive Gauss-Kronrod integration: with OR : NSUM a
// rule's degree reaches 2, and EPROD(0, 2) = 0 / 0.
#[test]
fn nsum_with_eprod_is_refused_naming_the_term() {
    let text = mamdani(
        "OR : NSUM; ACT : EPROD;",
        "RULE 1 : IF x IS a OR x IS a THEN y IS g;",
    );
    let mut engine = Engine::new(fcl::load(&text).unwrap()).unwrap();
    // degree 2 at the peak of `a`
    match engine.evaluate(&[0.5]) {
        Err(Error::NonFinite { what, value }) => {
            assert!(value.is_nan());
            assert!(
                what.contains("term `g`") && what.contains("output `y`"),
                "{what}"
            );
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // below degree 2 it is finite: degree 2 a(x) at x = 0.4 is 1.6
    assert!(engine.evaluate(&[0.4]).unwrap()[0].is_finite());
    // sampled, the same refusal
    engine
        .set_integration_all(fuzzy::Integration::Sampled { resolution: 100 })
        .unwrap();
    assert!(matches!(
        engine.evaluate(&[0.5]),
        Err(Error::NonFinite { .. })
    ));
}

/// A Takagi-Sugeno system with input `x` and the given output blocks.
fn sugeno(outputs: &[(&str, &str)]) -> String {
    let decl: Vec<&str> = outputs.iter().map(|o| o.0).collect();
    let mut text = format!(
        "FUNCTION_BLOCK t\nVAR_INPUT x : REAL; END_VAR\nVAR_OUTPUT {} : REAL; END_VAR\n\
         FUZZIFY x RANGE := (0 .. 10); TERM a := Ramp 0 10; END_FUZZIFY\n",
        decl.join(" : REAL; ")
    );
    for (name, term) in outputs {
        text.push_str(&format!(
            "DEFUZZIFY {name} RANGE := (-100 .. 100); TERM f := {term}; METHOD : COGS; END_DEFUZZIFY\n"
        ));
    }
    text.push_str("RULEBLOCK r\n");
    for (i, (name, _)) in outputs.iter().enumerate() {
        text.push_str(&format!("RULE {} : IF x IS any THEN {name} IS f;\n", i + 1));
    }
    text.push_str("END_RULEBLOCK\nEND_FUNCTION_BLOCK\n");
    text
}

// Used to exit 0 with NaN: a Function term read its own output, or two
// outputs read each other.
#[test]
fn function_terms_reading_their_own_output_or_a_cycle_are_refused() {
    let own = fcl::load(&sugeno(&[("y", "Function y + x")])).unwrap();
    match Engine::new(own) {
        Err(Error::InvalidSystem(m)) => {
            assert!(
                m.contains("output `y`") && m.contains("term `f`") && m.contains("its own"),
                "{m}"
            )
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    let cycle = fcl::load(&sugeno(&[
        ("p", "Function x + q"),
        ("u", "Function 2 * x"),
        ("q", "Function p - 1"),
    ]))
    .unwrap();
    match Engine::new(cycle) {
        Err(Error::InvalidSystem(m)) => assert!(
            m.contains("output `p` (Function term `f`) reads `q`")
                && m.contains("output `q` (Function term `f`) reads `p`")
                && !m.contains("output `u`"),
            "{m}"
        ),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

// An output reading one declared after it used that output's previous
// value (NaN at first); now outputs are computed after those they read.
#[test]
fn function_terms_read_outputs_computed_in_the_same_evaluation() {
    let system = fcl::load(&sugeno(&[("p", "Function 1 + q"), ("q", "Function 3 * x")])).unwrap();
    let mut engine = Engine::new(system).unwrap();
    for x in [0.0, 2.0, 7.5] {
        let y = engine.evaluate(&[x]).unwrap();
        assert_eq!(y, [1.0 + 3.0 * x, 3.0 * x]);
    }
}

// Infinite inputs were accepted (NaN was refused) and Linear terms passed
// the infinity on. The policy: inputs must be finite; refused by name.
#[test]
fn infinite_inputs_are_refused_naming_the_input() {
    let system = fcl::load(&sugeno(&[("y", "Linear 2 1")])).unwrap();
    let mut engine = Engine::new(system).unwrap();
    assert_eq!(engine.evaluate(&[3.0]).unwrap(), [7.0]);
    for v in [f64::INFINITY, f64::NEG_INFINITY] {
        match engine.evaluate(&[v]) {
            Err(Error::InfiniteInput { variable, value }) => {
                assert_eq!((variable.as_str(), value), ("x", v));
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
    }
    assert!(matches!(
        engine.evaluate(&[f64::NAN]),
        Err(Error::NanInput { .. })
    ));
    // a finite input far outside the range is used as given (not clamped)
    assert_eq!(engine.evaluate(&[1e6]).unwrap(), [2e6 + 1.0]);
}

// Huge but finite coefficients overflowed to an infinite output.
#[test]
fn overflowing_terms_are_refused_naming_the_term() {
    let system = fcl::load(&sugeno(&[("y", "Linear 1e308 1e308")])).unwrap();
    let mut engine = Engine::new(system).unwrap();
    match engine.evaluate(&[5.0]) {
        Err(Error::NonFinite { what, value }) => {
            assert!(
                what.contains("term `f`") && what.contains("output `y`"),
                "{what}"
            );
            assert_eq!(value, f64::INFINITY);
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // 0 / 0 in a Function term
    let system = fcl::load(&sugeno(&[("y", "Function sin(x) / x")])).unwrap();
    let mut engine = Engine::new(system).unwrap();
    assert!((engine.evaluate(&[2.0]).unwrap()[0] - 2f64.sin() / 2.0).abs() < 1e-15);
    assert!(matches!(
        engine.evaluate(&[0.0]),
        Err(Error::NonFinite { what, .. }) if what.contains("term `f`")
    ));
}

#[test]
fn huge_and_tiny_numbers_in_terms_and_ranges() {
    // a parameter that overflows when read is refused with the term and line
    let text =
        mamdani("", "RULE 1 : IF x IS a THEN y IS g;").replace("Gaussian 7 1", "Gaussian 7 1e400");
    let (line, _, message) = fcl_error(&text);
    assert_eq!(line, 5);
    assert!(
        message.contains("term `h`") && message.contains("finite"),
        "{message}"
    );
    // a range whose width overflows
    let text = mamdani("", "").replace("RANGE := (0 .. 10)", "RANGE := (-1e308 .. 1e308)");
    let (line, _, message) = fcl_error(&text);
    assert_eq!(line, 5);
    assert!(message.contains("finite width"), "{message}");
    // an infinite default
    let text = mamdani("", "").replace("DEFAULT := 0", "DEFAULT := inf");
    let (line, _, message) = fcl_error(&text);
    assert_eq!(line, 6);
    assert!(
        message.contains("DEFAULT") && message.contains("infinite"),
        "{message}"
    );
    // a standard deviation whose square underflows: 0 / 0 at the mean
    let text = mamdani("", "RULE 1 : IF x IS b THEN y IS g;")
        .replace("Gaussian 0.8 0.2", "Gaussian 0.8 1e-200");
    let mut engine = Engine::new(fcl::load(&text).unwrap()).unwrap();
    assert_eq!(engine.evaluate(&[0.3]).unwrap(), [0.0]); // no rule fires: the default
    match engine.evaluate(&[0.8]) {
        Err(Error::NonFinite { what, .. }) => {
            assert!(
                what.contains("term `b`") && what.contains("input `x`"),
                "{what}"
            )
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // huge but valid parameters stay finite
    let text = mamdani("", "RULE 1 : IF x IS a THEN y IS g;")
        .replace("Triangle 0 0.5 1;", "Triangle -1e308 0.5 1e308;");
    let mut engine = Engine::new(fcl::load(&text).unwrap()).unwrap();
    assert!((engine.evaluate(&[0.5]).unwrap()[0] - 2.0).abs() < 1e-9);
}

#[test]
fn rules_parsed_alone_name_the_limit() {
    let system = fcl::load(&mamdani("", "")).unwrap();
    // NOTs are tree levels too: one past the tree's limit
    let text = format!("IF {}x IS a THEN y IS g", "NOT ".repeat(MAX_RULE_DEPTH));
    match Rule::parse(&text, system.inputs(), system.outputs(), 4) {
        Err(Error::Rule {
            rule,
            column,
            message,
        }) => {
            // the first NOT, whose subtree is MAX_RULE_DEPTH + 1 deep
            assert_eq!((rule, column), (4, 4));
            assert!(message.contains("MAX_RULE_DEPTH"), "{message}");
        }
        other => panic!("expected a rule error, got {other:?}"),
    }
    let mut s = System::new("s");
    for v in system.inputs() {
        s.add_input(v.clone()).unwrap();
    }
    for v in system.outputs() {
        s.add_output(v.clone()).unwrap();
    }
    assert!(s.add_rule(&text).is_err());
}

// The breakpoints of an output used to include every clipped term's
// crossings of its level, preallocated as rules x points (20,000 rules
// concluding a 10,000-point term asked for 3.2 GB); they are now found
// piece by piece. The centroid of the clipped zigzag is checked against
// midpoint integration, and 2,000 copies of the rule under USUM scale the
// set without moving its centroid.
#[test]
fn clipped_many_point_terms_match_numerical_integration() {
    let n = 50;
    let points: Vec<(f64, f64)> = (0..=n)
        .map(|i| {
            (
                10.0 * i as f64 / n as f64,
                if i % 2 == 0 { 0.1 } else { 0.9 },
            )
        })
        .collect();
    let zigzag: String = points.iter().map(|(x, y)| format!("({x}, {y}) ")).collect();
    let system = |rules: usize, accu: &str| {
        let mut text = format!(
            "FUNCTION_BLOCK z
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM a := Triangle 0 1 2; END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 10); TERM z := {zigzag}; METHOD : COG; ACCU : {accu}; END_DEFUZZIFY
RULEBLOCK r
"
        );
        for i in 1..=rules {
            text.push_str(&format!("RULE {i} : IF x IS a THEN y IS z;\n"));
        }
        text.push_str("END_RULEBLOCK\nEND_FUNCTION_BLOCK\n");
        Engine::new(fcl::load(&text).unwrap()).unwrap()
    };
    let mut one = system(1, "MAX");
    let mut many = system(2_000, "USUM");
    let mu = |x: f64| {
        let k = (x / 10.0 * n as f64).floor().min(n as f64 - 1.0) as usize;
        let (x0, y0) = points[k];
        let (x1, y1) = points[k + 1];
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    };
    for d in [0.3, 0.55, 0.8] {
        // x = d gives degree d
        let samples = 1_000_000;
        let (mut m, mut a) = (0.0, 0.0);
        for i in 0..samples {
            let x = 10.0 * (i as f64 + 0.5) / samples as f64;
            let y = mu(x).min(d);
            m += x * y;
            a += y;
        }
        let want = m / a;
        let got = one.evaluate(&[d]).unwrap()[0];
        assert!((got - want).abs() < 1e-6, "d = {d}: {got} vs {want}");
        let scaled = many.evaluate(&[d]).unwrap()[0];
        assert!((scaled - got).abs() < 1e-9, "d = {d}: {scaled} vs {got}");
    }
}

#[test]
fn too_many_terms_variables_or_points_are_refused_with_line_and_limit() {
    use fuzzy::limits::{MAX_POINTS, MAX_TERMS, MAX_VARIABLES};
    // terms: refused at the first one past the limit
    let terms: String = (0..=MAX_TERMS)
        .map(|i| format!("TERM t{i} := Triangle 0 0.5 1;\n"))
        .collect();
    let text = format!(
        "FUNCTION_BLOCK t\nVAR_INPUT x : REAL; END_VAR\nFUZZIFY x RANGE := (0 .. 1);\n{terms}END_FUZZIFY\nEND_FUNCTION_BLOCK\n"
    );
    let (line, column, message) = fcl_error(&text);
    assert_eq!((line, column), (4 + MAX_TERMS, 6));
    assert!(
        message.contains("MAX_TERMS") && message.contains(&MAX_TERMS.to_string()),
        "{message}"
    );
    // variables
    let vars: String = (0..=MAX_VARIABLES)
        .map(|i| format!("v{i} : REAL;\n"))
        .collect();
    let text = format!("FUNCTION_BLOCK t\nVAR_INPUT\n{vars}END_VAR\nEND_FUNCTION_BLOCK\n");
    let (line, column, message) = fcl_error(&text);
    assert_eq!((line, column), (3 + MAX_VARIABLES, 1));
    assert!(
        message.contains(&format!("v{MAX_VARIABLES}")) && message.contains("MAX_VARIABLES"),
        "{message}"
    );
    // points
    let pts: String = (0..=MAX_POINTS).map(|i| format!("({i}, 0.5) ")).collect();
    let text = format!(
        "FUNCTION_BLOCK t\nVAR_INPUT x : REAL; END_VAR\nFUZZIFY x RANGE := (0 .. 1);\nTERM p := {pts};\nEND_FUZZIFY\nEND_FUNCTION_BLOCK\n"
    );
    let (line, _, message) = fcl_error(&text);
    assert_eq!(line, 4);
    assert!(
        message.contains("term `p`")
            && message.contains("MAX_POINTS")
            && message.contains(&(MAX_POINTS + 1).to_string()),
        "{message}"
    );
}

// A rule or an expression of megabytes used to be split into tokens first,
// some thirty times its text.
#[test]
fn over_long_rules_and_expressions_are_refused_by_length() {
    let clauses = MAX_RULE_BYTES / "x IS a AND ".len() + 1;
    let rule = format!(
        "RULE 1 : IF {}x IS a THEN y IS g;",
        "x IS a AND ".repeat(clauses)
    );
    let (line, _, message) = fcl_error(&mamdani("", &rule));
    assert_eq!(line, RULE_LINE);
    assert!(
        message.contains("rule 1")
            && message.contains("MAX_RULE_BYTES")
            && message.contains(&MAX_RULE_BYTES.to_string()),
        "{message}"
    );
    // Within the length, the same chain is refused for its depth instead.
    let (_, _, message) = fcl_error(&mamdani(
        "",
        &format!(
            "RULE 1 : IF {}x IS a THEN y IS g;",
            "x IS a AND ".repeat(300)
        ),
    ));
    assert!(message.contains("MAX_RULE_DEPTH"), "{message}");

    // An expression one byte too long, and one at the limit.
    let long = "x + ".repeat(MAX_EXPRESSION_BYTES / 4) + "x";
    assert_eq!(long.len(), MAX_EXPRESSION_BYTES + 1);
    let Err(Error::Expression {
        expression,
        column,
        message,
    }) = fuzzy::Expression::parse(&long)
    else {
        panic!("accepted")
    };
    assert_eq!(column, 1);
    assert!(expression.len() < 50, "the message quotes its start only");
    assert!(
        message.contains("MAX_EXPRESSION_BYTES")
            && message.contains(&(MAX_EXPRESSION_BYTES + 1).to_string()),
        "{message}"
    );
    let at = "x + ".repeat(MAX_EXPRESSION_BYTES / 4 - 1) + "1.5";
    assert!(at.len() <= MAX_EXPRESSION_BYTES);
    let e = fuzzy::Expression::parse(&at).expect("within the limit");
    // (n - 1) copies of x plus 1.5, at x = 2.
    let n = MAX_EXPRESSION_BYTES / 4;
    assert_eq!(e.eval(|_| 2.0), 2.0 * (n - 1) as f64 + 1.5);
}
