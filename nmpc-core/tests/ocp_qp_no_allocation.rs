//! A solve of the OCP QP solver (cold or warm) allocates nothing once the solver is built,
//! counted by a global allocator on the solving thread.

mod ocp_qp_support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use nmpc_core::ocp_qp::{IpmSettings, OcpQpSolver, OcpQpStatus};
use ocp_qp_support::{Options, Rng, random_qp};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn record() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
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
fn solves_allocate_nothing() {
    let mut rng = Rng::new(7);
    let o = Options {
        input_boxes: true,
        state_boxes: true,
        rows: 3,
        one_sided: true,
        epigraph: true,
        soft: true,
        ..Options::default()
    };
    let qps: Vec<_> = (0..3).map(|_| random_qp::<8, 4>(&mut rng, 20, o)).collect();
    // Solvers are built for one shape: each QP gets its own.
    let mut solvers: Vec<_> = qps
        .iter()
        .map(|qp| OcpQpSolver::new(qp, IpmSettings::default()))
        .collect();
    let mut statuses = Vec::with_capacity(3 * qps.len());
    COUNTING.with(|c| c.set(true));
    for (qp, solver) in qps.iter().zip(&mut solvers) {
        for _ in 0..2 {
            statuses.push(solver.solve(qp));
        }
        // A warm start keeps the last solution's multipliers in place.
        statuses.push(solver.solve_warm(qp));
    }
    COUNTING.with(|c| c.set(false));
    let count = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(count, 0, "the solves allocated {count} times");
    assert!(
        statuses
            .iter()
            .all(|s| matches!(s, Ok(OcpQpStatus::Solved | OcpQpStatus::Infeasible))),
        "{statuses:?}"
    );
    assert!(statuses.contains(&Ok(OcpQpStatus::Solved)));
}
