//! A bounded run of the scenario loader's fuzz target
//! (`fuzz/fuzz_targets/scenario.rs` runs the same body under cargo-fuzz):
//! the shipped scenario files with one or two mutations each (a number
//! replaced by an extreme, a line dropped or repeated, a key's value
//! replaced) never panic, and what is accepted runs with finite numbers.

use proptest::prelude::*;

const SHIPPED: [&str; 4] = [
    include_str!("../../../scenarios/obstacles-near-path.toml"),
    include_str!("../../../scenarios/obstacle-on-path.toml"),
    include_str!("../../../scenarios/moving-obstacle.toml"),
    include_str!("../../../scenarios/circle.toml"),
];

const EXTREMES: [&str; 16] = [
    "0",
    "-0.0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "18446744073709551615",
    "4294967296",
    "9223372036854775807",
    "1e9",
    "0.2",
    "[]",
    "\"x\"",
];

/// Byte ranges of the numbers in `text` (digits with sign, point, exponent).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() {
            let start = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
            let mut j = i;
            while j < b.len() && (b[j].is_ascii_digit() || b"._eE+-".contains(&b[j])) {
                j += 1;
            }
            out.push((start, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

#[derive(Clone, Debug)]
enum Mutation {
    Number { which: usize, value: usize },
    DropLine(usize),
    RepeatLine(usize),
}

fn apply(text: &str, m: &Mutation) -> String {
    match *m {
        Mutation::Number { which, value } => {
            let spans = numbers(text);
            let (a, b) = spans[which % spans.len()];
            format!(
                "{}{}{}",
                &text[..a],
                EXTREMES[value % EXTREMES.len()],
                &text[b..]
            )
        }
        Mutation::DropLine(i) | Mutation::RepeatLine(i) => {
            let lines: Vec<&str> = text.lines().collect();
            let k = i % lines.len();
            let mut out = Vec::new();
            for (j, l) in lines.iter().enumerate() {
                if j != k || matches!(m, Mutation::RepeatLine(_)) {
                    out.push(*l);
                }
                if j == k && matches!(m, Mutation::RepeatLine(_)) {
                    out.push(*l);
                }
            }
            out.join("\n")
        }
    }
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), any::<usize>()).prop_map(|(which, value)| Mutation::Number { which, value }),
        1 => any::<usize>().prop_map(Mutation::DropLine),
        1 => any::<usize>().prop_map(Mutation::RepeatLine),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn mutated_scenarios_never_panic(
        file in 0..SHIPPED.len(),
        first in mutation(),
        second in proptest::option::of(mutation()),
    ) {
        let mut text = apply(SHIPPED[file], &first);
        if let Some(m) = &second {
            text = apply(&text, m);
        }
        robot_arm::fuzzing::scenario(text.as_bytes());
    }

    #[test]
    fn arbitrary_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..200)) {
        robot_arm::fuzzing::scenario(&data);
    }
}

#[test]
fn the_shipped_scenarios_pass_the_target() {
    for text in SHIPPED {
        robot_arm::fuzzing::scenario(text.as_bytes());
    }
}
