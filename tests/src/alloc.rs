//! A counting global allocator for the allocation tests: a test binary installs it with
//! `#[global_allocator] static GLOBAL: Counting = Counting;` and reads [`thread_allocations`] (tests run
//! in parallel threads; each counts only its own) or [`all_allocations`] (every thread's: the binary
//! must then run one test at a time, or hold its tests to one).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator with two counters: this thread's allocations and every thread's.
pub struct Counting;

thread_local! {
    static THREAD_ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

static ALL_ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

/// This thread's allocations so far.
pub fn thread_allocations() -> usize {
    THREAD_ALLOCATIONS.with(Cell::get)
}

/// Every thread's allocations so far.
pub fn all_allocations() -> usize {
    ALL_ALLOCATIONS.load(Ordering::SeqCst)
}

// SAFETY: defers to the system allocator; only counters are added.
#[allow(unsafe_code)] // A counting global allocator is the only way to observe allocations.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALL_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // `try_with`: the thread-local may already be gone while a thread shuts down.
        let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}
