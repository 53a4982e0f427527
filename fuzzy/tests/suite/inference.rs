//! Inference against hand calculations, and exact integration against a very
//! fine numerical integration of the same set.

use approx::assert_abs_diff_eq;
use fuzzy::{
    ConsequentHedges, Defuzzifier, Engine, Error, InputVariable, Integration, NoFire,
    OutputVariable, RuleBlock, SNorm, Shape, System, TNorm, Term, fcl,
};

/// A 15-rule, two-input, two-output Mamdani system (the robot arm's weight
/// tuning) used as a realistic fixture.
const ARM_FCL: &str = include_str!("../../../robot-arm/systems/arm_weights.fcl");

fn term(name: &str, s: Shape) -> Term {
    Term::new(name, s).unwrap()
}

/// x: `half` = triangle (0, 1, 2) (0.5 at x = 0.5), `one` = rectangle (0, 10).
/// y on [0, 3]: A = points (0, 1) (2, 0), B = points (1, 0) (3, 1).
fn two_terms(d: Defuzzifier, rules: &[&str]) -> Engine {
    let mut s = System::new("two");
    s.add_input(
        InputVariable::new("x", 0.0, 10.0)
            .unwrap()
            .with_term(term("half", Shape::triangle(0.0, 1.0, 2.0).unwrap()))
            .unwrap()
            .with_term(term(
                "one",
                Shape::Rectangle {
                    start: 0.0,
                    end: 10.0,
                },
            ))
            .unwrap(),
    )
    .unwrap();
    s.add_output(
        OutputVariable::new("y", 0.0, 3.0)
            .unwrap()
            .with_term(term("A", Shape::points(&[(0.0, 1.0), (2.0, 0.0)]).unwrap()))
            .unwrap()
            .with_term(term("B", Shape::points(&[(1.0, 0.0), (3.0, 1.0)]).unwrap()))
            .unwrap()
            .with_defuzzifier(d),
    )
    .unwrap();
    for r in rules {
        s.add_rule(r).unwrap();
    }
    Engine::new(s).unwrap()
}

#[test]
fn centroid_and_bisector_by_hand() {
    // A clipped at 0.5 and B at 1, max: 0.5 on [0, 1], (2 - x)/2 on [1, 1.5],
    // (x - 1)/2 on [1.5, 3]. Area 13/8, moment 131/48: centroid 131/78.
    let rules = ["IF x IS half THEN y IS A", "IF x IS one THEN y IS B"];
    let mut e = two_terms(Defuzzifier::Centroid, &rules);
    assert_abs_diff_eq!(
        e.evaluate(&[0.5]).unwrap()[0],
        131.0 / 78.0,
        epsilon = 1e-14
    );
    // Bisector: half the area (13/16) is reached in [1.5, 2] where
    // 1/2 + 3/16 + ((x-1)^2 - 1/4)/4 = 13/16, so x = 1 + sqrt(3/4).
    let mut e = two_terms(Defuzzifier::Bisector, &rules);
    assert_abs_diff_eq!(
        e.evaluate(&[0.5]).unwrap()[0],
        1.0 + 0.75f64.sqrt(),
        epsilon = 1e-14
    );
    assert_eq!(
        e.fired_rules().collect::<Vec<_>>(),
        vec![(0, 0.5), (1, 1.0)]
    );
    assert_eq!(e.rule_strengths(), &[0.5, 1.0]);
}

