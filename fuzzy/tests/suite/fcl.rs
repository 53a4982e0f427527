//! FCL reading and writing: dialects, round trips, located errors.

use fuzzy::{
    Defuzzifier, Engine, Error, Expression, Hedge, InputVariable, NoFire, OutputVariable,
    RuleBlock, SNorm, Shape, System, TNorm, Term, fcl,
};
use std::path::Path;

/// A 15-rule, two-input, two-output Mamdani system (the robot arm's weight
/// tuning) used as a realistic fixture.
const ARM_FCL: &str = include_str!("../../../robot-arm/systems/arm_weights.fcl");

fn err_at(src: &str) -> (usize, usize, String) {
    match fcl::load(src) {
        Err(Error::Fcl {
            line,
            column,
            message,
        }) => (line, column, message),
        other => panic!("expected an FCL error, got {other:?}"),
    }
}

const HEAD: &str =
    "FUNCTION_BLOCK t\nVAR_INPUT\n  x : REAL;\nEND_VAR\nVAR_OUTPUT\n  y : REAL;\nEND_VAR\n";

/// `HEAD` then a FUZZIFY for x, a DEFUZZIFY for y, and `rules`; lines 8.. are ours.
fn with_blocks(fuzzify: &str, defuzzify: &str, rules: &str) -> String {
    format!(
        "{HEAD}FUZZIFY x\n{fuzzify}END_FUZZIFY\nDEFUZZIFY y\n{defuzzify}END_DEFUZZIFY\nRULEBLOCK b\n{rules}END_RULEBLOCK\nEND_FUNCTION_BLOCK\n"
    )
}

const FZ: &str = "  RANGE := (0 .. 1);\n  TERM lo := Triangle 0 0 1;\n";
const DF: &str = "  RANGE := (0 .. 1);\n  TERM a := Triangle 0 0.5 1;\n  METHOD : COG;\n";
const RL: &str = "  RULE 1 : IF x IS lo THEN y IS a;\n";

#[test]
fn well_formed_baseline_loads() {
    let sys = fcl::load(&with_blocks(FZ, DF, RL)).unwrap();
    assert_eq!(sys.rule_count(), 1);
    assert_eq!(sys.outputs()[0].no_fire(), NoFire::Error);
}

