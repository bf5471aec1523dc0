//! Quick timing check without Python: `cargo run --release -p refgov-rt --example latency --
//! SECONDS [SPIN_US] [FIFO_PRIO] [CPU]`. Runs the paper's loop against the ideal stage.
use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_core::{Controller, Governor, Options};
use refgov_rt::{run_on_thread, Loop, LoopConfig, RtRequest, SimParams, SimStage};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let secs: f64 = args.get(1).map_or(5.0, |s| s.parse().unwrap());
    let spin_us: i64 = args.get(2).map_or(0, |s| s.parse().unwrap());
    let prio: Option<i32> = args.get(3).and_then(|s| s.parse().ok()).filter(|&p| p > 0);
    let cpu: Option<usize> = args.get(4).and_then(|s| s.parse().ok());
    let ctrl = Controller {
        a: DMatrix::from_row_slice(
            2,
            2,
            &[7.767295765906806e-01, 0.0, 8.883647882953403e-04, 1.0],
        ),
        b: DVector::from_row_slice(&[8.883647882953403e-04, 4.441823941476702e-07]),
        c: RowDVector::from_row_slice(&[-6.1603622115065105e+07, 2.1819636391616544e+08]),
        d: 300816.89681906987,
    };
    // Proposed 1 (no rows) is enough for a timing check; the row scan costs well under 1 us.
    let (a, b) = (
        DMatrix::<f64>::identity(4, 4) * 0.5,
        DVector::from_element(4, 0.1),
    );
    let c = RowDVector::from_row_slice(&[1.0, 0.0, 0.0, 0.0]);
    let gov = Governor::new(
        &a,
        &b,
        &c,
        &DMatrix::zeros(0, 4),
        &DVector::zeros(0),
        &DVector::zeros(0),
        Options {
            current_rows: 0,
            ..Options::default()
        },
    )
    .unwrap();
    let n = (secs * 1000.0) as usize;
    let cfg = LoopConfig {
        realtime: true,
        spin_ns: spin_us * 1000,
        ..LoopConfig::default()
    };
    let lp = Loop::new(cfg, &ctrl, Some(gov), vec![0.0; n], vec![0.0; n]).unwrap();
    let stage = SimStage::new(SimParams::ideal(14.0, 1e-3)).unwrap();
    let req = RtRequest {
        fifo_priority: prio,
        lock_memory: prio.is_some(),
        cpu,
        cpu_dma_latency_us: std::env::var("QOS").ok().and_then(|v| v.parse().ok()),
    };
    let (lp, _, rep) = run_on_thread(lp, stage, req).unwrap();
    let s = lp.summary();
    println!("{rep:?}");
    println!("{:?}", s.counters);
    println!("wake  {:?}", s.wake_latency_ns);
    println!("comp  {:?}", s.compute_ns);
    println!("mean period {} ns", s.mean_period_ns);
}
