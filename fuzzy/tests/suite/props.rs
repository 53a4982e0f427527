//! Property tests: memberships within [0, 1]; operators closed on [0, 1];
//! outputs within their ranges.

use fuzzy::{Defuzzifier, Engine, Hedge, Integration, SNorm, Shape, TNorm, fcl};
use proptest::prelude::*;

/// A 15-rule, two-input, two-output Mamdani system (the robot arm's weight
/// tuning) used as a realistic fixture.
const ARM_FCL: &str = include_str!("../../../robot-arm/systems/arm_weights.fcl");

fn sorted<const N: usize>(mut v: [f64; N]) -> [f64; N] {
    v.sort_by(f64::total_cmp);
    v
}

/// Valid shapes from arbitrary parameters (sorted or made positive as needed).
fn shapes(p: [f64; 4], w: f64) -> Vec<Shape> {
    let [a, b, c, d] = sorted(p);
    let w = w.abs() + 1e-3;
    let mut v = vec![
        Shape::Gaussian { mean: a, sd: w },
        Shape::GaussianProduct {
            mean_a: a,
            sd_a: w,
            mean_b: c,
            sd_b: 2.0 * w,
        },
        Shape::Bell {
            center: b,
            width: w,
            slope: 1.0 + w,
        },
        Shape::Sigmoid {
            inflection: b,
            slope: p[0],
        },
        Shape::SigmoidDifference {
            left: a,
            rising: 1.0 / w,
            falling: 1.0 / w,
            right: d,
        },
        Shape::SigmoidProduct {
            left: a,
            rising: 1.0 / w,
            falling: -1.0 / w,
            right: d,
        },
        Shape::Cosine {
            center: b,
            width: w,
        },
        Shape::Spike {
            center: c,
            width: w,
        },
        Shape::points(&[(a, 0.3), (b, 1.0), (b, 0.2), (c, 0.9), (d, 0.0)]).unwrap(),
    ];
    if a < c {
        v.push(Shape::Triangle { a, b, c });
    }
    if a < d {
        v.push(Shape::Trapezoid { a, b, c, d });
        v.push(Shape::Ramp { start: d, end: a });
        v.push(Shape::Rectangle { start: a, end: d });
        v.push(Shape::SShape { start: a, end: d });
        v.push(Shape::ZShape { start: a, end: d });
        v.push(Shape::Concave {
            inflection: a,
            end: d,
        });
        v.push(Shape::Concave {
            inflection: d,
            end: a,
        });
    }
    if a < b && c < d {
        v.push(Shape::PiShape { a, b, c, d });
    }
    v
}

proptest! {
    #[test]
    fn memberships_are_within_unit_interval(
        p in prop::array::uniform4(-10.0f64..10.0),
        w in 0.0f64..5.0,
        x in -20.0f64..20.0,
    ) {
        for s in shapes(p, w) {
            s.validate().unwrap();
            let m = s.membership(x);
            prop_assert!((0.0..=1.0).contains(&m), "{s:?} at {x}: {m}");
        }
    }

    #[test]
    fn operators_are_closed_on_unit_interval(a in 0.0f64..=1.0, b in 0.0f64..=1.0) {
        for t in TNorm::ALL {
            let v = t.apply(a, b);
            prop_assert!((0.0..=1.0).contains(&v) && v <= a.min(b) + 1e-15, "{t:?}");
        }
        for s in SNorm::ALL {
            if matches!(s, SNorm::UnboundedSum | SNorm::NormalizedSum) {
                continue;
            }
            let v = s.apply(a, b);
            prop_assert!((0.0..=1.0 + 1e-15).contains(&v) && v >= a.max(b) - 1e-15, "{s:?}");
        }
        for h in [Hedge::Not, Hedge::Very, Hedge::Somewhat, Hedge::Extremely, Hedge::Seldom, Hedge::Any] {
            prop_assert!((0.0..=1.0).contains(&h.apply(a)), "{h:?}");
        }
    }

    #[test]
    fn mamdani_outputs_within_range_for_every_method(
        d in -0.1f64..0.3,
        r in -0.2f64..0.2,
        imp in 0usize..7,
        agg in 0usize..9,
        method in 0usize..5,
        sampled in any::<bool>(),
    ) {
        let mut s = fcl::load(ARM_FCL).unwrap();
        s.rule_blocks_mut()[0].implication = Some(TNorm::ALL[imp]);
        let m = [
            Defuzzifier::Centroid,
            Defuzzifier::Bisector,
            Defuzzifier::SmallestOfMaximum,
            Defuzzifier::MeanOfMaximum,
            Defuzzifier::LargestOfMaximum,
        ][method];
        for o in s.outputs_mut() {
            o.set_aggregation(Some(SNorm::ALL[agg]));
            o.set_defuzzifier(m);
        }
        let mut e = Engine::new(s).unwrap();
        if sampled {
            e.set_integration_all(Integration::Sampled { resolution: 101 }).unwrap();
        }
        let y = e.evaluate(&[d, r]).unwrap().to_vec();
        prop_assert!((5.0..=10.0).contains(&y[0]), "{y:?}");
        prop_assert!((0.0..=5.0).contains(&y[1]), "{y:?}");
    }
}
