//! The loop against the simulated stage: exactness, structure, overrun policy.
mod common;

use common::*;
use nalgebra::DVector;
use refgov_core::{simulate, SimOptions, Trace};
use refgov_rt::{Loop, LoopConfig, SimParams, SimStage, Stage};

struct Ideal {
    r: Vec<f64>,
    u: Vec<f64>,
    y: Vec<f64>,
}

fn reference(gov: Option<refgov_core::Governor>, w: &[f64], r_star: &[f64]) -> Ideal {
    let n = w.len();
    let mut g = gov;
    let (mut r, mut alpha, mut r_opt, mut u, mut u_cmd, mut y) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    let (mut status, mut guarantee, mut x) = (vec![0u8; n], vec![0u8; n], vec![0.0; 4 * n]);
    simulate(
        &plant(),
        &pid(),
        w,
        r_star,
        g.as_mut(),
        &SimOptions::default(),
        &DVector::zeros(2),
        &DVector::zeros(2),
        Trace {
            r: &mut r,
            alpha: &mut alpha,
            r_opt: &mut r_opt,
            status: &mut status,
            guarantee: &mut guarantee,
            u: &mut u,
            u_cmd: &mut u_cmd,
            y: &mut y,
            x: &mut x,
        },
    )
    .unwrap();
    Ideal { r, u, y }
}

fn exact_config() -> LoopConfig {
    LoopConfig {
        // Removes the half-sample lag of the position difference: exact for the ideal stage.
        velocity_comp: TS / (2.0 * M),
        ..LoopConfig::default()
    }
}

#[test]
fn ideal_stage_loop_equals_the_sampled_closed_loop() {
    let n = 400;
    let w = vec![0.0; n];
    // A 1 um reference step with the constrained governor: the fallback is active early on.
    let r_star = vec![1e-6; n];
    for kappa in [None, Some(80)] {
        let want = reference(Some(governor(kappa)), &w, &r_star);
        let mut lp = Loop::new(
            exact_config(),
            &pid(),
            Some(governor(kappa)),
            w.clone(),
            r_star.clone(),
        )
        .unwrap();
        let mut stage = SimStage::new(SimParams::ideal(M, TS)).unwrap();
        let c = lp.run(&mut stage);
        assert_eq!((c.cycles, c.misses), (n, 0));
        let log = lp.log();
        let dy = log
            .y
            .iter()
            .zip(&want.y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let dr = log
            .r
            .iter()
            .zip(&want.r)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let du = log
            .u
            .iter()
            .zip(&want.u)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            dy < 1e-12 && dr < 1e-12,
            "kappa {kappa:?}: dy {dy:e} dr {dr:e}"
        );
        assert!(du < 1e-6, "kappa {kappa:?}: du {du:e}");
        assert!(
            want.y.iter().any(|v| v.abs() > 5e-7),
            "the step moved the stage"
        );
    }
}

#[test]
fn plain_difference_lags_and_changes_the_response() {
    let n = 300;
    let mut w = vec![0.0; n];
    w[0] = 100.0;
    let r_star = vec![0.0; n];
    let want = reference(None, &w, &r_star);
    // Without a governor the PID sees only y: plain difference or not, identical.
    let mut lp = Loop::new(
        LoopConfig::default(),
        &pid(),
        None,
        w.clone(),
        r_star.clone(),
    )
    .unwrap();
    let mut stage = SimStage::new(SimParams::ideal(M, TS)).unwrap();
    lp.run(&mut stage);
    let dy = lp
        .log()
        .y
        .iter()
        .zip(&want.y)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dy < 1e-12, "dy {dy:e}");
    // The estimate lags the true velocity by half a sample of acceleration.
    let log = lp.log();
    let k = 50;
    let accel = log.u[k - 1] / M;
    let lag = log.vel_true[k] - log.v_est[k];
    assert!((lag - accel * TS / 2.0).abs() < 1e-12, "lag {lag:e}");
}

