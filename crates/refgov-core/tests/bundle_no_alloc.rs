//! `bundle::parse` needs no allocation (counting global allocator) and the step of a loaded
//! governor allocates nothing either.
use alloc_count::{allocations, Counting};
use refgov_core::bundle::{load, parse, write_scalar, Precision, ScalarDesign};
use refgov_core::Options;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn parse_and_loaded_step_never_allocate() {
    // x+ = 0.9 x + 0.1 r, |u| = |-x + r| <= 1 for i = 0..2 (the crate's doc example).
    let h = [-1.0, 1.0, -0.9, 0.9, -0.81, 0.81];
    let g = [1.0, -1.0, 0.9, -0.9, 0.81, -0.81];
    let options = Options::default();
    let bytes = write_scalar(
        &ScalarDesign {
            a: &[0.9],
            b: &[0.1],
            c: &[1.0],
            h: &h,
            g: &g,
            m: &[1.0; 6],
            options: &options,
            u_lim: 1.0,
            ts: 1e-3,
            provenance: &[("units", "SI")],
        },
        Precision::F64,
    )
    .unwrap();
    let mut gov = load(&bytes).unwrap().governor;
    let before = allocations();
    let mut sink = 0.0;
    for _ in 0..100 {
        let view = parse(&bytes).unwrap();
        sink += view.u_lim() + view.reals(1).unwrap().get(0).unwrap();
        sink += view.provenance().count() as f64;
        let mut bad = [0u8; 64];
        bad[..8].copy_from_slice(&bytes[..8]);
        assert!(parse(&bad).is_err());
    }
    for k in 0..1000 {
        let x = [f64::from(k) * 1e-3 - 0.5];
        sink += gov.step(&x, 0.3).r;
    }
    sink += gov.step(&[f64::NAN], 0.0).r;
    assert_eq!(allocations(), before, "parse or step allocated");
    assert!(sink.is_finite());
}
