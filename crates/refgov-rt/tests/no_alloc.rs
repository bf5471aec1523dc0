//! `Loop::run` does not allocate: a counting global allocator around the hot loop.
mod common;

use alloc_count::{allocations, Counting};
use common::*;
use refgov_rt::{Loop, LoopConfig, SimParams, SimStage};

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
        let before = allocations();
        let c = lp.run(&mut stage);
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "realtime {realtime}: {} allocations",
            after - before
        );
        assert_eq!(c.cycles + c.misses, n);
        // The counter works: summary() allocates.
        let _ = lp.summary();
        assert!(allocations() > after);
    }
}
