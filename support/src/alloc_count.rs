//! Test support: a counting global allocator with a thread-local counter.
//!
//! The step functions and participant nodes must not allocate per cycle. A test binary installs
//! [`CountingAllocator`] as its global allocator and reads [`allocations`] before and after the
//! code under test. The counter is per thread, so the test harness's other threads do not count.
//!
//! ```text
//! #[global_allocator]
//! static GLOBAL: support::alloc_count::CountingAllocator = support::alloc_count::CountingAllocator;
//! let before = support::alloc_count::allocations();
//! // ... the code under test ...
//! assert_eq!(support::alloc_count::allocations(), before);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

/// Forwards to the system allocator and counts allocations and reallocations of this thread.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is a
// thread-local Cell (`try_with`, so it is never touched during thread teardown).
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations (and reallocations) made by the calling thread so far.
pub fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}