#[test]
fn maxima_by_hand() {
    // Both clipped at 0.5: plateaus [0, 1] (A) and [2, 3] (B).
    let rules = ["IF x IS half THEN y IS A", "IF x IS half THEN y IS B"];
    let cases = [
        (Defuzzifier::SmallestOfMaximum, 0.0),
        (Defuzzifier::LargestOfMaximum, 3.0),
        // mean of the maximal set [0, 1] U [2, 3]
        (Defuzzifier::MeanOfMaximum, 1.5),
    ];
    for (d, want) in cases {
        let mut e = two_terms(d, &rules);
        assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[0], want, epsilon = 1e-12);
    }
    // fuzzylite's sampled mean of maximum takes the first plateau: its middle
    // sample-wise, 0.5 (samples at (i + 1/2) 3/300, the first plateau's
    // samples run from 0.005 to 0.995).
    let mut e = two_terms(Defuzzifier::MeanOfMaximum, &rules);
    e.set_integration(0, Integration::Sampled { resolution: 300 })
        .unwrap();
    assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[0], 0.5, epsilon = 1e-12);
    // product implication: A scaled by 0.5 peaks at 0 (0.5); B scaled by 0.5 at 3 (0.5)
    let mut s = two_terms(Defuzzifier::SmallestOfMaximum, &rules)
        .system()
        .clone();
    s.rule_blocks_mut()[0].implication = Some(TNorm::AlgebraicProduct);
    let mut e = Engine::new(s.clone()).unwrap();
    assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[0], 0.0, epsilon = 1e-12);
    s.outputs_mut()[0].set_defuzzifier(Defuzzifier::LargestOfMaximum);
    let mut e = Engine::new(s).unwrap();
    assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[0], 3.0, epsilon = 1e-12);
}

#[test]
fn aggregation_by_sum_by_hand() {
    // A and B each clipped at 0.5, unbounded sum on [0, 3]:
    // [0,1]: 0.5 + 0 ; [1,2]: 0.5... let the pieces be:
    // A_c = 0.5 on [0,1], (2-x)/2 on [1,2], 0 after; B_c = 0 on [0,1], (x-1)/2 on [1,2], 0.5 on [2,3].
    // Sum: 0.5 on [0,1], 0.5 on [1,2] (the two lines add to 1/2), 0.5 on [2,3]: flat, centroid 1.5.
    let rules = ["IF x IS half THEN y IS A", "IF x IS half THEN y IS B"];
    let mut s = two_terms(Defuzzifier::Centroid, &rules).system().clone();
    s.outputs_mut()[0].set_aggregation(Some(SNorm::UnboundedSum));
    let mut e = Engine::new(s.clone()).unwrap();
    assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[0], 1.5, epsilon = 1e-14);
    // with the second rule at full strength, unbounded sum:
    // [0,1]: 0.5; [1,2]: (2-x)/2 + (x-1)/2 = 1/2; [2,3]: (x-1)/2.
    // area = 0.5 + 0.5 + 0.75 = 1.75; moment = 0.25 + 0.75 + 23/12 = 35/12; centroid 5/3.
    let rules = ["IF x IS half THEN y IS A", "IF x IS one THEN y IS B"];
    let mut s = two_terms(Defuzzifier::Centroid, &rules).system().clone();
    s.outputs_mut()[0].set_aggregation(Some(SNorm::UnboundedSum));
    let mut e = Engine::new(s.clone()).unwrap();
    assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[0], 5.0 / 3.0, epsilon = 1e-14);
}

