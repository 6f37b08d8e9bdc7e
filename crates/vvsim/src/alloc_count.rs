//! The program's allocator: the system allocator, counting the allocations each thread makes
//! (`alloc`, `alloc_zeroed` and `realloc` calls), so that `vvsim bench` can report
//! allocations per node and per simulated cycle (docs/PERFORMANCE.md, "Allocations"). The
//! count is a plain thread-local cell: no lock, no atomic, one add per allocation, and the
//! hot loops allocate nothing anyway (`tests/alloc.rs`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: allocations while the thread's locals are torn down are not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// Allocations this thread has made so far.
pub(crate) fn thread_allocations() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

pub(crate) struct Counting;

// SAFETY: every call goes to the system allocator unchanged; counting touches only a
// const-initialised thread-local `Cell` (it neither allocates nor has a destructor).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}
