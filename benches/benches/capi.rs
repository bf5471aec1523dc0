//! Open and step through the C ABI against the Rust step, side by side in one run (issue 9).
//!
//! ```text
//! cargo bench -p refgov-benches --bench capi -- [--steps N] [--opens N]
//!       [--callgrind-one N --case scalar|command --via c|rust]
//! ```
//!
//! Designs: the paper's bundles (`refgov design`, defaults; committed in
//! crates/refgov-capi/tests/data/). States: the closed loop `x+ = A x + B r` of the bundle's
//! own A and B driven from a kick of the first state and governed by the step under test, so
//! the sequence holds admissible and fallback samples; the same sequence for both paths. Each
//! step is timed with `Instant` into a histogram allocated beforehand; medians and worst
//! cases are printed, C ABI beside Rust, interleaved in blocks so that machine noise hits both.
//! `--callgrind-one N` runs N steps of one path inside `callgrind_steps`, for
//! `valgrind --tool=callgrind --toggle-collect='*callgrind_steps*'` (instructions per step =
//! Ir / N).

use std::hint::black_box;
use std::ptr::null_mut;
use std::time::Instant;

use refgov_benches::Histogram;
use refgov_capi::*;
use refgov_core::bundle::{load, parse, tag, AnyGovernor};

static SCALAR: &[u8] = include_bytes!("../../crates/refgov-capi/tests/data/scalar.bundle");
static COMMAND: &[u8] = include_bytes!("../../crates/refgov-capi/tests/data/command.bundle");

/// States of the governed closed loop: A, B from the bundle, r from a Rust governor.
fn states(bundle: &[u8], count: usize) -> Vec<Vec<f64>> {
    let view = parse(bundle).expect("bundle");
    let n = view.n();
    let a: Vec<f64> = view.reals(tag::A).expect("A").iter().collect();
    let b: Vec<f64> = view
        .reals(tag::B)
        .map(|r| r.iter().collect())
        .unwrap_or_else(|| vec![0.0; n]);
    let mut gov = load(bundle).expect("load").governor;
    let mut out = Vec::with_capacity(count);
    let mut x = vec![0.0; n];
    let mut k = 0;
    while out.len() < count {
        if k % 300 == 0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            x[0] = 2e-4 * if (k / 300) % 2 == 0 { 1.0 } else { -1.0 };
            let _ = gov.reset(0.0);
        }
        let d = gov.step(&x, 0.0);
        out.push(x.clone());
        let next: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| a[i * n + j] * x[j]).sum::<f64>() + b[i] * d.r)
            .collect();
        x = next;
        k += 1;
    }
    out
}

fn open_c(bundle: &[u8]) -> *mut refgov_governor {
    let mut g = null_mut();
    let s = unsafe { refgov_open(bundle.as_ptr(), bundle.len(), &mut g) };
    assert_eq!(s, REFGOV_OK);
    g
}

#[inline(never)]
fn callgrind_steps(
    via_c: bool,
    g: *mut refgov_governor,
    gov: &mut AnyGovernor,
    xs: &[Vec<f64>],
) -> f64 {
    let mut sink = 0.0;
    let mut d = refgov_decision {
        r: 0.0,
        alpha: 0.0,
        r_opt: 0.0,
        status: 0,
        guarantee: 0,
    };
    for x in xs {
        if via_c {
            unsafe { refgov_step(g, x.as_ptr(), x.len(), 0.0, &mut d) };
            sink += d.r;
        } else {
            sink += gov.step(x, 0.0).r;
        }
    }
    sink
}

