//! `Loop::run` does not allocate: a counting global allocator around the hot loop, with the
//! scalar governor and with the command governor.
mod common;

use alloc_count::{allocations, Counting};
use common::*;
use refgov_rt::{Loop, LoopConfig, Shaper, SimParams, SimStage};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_loop_does_not_allocate_with_the_command_governor() {
    for (realtime, max_iter) in [(false, 10), (false, 60), (true, 10)] {
        let n = if realtime { 50 } else { 2000 };
        let mut w = vec![0.0; n];
        w[0] = 100.0;
        let cfg = LoopConfig {
            realtime,
            spin_ns: 10_000,
            ..LoopConfig::default()
        };
        let gov = Shaper::from(command_governor(max_iter));
        let mut lp = Loop::with_shaper(cfg, &pid(), Some(gov), w, vec![0.0; n]).unwrap();
        let mut p = SimParams::ideal(M, TS);
        p.resolution = 1e-9;
        p.noise = 1e-9;
        let mut stage = SimStage::new(p).unwrap();
        let before = allocations();
        let c = lp.run(&mut stage);
        let after = allocations();
        assert_eq!(after - before, 0, "realtime {realtime}, {max_iter} it.");
        assert_eq!(c.cycles + c.misses, n);
        let log = lp.log();
        // The governor ran (iterations logged) and its clamp held the limit.
        assert!(log.alpha.iter().any(|&a| a >= 1.0));
        assert!(log
            .u
            .iter()
            .filter(|u| u.is_finite())
            .all(|u| u.abs() <= 6.0 * (1.0 + 1e-9)));
    }
}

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

#[test]
fn the_fault_paths_and_the_floor_do_not_allocate() {
    for realtime in [false, true] {
        let n = if realtime { 120 } else { 1500 };
        let mut w = vec![0.0; n];
        w[0] = 100.0;
        let cfg = LoopConfig {
            realtime,
            spin_ns: 10_000,
            max_jump: Some(20e-6),
            overrun_every: 37,
            overrun_ns: 1_500_000,
            floor: true,
            ..LoopConfig::default()
        };
        for (cheap, gov) in [
            (true, Shaper::from(governor(Some(80)))),
            (false, Shaper::from(command_governor(10))),
        ] {
            let mut lp =
                Loop::with_shaper(cfg.clone(), &pid(), Some(gov), w.clone(), vec![0.0; n]).unwrap();
            let mut p = SimParams::experiment(M, TS);
            p.lost_frame_every = 7;
            p.glitch_every = 11;
            p.nonfinite_every = 13;
            let mut stage = SimStage::new(p).unwrap();
            let before = allocations();
            let c = lp.run(&mut stage);
            let after = allocations();
            assert_eq!(after - before, 0, "realtime {realtime}");
            if realtime {
                // How many cycles a loaded machine lets run varies: a debug build of the
                // command governor may cover every floor instant with its own computation
                // (seen at load 10: 6 cycles of 120, every floor instant skipped). The floor
                // path is reached either way; it is measured for the cheap scalar step.
                assert!(c.floor_samples + c.floor_skipped > 0, "{c:?}");
                if cheap {
                    assert!(c.floor_samples > 0, "{c:?}");
                }
            } else {
                // Every fault path ran.
                assert!(c.rejected_nonfinite > 0 && c.rejected_jumps > 0, "{c:?}");
                assert!(c.injected_overruns > 0 && c.misses > 0, "{c:?}");
            }
        }
    }
}