/// An independent reference: the aggregated set of output `j` written out
/// from the rules' syntax trees (Term::membership is checked by hand in the
/// unit tests), integrated by the trapezoid rule on `n` cells; the bisector
/// interpolates the cumulative area linearly inside its cell.
fn reference(s: &System, x: &[f64], j: usize, n: usize) -> (f64, f64) {
    use fuzzy::Antecedent;
    fn deg(a: &Antecedent, s: &System, x: &[f64], and: TNorm, or: SNorm) -> f64 {
        match a {
            Antecedent::Is {
                variable,
                hedges,
                term,
            } => {
                let i = s.input_index(variable).expect("inputs only here");
                let v = &s.inputs()[i];
                let mu =
                    v.terms()[v.term_index(term.as_deref().unwrap()).unwrap()].membership(x[i]);
                hedges.iter().rev().fold(mu, |m, h| h.apply(m))
            }
            Antecedent::And(l, r) => and.apply(deg(l, s, x, and, or), deg(r, s, x, and, or)),
            Antecedent::Or(l, r) => or.apply(deg(l, s, x, and, or), deg(r, s, x, and, or)),
            Antecedent::Not(a) => 1.0 - deg(a, s, x, and, or),
        }
    }
    let out = &s.outputs()[j];
    let mut acts = Vec::new();
    for b in s.rule_blocks() {
        let (and, or, imp) = (
            b.conjunction.unwrap_or(TNorm::Minimum),
            b.disjunction.unwrap_or(SNorm::Maximum),
            b.implication.unwrap_or(TNorm::Minimum),
        );
        for r in &b.rules {
            let d = r.weight * deg(&r.antecedent, s, x, and, or);
            for c in r.conclusions.iter().filter(|c| c.variable == out.name()) {
                let d = c.hedges.iter().rev().fold(d, |m, h| h.apply(m));
                if d > 0.0 {
                    acts.push((out.term_index(&c.term).unwrap(), d, imp));
                }
            }
        }
    }
    let agg = out.aggregation().unwrap_or(SNorm::Maximum);
    let f = |y: f64| {
        acts.iter()
            .fold(0.0, |m, &(t, d, imp): &(usize, f64, TNorm)| {
                agg.apply(m, imp.apply(out.terms()[t].membership(y), d))
            })
    };
    let (lo, hi) = out.range();
    let h = (hi - lo) / n as f64;
    let ys: Vec<f64> = (0..=n).map(|i| f(lo + i as f64 * h)).collect();
    let mut cum = vec![0.0; n + 1];
    let mut moment = 0.0;
    for i in 0..n {
        let (a, b) = (lo + i as f64 * h, lo + (i + 1) as f64 * h);
        cum[i + 1] = cum[i] + 0.5 * (ys[i] + ys[i + 1]) * h;
        moment += h / 6.0 * (a * (2.0 * ys[i] + ys[i + 1]) + b * (ys[i] + 2.0 * ys[i + 1]));
    }
    let area = cum[n];
    let half = 0.5 * area;
    let k = cum.partition_point(|&c| c < half).max(1);
    let frac = (half - cum[k - 1]) / (cum[k] - cum[k - 1]);
    (moment / area, lo + (k as f64 - 1.0 + frac) * h)
}

/// Exact against [`reference`] on 100 000 cells.
fn exact_vs_fine(mut s: System, inputs: &[Vec<f64>], rel_tol: f64) {
    for o in s.outputs_mut() {
        if o.no_fire() == NoFire::Error {
            o.set_no_fire(NoFire::Default(f64::NAN));
        }
    }
    let mut exact = Engine::new(s.clone()).unwrap();
    for x in inputs {
        let a = exact.evaluate(x).unwrap().to_vec();
        for (j, o) in s.outputs().iter().enumerate() {
            let (c, b) = reference(&s, x, j, 100_000);
            let want = match o.defuzzifier() {
                Defuzzifier::Centroid => c,
                Defuzzifier::Bisector => b,
                d => panic!("{d:?}"),
            };
            let (lo, hi) = o.range();
            assert!(
                (a[j] - want).abs() <= rel_tol * (hi - lo),
                "{} at {x:?}: exact {} fine {}",
                s.name(),
                a[j],
                want
            );
        }
    }
}

fn grid2(r0: (f64, f64), r1: (f64, f64), n: usize) -> Vec<Vec<f64>> {
    let mut v = Vec::new();
    for i in 0..n {
        for j in 0..n {
            v.push(vec![
                r0.0 + (r0.1 - r0.0) * (i as f64 + 0.31) / n as f64,
                r1.0 + (r1.1 - r1.0) * (j as f64 + 0.27) / n as f64,
            ]);
        }
    }
    v
}

