//! A controller step allocates nothing once the controller is built and has
//! taken its first step (which sizes the solver's typed scratch), counted by
//! a global allocator that tallies every allocation the stepping thread makes
//! during the steps (the test harness's own threads are not the
//! controller's; counting them made the test flaky under load).
//!
//! One exception is outside this workspace: Clarabel 0.11 rebuilds the
//! nested maps of its internal solve timers at every QP solve (about nine
//! small blocks per solve, from `clarabel::timers`). The allocator tells
//! those apart by their backtrace and the test reports them; every other
//! allocation fails it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use nmpc_core::Formulation;
use robot_arm::{Scenario, SchedulerKind, build_controller};

struct Counting;

static OURS: AtomicUsize = AtomicUsize::new(0);
static CLARABEL_TIMERS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Set on the stepping thread while the steps run.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    // Set while the allocator itself captures a backtrace (which allocates).
    static INSIDE: Cell<bool> = const { Cell::new(false) };
}

fn record() {
    // `try_with`: a thread being torn down may allocate after its locals are gone.
    if !COUNTING.try_with(Cell::get).unwrap_or(false)
        || INSIDE.try_with(|c| c.replace(true)).unwrap_or(true)
    {
        return;
    }
    let trace = std::backtrace::Backtrace::force_capture().to_string();
    if trace.contains("clarabel::timers") {
        CLARABEL_TIMERS.fetch_add(1, Ordering::Relaxed);
    } else {
        OURS.fetch_add(1, Ordering::Relaxed);
        eprintln!("allocation during a step:\n{trace}");
    }
    INSIDE.with(|c| c.set(false));
}

// SAFETY: every call forwards to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record();
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn arm_steps_allocate_nothing() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/obstacles-near-path.toml");
    let mut scenario = Scenario::load(file).expect("the shipped scenario loads");
    let x0 = scenario.initial_state();
    check(&scenario, &x0, "single shooting");
    scenario.controller.solver.formulation = Formulation::MultipleShooting;
    scenario.controller.prediction_horizon = 20;
    scenario.controller.control_horizon = 20;
    check(&scenario, &x0, "multiple shooting, Np = Nc = 20");
    scenario.controller.solver.mode = nmpc_core::IterationMode::RealTimeIteration;
    check(
        &scenario,
        &x0,
        "multiple shooting, real-time iteration with prepare",
    );
}

fn check(scenario: &Scenario, x0: &nmpc_core::nalgebra::SVector<f64, 8>, what: &str) {
    for kind in [SchedulerKind::Fixed, SchedulerKind::FUZZY] {
        let mut controller = build_controller(scenario, &kind).expect("controller");
        let _ = controller.step(0.0, x0).expect("first step");
        let mut qp_iterations = 0;
        COUNTING.with(|c| c.set(true));
        for k in 1..=5 {
            let step = controller.step(0.5 * k as f64, x0).expect("step");
            qp_iterations += step.report.qp_iterations;
            // A no-op outside multiple shooting's real-time iteration.
            controller.prepare(0.5 * (k + 1) as f64).expect("prepare");
        }
        COUNTING.with(|c| c.set(false));
        let ours = OURS.swap(0, Ordering::Relaxed);
        let timers = CLARABEL_TIMERS.swap(0, Ordering::Relaxed);
        eprintln!(
            "{what}, {kind}: {ours} allocations of ours, {timers} of Clarabel's timers ({qp_iterations} interior-point iterations)"
        );
        assert_eq!(ours, 0, "{what}, {kind}: the steps allocated");
    }
}
