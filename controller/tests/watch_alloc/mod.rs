//! A global allocator that counts the allocations of the threads that opt in, shared
//! by the test binaries that prove a loop allocates nothing. Each binary installs it
//! with `#[global_allocator] static GLOBAL: watch_alloc::Counting = watch_alloc::Counting;`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

pub struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if WATCHING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Start or stop counting this thread's allocations.
pub fn watch(on: bool) {
    WATCHING.with(|w| w.set(on));
}

/// Allocations counted so far.
pub fn count() -> usize {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Allocations made by this thread while `f` runs.
#[allow(dead_code)]
pub fn allocations_in<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = count();
    watch(true);
    let out = f();
    watch(false);
    (out, count() - before)
}