#[test]
fn exact_centroid_matches_fine_integration_piecewise_linear() {
    // The arm (min / max), then with product implication, bounded and unbounded sums.
    let arm = fcl::load(ARM_FCL).unwrap();
    let pts = grid2((0.0, 0.2), (-0.1, 0.1), 3);
    exact_vs_fine(arm.clone(), &pts, 1e-9);
    for (imp, agg) in [
        (TNorm::AlgebraicProduct, SNorm::Maximum),
        (TNorm::Minimum, SNorm::BoundedSum),
        (TNorm::AlgebraicProduct, SNorm::UnboundedSum),
    ] {
        let mut s = arm.clone();
        s.rule_blocks_mut()[0].implication = Some(imp);
        for o in s.outputs_mut() {
            o.set_aggregation(Some(agg));
        }
        exact_vs_fine(s, &pts, 1e-9);
    }
    // bisector too
    let mut s = arm;
    for o in s.outputs_mut() {
        o.set_defuzzifier(Defuzzifier::Bisector);
    }
    exact_vs_fine(s, &pts, 1e-9);
}

#[test]
fn adaptive_quadrature_matches_fine_integration_curved() {
    // Curved terms, and operators that make the set non-linear.
    let mut s = System::new("curved");
    s.add_input(
        InputVariable::new("a", 0.0, 1.0)
            .unwrap()
            .with_term(term("lo", Shape::gaussian(0.0, 0.4).unwrap()))
            .unwrap()
            .with_term(term("hi", Shape::bell(1.0, 0.5, 2.0).unwrap()))
            .unwrap(),
    )
    .unwrap();
    s.add_input(
        InputVariable::new("b", 0.0, 1.0)
            .unwrap()
            .with_term(term(
                "lo",
                Shape::ZShape {
                    start: 0.0,
                    end: 1.0,
                },
            ))
            .unwrap()
            .with_term(term("hi", Shape::sigmoid(0.5, 10.0).unwrap()))
            .unwrap(),
    )
    .unwrap();
    let out = OutputVariable::new("y", -1.0, 2.0)
        .unwrap()
        .with_term(term("g", Shape::gaussian(0.0, 0.3).unwrap()))
        .unwrap()
        .with_term(term(
            "c",
            Shape::Cosine {
                center: 1.0,
                width: 1.2,
            },
        ))
        .unwrap()
        .with_term(term(
            "p",
            Shape::PiShape {
                a: 0.2,
                b: 0.6,
                c: 0.9,
                d: 1.7,
            },
        ))
        .unwrap()
        .with_term(term("t", Shape::triangle(1.0, 1.5, 2.0).unwrap()))
        .unwrap();
    s.add_output(out).unwrap();
    s.add_rule_block(RuleBlock::new().with_and(TNorm::AlgebraicProduct));
    for r in [
        "IF a IS lo AND b IS lo THEN y IS g",
        "IF a IS lo AND b IS hi THEN y IS c",
        "IF a IS hi AND b IS lo THEN y IS p",
        "IF a IS hi OR b IS hi THEN y IS t",
    ] {
        s.add_rule(r).unwrap();
    }
    let pts = grid2((0.0, 1.0), (0.0, 1.0), 3);
    for (imp, agg) in [
        (TNorm::Minimum, SNorm::Maximum),
        (TNorm::EinsteinProduct, SNorm::AlgebraicSum),
        (TNorm::AlgebraicProduct, SNorm::EinsteinSum),
    ] {
        let mut s = s.clone();
        s.rule_blocks_mut()[0].implication = Some(imp);
        s.outputs_mut()[0].set_aggregation(Some(agg));
        exact_vs_fine(s.clone(), &pts, 1e-9);
        s.outputs_mut()[0].set_defuzzifier(Defuzzifier::Bisector);
        exact_vs_fine(s, &pts, 1e-9);
    }
}

