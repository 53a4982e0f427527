//! A bounded run of the fuzz targets' bodies (`fuzzy::fuzz`, shared with
//! `fuzz/fuzz_targets/`) on mutations of real systems: the shipped FCL
//! file, small systems covering every part of the reader, and the fuzzylite
//! example systems when `../../shared/testdata/fuzzylite` is present (read
//! at test time, never copied). Mutations insert, delete, duplicate and
//! swap tokens, replace numbers by huge or tiny ones, repeat lines up to
//! 2,000 times, and nest rules and expressions deeply.
//!
//! `FUZZ_PROPS_CASES` sets the number of cases per property (default 1024).

use fuzzy::fuzz::{expression_text, fcl_text, rule_text};
use proptest::prelude::*;
use std::path::Path;

const ARM: &str = include_str!("../../../robot-arm/systems/arm_weights.fcl");

/// Small systems that together use every construct of the reader.
const SMALL: [&str; 2] = [
    "FUNCTION_BLOCK small
VAR_INPUT a : REAL; b : REAL; END_VAR
VAR_OUTPUT y : REAL; z : REAL; END_VAR
FUZZIFY a RANGE := (0 .. 1); TERM lo := (0, 1) (0.5, 0); TERM hi := Gaussian 1 0.3; TERM mid := trian 0.2 0.5 0.8; END_FUZZIFY
FUZZIFY b RANGE := (-1 .. 1); TERM neg := Sigmoid 0 -8; TERM pos := Bell 1 0.5 2 0.9; END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 10);
  TERM s := Triangle 0 2 4; TERM m := Cosine 5 4; TERM l := PiShape 6 7 8 10; TERM r := Rectangle 8 9;
  METHOD : COA; ACCU : ASUM; DEFAULT := 5 | NC; END_DEFUZZIFY
DEFUZZIFY z RANGE := (0 .. 1); TERM p := ZShape 0 1; TERM q := SShape 0 1; TERM c := Concave 0.5 1;
  METHOD : MM; DEFAULT := nan; END_DEFUZZIFY
RULEBLOCK first AND : PROD; OR : ASUM; ACT : MIN; ACCU : MAX;
  RULE 1 : IF a IS lo AND b IS neg THEN y IS s WITH 0.5;
  RULE 2 : IF (a IS very hi OR NOT b IS pos) AND a IS any THEN y IS m, z IS p;
  RULE 3 : IF a IS somewhat mid THEN y IS l AND z IS extremely q
  RULE 4 : IF y IS m THEN z IS c;
END_RULEBLOCK
RULEBLOCK second AND : EPROD; OR : NSUM; ACT : EPROD;
  RULE 5 : IF a IS seldom hi OR b IS pos OR b IS neg THEN y IS r;
END_RULEBLOCK
END_FUNCTION_BLOCK
",
    "FUNCTION_BLOCK sugeno
VAR_INPUT x : REAL; w : REAL; END_VAR
VAR_OUTPUT f : REAL; g : REAL; d : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 10); TERM near := Spike 2 3; TERM far := Ramp 4 10; END_FUZZIFY
FUZZIFY w RANGE := (-5 .. 5); TERM any_w := Trapezoid -5 -2 2 5; END_FUZZIFY
DEFUZZIFY f RANGE := (-1 .. 1); TERM c := 0.5; TERM l := Linear 0.1 -0.2 0.3; METHOD : COGS; DEFAULT := 0; END_DEFUZZIFY
DEFUZZIFY g RANGE := (-1 .. 1); TERM e := Function sin(x) / (1 + w ^ 2) - max(f, 0.1); METHOD : COGSS; DEFAULT := nan; END_DEFUZZIFY
DEFUZZIFY d RANGE := (-9 .. 9); TERM k := Function fabs(f - g) * 2 + pow(x, 0.5); METHOD : COGS; DEFAULT := 1; END_DEFUZZIFY
RULEBLOCK r
  RULE 1 : if x is near then f is c;
  RULE 2 : if x is far and w is any_w then f is l and g is e;
  RULE 3 : if x is any then d is k;
END_RULEBLOCK
END_FUNCTION_BLOCK
",
];