#[test]
fn malformed_files_give_located_errors() {
    // Lines: 1 FUNCTION_BLOCK, 2-4 VAR_INPUT, 5-7 VAR_OUTPUT, 8 FUZZIFY x,
    // 9.. the FUZZIFY body.
    let (l, c, m) = err_at("VAR_INPUT x : REAL; END_VAR");
    assert_eq!((l, c), (1, 1), "{m}");
    assert!(m.contains("FUNCTION_BLOCK"));

    let (l, c, m) = err_at(&with_blocks(
        "  RANGE := (0 .. 1);\n  TERM lo := Wobble 0 1;\n",
        DF,
        RL,
    ));
    assert_eq!((l, c), (10, 14), "{m}");
    assert!(m.contains("Wobble"), "{m}");

    let (l, c, m) = err_at(&with_blocks(
        "  RANGE := (0 .. 1);\n  TERM lo := Triangle 1 0 2;\n",
        DF,
        RL,
    ));
    assert_eq!((l, c), (10, 14), "{m}");
    assert!(m.contains("lo") && m.contains("a <= b <= c"), "{m}");

    let (l, c, m) = err_at(&with_blocks(
        "  RANGE := (0 .. 1);\n  TERM lo := Triangle 0 0 1\n",
        DF,
        RL,
    ));
    assert_eq!((l, c), (11, 1), "{m}"); // found END_FUZZIFY where `;` was expected
    assert!(m.contains("`;`"), "{m}");

    let (l, c, m) = err_at(&with_blocks("  RANGE := (1 .. 0);\n", DF, RL));
    assert_eq!((l, c), (9, 9), "{m}");

    let (l, c, m) = err_at(&with_blocks("  RANGE := (0 .. 1.2.3);\n", DF, RL));
    assert_eq!((l, c), (9, 18), "{m}");
    assert!(m.contains("1.2.3"));

    let (l, c, m) = err_at(&with_blocks(
        "  RANGE := (0 .. 1);\n  TERM lo := Triangle 0 0 1;\n  TERM lo := Triangle 0 1 1;\n",
        DF,
        RL,
    ));
    assert_eq!((l, c), (11, 8), "{m}");
    assert!(m.contains("twice"));

    // DEFUZZIFY body starts on line 12 (FUZZIFY body is 2 lines: 9, 10; END_FUZZIFY 11; DEFUZZIFY 12).
    let (l, c, m) = err_at(&with_blocks(
        FZ,
        "  RANGE := (0 .. 1);\n  TERM a := Triangle 0 0.5 1;\n  METHOD : MEDIAN;\n",
        RL,
    ));
    assert_eq!((l, c), (15, 12), "{m}");
    assert!(m.contains("MEDIAN"));

    // RULEBLOCK on line 17, rules from line 18.
    let (l, c, m) = err_at(&with_blocks(
        FZ,
        DF,
        "  RULE 1 : IF x IS high THEN y IS a;\n",
    ));
    assert_eq!((l, c), (18, 20), "{m}");
    assert!(m.contains("`high`") && m.contains("rule 1"), "{m}");

    let (l, c, m) = err_at(&with_blocks(FZ, DF, "  RULE 1 : IF x IS lo THEN z IS a;\n"));
    assert_eq!((l, c), (18, 28), "{m}");
    assert!(m.contains("`z`"), "{m}");

    let (l, c, m) = err_at(&with_blocks(FZ, DF, "  ACT : WOBBLE;\n"));
    assert_eq!((l, c), (18, 9), "{m}");

    let (l, c, m) = err_at(&with_blocks(FZ, DF, "  RULE 1 IF x IS lo THEN y IS a;\n"));
    assert_eq!((l, c), (18, 10), "{m}");

    let (l, c, m) = err_at(&HEAD.replace(
        "FUNCTION_BLOCK t\n",
        "FUNCTION_BLOCK t\nFUZZIFY w\nEND_FUZZIFY\n",
    ));
    assert_eq!((l, c), (2, 9), "{m}");
    assert!(m.contains("`w`"));

    let (l, c, m) = err_at("FUNCTION_BLOCK t\n(* a comment that never ends\n");
    assert_eq!((l, c), (2, 1), "{m}");

    let (l, c, m) = err_at(HEAD);
    assert_eq!((l, c), (8, 1), "{m}"); // the end of the file where a block was expected
    assert!(m.contains("end of the file"));

    let (l, c, m) = err_at(&with_blocks(
        FZ,
        "  RANGE := (0 .. 1);\n  TERM f := Function 1 + * x;\n  METHOD : COGS;\n",
        RL,
    ));
    assert_eq!((l, c), (14, 26), "{m}");

    let (l, c, m) = err_at(&with_blocks(
        FZ,
        "  RANGE := (0 .. 1);\n  TERM a := (0, 0) (0.5 1) ;\n",
        RL,
    ));
    assert_eq!((l, c), (14, 25), "{m}");

    let (l, c, m) = err_at(&format!("{}\nEXTRA", with_blocks(FZ, DF, RL)));
    assert_eq!((l, c), (22, 1), "{m}");
}