#[test]
fn takagi_sugeno_by_hand() {
    let mut s = System::new("ts");
    s.add_input(
        InputVariable::new("x", 0.0, 1.0)
            .unwrap()
            .with_term(term(
                "lo",
                Shape::points(&[(0.0, 1.0), (1.0, 0.0)]).unwrap(),
            ))
            .unwrap()
            .with_term(term(
                "hi",
                Shape::points(&[(0.0, 0.0), (1.0, 1.0)]).unwrap(),
            ))
            .unwrap(),
    )
    .unwrap();
    s.add_input(InputVariable::new("z", 0.0, 10.0).unwrap())
        .unwrap();
    for (name, d) in [
        ("avg", Defuzzifier::WeightedAverage),
        ("sum", Defuzzifier::WeightedSum),
    ] {
        s.add_output(
            OutputVariable::new(name, -100.0, 100.0)
                .unwrap()
                .with_defuzzifier(d)
                .with_term(term("k", Shape::Constant(2.0)))
                .unwrap()
                .with_term(term("lin", Shape::Linear(vec![3.0, 0.5, 1.0])))
                .unwrap(),
        )
        .unwrap();
    }
    s.add_rule("IF x IS lo THEN avg IS k AND sum IS k").unwrap();
    s.add_rule("IF x IS hi THEN avg IS lin AND sum IS lin WITH 0.5")
        .unwrap();
    let mut e = Engine::new(s).unwrap();
    // x = 0.25, z = 4: w1 = 0.75 (z = 2), w2 = 0.5 * 0.25 = 0.125 (z = 3*0.25 + 0.5*4 + 1 = 3.75)
    let y = e.evaluate(&[0.25, 4.0]).unwrap();
    let (w1, w2, z2) = (0.75, 0.125, 3.75);
    assert_abs_diff_eq!(y[0], (w1 * 2.0 + w2 * z2) / (w1 + w2), epsilon = 1e-14);
    assert_abs_diff_eq!(y[1], w1 * 2.0 + w2 * z2, epsilon = 1e-14);
}

#[test]
fn hedges_chaining_and_consequent_conventions() {
    let mut s = System::new("chain");
    s.add_input(
        InputVariable::new("x", 0.0, 1.0)
            .unwrap()
            .with_term(term("up", Shape::ramp(0.0, 1.0).unwrap()))
            .unwrap(),
    )
    .unwrap();
    for name in ["p", "q"] {
        s.add_output(
            OutputVariable::new(name, 0.0, 10.0)
                .unwrap()
                .with_defuzzifier(Defuzzifier::WeightedSum)
                .with_term(term("one", Shape::Constant(1.0)))
                .unwrap(),
        )
        .unwrap();
    }
    s.add_output(
        OutputVariable::new("r", 0.0, 10.0)
            .unwrap()
            .with_defuzzifier(Defuzzifier::WeightedSum)
            .with_no_fire(NoFire::Default(-1.0))
            .with_term(term("one", Shape::Constant(1.0)))
            .unwrap(),
    )
    .unwrap();
    s.add_rule("IF x IS not very up THEN p IS very one AND q IS one")
        .unwrap();
    // chained: the degree of `p IS one` so far, seldom-hedged
    s.add_rule("IF p IS seldom one THEN r IS one").unwrap();
    let mut e = Engine::new(s.clone()).unwrap();
    // x = 0.5: very up = 0.25, not very up = 0.75; p = 0.75^2, q = 0.75
    let y = e.evaluate(&[0.5]).unwrap().to_vec();
    assert_abs_diff_eq!(y[0], 0.5625, epsilon = 1e-15);
    assert_abs_diff_eq!(y[1], 0.75, epsilon = 1e-15);
    // seldom(0.5625) = 1 - sqrt(0.4375 / 2)
    assert_abs_diff_eq!(y[2], 1.0 - (0.4375f64 / 2.0).sqrt(), epsilon = 1e-15);
    // fuzzylite 6.0 carries the hedged degree on to the next conclusion: q = 0.5625
    e.set_consequent_hedges(ConsequentHedges::Cumulative);
    assert_abs_diff_eq!(e.evaluate(&[0.5]).unwrap()[1], 0.5625, epsilon = 1e-15);
    // x = 1: not very up = 0, nothing fires: p and q fail (NoFire::Error), r has a default
    let err = e.evaluate(&[1.0]).unwrap_err();
    assert_eq!(err, Error::NoRuleFired { output: "p".into() });
}

