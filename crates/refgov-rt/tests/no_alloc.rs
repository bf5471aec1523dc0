//! `Loop::run` does not allocate: a counting global allocator around the hot loop.
mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::*;
use refgov_rt::{Loop, LoopConfig, SimParams, SimStage};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_loop_does_not_allocate() {
    for realtime in [false, true] {
        let n = if realtime { 50 } else { 5000 };
        let mut w = vec![0.0; n];
        w[0] = 100.0;
        let cfg = LoopConfig {
            realtime,
            spin_ns: 10_000,
            aw_gain: Some(vec![1e-6, 0.0]),
            u_sat: Some(6.0),
            ..LoopConfig::default()
        };
        let mut lp = Loop::new(cfg, &pid(), Some(governor(Some(80))), w, vec![0.0; n]).unwrap();
        let mut p = SimParams::ideal(M, TS);
        p.resolution = 1e-9;
        p.noise = 1e-9;
        p.coulomb = 0.05;
        p.flex_hz = 300.0;
        let mut stage = SimStage::new(p).unwrap();
        let before = ALLOCS.load(Ordering::SeqCst);
        let c = lp.run(&mut stage);
        let after = ALLOCS.load(Ordering::SeqCst);
        assert_eq!(
            after - before,
            0,
            "realtime {realtime}: {} allocations",
            after - before
        );
        assert_eq!(c.cycles + c.misses, n);
        // The counter works: summary() allocates.
        let _ = lp.summary();
        assert!(ALLOCS.load(Ordering::SeqCst) > after);
    }
}
