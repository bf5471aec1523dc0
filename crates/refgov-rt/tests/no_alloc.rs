//! `Loop::run` does not allocate: a counting global allocator around the hot loop, with the
//! scalar governor and with the command governor.
mod common;

use alloc_count::{allocations, Counting};
use common::*;
use refgov_core::command::{CommandData, CommandGovernor, CommandOptions};
use refgov_rt::{Loop, LoopConfig, Shaper, SimParams, SimStage};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A command governor of the default design's size (20 variables, 232 rows) with
/// pseudo-random matrices and the loop's real `u = L x + D r`, so its clamp keeps the stage
/// input within 6 N whatever the plan.
fn command_governor(max_iter: u32) -> CommandGovernor {
    let (n, nz, rows) = (4, 20, 232);
    let mut seed = 7u64;
    let mut sym = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let g: Vec<f64> = (0..nz * nz).map(|_| sym()).collect();
    let mut h = vec![0.0; nz * nz];
    for i in 0..nz {
        for j in 0..nz {
            h[i * nz + j] = (0..nz).map(|k| g[k * nz + i] * g[k * nz + j]).sum::<f64>()
                + if i == j { 1.0 } else { 0.0 };
        }
    }
    let fx: Vec<f64> = (0..nz * n).map(|_| 1e6 * sym()).collect();
    let fr: Vec<f64> = (0..nz).map(|_| sym()).collect();
    let a: Vec<f64> = (0..rows * nz).map(|_| sym()).collect();
    let b0: Vec<f64> = (0..rows).map(|_| 1.0 + sym().abs()).collect();
    let bx: Vec<f64> = (0..rows * n).map(|_| 1e6 * sym()).collect();
    let step_of: Vec<i64> = (0..rows)
        .map(|i| if i % 2 == 0 { (i / 2) as i64 } else { -1 })
        .collect();
    let c = pid();
    let l = [-c.d, 0.0, c.c[0], c.c[1]];
    let data = CommandData {
        h: &h,
        fx: &fx,
        fr: &fr,
        a: &a,
        b0: &b0,
        bx: &bx,
        br: &vec![0.0; rows],
        mu: &vec![1e3; rows],
        step_of: &step_of,
        mu_late: &vec![1e6; rows],
        l: &l,
        d: c.d,
        u_lim: 6.0,
    };
    let opts = CommandOptions {
        max_iter,
        ..Default::default()
    };
    CommandGovernor::new(data, opts).unwrap()
}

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