fn ns(h: &Histogram, p: f64) -> f64 {
    h.quantile(p)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let steps: usize = arg("--steps")
        .and_then(|v| v.parse().ok())
        .unwrap_or(200_000);
    let opens: usize = arg("--opens").and_then(|v| v.parse().ok()).unwrap_or(200);
    let cases = [("scalar", SCALAR), ("command", COMMAND)];

    if let Some(n) = arg("--callgrind-one").and_then(|v| v.parse::<usize>().ok()) {
        let case = arg("--case").unwrap_or_else(|| "scalar".into());
        let via_c = arg("--via").as_deref() != Some("rust");
        let bundle = if case == "command" { COMMAND } else { SCALAR };
        let xs = states(bundle, n);
        let g = open_c(bundle);
        let mut gov = load(bundle).unwrap().governor;
        let sink = callgrind_steps(via_c, g, &mut gov, black_box(&xs));
        println!(
            "{case} via {}: {n} steps, sink {sink}",
            if via_c { "C" } else { "Rust" }
        );
        return;
    }

    println!("case     what                       median ns   p99 ns   worst ns");
    for (name, bundle) in cases {
        // Open: refgov_open + refgov_close, refgov_open_in (buffer reused), Rust load.
        let need = unsafe { refgov_workspace_size(bundle.as_ptr(), bundle.len()) };
        let mut buf = vec![0u8; need + 64];
        let off = buf.as_ptr().align_offset(64);
        let mem = unsafe { buf.as_mut_ptr().add(off) };
        let (mut h_open, mut h_in, mut h_load) =
            (Histogram::new(), Histogram::new(), Histogram::new());
        for _ in 0..opens {
            let t = Instant::now();
            let g = open_c(bundle);
            unsafe { refgov_close(g) };
            h_open.record(t.elapsed().as_nanos() as u64);
            let t = Instant::now();
            let mut g = null_mut();
            let s =
                unsafe { refgov_open_in(mem.cast(), need, bundle.as_ptr(), bundle.len(), &mut g) };
            h_in.record(t.elapsed().as_nanos() as u64);
            assert_eq!(s, REFGOV_OK);
            let t = Instant::now();
            let loaded = black_box(load(bundle).unwrap());
            drop(loaded);
            h_load.record(t.elapsed().as_nanos() as u64);
        }
        for (what, h) in [
            ("refgov_open+close", &h_open),
            ("refgov_open_in", &h_in),
            ("Rust bundle::load", &h_load),
        ] {
            println!(
                "{name:8} {what:26} {:10.0} {:8.0} {:10}",
                ns(h, 0.5),
                ns(h, 0.99),
                h.max()
            );
        }

        // Step: C ABI and Rust, same states, interleaved blocks of 1000.
        let xs = states(bundle, 3000);
        let g = open_c(bundle);
        let mut gov = load(bundle).unwrap().governor;
        let (mut h_c, mut h_r, mut h_floor) =
            (Histogram::new(), Histogram::new(), Histogram::new());
        let mut d = refgov_decision {
            r: 0.0,
            alpha: 0.0,
            r_opt: 0.0,
            status: 0,
            guarantee: 0,
        };
        let mut sink = 0.0;
        let mut done = 0;
        while done < steps {
            for (k, x) in xs.iter().enumerate().take(1000.min(steps - done)) {
                if k % 300 == 0 {
                    unsafe { refgov_reset(g, 0.0) };
                    let _ = gov.reset(0.0);
                }
                let t = Instant::now();
                unsafe { refgov_step(g, x.as_ptr(), x.len(), 0.0, &mut d) };
                h_c.record(t.elapsed().as_nanos() as u64);
                sink += d.r;
                let t = Instant::now();
                sink += black_box(gov.step(black_box(x), 0.0)).r;
                h_r.record(t.elapsed().as_nanos() as u64);
                let t = Instant::now();
                black_box(());
                h_floor.record(t.elapsed().as_nanos() as u64);
            }
            done += 1000.min(steps - done);
        }
        for (what, h) in [
            ("refgov_step (C ABI)", &h_c),
            ("AnyGovernor::step (Rust)", &h_r),
            ("empty timed region", &h_floor),
        ] {
            println!(
                "{name:8} {what:26} {:10.0} {:8.0} {:10}",
                ns(h, 0.5),
                ns(h, 0.99),
                h.max()
            );
        }
        println!(
            "{name:8} C/Rust median ratio {:.3}   ({steps} steps each, sink {sink:.3e})",
            ns(&h_c, 0.5) / ns(&h_r, 0.5)
        );
        unsafe { refgov_close(g) };
    }
}
