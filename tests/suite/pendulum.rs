//! The plant that README.md and nmpc-core's README show is
//! `examples/pendulum.rs`: each README's first Rust block is a contiguous
//! part of that file, and the example swings the pendulum up.

use std::f64::consts::{PI, TAU};
use std::path::Path;

#[path = "../../examples/pendulum.rs"]
mod example;

/// The first fenced block tagged `rust` in `text`, without its fences.
fn first_rust_block(text: &str) -> Option<String> {
    let mut lines = text.lines();
    lines.by_ref().find(|l| l.trim() == "```rust")?;
    let block: Vec<&str> = lines.take_while(|l| l.trim() != "```").collect();
    Some(block.join("\n") + "\n")
}

#[test]
fn the_readmes_show_the_pendulum_example_as_it_is() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let example = std::fs::read_to_string(root.join("examples/pendulum.rs")).unwrap();
    for readme in ["README.md", "nmpc-core/README.md"] {
        let text = std::fs::read_to_string(root.join(readme)).unwrap();
        let block =
            first_rust_block(&text).unwrap_or_else(|| panic!("{readme} has no ```rust block"));
        assert!(
            block.lines().count() >= 20,
            "{readme}'s first Rust block is not the plant:\n{block}"
        );
        assert!(
            example.contains(&block),
            "{readme}'s first Rust block differs from examples/pendulum.rs; copy the file's \
             lines from its first `use` on into the README:\n{block}"
        );
    }
}

#[test]
fn the_pendulum_example_swings_up_and_rests_upright() {
    // Five seconds from 0.1 rad off hanging, with at most 5 rad/s^2 against
    // gravity's 9.81: the cost's minimum, upright at rest, is reached only
    // by swinging.
    let x = example::swing_up(100).expect("the closed loop runs");
    let off = (x[0] - PI).rem_euclid(TAU);
    let off = off.min(TAU - off);
    assert!(off < 0.05, "{off} rad from upright (angle {})", x[0]);
    assert!(x[1].abs() < 0.1, "still turning at {} rad/s", x[1]);
}

#[test]
fn the_pendulum_example_runs() {
    example::main().expect("the example's main succeeds");
}