#[test]
fn quantized_noisy_stage_still_regulates() {
    let n = 3000;
    let mut w = vec![0.0; n];
    w[0] = 100.0;
    let mut p = SimParams::ideal(M, TS);
    p.resolution = 1e-9;
    p.noise = 1e-9;
    p.viscous = 5.0;
    p.coulomb = 0.05;
    p.ripple = 0.01;
    p.cogging = 0.1;
    p.flex_hz = 300.0;
    p.flex_gain = 0.05;
    let mut lp = Loop::new(
        LoopConfig::default(),
        &pid(),
        Some(governor(Some(80))),
        w,
        vec![0.0; n],
    )
    .unwrap();
    let mut stage = SimStage::new(p).unwrap();
    lp.run(&mut stage);
    let log = lp.log();
    // Counts: every measurement is a whole number of nanometres.
    assert!(log
        .y
        .iter()
        .all(|y| ((y / 1e-9) - (y / 1e-9).round()).abs() < 1e-6));
    let tail = log.y[n - 200..].iter().map(|y| y.abs()).fold(0.0, f64::max);
    assert!(tail < 1e-7, "tail {tail:e}");
    assert!(log.u.iter().all(|u| u.is_finite()));
}

/// Wraps a stage and stalls one read (an overrun), counting every elapsed period.
struct Stalling {
    inner: SimStage,
    stall_at: usize,
    stall_ns: u64,
    reads: usize,
    elapsed: usize,
    stalled_period: Option<usize>,
}

impl Stage for Stalling {
    fn read_position(&mut self) -> f64 {
        if self.reads == self.stall_at {
            self.stalled_period = Some(self.elapsed);
            std::thread::sleep(std::time::Duration::from_nanos(self.stall_ns));
        }
        self.reads += 1;
        self.inner.read_position()
    }
    fn write_force(&mut self, force: f64) {
        self.inner.write_force(force)
    }
    fn elapse(&mut self) {
        self.elapsed += 1;
        self.inner.elapse()
    }
    fn truth(&self) -> Option<(f64, f64)> {
        self.inner.truth()
    }
}

#[test]
fn overrun_skips_periods_and_counts_them() {
    let n = 60;
    let cfg = LoopConfig {
        realtime: true,
        ..LoopConfig::default()
    };
    let mut lp = Loop::new(cfg, &pid(), None, vec![0.0; n], vec![0.0; n]).unwrap();
    let mut stage = Stalling {
        inner: SimStage::new(SimParams::ideal(M, TS)).unwrap(),
        // Early, so that the stall happens even when a loaded machine makes the loop miss many
        // periods (a late stall at read 20 was never reached in a 60-period run at load 13).
        stall_at: 3,
        stall_ns: 2_500_000,
        reads: 0,
        elapsed: 0,
        stalled_period: None,
    };
    let c = lp.run(&mut stage);
    let log = lp.log();
    // A 2.5 ms stall in a 1 ms period loses at least the two periods it covers.
    assert!(c.misses >= 2, "{c:?}");
    assert!(c.overruns >= 1, "{c:?}");
    assert_eq!(c.cycles + c.misses, n);
    assert_eq!(log.executed.iter().filter(|&&e| e == 0).count(), c.misses);
    // The periods covered by the stall are skipped (other misses may come from a loaded machine).
    let k = stage.stalled_period.unwrap();
    assert_eq!(log.executed[k], 1);
    assert_eq!(log.executed[k + 1], 0);
    assert_eq!(log.executed[k + 2], 0);
    assert!(log.y[k + 1].is_nan() && log.latency_ns[k + 1] == -1);
    // Physical time passed for every period, skipped or not.
    assert_eq!(stage.elapsed, n);
    assert_eq!(stage.reads, c.cycles);
}

