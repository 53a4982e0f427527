//! Evaluation allocates nothing once the engine is built, and reading FCL
//! holds no copy of the text: counted with a global allocator (this test
//! binary only), per thread, so that the test harness's own threads do not
//! count. It counts allocations, and the bytes live at once (their peak).

use fuzzy::{Engine, Integration, fcl};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// A 15-rule, two-input, two-output Mamdani system (the robot arm's weight
/// tuning) used as a realistic fixture.
const ARM_FCL: &str = include_str!("../../robot-arm/systems/arm_weights.fcl");

struct Counting;

thread_local! {
    // const-initialised without a destructor: reading them never allocates
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    /// Bytes allocated and not freed on this thread (wrapping: a block freed
    /// on another thread than its own makes it meaningless there, and this
    /// binary's tests free on the thread that allocated).
    static LIVE: Cell<usize> = const { Cell::new(0) };
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

fn grow(bytes: usize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get().wrapping_add(bytes);
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

fn shrink(bytes: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get().wrapping_sub(bytes)));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// The bytes live now, and the peak reset to them.
fn reset_peak() -> usize {
    let live = LIVE.with(Cell::get);
    PEAK.with(|peak| peak.set(live));
    live
}

fn peak() -> usize {
    PEAK.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        grow(layout.size());
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        shrink(layout.size());
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // Counted as a new block before the old one is freed, as a moving
        // reallocation holds both.
        grow(new_size);
        shrink(layout.size());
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

/// Reading FCL borrows the text: over 8 MiB of comments and blank lines
/// around the arm's rule base, reading takes at its peak no more than a
/// small fraction of the text (a lexer holding the text as `char`s would take
/// four times its length), and gives the rule base's system.
#[test]
fn reading_fcl_holds_no_copy_of_the_text() {
    let comment = format!("(* {} *)\n", "x".repeat(1 << 20));
    let mut text = String::new();
    for _ in 0..8 {
        text.push_str(&comment);
        text.push_str(&"\n".repeat(1 << 10));
    }
    text.push_str(ARM_FCL);
    let base = reset_peak();
    let system = fcl::load(&text).unwrap();
    let used = peak().wrapping_sub(base);
    assert_eq!(system, fcl::load(ARM_FCL).unwrap());
    assert!(
        used < text.len() / 16,
        "reading {} bytes of FCL took {used} bytes at its peak",
        text.len()
    );
}

/// A rule of megabytes is refused by its length before it is split into
/// tokens (some thirty times its text): the refusal costs little more than
/// the rule's line.
#[test]
fn an_over_long_rule_is_refused_before_its_tokens_exist() {
    let rule = format!(
        "RULE 1 : IF {}x IS a THEN y IS b;\n",
        "x IS a AND ".repeat(400_000)
    );
    let text = format!(
        "FUNCTION_BLOCK t
VAR_INPUT x : REAL; END_VAR
VAR_OUTPUT y : REAL; END_VAR
FUZZIFY x RANGE := (0 .. 1); TERM a := (0, 1) (1, 0); END_FUZZIFY
DEFUZZIFY y RANGE := (0 .. 1); TERM b := (0, 1) (1, 0); METHOD : COG; DEFAULT := 0; END_DEFUZZIFY
RULEBLOCK r AND : MIN; ACT : MIN; ACCU : MAX;
{rule}END_RULEBLOCK
END_FUNCTION_BLOCK"
    );
    let base = reset_peak();
    let err = fcl::load(&text).unwrap_err();
    let used = peak().wrapping_sub(base);
    assert!(err.to_string().contains("MAX_RULE_BYTES"), "{err}");
    assert!(
        used < 2 * text.len(),
        "refusing a {}-byte rule took {used} bytes at its peak",
        text.len()
    );
}
