//! The standalone runner's library side: the controller taken back out of a bundle's closed
//! loop, both governor kinds in the loop, the report's keys, and refused bundles.
mod common;

use common::*;
use refgov_core::bundle::{self, CommandDesign, Precision, ScalarDesign};
use refgov_core::command::CommandOptions;
use refgov_core::Options;
use refgov_rt::runner::{self, Options as RunOptions};

fn row_major(m: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    (0..m.nrows() * m.ncols())
        .map(|k| m[(k / m.ncols(), k % m.ncols())])
        .collect()
}

/// The paper's Proposed 2 (kappa 80) as a bundle.
pub fn scalar_bundle() -> Vec<u8> {
    let (a, b, c, _, _) = closed_loop();
    let (h, g, m) = rows(80, 6.0);
    let opts = Options {
        current_rows: 2,
        ..Options::default()
    };
    let d = ScalarDesign {
        a: &row_major(&a),
        b: b.as_slice(),
        c: &c.iter().copied().collect::<Vec<_>>(),
        h: &row_major(&h),
        g: g.as_slice(),
        m: m.as_slice(),
        options: &opts,
        u_lim: 6.0,
        ts: TS,
        provenance: &[("source", "refgov-rt tests")],
    };
    bundle::write_scalar(&d, Precision::F64).unwrap()
}

/// The command governor of `common::command_parts` on the paper's closed loop, as a bundle.
pub fn command_bundle() -> Vec<u8> {
    let (a, b, c, _, _) = closed_loop();
    let parts = command_parts();
    let d = CommandDesign {
        data: parts.as_data(),
        options: CommandOptions {
            max_iter: 10,
            ..Default::default()
        },
        a: &row_major(&a),
        b: b.as_slice(),
        c: &c.iter().copied().collect::<Vec<_>>(),
        ts: TS,
        provenance: &[],
    };
    bundle::write_command(&d, Precision::F64).unwrap()
}

fn simulated(seconds: f64) -> RunOptions {
    RunOptions {
        seconds,
        realtime: false,
        fifo: None,
        mlock: false,
        cpu: None,
        dma_latency_us: None,
        ..RunOptions::default()
    }
}

#[test]
fn the_controller_comes_back_out_of_both_kinds_of_bundle() {
    let want = pid();
    for bytes in [scalar_bundle(), command_bundle()] {
        let d = runner::load_design(&bytes).unwrap();
        let rel = |x: f64, y: f64| (x - y).abs() <= 1e-12 * y.abs().max(1e-300);
        assert!(rel(d.controller.d, want.d));
        for (x, y) in d.controller.a.iter().zip(want.a.iter()) {
            assert!(rel(*x, *y) || (x - y).abs() < 1e-300, "{x} vs {y}");
        }
        for (x, y) in d.controller.b.iter().zip(want.b.iter()) {
            assert!(rel(*x, *y));
        }
        for (x, y) in d.controller.c.iter().zip(want.c.iter()) {
            assert!(rel(*x, *y));
        }
        assert!((d.model_mass / M - 1.0).abs() < 1e-12, "{}", d.model_mass);
        assert_eq!(d.u_lim, 6.0);
        assert_eq!(d.ts, TS);
    }
}

#[test]
fn both_governors_run_the_loop_and_keep_the_limit() {
    for (bytes, kind) in [(scalar_bundle(), "scalar"), (command_bundle(), "command")] {
        let d = runner::load_design(&bytes).unwrap();
        assert_eq!(d.kind, kind);
        let out = runner::run(&simulated(2.0), &d, "test.bundle").unwrap();
        let r = &out.report;
        let c = &r["control"];
        assert_eq!(c["samples_above_limit"], 0, "{kind}: {c}");
        assert!(c["max_abs_u"].as_f64().unwrap() <= 6.0 * (1.0 + 1e-9));
        assert_eq!(c["impulses"], 2);
        if kind == "scalar" {
            // The 100 N impulses were regulated away (the command governor here has
            // pseudo-random plan matrices: only its clamp is meaningful).
            assert_eq!(c["settled_impulses"], 2, "{kind}: {c}");
        }
        assert_eq!(r["cycles"], 2000);
        assert_eq!(r["design"]["kind"], kind);
        assert_eq!(r["design"]["id"].as_str().unwrap().len(), 32);
    }
}

