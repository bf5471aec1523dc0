//! The row scan must give bit-for-bit the result of the plain per-row arithmetic
//! (`slack = ((m/|g| - h_0/|g| x_0) - h_1/|g| x_1) - ...`, then min/max), whatever layout or
//! pairing the core uses internally. This guards scan optimizations in `rows.rs`.

use nalgebra::{DMatrix, DVector, RowDVector};
use refgov_benches::{constraint_rows, synthetic, Rng};
use refgov_core::{ConstraintRows, Governor, Options};

/// (lo, hi, min_bound, max_bound, fixed_ok) by the plain per-row formula.
fn reference(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    m: &DVector<f64>,
    x: &[f64],
) -> (f64, f64, f64, f64, bool) {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ok = true;
    for l in 0..g.len() {
        let scale = if g[l] == 0.0 { 1.0 } else { g[l].abs() };
        let mut acc = m[l] / scale;
        for (j, xj) in x.iter().enumerate() {
            acc -= (h[(l, j)] / scale) * xj;
        }
        if g[l] > 0.0 {
            hi = hi.min(acc);
            mn = mn.min(acc);
            mx = mx.max(acc);
        } else if g[l] < 0.0 {
            lo = lo.max(-acc);
            mn = mn.min(-acc);
            mx = mx.max(-acc);
        } else {
            ok &= acc >= 0.0;
        }
    }
    (lo, hi, mn, mx, ok)
}

/// Equal bits, except that +0 and -0 count as equal (which zero a min/max of equal zeros
/// returns was never specified).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a == 0.0 && b == 0.0)
}

fn check(h: &DMatrix<f64>, g: &DVector<f64>, m: &DVector<f64>, states: &[Vec<f64>]) {
    let rows = ConstraintRows::new(h, g, m).unwrap();
    for (k, x) in states.iter().enumerate() {
        let s = rows.scan(x);
        let (lo, hi, mn, mx, ok) = reference(h, g, m, x);
        let ok_all =
            same(s.lo, lo) && same(s.hi, hi) && same(s.min_bound, mn) && same(s.max_bound, mx);
        assert!(
            ok_all && s.fixed_ok == ok,
            "state {k}: {s:?} vs {:?}",
            (lo, hi, mn, mx, ok)
        );
    }
}

fn random_states(rng: &mut Rng, n: usize, count: usize) -> Vec<Vec<f64>> {
    (0..count)
        .map(|k| {
            let scale = [1e-6, 0.3, 5.0][k % 3];
            (0..n).map(|_| scale * rng.normal()).collect()
        })
        .collect()
}

#[test]
fn symmetric_rows_every_width() {
    // |u| <= u_lim rows (exact +- pairs), for every state count the scan may specialize.
    let mut rng = Rng::new(7);
    for n in 1..=18 {
        let a = DMatrix::from_fn(n, n, |i, j| if i == j { 0.9 } else { 0.05 * rng.normal() });
        let b = DVector::from_fn(n, |_, _| rng.normal());
        let l = RowDVector::from_fn(n, |_, _| rng.normal());
        for kappa in [0, 3, 7, 30] {
            let (h, g, m) = constraint_rows(&a, &b, &l, 0.3, 2.0, kappa);
            check(&h, &g, &m, &random_states(&mut rng, n, 60));
        }
    }
}

#[test]
fn unpaired_mixed_and_zero_rows() {
    let mut rng = Rng::new(8);
    for n in [1, 2, 4, 5, 8, 16] {
        for rows in [1, 5, 17, 40] {
            let h = DMatrix::from_fn(rows, n, |_, _| rng.normal());
            let g = DVector::from_fn(rows, |i, _| match i % 4 {
                0 => 0.0,
                1 => -rng.range(0.1, 2.0),
                _ => rng.range(0.1, 2.0),
            });
            let m = DVector::from_fn(rows, |_, _| rng.range(0.5, 3.0));
            check(&h, &g, &m, &random_states(&mut rng, n, 60));
            // The same rows plus their exact negations (pairs that are not adjacent).
            let h2 = DMatrix::from_fn(2 * rows, n, |i, j| {
                if i < rows {
                    h[(i, j)]
                } else {
                    -h[(i - rows, j)]
                }
            });
            let g2 = DVector::from_fn(2 * rows, |i, _| if i < rows { g[i] } else { -g[i - rows] });
            let m2 = DVector::from_fn(2 * rows, |i, _| m[i % rows]);
            check(&h2, &g2, &m2, &random_states(&mut rng, n, 60));
        }
    }
}

#[test]
fn synthetic_and_signed_zero_states() {
    for (n, kappa) in [(4, 10), (8, 100), (16, 10)] {
        let sys = synthetic(n, kappa, 3, 200, |s| {
            Governor::new(&s.a, &s.b, &s.c, &s.h, &s.g, &s.m, Options::default()).unwrap()
        });
        let mut states: Vec<Vec<f64>> = sys.states.chunks_exact(n).map(<[f64]>::to_vec).collect();
        states.push(vec![0.0; n]);
        states.push(vec![-0.0; n]);
        check(&sys.h, &sys.g, &sys.m, &states);
    }
}

#[test]
fn paper_rows_and_states() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/paper.json")).unwrap();
    let doc = refgov_benches::Json::parse(&text).unwrap();
    let (r, c, h) = doc.get("h").unwrap().matrix().unwrap();
    let h = DMatrix::from_row_slice(r, c, &h);
    let g = DVector::from_vec(doc.get("g").unwrap().vec().unwrap());
    let m = DVector::from_vec(doc.get("m").unwrap().vec().unwrap());
    let (_, n, s) = doc.get("states").unwrap().matrix().unwrap();
    let states: Vec<Vec<f64>> = s.chunks_exact(n).map(<[f64]>::to_vec).collect();
    check(&h, &g, &m, &states);
}
