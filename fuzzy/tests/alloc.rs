//! Evaluation allocates nothing once the engine is built: counted with a
//! global allocator (this test binary only), per thread, so that the test
//! harness's own threads do not count.

use fuzzy::{Engine, Integration, fcl};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// A 15-rule, two-input, two-output Mamdani system (the robot arm's weight
/// tuning) used as a realistic fixture.
const ARM_FCL: &str = include_str!("../../robot-arm/systems/arm_weights.fcl");

struct Counting;

thread_local! {
    // const-initialised without a destructor: reading it never allocates
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const CURVED: &str = "FUNCTION_BLOCK c
VAR_INPUT a : REAL; b : REAL; END_VAR
VAR_OUTPUT y : REAL; z : REAL; w : REAL; END_VAR
FUZZIFY a RANGE := (0 .. 1); TERM lo := Gaussian 0 0.4; TERM hi := Bell 1 0.5 2; END_FUZZIFY
FUZZIFY b RANGE := (0 .. 1); TERM lo := ZShape 0 1; TERM hi := Sigmoid 0.5 10; END_FUZZIFY
DEFUZZIFY y RANGE := (-1 .. 2);
  TERM g := Gaussian 0 0.3; TERM c := Cosine 1 1.2; TERM p := PiShape 0.2 0.6 0.9 1.7; TERM t := Triangle 1 1.5 2;
  METHOD : COA; ACCU : ASUM; DEFAULT := 0; END_DEFUZZIFY
DEFUZZIFY z RANGE := (-1 .. 2);
  TERM g := Gaussian 0 0.3; TERM t := Triangle 1 1.5 2;
  METHOD : MM; ACCU : MAX; DEFAULT := 0; END_DEFUZZIFY
DEFUZZIFY w RANGE := (-10 .. 10);
  TERM k := 1.5; TERM l := Linear 1 2 3; TERM f := Function sin(a) * b + y;
  METHOD : COGS; DEFAULT := 0; END_DEFUZZIFY
RULEBLOCK r AND : PROD; ACT : MIN;
  RULE 1 : IF a IS lo AND b IS lo THEN y IS g AND z IS g AND w IS k;
  RULE 2 : IF a IS lo AND b IS hi THEN y IS c AND w IS l;
  RULE 3 : IF a IS hi AND NOT b IS lo THEN y IS p AND w IS f;
  RULE 4 : IF a IS hi OR b IS very hi THEN y IS t AND z IS t;
  RULE 5 : IF y IS t THEN z IS g;
END_RULEBLOCK
END_FUNCTION_BLOCK";

#[test]
fn evaluation_does_not_allocate() {
    let mut arm = Engine::new(fcl::load(ARM_FCL).unwrap()).unwrap();
    let mut curved = Engine::new(fcl::load(CURVED).unwrap()).unwrap();
    let mut sampled = Engine::new(fcl::load(CURVED).unwrap()).unwrap();
    sampled
        .set_integration_all(Integration::Sampled { resolution: 200 })
        .unwrap();
    let points: Vec<[f64; 2]> = (0..50)
        .map(|i| [i as f64 / 49.0, ((i * 7) % 50) as f64 / 49.0])
        .collect();
    let before = allocations();
    let mut sum = 0.0;
    for p in &points {
        sum += arm.evaluate(&[0.2 * p[0], 0.2 * p[1] - 0.1]).unwrap()[0];
        sum += curved.evaluate(p).unwrap()[0];
        sum += sampled.evaluate(p).unwrap()[1];
        sum += arm.fired_rules().map(|r| r.1).sum::<f64>();
    }
    let after = allocations();
    assert!(sum.is_finite());
    assert_eq!(
        after - before,
        0,
        "evaluate allocated {} times",
        after - before
    );
}
