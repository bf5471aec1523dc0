//! The step must never touch the heap: a counting global allocator proves it, in debug and
//! release builds, for every policy and for valid, inadmissible and invalid inputs.
mod common;

use alloc_count::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_never_allocates() {
    let sys = common::system(6, 60, 7);
    let mut rng = common::Rng(99);
    // States prepared before counting starts: small (admissible), large (fallback), invalid.
    let mut states: Vec<Vec<f64>> = (0..300)
        .map(|k| {
            let scale = [0.01, 1.0, 100.0][k % 3];
            (0..6).map(|_| scale * rng.sym()).collect()
        })
        .collect();
    states.push(vec![f64::NAN; 6]);
    states.push(vec![f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0]);
    states.push(vec![1e200; 6]);
    states.push(vec![0.0; 5]);
    for options in common::all_options() {
        let mut gov = common::governor(&sys, options);
        let before = allocations();
        let mut sink = 0.0;
        for (k, x) in states.iter().enumerate() {
            let d = gov.step(x, if k % 7 == 0 { f64::NAN } else { 0.3 });
            sink += d.r + d.alpha;
        }
        let after = allocations();
        assert!(sink.is_finite());
        assert_eq!(after - before, 0, "step allocated {} times", after - before);
    }
}

#[test]
fn f32_step_never_allocates() {
    let sys = common::system(6, 60, 7);
    let rows = refgov_core::certify_f32(&sys.h, &sys.g, &sys.m, &[150.0; 6]).unwrap();
    let mut rng = common::Rng(98);
    // Admissible, fallback, out of the certified box, non-finite and wrong length.
    let mut states: Vec<Vec<f32>> = (0..300)
        .map(|k| {
            let scale = [0.01, 1.0, 100.0, 1000.0][k % 4];
            (0..6).map(|_| (scale * rng.sym()) as f32).collect()
        })
        .collect();
    states.push(vec![f32::NAN; 6]);
    states.push(vec![f32::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0]);
    states.push(vec![0.0; 5]);
    for options in common::all_options() {
        let mut gov =
            refgov_core::Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, options).unwrap();
        let before = allocations();
        let mut sink = 0.0f32;
        for (k, x) in states.iter().enumerate() {
            let d = gov.step(x, if k % 7 == 0 { f32::NAN } else { 0.3 });
            sink += d.r + d.alpha;
        }
        let after = allocations();
        assert!(sink.is_finite());
        assert_eq!(
            after - before,
            0,
            "f32 step allocated {} times",
            after - before
        );
    }
}

#[test]
fn counter_sees_allocations() {
    // The counter itself must work, or the test above proves nothing.
    let before = allocations();
    let v: Vec<f64> = std::hint::black_box(vec![1.0; 16]);
    assert!(allocations() > before);
    drop(v);
}
