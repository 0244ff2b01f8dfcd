//! Test support shared by the Kraken crates: the counting allocator and the tests' seeded
//! generator ([`Rng`]).
//!
//! [`CountingAllocator`] proves a hot path allocates nothing: install it as the test
//! binary's global allocator and compare [`allocations`] before and after. It counts per
//! thread, so other test threads running at the same time do not disturb the count.
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: kraken_testkit::CountingAllocator = kraken_testkit::CountingAllocator;
//! ```

// A global allocator is the one place here that needs `unsafe`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting allocations and reallocations of the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct CountingAllocator;

// SAFETY: forwards every call to the system allocator unchanged; it only counts.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations (and reallocations) made so far by this thread.
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// Run `f` and return its result with the number of allocations it made on this thread.
pub fn count_allocations<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = allocations();
    let out = f();
    (out, allocations() - before)
}

/// Panics unless the counter is live, i.e. this binary installed [`CountingAllocator`]:
/// a zero count from a counter that never counts would prove nothing.
pub fn assert_counting() {
    let (v, n) = count_allocations(|| std::hint::black_box(vec![0u8; 32]));
    assert!(n > 0 && v.len() == 32, "CountingAllocator is not the global allocator of this test binary");
}

/// The tests' seeded generator: the project's one SplitMix64 ([`kraken_rng::Rng`]), so every
/// random case is reproducible from its seed.
pub use kraken_rng::Rng;