/// Tokens inserted or substituted by the mutations.
const DICTIONARY: &[&str] = &[
    "FUNCTION_BLOCK",
    "END_FUNCTION_BLOCK",
    "VAR_INPUT",
    "VAR_OUTPUT",
    "END_VAR",
    "FUZZIFY",
    "END_FUZZIFY",
    "DEFUZZIFY",
    "END_DEFUZZIFY",
    "RULEBLOCK",
    "END_RULEBLOCK",
    "RULE",
    "TERM",
    "RANGE",
    "METHOD",
    "ACCU",
    "DEFAULT",
    "ACT",
    "AND",
    "OR",
    "NOT",
    "IS",
    "IF",
    "THEN",
    "WITH",
    "NC",
    "any",
    "very",
    "not",
    ":",
    ":=",
    ";",
    "(",
    ")",
    "..",
    "|",
    ",",
    "(*",
    "*)",
    "//",
    "0",
    "-0",
    "1",
    "0.5",
    "2",
    "-1",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "1e400",
    "inf",
    "-inf",
    "nan",
    "Function",
    "Linear",
    "Gaussian",
    "Triangle",
    "Discrete",
    "Concave",
    "Bell",
    "NSUM",
    "USUM",
    "EPROD",
    "HSUM",
    "DPROD",
    "COG",
    "COA",
    "MM",
    "LM",
    "RM",
    "COGS",
    "COGSS",
    "x",
    "y",
    "a",
    "b",
    "REAL",
];

/// Numbers that stress the arithmetic.
const NUMBERS: &[&str] = &[
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e-308",
    "5e-324",
    "-5e-324",
    "0",
    "1e300",
    "1e-300",
    "1e400",
    "123456789012345678901234567890",
];

fn seeds() -> Vec<String> {
    let mut out: Vec<String> = std::iter::once(ARM)
        .chain(SMALL)
        .map(str::to_string)
        .collect();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/testdata/fuzzylite");
    let mut stack = vec![dir];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == "fcl")
                && let Ok(text) = std::fs::read_to_string(&p)
            {
                out.push(text);
            }
        }
    }
    out
}

/// The text as tokens, each with the white space after it (so that lines survive).
fn tokens(text: &str) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    let mut lead = String::new();
    for c in text.chars() {
        let space = c.is_whitespace();
        match out.last_mut() {
            Some((_, gap)) if space => gap.push(c),
            Some((tok, gap)) if gap.is_empty() => tok.push(c),
            _ if space => lead.push(c),
            _ => out.push((c.to_string(), String::new())),
        }
    }
    out
}

fn join(toks: &[(String, String)]) -> String {
    toks.iter().map(|(t, g)| format!("{t}{g}")).collect()
}

