//! Test-only helpers shared by the pure libraries' test suites (a
//! dev-dependency only; nothing here ships in a process), the network
//! namespaces of the mesh-across-hosts test and bench, and the hypervisor's
//! steal the timing tests read.

pub mod netns;
pub mod steal;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// A global allocator that counts the allocations made by each thread, for
/// "never allocates per step" tests (STYLE: preallocated workspace). Install
/// in a test binary with
/// `#[global_allocator] static GLOBAL: nm_testkit::Counting = nm_testkit::Counting;`
/// and compare [`allocs`] before and after the code under test.
pub struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract for `alloc` is System's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract for `alloc_zeroed` is System's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: `ptr` came from this allocator, i.e. from System.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from System.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations made by the calling thread so far (with [`Counting`] installed).
pub fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}
