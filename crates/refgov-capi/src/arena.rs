//! The library's global allocator: the system allocator, except while a governor is being built
//! in caller memory (`refgov_open_in`) or measured (`refgov_workspace_size`).
//!
//! The core builds its governors with ordinary `Vec`s. Rather than keep a second constructor
//! that writes into caller memory (a second definition of every governor's layout), the core's
//! one constructor runs unchanged while this allocator, for the calling thread only, serves
//! every request from the caller's buffer with a bump pointer (frees inside the buffer do
//! nothing: the buffer is released as a whole by the caller). Construction is deterministic
//! (the allocation sequence depends only on the bundle's bytes), so a dry run that tallies
//! what the bump pointer would use gives the exact buffer size (`refgov_workspace_size`).
//!
//! Bump layout: the buffer start is [`ALIGN`]-aligned and every block's size is rounded up to
//! a multiple of [`ALIGN`], so the pointer stays [`ALIGN`]-aligned; a request with a larger
//! alignment pads by at most `align - ALIGN` bytes, which the tally counts in full. The tally
//! is therefore an upper bound of the real use whatever the buffer's address (given [`ALIGN`]).
//!
//! If the buffer runs out anyway (a caller passing less than the measured size), the request
//! spills to the system allocator instead of failing (a failing global allocator aborts the
//! process); `refgov_open_in` then drops what was built, frees the spill and reports
//! `REFGOV_ERR_WORKSPACE_TOO_SMALL`. With a buffer of at least the measured size nothing
//! reaches the system allocator: [`system_calls`] counts every forwarded call on this thread,
//! and the tests check it stays unchanged through `refgov_open_in`.
//!
//! The state is thread-local (const-initialized `Cell`s, no destructor: access never
//! allocates), so other threads allocate normally while one thread builds in its buffer.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Alignment of the bump pointer and the required alignment of caller buffers [bytes].
pub const ALIGN: usize = 16;

const OFF: u8 = 0;
const MEASURE: u8 = 1;
const ARENA: u8 = 2;

thread_local! {
    static MODE: Cell<u8> = const { Cell::new(OFF) };
    /// Arena: [start, end) is the caller's buffer, next the bump pointer.
    static START: Cell<usize> = const { Cell::new(0) };
    static END: Cell<usize> = const { Cell::new(0) };
    static NEXT: Cell<usize> = const { Cell::new(0) };
    /// Measure: bytes the bump pointer would have used.
    static TALLY: Cell<usize> = const { Cell::new(0) };
    /// Arena: a request did not fit and went to the system allocator.
    static SPILLED: Cell<bool> = const { Cell::new(false) };
    /// Calls forwarded to the system allocator (alloc, alloc_zeroed, realloc) on this thread.
    static SYSTEM_CALLS: Cell<usize> = const { Cell::new(0) };
}

fn get<T: Copy>(key: &'static std::thread::LocalKey<Cell<T>>, default: T) -> T {
    // try_with: the thread's storage may already be gone while the thread exits.
    key.try_with(Cell::get).unwrap_or(default)
}

fn set<T: Copy>(key: &'static std::thread::LocalKey<Cell<T>>, v: T) {
    let _ = key.try_with(|c| c.set(v));
}

#[inline]
fn round_up(v: usize, align: usize) -> Option<usize> {
    v.checked_add(align - 1).map(|s| s & !(align - 1))
}

/// Bytes the bump arena uses for `layout`, at most (see the module docs).
fn bump_cost(layout: Layout) -> usize {
    let pad = layout.align().saturating_sub(ALIGN);
    round_up(layout.size(), ALIGN)
        .and_then(|s| s.checked_add(pad))
        .unwrap_or(usize::MAX)
}

/// Calls this thread has forwarded to the system allocator so far.
pub fn system_calls() -> usize {
    get(&SYSTEM_CALLS, 0)
}

fn count_system() {
    set(&SYSTEM_CALLS, get(&SYSTEM_CALLS, 0).wrapping_add(1));
}

fn in_arena(ptr: *mut u8) -> bool {
    let p = ptr as usize;
    get(&MODE, OFF) == ARENA && p >= get(&START, 0) && p < get(&END, 0)
}

/// Whether a request of the active arena has spilled to the system allocator so far.
pub fn spilled() -> bool {
    get(&SPILLED, false)
}

