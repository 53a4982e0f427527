//! A team of helper threads for the short parallel regions of a control
//! step.
//!
//! A step of multiple shooting splits its per-stage work into a few regions
//! of some tens to hundreds of microseconds each, separated by sequential
//! work (the QP, the line search's bookkeeping). A thread that sleeps
//! between regions takes longer to wake than many of these regions last, so
//! the helpers here spin while a step is under way ([`Team::active`]) and
//! sleep between steps. The calling thread claims pieces of a region as
//! the helpers do and runs every piece no helper has taken, so a helper that
//! is late, asleep or descheduled never makes a region wait for its start;
//! the caller waits only for pieces a helper is running.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The low bits of [`Shared::state`] count a region's claimed pieces; the
/// high ones number the region.
const PIECE_BITS: u32 = 24;
const PIECE_MASK: u64 = (1 << PIECE_BITS) - 1;

/// How long a helper keeps spinning after its last piece once no step is
/// under way, before it sleeps.
const GRACE: Duration = Duration::from_micros(200);

/// How many spins a waiting helper makes between offers of its core.
const YIELD_EVERY: u32 = 64;

/// How long a sleeping helper waits before it looks for work again (the
/// caller wakes it at the start of every step; this only bounds a missed
/// wake-up, which costs time, never a result).
const NAP: Duration = Duration::from_millis(100);

/// A region's piece function, type-erased: `call(data, piece)`.
type Call = unsafe fn(*const (), usize);

/// The region being run.
#[derive(Clone, Copy)]
struct Slot {
    data: *const (),
    call: Call,
    pieces: usize,
    region: u64,
}

// The pointer is dereferenced only by a helper that has claimed one of the
// region's pieces, while the caller of `Team::run` waits for that piece.
unsafe impl Send for Slot {}

struct Shared {
    /// `(region << PIECE_BITS) | pieces claimed`.
    state: AtomicU64,
    /// Pieces of the current region finished (run, or skipped after a panic).
    done: AtomicUsize,
    slot: Mutex<Slot>,
    /// The first panic of a piece in the current region.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    /// Whether a step is under way: the helpers spin rather than sleep.
    active: AtomicBool,
    sleeping: AtomicUsize,
    sleep: Mutex<()>,
    wake: Condvar,
    quit: AtomicBool,
}

/// Helper threads and the protocol that shares a region's pieces with them.
pub(crate) struct Team {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
    /// Serialises regions: one runs at a time.
    run: Mutex<u64>,
}

/// Marks a step under way while it lives (see [`Team::active`]).
pub(crate) struct Active<'a>(&'a Team);

impl Drop for Active<'_> {
    fn drop(&mut self) {
        self.0.shared.active.store(false, Ordering::SeqCst);
    }
}

/// Locks `m`, poisoned or not: the team's locks (and the regions' tables
/// of pieces) are held only to copy or take a value, never while a panic
/// can be raised, so a poisoned lock's value is whole.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// # Safety
/// `data` points to a live `F`.
unsafe fn call_piece<F: Fn(usize) + Sync>(data: *const (), piece: usize) {
    // SAFETY: the caller of `Team::run` keeps `F` alive until every claimed
    // piece is done.
    let f = unsafe { &*data.cast::<F>() };
    f(piece);
}

/// Placeholder before the first region: runs nothing.
unsafe fn no_piece(_: *const (), _: usize) {}

impl Shared {
    /// Claims the next piece of `region`, if it has one left.
    fn claim(&self, region: u64, pieces: usize) -> Option<usize> {
        let mut cur = self.state.load(Ordering::Acquire);
        loop {
            let n = (cur & PIECE_MASK) as usize;
            if cur >> PIECE_BITS != region || n >= pieces {
                return None;
            }
            match self.state.compare_exchange_weak(
                cur,
                cur + 1,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => return Some(n),
                Err(now) => cur = now,
            }
        }
    }

    /// Runs `piece` by `run` unless a piece of the region has panicked,
    /// keeping the first panic; counts it done either way.
    fn finish_piece(&self, run: impl FnOnce()) {
        let skip = lock(&self.panic).is_some();
        if !skip && let Err(payload) = catch_unwind(AssertUnwindSafe(run)) {
            lock(&self.panic).get_or_insert(payload);
        }
        self.done.fetch_add(1, Ordering::Release);
    }
}