#[derive(Debug, Clone)]
enum Edit {
    Delete(usize),
    Duplicate(usize),
    Insert(usize, usize),
    Replace(usize, usize),
    Swap(usize, usize),
    Number(usize, usize),
    /// Cut a token at a character.
    Split(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let i = any::<usize>();
    prop_oneof![
        i.prop_map(Edit::Delete),
        i.prop_map(Edit::Duplicate),
        (i, 0..DICTIONARY.len()).prop_map(|(a, b)| Edit::Insert(a, b)),
        (i, 0..DICTIONARY.len()).prop_map(|(a, b)| Edit::Replace(a, b)),
        (i, i).prop_map(|(a, b)| Edit::Swap(a, b)),
        (i, 0..NUMBERS.len()).prop_map(|(a, b)| Edit::Number(a, b)),
        (i, i).prop_map(|(a, b)| Edit::Split(a, b)),
    ]
}

fn apply(toks: &mut Vec<(String, String)>, e: &Edit) {
    if toks.is_empty() {
        return;
    }
    let n = toks.len();
    let word = |s: &str| (s.to_string(), " ".to_string());
    match *e {
        Edit::Delete(i) => {
            toks.remove(i % n);
        }
        Edit::Duplicate(i) => {
            let t = toks[i % n].clone();
            toks.insert(i % n, t);
        }
        Edit::Insert(i, w) => toks.insert(i % (n + 1), word(DICTIONARY[w])),
        Edit::Replace(i, w) => toks[i % n].0 = DICTIONARY[w].to_string(),
        Edit::Swap(i, j) => toks.swap(i % n, j % n),
        Edit::Number(i, w) => {
            // the k-th token that reads as a number, if any
            let numeric: Vec<usize> = (0..n)
                .filter(|&k| toks[k].0.trim_end_matches(';').parse::<f64>().is_ok())
                .collect();
            if let Some(&k) = numeric.get(i % numeric.len().max(1)) {
                toks[k].0 = NUMBERS[w].to_string();
            }
        }
        Edit::Split(i, at) => {
            let (t, g) = toks[i % n].clone();
            let chars: Vec<char> = t.chars().collect();
            let cut = at % (chars.len() + 1);
            toks[i % n] = (chars[..cut].iter().collect(), " ".into());
            toks.insert(i % n + 1, (chars[cut..].iter().collect(), g));
        }
    }
}

/// A rule line with its condition nested `depth` deep in one of four ways.
fn nest(text: &str, depth: usize, how: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let r = lines.iter().position(|l| {
        let u = l.to_ascii_uppercase();
        u.contains(" IF ") && u.contains(" THEN ")
    })?;
    let line = lines[r];
    let upper = line.to_ascii_uppercase();
    let (i, t) = (upper.find(" IF ")? + 4, upper.find(" THEN ")?);
    let cond = &line[i..t];
    let deep = match how {
        0 => format!("{}{cond}{}", "(".repeat(depth), ")".repeat(depth)),
        1 => format!("{}{cond}", "NOT ".repeat(depth)),
        2 => vec![format!("({cond})"); depth].join(" AND "),
        _ => vec![format!("({cond})"); depth].join(" OR "),
    };
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    out[r] = format!("{}{deep}{}", &line[..i], &line[t..]);
    Some(out.join("\n"))
}

/// A `Function` term nested `depth` deep in place of the first term of an output.
fn nest_function(text: &str, depth: usize, how: usize) -> Option<String> {
    let at = text.find("DEFUZZIFY")?;
    let term = at + text[at..].find("TERM")?;
    let assign = term + text[term..].find(":=")? + 2;
    let end = assign + text[assign..].find(';')?;
    let e = match how {
        0 => format!("{}1{}", "(".repeat(depth), ")".repeat(depth)),
        1 => format!("{}1", "-".repeat(depth)),
        2 => vec!["2"; depth].join("^"),
        _ => format!("{}1{}", "sin(".repeat(depth), ")".repeat(depth)),
    };
    Some(format!("{} Function {e}{}", &text[..assign], &text[end..]))
}

const DEPTHS: &[usize] = &[1, 63, 64, 65, 255, 256, 257, 1_000, 20_000];

fn config() -> ProptestConfig {
    let cases = std::env::var("FUZZ_PROPS_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(1024);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn mutated_systems(seed in any::<usize>(), edits in prop::collection::vec(edit(), 1..8)) {
        let seeds = seeds();
        let mut toks = tokens(&seeds[seed % seeds.len()]);
        for e in &edits {
            apply(&mut toks, e);
        }
        fcl_text(&join(&toks));
    }

    #[test]
    fn deeply_nested_rules_and_terms(
        seed in any::<usize>(),
        depth in prop::sample::select(DEPTHS),
        how in 0..4usize,
        function in any::<bool>(),
    ) {
        let seeds = seeds();
        let text = &seeds[seed % seeds.len()];
        let nested = if function { nest_function(text, depth, how) } else { nest(text, depth, how) };
        if let Some(t) = nested {
            fcl_text(&t);
        }
    }

    #[test]
    fn repeated_lines(seed in any::<usize>(), line in any::<usize>(), times in prop::sample::select(&[2usize, 50, 2_000][..])) {
        let seeds = seeds();
        let lines: Vec<&str> = seeds[seed % seeds.len()].lines().collect();
        let k = line % lines.len();
        let mut out: Vec<&str> = lines[..k].to_vec();
        out.extend(std::iter::repeat_n(lines[k], times));
        out.extend(&lines[k + 1..]);
        fcl_text(&out.join("\n"));
    }

    #[test]
    fn rules(words in prop::collection::vec(
        prop::sample::select(&[
            "IF", "THEN", "AND", "OR", "NOT", "IS", "WITH", "(", ")", ",", ";", ":", "RULE", "1",
            "0.5", "2", "a", "b", "y", "lo", "hi", "very", "any", "somewhat", "s", "m", "not",
            "seldom", "extremely", "1e400", "-0", "x",
        ][..]),
        0..40,
    )) {
        rule_text(&words.join(" "));
        // and the shape of a valid rule, with the words as its condition
        rule_text(&format!("IF {} THEN y IS s", words.join(" ")));
    }

    #[test]
    fn expressions(parts in prop::collection::vec(
        prop::sample::select(&[
            "x", "y", "w", "(", ")", "+", "-", "*", "/", "%", "^", ",", "sin", "pow", "max",
            "fabs", "log", "sqrt", "1", "0", "2.5", "1e308", "1e-308", "pi", "e", "atan2", "1e",
        ][..]),
        1..30,
    )) {
        expression_text(&parts.join(" "));
        expression_text(&parts.concat());
    }
}

/// Inputs the fuzzing found, kept with what they did.
#[test]
fn regressions() {
    // Found by `deeply_nested_rules_and_terms` while the reader allowed only
    // MAX_RULE_DEPTH parentheses and NOTs open at once: 200 chained NOTs
    // (a tree 201 deep) loaded, but their written form `NOT (NOT (...))`
    // opens 399 and did not load back. `fcl_text` asserts that it does.
    let arm = ARM.replacen(" IF ", &format!(" IF {}", "NOT ".repeat(200)), 1);
    assert_ne!(arm, ARM);
    fcl_text(&arm);
    let system = fuzzy::fcl::load(&arm).expect("200 NOTs are within the limits");
    let written = fuzzy::fcl::write(&system);
    assert!(written.contains(&"NOT (".repeat(199)));
    assert_eq!(fuzzy::fcl::load(&written).expect("reads back"), system);
}