/// Runs `f` with allocations tallied (and forwarded to the system allocator); returns the
/// result and the bytes a bump arena would need for them.
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let mode = get(&MODE, OFF);
    let tally = get(&TALLY, 0);
    set(&MODE, MEASURE);
    set(&TALLY, 0);
    let r = f();
    let used = get(&TALLY, 0);
    set(&MODE, mode);
    set(&TALLY, tally);
    (r, used)
}

/// Runs `f` with every allocation of this thread served from `[start, start + len)`
/// (`start` must be [`ALIGN`]-aligned). Returns the result and whether any request spilled to
/// the system allocator. `f` must drop, before returning, everything it allocated that does
/// not live in the buffer for good: after `f` the buffer's range is forgotten.
pub fn within<R>(start: usize, len: usize, f: impl FnOnce() -> R) -> (R, bool) {
    let saved = (
        get(&MODE, OFF),
        get(&START, 0),
        get(&END, 0),
        get(&NEXT, 0),
        get(&SPILLED, false),
    );
    set(&MODE, ARENA);
    set(&START, start);
    set(&END, start.saturating_add(len));
    set(&NEXT, start);
    set(&SPILLED, false);
    let r = f();
    let spilled = get(&SPILLED, false);
    set(&MODE, saved.0);
    set(&START, saved.1);
    set(&END, saved.2);
    set(&NEXT, saved.3);
    set(&SPILLED, saved.4);
    (r, spilled)
}

/// Bump allocation from the active arena; null if it does not fit.
fn bump(layout: Layout) -> *mut u8 {
    let align = layout.align().max(ALIGN);
    let next = get(&NEXT, 0);
    let end = get(&END, 0);
    let Some(at) = round_up(next, align) else {
        return core::ptr::null_mut();
    };
    let Some(stop) = at
        .checked_add(layout.size())
        .and_then(|s| round_up(s, ALIGN))
    else {
        return core::ptr::null_mut();
    };
    if stop > end {
        return core::ptr::null_mut();
    }
    set(&NEXT, stop);
    at as *mut u8
}

/// The allocator (installed with `#[global_allocator]` in the crate root).
pub struct Allocator;

impl Allocator {
    unsafe fn system_alloc(&self, layout: Layout, zeroed: bool) -> *mut u8 {
        count_system();
        // SAFETY: forwarded unchanged from the caller's GlobalAlloc contract.
        unsafe {
            if zeroed {
                System.alloc_zeroed(layout)
            } else {
                System.alloc(layout)
            }
        }
    }
}

// SAFETY: arena blocks are disjoint, aligned as requested and never handed out twice (bump
// only); everything else is the system allocator's, and `dealloc`/`realloc` route each
// pointer back to whoever made it (arena range check first).
unsafe impl GlobalAlloc for Allocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        match get(&MODE, OFF) {
            ARENA => {
                let p = bump(layout);
                if !p.is_null() {
                    return p;
                }
                set(&SPILLED, true);
            }
            MEASURE => set(&TALLY, get(&TALLY, 0).saturating_add(bump_cost(layout))),
            _ => {}
        }
        unsafe { self.system_alloc(layout, false) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        match get(&MODE, OFF) {
            ARENA => {
                let p = bump(layout);
                if !p.is_null() {
                    // SAFETY: p is a fresh block of layout.size() bytes in the caller's buffer.
                    unsafe { core::ptr::write_bytes(p, 0, layout.size()) };
                    return p;
                }
                set(&SPILLED, true);
            }
            MEASURE => set(&TALLY, get(&TALLY, 0).saturating_add(bump_cost(layout))),
            _ => {}
        }
        unsafe { self.system_alloc(layout, true) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if in_arena(ptr) {
            return; // The caller releases the whole buffer.
        }
        // SAFETY: not an arena block, so the system allocator made it with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let mode = get(&MODE, OFF);
        if mode == ARENA {
            // New block (arena, or a spill), copy, old block freed (a no-op in the arena).
            // SAFETY: the caller guarantees new_size with layout.align() is a valid layout.
            let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
            let new = unsafe { self.alloc(new_layout) };
            if !new.is_null() {
                // SAFETY: both blocks hold at least min(old, new) bytes and do not overlap.
                unsafe {
                    core::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                    self.dealloc(ptr, layout);
                }
            }
            return new;
        }
        if mode == MEASURE {
            // A bump arena would make a new block of the new size.
            if let Ok(new_layout) = Layout::from_size_align(new_size, layout.align()) {
                set(&TALLY, get(&TALLY, 0).saturating_add(bump_cost(new_layout)));
            }
        }
        count_system();
        // SAFETY: a system block (arena blocks exist only while the mode is ARENA).
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