#[test]
fn iec_dialect() {
    let src = r#"
(* IEC 61131-7 style *)
FUNCTION_BLOCK tipper
VAR_INPUT
    service : REAL; (* 0 .. 10 *)
    food : REAL;
END_VAR
VAR_OUTPUT
    tip : REAL;
END_VAR
FUZZIFY service
    TERM poor := (0, 1) (4, 0) ;
    TERM good := (1, 0) (4, 1) (6, 1) (9, 0);
    TERM excellent := (6, 0) (9, 1);
END_FUZZIFY
FUZZIFY food
    TERM rancid := trian 0 0 3;
    TERM delicious := trape 5 7 9 9;
END_FUZZIFY
DEFUZZIFY tip
    TERM cheap := (0,0) (5,1) (10,0);
    TERM average := gauss 15 3;
    TERM generous := (20,0) (25,1) (30,0);
    METHOD : COA;
    DEFAULT := 0 | NC;
    RANGE := (0 .. 30);
END_DEFUZZIFY
RULEBLOCK No1
    AND : MIN;
    ACT : PROD;
    ACCU : BSUM;
    RULE 1 : IF service IS poor OR food IS rancid THEN tip IS cheap;
    RULE 2 : IF service IS good THEN tip IS average WITH 0.5;
    RULE 3 : IF (service IS excellent) AND NOT (food IS rancid) THEN tip IS generous; // trailing comment
END_RULEBLOCK
END_FUNCTION_BLOCK
"#;
    let sys = fcl::load(src).unwrap();
    assert_eq!(sys.name(), "tipper");
    assert_eq!(sys.inputs()[0].range(), (0.0, 9.0)); // no RANGE: spans the points
    assert_eq!(sys.inputs()[1].range(), (0.0, 9.0));
    let tip = &sys.outputs()[0];
    assert_eq!(tip.range(), (0.0, 30.0));
    assert_eq!(tip.defuzzifier(), Defuzzifier::Bisector);
    assert_eq!(tip.aggregation(), Some(SNorm::BoundedSum)); // ACCU from the rule block
    assert_eq!(tip.no_fire(), NoFire::HoldPrevious(0.0));
    assert_eq!(
        tip.terms()[1].shape(),
        &Shape::Gaussian {
            mean: 15.0,
            sd: 3.0
        }
    );
    let b = &sys.rule_blocks()[0];
    assert_eq!(b.name.as_deref(), Some("No1"));
    assert_eq!(b.implication, Some(TNorm::AlgebraicProduct));
    assert_eq!(b.rules[1].weight, 0.5);
    let mut e = Engine::new(sys.clone()).unwrap();
    let y = e.evaluate(&[2.0, 8.0]).unwrap()[0];
    assert!((0.0..=30.0).contains(&y));
    // and it round-trips through the writer
    assert_eq!(fcl::load(&fcl::write(&sys)).unwrap(), sys);
}