impl Team {
    /// A team of `helpers` threads, named `nmpc-stages-{i}`.
    pub(crate) fn new(helpers: usize) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            state: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            slot: Mutex::new(Slot {
                data: std::ptr::null(),
                call: no_piece,
                pieces: 0,
                region: 0,
            }),
            panic: Mutex::new(None),
            active: AtomicBool::new(false),
            sleeping: AtomicUsize::new(0),
            sleep: Mutex::new(()),
            wake: Condvar::new(),
            quit: AtomicBool::new(false),
        });
        let mut team = Team {
            shared,
            helpers: Vec::with_capacity(helpers),
            run: Mutex::new(0),
        };
        for i in 0..helpers {
            let shared = Arc::clone(&team.shared);
            let handle = std::thread::Builder::new()
                .name(format!("nmpc-stages-{i}"))
                .spawn(move || helper(&shared))?;
            team.helpers.push(handle);
        }
        Ok(team)
    }

    /// The threads a region runs on: the caller's and the helpers'.
    pub(crate) fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Marks a step under way until the guard drops: the helpers are woken
    /// and spin between regions instead of sleeping.
    pub(crate) fn active(&self) -> Active<'_> {
        self.shared.active.store(true, Ordering::SeqCst);
        self.wake_sleepers();
        Active(self)
    }

    fn wake_sleepers(&self) {
        let s = &*self.shared;
        if s.sleeping.load(Ordering::SeqCst) > 0 {
            let _g = lock(&s.sleep);
            s.wake.notify_all();
        }
    }

    /// Runs `f(piece)` for every piece in `0..pieces`, each exactly once, on
    /// the calling thread and the helpers; returns when all are done. A
    /// panic in a piece is raised here once every started piece is done
    /// (the pieces not yet started are then skipped). `f` must not run a
    /// region of the same team.
    pub(crate) fn run<F: Fn(usize) + Sync>(&self, pieces: usize, f: &F) {
        if pieces <= 1 || self.helpers.is_empty() {
            (0..pieces).for_each(f);
            return;
        }
        assert!(pieces as u64 <= PIECE_MASK, "too many pieces in one region");
        let s = &*self.shared;
        let mut serial = lock(&self.run);
        *serial += 1;
        let region = *serial;
        {
            let mut slot = lock(&s.slot);
            *slot = Slot {
                data: (f as *const F).cast(),
                call: call_piece::<F>,
                pieces,
                region,
            };
            s.done.store(0, Ordering::Relaxed);
            s.state.store(region << PIECE_BITS, Ordering::SeqCst);
        }
        self.wake_sleepers();
        while let Some(piece) = s.claim(region, pieces) {
            s.finish_piece(|| f(piece));
        }
        // Only pieces a helper has claimed remain: wait for them, and give
        // way to a helper that another process has preempted.
        let mut spins = 0u32;
        while s.done.load(Ordering::Acquire) < pieces {
            if spins < 1 << 12 {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        drop(serial);
        if let Some(payload) = lock(&s.panic).take() {
            resume_unwind(payload);
        }
    }
}

fn helper(s: &Shared) {
    let mut seen = 0u64;
    let mut last = Instant::now();
    let mut spins = 0u32;
    loop {
        if s.quit.load(Ordering::Acquire) {
            return;
        }
        if s.state.load(Ordering::Acquire) >> PIECE_BITS != seen {
            let slot = *lock(&s.slot);
            seen = slot.region;
            while let Some(piece) = s.claim(slot.region, slot.pieces) {
                // SAFETY: the claim succeeded, so the region's caller waits
                // in `Team::run` for this piece and its `F` is alive.
                s.finish_piece(|| unsafe { (slot.call)(slot.data, piece) });
            }
            last = Instant::now();
            continue;
        }
        if s.active.load(Ordering::Relaxed) || last.elapsed() < GRACE {
            // Now and then give the core to a thread that waits for it (the
            // caller's, when the team has more threads than the machine
            // has free cores).
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(YIELD_EVERY) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
            continue;
        }
        let g = lock(&s.sleep);
        s.sleeping.fetch_add(1, Ordering::SeqCst);
        if s.state.load(Ordering::SeqCst) >> PIECE_BITS == seen
            && !s.active.load(Ordering::SeqCst)
            && !s.quit.load(Ordering::SeqCst)
        {
            drop(s.wake.wait_timeout(g, NAP));
        } else {
            drop(g);
        }
        s.sleeping.fetch_sub(1, Ordering::SeqCst);
        last = Instant::now();
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        {
            let _g = lock(&self.shared.sleep);
            self.shared.wake.notify_all();
        }
        for handle in self.helpers.drain(..) {
            // A helper's pieces catch their panics; it ends on `quit`.
            let _ = handle.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    #[test]
    fn every_piece_runs_exactly_once() {
        let team = Team::new(1).unwrap();
        let _active = team.active();
        for pieces in [0, 1, 2, 3, 7] {
            for _ in 0..200 {
                let runs: Vec<AtomicU32> = (0..pieces).map(|_| AtomicU32::new(0)).collect();
                team.run(pieces, &|p| {
                    runs[p].fetch_add(1, Ordering::Relaxed);
                });
                assert!(runs.iter().all(|r| r.load(Ordering::Relaxed) == 1));
            }
        }
    }

    #[test]
    fn a_sleeping_team_still_runs_every_piece() {
        let team = Team::new(2).unwrap();
        // No step under way: the helpers go to sleep after their grace.
        std::thread::sleep(GRACE * 5);
        let sum = AtomicU32::new(0);
        team.run(4, &|p| {
            sum.fetch_add(p as u32 + 1, Ordering::Relaxed);
        });
        assert_eq!(sum.load(Ordering::Relaxed), 1 + 2 + 3 + 4);
    }

    #[test]
    fn a_panicking_piece_is_raised_to_the_caller_and_the_team_goes_on() {
        let team = Team::new(1).unwrap();
        let _active = team.active();
        let result = catch_unwind(AssertUnwindSafe(|| {
            team.run(2, &|p| {
                if p == 1 {
                    panic!("piece one");
                }
            })
        }));
        let payload = result.unwrap_err();
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"piece one"));
        let count = AtomicU32::new(0);
        team.run(3, &|_| {
            count.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(count.load(Ordering::Relaxed), 3);
    }
}