#[test]
fn the_report_has_the_keys_of_refgov_rt() {
    let d = runner::load_design(&scalar_bundle()).unwrap();
    let out = runner::run(&simulated(0.1), &d, "x").unwrap();
    let keys: Vec<&str> = out
        .report
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    // refgov rt's keys, in its order, then the runner's additions.
    let want = [
        "method",
        "stage",
        "seconds",
        "period_s",
        "spin_us",
        "wake_latency_ns",
        "compute_ns",
        "cycles",
        "periods",
        "misses",
        "overruns",
        "late_wakeups",
        "mean_period_ns",
        "wall_s",
        "rt_settings",
        "steal_ms",
        "control",
        "load_average",
        "design",
        "floor",
        "floor_ratio",
        "faults",
    ];
    assert_eq!(keys, want);
    let floor = out.report["floor"].as_object().unwrap();
    for k in [
        "wake_latency_ns",
        "misses",
        "late_wakeups",
        "samples",
        "skipped",
    ] {
        assert!(floor.contains_key(k), "{k}");
    }
    // Same shapes as the loop's own figures.
    let shape = |v: &serde_json::Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(
        shape(&out.report["floor"]["wake_latency_ns"]),
        shape(&out.report["wake_latency_ns"])
    );
    assert!(out.report["floor"]["misses"].is_u64());
}

#[test]
fn the_floor_is_measured_in_real_time() {
    let d = runner::load_design(&scalar_bundle()).unwrap();
    let opts = RunOptions {
        realtime: true,
        spin_us: 50.0,
        ..simulated(0.2)
    };
    let out = runner::run(&opts, &d, "x").unwrap();
    let f = &out.report["floor"];
    let samples = f["samples"].as_u64().unwrap();
    let cycles = out.report["cycles"].as_u64().unwrap();
    // One floor instant per executed cycle: sampled, or skipped when the cycle's own
    // computation was still running at it.
    let skipped = f["skipped"].as_u64().unwrap();
    assert_eq!(samples + skipped, cycles);
    assert!(samples > 0, "{f}");
    assert_eq!(f["wake_latency_ns"]["count"].as_u64().unwrap(), samples);
    assert!(f["wake_latency_ns"]["min"].as_f64().unwrap() >= 0.0);
    // loop / floor, null only where the floor's figure is 0.
    let ratio = &out.report["floor_ratio"]["wake_latency_ns"]["median"];
    let floor_median = f["wake_latency_ns"]["median"].as_f64().unwrap();
    assert!(
        ratio.is_number() || (ratio.is_null() && floor_median == 0.0),
        "{ratio}"
    );
}

#[test]
fn bad_bundles_and_options_are_refused_with_a_reason() {
    let mut b = scalar_bundle();
    let k = b.len() / 2;
    b[k] ^= 1;
    let e = runner::load_design(&b).err().unwrap();
    assert!(e.starts_with("design: "), "{e}");
    assert!(runner::load_design(b"not a bundle").is_err());
    let d = runner::load_design(&scalar_bundle()).unwrap();
    let bad = |o: RunOptions| runner::run(&o, &d, "x").err().unwrap();
    assert!(bad(RunOptions {
        period: Some(2e-3),
        ..simulated(0.1)
    })
    .starts_with("--period"));
    assert!(bad(RunOptions {
        stage: "moon".into(),
        ..simulated(0.1)
    })
    .starts_with("--stage"));
    assert!(bad(RunOptions {
        stage_set: vec![("warp".into(), 1.0)],
        ..simulated(0.1)
    })
    .starts_with("--stage-set"));
    assert!(bad(simulated(0.0)).starts_with("--seconds"));
}
