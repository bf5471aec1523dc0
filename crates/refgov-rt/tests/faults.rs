//! The faults the loop survives (docs/realtime.md): a lost sensor frame, an encoder glitch, a
//! non-finite measurement and a cycle whose computation overruns the period. In each case the
//! period grid is kept, every period is logged, the governor's decisions stay finite and
//! |u| <= u_lim holds (the state the governor is given is always finite), and each fault is
//! counted.
mod common;

use common::*;
use refgov_rt::control::fault;
use refgov_rt::{Counters, Log, Loop, LoopConfig, Shaper, SimParams, SimStage};

const U_LIM: f64 = 6.0;

fn run(cfg: LoopConfig, stage: SimParams, gov: Shaper, n: usize) -> (Log, Counters) {
    let mut w = vec![0.0; n];
    for v in w.iter_mut().step_by(400) {
        *v = 100.0;
    }
    let mut lp = Loop::with_shaper(cfg, &pid(), Some(gov), w, vec![0.0; n]).unwrap();
    let mut st = SimStage::new(stage).unwrap();
    let c = lp.run(&mut st);
    (lp.take_log(), c)
}

fn experiment() -> SimParams {
    SimParams::experiment(M, TS)
}

/// The promises of every run with faults (scalar governor).
fn check_survived(log: &Log, c: &Counters, n: usize) {
    // Nothing is lost from the log: every period ran or was logged as skipped.
    assert_eq!(c.cycles + c.misses, n);
    assert_eq!(log.executed.len(), n);
    for k in 0..n {
        assert!(log.u[k].is_finite(), "u[{k}] not finite");
        assert!(log.pos_true[k].is_finite(), "pos_true[{k}]");
        if log.executed[k] == 1 {
            for (name, v) in [
                ("r", log.r[k]),
                ("alpha", log.alpha[k]),
                ("r_opt", log.r_opt[k]),
                ("v_est", log.v_est[k]),
                ("u_cmd", log.u_cmd[k]),
            ] {
                assert!(v.is_finite(), "{name}[{k}] = {v}");
            }
            assert!(
                log.u[k].abs() <= U_LIM * (1.0 + 1e-9),
                "|u[{k}]| = {} (status {}, fault {})",
                log.u[k],
                log.status[k],
                log.fault[k]
            );
            // The scalar governor never reports invalid input (2): the loop hands it a
            // finite state whatever the sensor did.
            assert_ne!(log.status[k], 2, "period {k}");
        }
    }
    // The stage came back to rest after the last impulse (within 1 um at the end).
    assert!(log.pos_true[n - 1].abs() < 1e-6, "{}", log.pos_true[n - 1]);
}