#[test]
fn short_realtime_run_has_the_expected_structure() {
    let n = 200;
    let cfg = LoopConfig {
        realtime: true,
        spin_ns: 20_000,
        ..LoopConfig::default()
    };
    let lp = Loop::new(
        cfg,
        &pid(),
        Some(governor(Some(80))),
        vec![0.0; n],
        vec![0.0; n],
    )
    .unwrap();
    let stage = SimStage::new(SimParams::ideal(M, TS)).unwrap();
    let (lp, _stage, rep) = refgov_rt::run_on_thread(lp, stage, Default::default()).unwrap();
    let s = lp.summary();
    assert_eq!(s.counters.periods, n);
    assert_eq!(s.counters.cycles + s.counters.misses, n);
    assert_eq!(s.wake_latency_ns.count, s.counters.cycles);
    // With a spin the wake-up is never before the deadline.
    assert!(s.wake_latency_ns.min >= 0.0);
    assert!(s.compute_ns.min > 0.0);
    assert!(s.wake_latency_ns.median <= s.wake_latency_ns.p99);
    assert!(s.wake_latency_ns.p99 <= s.wake_latency_ns.p999);
    assert_eq!(rep.fifo, refgov_rt::Grant::NotRequested);
    assert_ne!(rep.timer_slack, refgov_rt::Grant::NotRequested);
}

#[test]
fn bad_configuration_is_refused_with_a_name() {
    let bad = |cfg: LoopConfig, w: usize, r: usize| {
        Loop::new(cfg, &pid(), None, vec![0.0; w], vec![0.0; r])
            .err()
            .unwrap()
    };
    assert!(bad(LoopConfig::default(), 3, 4).starts_with("r_star"));
    let cfg = LoopConfig {
        spin_ns: 2_000_000,
        ..LoopConfig::default()
    };
    assert!(bad(cfg, 3, 3).starts_with("spin"));
    let cfg = LoopConfig {
        est_map: Some(vec![1.0, 0.0, 0.0]),
        ..LoopConfig::default()
    };
    assert!(bad(cfg, 3, 3).starts_with("est_map"));
    let gov = governor(None);
    let cfg = LoopConfig {
        est_map: Some(vec![1.0, 0.0]),
        ..LoopConfig::default()
    };
    let e = Loop::new(cfg, &pid(), Some(gov), vec![0.0; 3], vec![0.0; 3])
        .err()
        .unwrap();
    assert!(e.starts_with("governor"));
}

/// Records every force written and stalls the first read (so the impulse cycle overruns).
struct Recording {
    inner: SimStage,
    forces: Vec<f64>,
    stalled: bool,
}

impl Stage for Recording {
    fn read_position(&mut self) -> f64 {
        if !self.stalled {
            self.stalled = true;
            std::thread::sleep(std::time::Duration::from_micros(2500));
        }
        self.inner.read_position()
    }
    fn write_force(&mut self, force: f64) {
        self.forces.push(force);
        self.inner.write_force(force)
    }
    fn elapse(&mut self) {
        self.inner.elapse()
    }
}

#[test]
fn a_skipped_period_holds_the_control_output_not_the_disturbance() {
    let n = 10;
    // A disturbance in every period: an executed cycle writes u + 100 N, a skipped period
    // re-writes the held u alone.
    let w = vec![100.0; n];
    let cfg = LoopConfig {
        realtime: true,
        ..LoopConfig::default()
    };
    let mut lp = Loop::new(cfg, &pid(), None, w, vec![0.0; n]).unwrap();
    let mut stage = Recording {
        inner: SimStage::new(SimParams::ideal(M, TS)).unwrap(),
        forces: Vec::new(),
        stalled: false,
    };
    let c = lp.run(&mut stage);
    assert!(c.misses >= 2, "{c:?}");
    let log = lp.log();
    assert_eq!(stage.forces.len(), n, "one write per period");
    let mut held = 0.0;
    for p in 0..n {
        if log.executed[p] == 1 {
            assert_eq!(stage.forces[p], log.u[p] + 100.0, "period {p}");
            held = log.u[p];
        } else {
            assert_eq!(stage.forces[p], held, "period {p}");
            assert_eq!(log.u[p], held);
        }
    }
}