#[test]
fn no_fire_policies() {
    let src = |default: &str| {
        format!(
            "FUNCTION_BLOCK f
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM lo := (0, 1) (0.5, 0); END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 1); TERM a := Triangle 0 0.25 0.5; METHOD : COG; {default} END_DEFUZZIFY
RULEBLOCK r
  RULE 1 : IF x IS lo THEN y IS a;
END_RULEBLOCK
END_FUNCTION_BLOCK"
        )
    };
    let mut e = Engine::new(fcl::load(&src("DEFAULT := 0.9;")).unwrap()).unwrap();
    assert_abs_diff_eq!(e.evaluate(&[0.0]).unwrap()[0], 0.25, epsilon = 1e-15);
    assert_eq!(e.evaluate(&[0.7]).unwrap()[0], 0.9);
    assert_eq!(e.used_no_fire_policy(), &[true]);
    let mut e = Engine::new(fcl::load(&src("DEFAULT := 0.9 | NC;")).unwrap()).unwrap();
    assert_eq!(e.evaluate(&[0.7]).unwrap()[0], 0.9); // nothing to hold yet
    assert_abs_diff_eq!(e.evaluate(&[0.0]).unwrap()[0], 0.25, epsilon = 1e-15);
    assert_abs_diff_eq!(e.evaluate(&[0.7]).unwrap()[0], 0.25, epsilon = 1e-15);
    e.reset();
    assert_eq!(e.evaluate(&[0.7]).unwrap()[0], 0.9);
    let mut e = Engine::new(fcl::load(&src("")).unwrap()).unwrap();
    assert!(matches!(e.evaluate(&[0.7]), Err(Error::NoRuleFired { .. })));
    assert!(matches!(
        e.evaluate(&[f64::NAN]),
        Err(Error::NanInput { .. })
    ));
    assert!(matches!(
        e.evaluate(&[0.1, 0.2]),
        Err(Error::InputCount {
            expected: 1,
            got: 2
        })
    ));
    // fuzzylite's `nan` default is an explicit NaN
    let mut e = Engine::new(fcl::load(&src("DEFAULT := nan;")).unwrap()).unwrap();
    assert!(e.evaluate(&[0.7]).unwrap()[0].is_nan());
}

#[test]
fn build_errors() {
    // a Mamdani output with a constant term
    let src = "FUNCTION_BLOCK f
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM lo := (0, 1) (0.5, 0); END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 1); TERM a := 0.5; METHOD : COG; END_DEFUZZIFY
END_FUNCTION_BLOCK";
    assert!(matches!(
        Engine::new(fcl::load(src).unwrap()),
        Err(Error::InvalidSystem(_))
    ));
    let bad_linear = src.replace(
        "TERM a := 0.5; METHOD : COG;",
        "TERM a := Linear 1 2 3 4; METHOD : COGS;",
    );
    assert!(matches!(
        Engine::new(fcl::load(&bad_linear).unwrap()),
        Err(Error::InvalidSystem(_))
    ));
    let bad_fn = src.replace(
        "TERM a := 0.5; METHOD : COG;",
        "TERM a := Function 2 * w; METHOD : COGS;",
    );
    assert!(matches!(
        Engine::new(fcl::load(&bad_fn).unwrap()),
        Err(Error::InvalidSystem(_))
    ));
}