fn everything() -> System {
    let mut s = System::new("everything");
    let shapes = vec![
        Shape::triangle(0.0, 0.25, 0.5).unwrap(),
        Shape::trapezoid(0.0, 0.1, 0.2, 0.3).unwrap(),
        Shape::gaussian(0.5, 0.1).unwrap(),
        Shape::GaussianProduct {
            mean_a: 0.3,
            sd_a: 0.1,
            mean_b: 0.6,
            sd_b: 0.2,
        },
        Shape::bell(0.5, 0.2, 2.0).unwrap(),
        Shape::sigmoid(0.5, -12.5).unwrap(),
        Shape::SigmoidDifference {
            left: 0.2,
            rising: 10.0,
            falling: 10.0,
            right: 0.7,
        },
        Shape::SigmoidProduct {
            left: 0.2,
            rising: 10.0,
            falling: -10.0,
            right: 0.7,
        },
        Shape::SShape {
            start: 0.1,
            end: 0.9,
        },
        Shape::ZShape {
            start: 0.1,
            end: 0.9,
        },
        Shape::PiShape {
            a: 0.1,
            b: 0.3,
            c: 0.6,
            d: 0.9,
        },
        Shape::ramp(0.9, 0.1).unwrap(),
        Shape::Rectangle {
            start: 0.2,
            end: 0.4,
        },
        Shape::Cosine {
            center: 0.5,
            width: 0.3,
        },
        Shape::Concave {
            inflection: 0.4,
            end: 0.6,
        },
        Shape::Spike {
            center: 0.5,
            width: 0.1,
        },
        Shape::points(&[(0.0, 0.0), (0.1, 1.0 / 3.0), (0.1, 0.7), (1.0, 0.0)]).unwrap(),
    ];
    let mut x = InputVariable::new("x", -1.0, 1.0).unwrap();
    let mut y = OutputVariable::new("y", 0.0, 1.0)
        .unwrap()
        .with_aggregation(Some(SNorm::EinsteinSum))
        .with_defuzzifier(Defuzzifier::Bisector)
        .with_no_fire(NoFire::Default(f64::NAN));
    for (i, sh) in shapes.into_iter().enumerate() {
        let h = if i % 3 == 0 { 0.75 } else { 1.0 };
        let h = if matches!(sh, Shape::Points(_)) {
            1.0
        } else {
            h
        };
        x.add_term(Term::with_height(format!("t{i}"), sh.clone(), h).unwrap())
            .unwrap();
        y.add_term(Term::with_height(format!("u{i}"), sh, h).unwrap())
            .unwrap();
    }
    s.add_input(x).unwrap();
    s.add_input(InputVariable::new("z", 0.0, 1.0).unwrap())
        .unwrap();
    s.add_output(y).unwrap();
    let ts = OutputVariable::new("w", -10.0, 10.0)
        .unwrap()
        .with_defuzzifier(Defuzzifier::WeightedSum)
        .with_no_fire(NoFire::HoldPrevious(1.5))
        .with_term(Term::new("c", Shape::Constant(-0.1)).unwrap())
        .unwrap()
        .with_term(Term::new("l", Shape::Linear(vec![1.0, -2.5, 0.125])).unwrap())
        .unwrap()
        .with_term(
            Term::new(
                "f",
                Shape::Function(Expression::parse("sin(x) * z + y").unwrap()),
            )
            .unwrap(),
        )
        .unwrap();
    s.add_output(ts).unwrap();
    s.add_rule_block(
        RuleBlock::new()
            .with_name("first")
            .with_and(TNorm::HamacherProduct)
            .with_or(SNorm::NilpotentMaximum)
            .with_implication(TNorm::AlgebraicProduct),
    );
    s.add_rule("IF x IS t0 AND NOT (x IS very t1 OR x IS not somewhat t2) THEN y IS u3 WITH 0.25")
        .unwrap();
    s.add_rule("IF x IS extremely seldom t4 OR x IS t5 AND x IS t6 THEN y IS very u7 AND w IS c")
        .unwrap();
    s.add_rule_block(RuleBlock::new());
    s.add_rule("IF x IS any THEN w IS l AND w IS f").unwrap();
    s.add_rule("IF y IS u3 THEN w IS c").unwrap();
    s
}

#[test]
fn round_trip_of_everything() {
    let sys = everything();
    let text = fcl::write(&sys);
    let back = fcl::load(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(back, sys, "{text}");
    // the hedges survived
    let r = &back.rule_blocks()[0].rules[1];
    assert_eq!(r.conclusions[0].hedges, vec![Hedge::Very]);
    // and the two engines agree
    let mut a = Engine::new(sys).unwrap();
    let mut b = Engine::new(back).unwrap();
    for x in [-0.5, 0.1, 0.3, 0.55] {
        let ya = a.evaluate(&[x, 0.5]).unwrap().to_vec();
        let yb = b.evaluate(&[x, 0.5]).unwrap().to_vec();
        assert_eq!(format!("{ya:?}"), format!("{yb:?}"));
    }
}

#[test]
fn round_trip_of_the_arm_and_fuzzylite_files() {
    let arm = fcl::load(ARM_FCL).unwrap();
    assert_eq!(fcl::load(&fcl::write(&arm)).unwrap(), arm);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/testdata/fuzzylite");
    if !dir.is_dir() {
        println!("SKIPPED: fuzzylite files not found at {}", dir.display());
        return;
    }
    let mut n = 0;
    for sub in [
        "mamdani",
        "mamdani/matlab",
        "mamdani/octave",
        "takagi-sugeno",
        "takagi-sugeno/matlab",
        "takagi-sugeno/octave",
    ] {
        for e in std::fs::read_dir(dir.join(sub)).unwrap().flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "fcl")
                && let Ok(sys) = fcl::load(&std::fs::read_to_string(&p).unwrap())
            {
                assert_eq!(
                    fcl::load(&fcl::write(&sys)).unwrap(),
                    sys,
                    "{}",
                    p.display()
                );
                n += 1;
            }
        }
    }
    assert!(n >= 35, "{n}");
}