fn both() -> [(Shaper, &'static str); 2] {
    [
        (Shaper::from(governor(Some(80))), "scalar"),
        (Shaper::from(command_governor(10)), "command"),
    ]
}

#[test]
fn a_lost_frame_repeats_the_last_position() {
    let n = 1200;
    for (gov, kind) in both() {
        let mut p = experiment();
        p.lost_frame_every = 7;
        let (log, c) = run(LoopConfig::default(), p, gov, n);
        let lost = log.fault.iter().filter(|&&f| f & fault::LOST_FRAME != 0);
        assert_eq!(lost.count(), n / 7, "{kind}");
        // The frame repeats what the previous read returned.
        for k in 1..n {
            if log.fault[k] & fault::LOST_FRAME != 0 && log.fault[k - 1] == 0 {
                assert_eq!(log.y[k], log.y[k - 1]);
            }
        }
        if kind == "scalar" {
            check_survived(&log, &c, n);
        } else {
            assert!(log.u.iter().all(|u| u.abs() <= U_LIM * (1.0 + 1e-9)));
        }
    }
}

#[test]
fn a_non_finite_measurement_is_rejected_and_predicted() {
    let n = 1200;
    for (gov, kind) in both() {
        let mut p = experiment();
        p.nonfinite_every = 11;
        let (log, c) = run(LoopConfig::default(), p, gov, n);
        assert_eq!(c.rejected_nonfinite, n / 11, "{kind}");
        for k in 0..n {
            if log.y[k].is_nan() {
                assert_ne!(log.fault[k] & fault::NONFINITE, 0);
                assert_ne!(log.fault[k] & fault::STAGE_NONFINITE, 0);
            }
        }
        if kind == "scalar" {
            check_survived(&log, &c, n);
        } else {
            assert!(log
                .u
                .iter()
                .all(|u| u.is_finite() && u.abs() <= U_LIM * (1.0 + 1e-9)));
            assert!(log.r.iter().all(|r| r.is_finite()));
        }
    }
}

#[test]
fn an_encoder_glitch_is_rejected_by_the_gate() {
    let n = 1200;
    for gate in [None, Some(20e-6)] {
        let mut p = experiment();
        p.glitch_every = 13;
        p.glitch_counts = 65536.0; // a flipped counter bit: 65.5 um for one sample
        let cfg = LoopConfig {
            max_jump: gate,
            ..LoopConfig::default()
        };
        let (log, c) = run(cfg, p, Shaper::from(governor(Some(80))), n);
        let glitches = log
            .fault
            .iter()
            .filter(|&&f| f & fault::GLITCH != 0)
            .count();
        assert_eq!(glitches, n / 13);
        match gate {
            // Without the gate the glitch goes through: the governor still keeps |u|.
            None => assert_eq!(c.rejected_jumps, 0),
            Some(_) => {
                // Every glitch rejected, nothing else: the gate (20 um) is above the largest
                // prediction error the motion makes (a 100 N, 1 ms impulse on 14 kg: 7.1 um
                // in the sample after it) and below the glitch.
                assert_eq!(c.rejected_jumps, glitches, "{c:?}");
                for k in 0..n {
                    assert_eq!(
                        log.fault[k] & fault::GLITCH != 0,
                        log.fault[k] & fault::JUMP != 0,
                        "period {k}"
                    );
                }
            }
        }
        check_survived(&log, &c, n);
    }
}

#[test]
fn a_stage_that_really_moves_is_followed_after_max_rejected() {
    // A gate far too tight (0.1 nm): real motion is rejected MAX_REJECTED times, then the loop
    // resynchronizes rather than dead-reckoning forever.
    let n = 1000;
    let cfg = LoopConfig {
        max_jump: Some(1e-10),
        ..LoopConfig::default()
    };
    let (log, c) = run(cfg, experiment(), Shaper::from(governor(Some(80))), n);
    assert!(c.resyncs > 0, "{c:?}");
    assert!(log.r.iter().all(|v| v.is_finite()));
    assert!(log.u.iter().all(|u| u.abs() <= U_LIM * (1.0 + 1e-9)));
}

#[test]
fn an_overrun_in_simulated_time_skips_the_periods_it_covers() {
    let n = 1200;
    for (gov, kind) in both() {
        let cfg = LoopConfig {
            overrun_every: 50,
            overrun_ns: 2_500_000,
            ..LoopConfig::default()
        };
        let (log, c) = run(cfg, experiment(), gov, n);
        // 2.5 ms from the start of a 1 ms period covers the next two periods.
        assert_eq!(c.injected_overruns, c.overruns, "{kind}");
        assert_eq!(c.misses, 2 * c.overruns);
        let expected = n / 52; // every 50 cycles, each followed by 2 skipped periods
        assert!(c.injected_overruns >= expected - 1, "{c:?}");
        for k in 0..n {
            if log.fault[k] & fault::OVERRUN != 0 && k + 2 < n {
                assert_eq!(&log.executed[k..k + 4], &[1, 0, 0, 1]);
                // The actuator held the last output during the skipped periods.
                assert_eq!(log.u[k + 1], log.u[k]);
            }
        }
        if kind == "scalar" {
            check_survived(&log, &c, n);
        }
    }
}

#[test]
fn an_overrun_in_real_time_keeps_the_period_grid() {
    let n = 300;
    let cfg = LoopConfig {
        realtime: true,
        overrun_every: 40,
        overrun_ns: 2_500_000,
        floor: true,
        ..LoopConfig::default()
    };
    let (log, c) = run(cfg, experiment(), Shaper::from(governor(Some(80))), n);
    assert!(c.injected_overruns >= 1, "{c:?}");
    assert!(c.overruns >= c.injected_overruns);
    assert!(c.floor_skipped >= c.injected_overruns);
    assert_eq!(c.cycles + c.misses, n);
    // The cycle after an overrun starts on the grid t0 + k T (latency below a period), so the
    // deadlines did not move.
    for k in 0..n {
        if log.fault[k] & fault::OVERRUN != 0 {
            let next = (k + 1..n).find(|&j| log.executed[j] == 1);
            if let Some(j) = next {
                assert!(
                    j >= k + 3,
                    "2.5 ms must cover 2 periods, next cycle {j} after {k}"
                );
                assert!((0..1_000_000).contains(&log.latency_ns[j]));
            }
        }
    }
    assert!(log
        .u
        .iter()
        .all(|u| u.is_finite() && u.abs() <= U_LIM * (1.0 + 1e-9)));
    assert!(log
        .r
        .iter()
        .zip(&log.executed)
        .all(|(r, &e)| e == 0 || r.is_finite()));
}
