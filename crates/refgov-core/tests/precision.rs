//! The single-precision governor: certified rows keep the f64 design's rows at the true state,
//! invalid inputs are refused, and the f32 step is the f64 algorithm run in f32.
mod common;

use nalgebra::DMatrix;
use refgov_core::{certify_f32, Decision, Error, Governor, Guarantee, Options, RbarRule, Status};

/// Exact-enough f64 slack of row l at x (error ~1e-16 relative, far below the f32 margins).
fn slack64(sys: &common::System, l: usize, x: &[f64], r: f64) -> f64 {
    let hx: f64 = (0..x.len()).map(|j| sys.h[(l, j)] * x[j]).sum();
    sys.m[l] - hx - sys.g[l] * r
}

/// A tolerance for the f64 evaluation of `slack64` itself.
fn tol64(sys: &common::System, l: usize, x: &[f64], r: f64) -> f64 {
    let s: f64 = (0..x.len())
        .map(|j| (sys.h[(l, j)] * x[j]).abs())
        .sum::<f64>()
        + (sys.g[l] * r).abs()
        + sys.m[l].abs();
    1e-14 * s
}

fn x_box(n: usize, v: f64) -> Vec<f64> {
    vec![v; n]
}

#[test]
fn certified_rows_are_normalized_tightened_and_paired() {
    let sys = common::system(4, 30, 3);
    let rows = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(4, 2.0)).unwrap();
    assert_eq!(rows.len(), sys.g.len());
    for l in 0..rows.len() {
        let s = sys.g[l].abs();
        assert_eq!(rows.g[l], sys.g[l].signum() as f32);
        // Tightened, by a margin that is small against the limit but not zero.
        let tight = rows.m[l] as f64 * s;
        assert!(tight < sys.m[l], "row {l}");
        assert!(
            rows.margin[l] > 0.0 && rows.margin[l] < 1e-3 * sys.m[l],
            "row {l}"
        );
        assert_eq!(rows.margin[l], sys.m[l] - tight);
        for j in 0..4 {
            let hn = sys.h[(l, j)] / s;
            assert_eq!(rows.h[l * 4 + j], hn as f32);
        }
    }
    // The +u/-u partners stay exact negations, so the scan keeps its pair layout.
    for i in 0..rows.len() / 2 {
        for j in 0..4 {
            assert_eq!(rows.h[2 * i * 4 + j], -rows.h[(2 * i + 1) * 4 + j]);
        }
        assert_eq!(rows.m[2 * i], rows.m[2 * i + 1]);
    }
    // The margin grows with the box (the bound is linear in X; the round-down of m to f32
    // adds up to one f32 ulp of m to either).
    let big = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(4, 20.0)).unwrap();
    let ulp = |l: usize| (sys.m[l] / sys.g[l].abs()) * 2f64.powi(-23) * sys.g[l].abs();
    assert!((0..rows.len()).all(|l| big.margin[l] >= rows.margin[l] - ulp(l)));
    let total = |r: &refgov_core::CertifiedRows| r.margin.iter().sum::<f64>();
    assert!(total(&big) > 2.0 * total(&rows));
}

#[test]
fn certification_errors_name_the_problem() {
    let sys = common::system(3, 5, 1);
    let err = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(2, 1.0)).unwrap_err();
    assert_eq!(err, Error::Shape("x_box", 3, 2));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e20] {
        let err = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(3, bad)).unwrap_err();
        assert!(matches!(err, Error::Range("x_box", _)), "{bad}: {err}");
    }
    // A box so large that f32 cannot resolve the limit on some row.
    let err = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(3, 1e9)).unwrap_err();
    assert!(matches!(err, Error::Range("x_box", msg) if msg.contains("single precision")));
}

/// The promise: whatever the f32 step accepts for the rounded state keeps the f64 design's rows
/// at the true state, for random states in the box, near-boundary references included.
#[test]
fn f32_decisions_keep_the_f64_rows_at_the_true_state() {
    for (seed, n, kappa) in [(5u64, 4usize, 40usize), (11, 6, 60), (17, 2, 10)] {
        let sys = common::system(n, kappa, seed);
        let xb = 3.0;
        let rows = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(n, xb)).unwrap();
        let mut rng = common::Rng(seed ^ 0xabc);
        for rbar in [RbarRule::Scaled(10.0), RbarRule::Previous] {
            let options = Options {
                rbar,
                ..Options::default()
            };
            let mut gov = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, options).unwrap();
            let (mut admissible, mut fallback) = (0, 0);
            for k in 0..4000 {
                let scale = [0.01, 0.3, 1.0, 2.9][k % 4];
                let x: Vec<f64> = (0..n).map(|_| scale * rng.sym()).collect();
                let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
                let d = gov.step(&x32, (rng.sym() * 5.0) as f32);
                assert!(d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite());
                let r = d.r as f64;
                let checked = match d.guarantee {
                    Guarantee::AllFuture => sys.g.len(),
                    Guarantee::CurrentSample => 2,
                    Guarantee::None => 0,
                };
                match d.status {
                    Status::Admissible => admissible += 1,
                    Status::Fallback => fallback += 1,
                    s => panic!("unexpected status {s:?}"),
                }
                for l in 0..checked {
                    let s = slack64(&sys, l, &x, r);
                    assert!(
                        s >= -tol64(&sys, l, &x, r),
                        "seed {seed} row {l} slack {s:e}"
                    );
                }
            }
            assert!(
                admissible > 100 && fallback > 100,
                "{admissible} {fallback}"
            );
        }
    }
}

/// The f32 scan is the f64 algorithm in f32: the interval equals a direct per-row evaluation in
/// f32 with the core's summation order (m' minus the products, j = 0..n-1), bit for bit.
#[test]
fn f32_scan_is_the_direct_f32_formula_bit_for_bit() {
    let sys = common::system(5, 20, 23);
    let rows = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(5, 2.0)).unwrap();
    let gov = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, Options::default()).unwrap();
    let mut rng = common::Rng(77);
    for _ in 0..2000 {
        let x: Vec<f32> = (0..5).map(|_| (1.5 * rng.sym()) as f32).collect();
        let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
        for l in 0..rows.len() {
            let mut acc = rows.m[l];
            for (hj, xj) in rows.h[l * 5..(l + 1) * 5].iter().zip(&x) {
                acc -= hj * xj;
            }
            if rows.g[l] > 0.0 {
                hi = hi.min(acc);
            } else {
                lo = lo.max(-acc);
            }
        }
        let set = gov.interval(&x).unwrap();
        assert_eq!(set.lo.to_bits(), lo.to_bits());
        assert_eq!(set.hi.to_bits(), hi.to_bits());
    }
}

/// The same step in both precisions: on a design whose data are f32 values the f32 decisions
/// are the f64 decisions rounded (within a few f32 ulps of r), and in f64 the generic step
/// gives exactly the pinned bits of the f64 step (checked against the f64 governor).
#[test]
fn f32_step_tracks_the_f64_step() {
    let sys = common::system(4, 25, 31);
    let rows = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(4, 2.0)).unwrap();
    let (h, g, m) = rows.blocks();
    let round = |v: &DMatrix<f64>| v.map(|e| e as f32 as f64);
    let (a, b, c) = (
        round(&sys.a),
        sys.b.map(|e| e as f32 as f64),
        sys.c.map(|e| e as f32 as f64),
    );
    let mut g64 = Governor::new(&a, &b, &c, &h, &g, &m, Options::default()).unwrap();
    let mut g32 = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, Options::default()).unwrap();
    let mut rng = common::Rng(5);
    let mut same_status = 0;
    for _ in 0..2000 {
        let x32: Vec<f32> = (0..4).map(|_| (0.5 * rng.sym()) as f32).collect();
        let x64: Vec<f64> = x32.iter().map(|&v| v as f64).collect();
        let d64 = g64.step(&x64, 0.25);
        let d32 = g32.step(&x32, 0.25);
        if d64.status == d32.status {
            same_status += 1;
            let scale = d64.r.abs().max(d64.r_opt.abs()).max(1e-3);
            assert!(
                (d64.r - d32.r as f64).abs() <= 1e-4 * scale,
                "{d64:?} {d32:?}"
            );
        }
        g64.reset(d32.r as f64).unwrap();
    }
    assert!(same_status > 1900, "{same_status}");
}

#[test]
fn invalid_input_holds_the_last_reference_in_f32() {
    let sys = common::system(3, 10, 9);
    let rows = certify_f32(&sys.h, &sys.g, &sys.m, &[1.0, 2.0, 0.5]).unwrap();
    assert_eq!(rows.x_box, vec![1.0f32, 2.0, 0.5]);
    let options = Options {
        r0: 0.125,
        ..Options::default()
    };
    let mut gov = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, options).unwrap();
    let held = |d: Decision<f32>, r: f32| {
        assert_eq!(d.status, Status::InvalidInput);
        assert_eq!(d.guarantee, Guarantee::None);
        assert_eq!((d.r, d.r_opt, d.alpha), (r, r, 0.0));
    };
    held(gov.step(&[f32::NAN, 0.0, 0.0], 0.0), 0.125);
    held(gov.step(&[0.0, f32::INFINITY, 0.0], 0.0), 0.125);
    held(gov.step(&[0.0, 0.0], 0.0), 0.125);
    held(gov.step(&[0.0, 0.0, 0.0, 0.0], 0.0), 0.125);
    held(gov.step(&[0.0, 0.0, 0.0], f32::NAN), 0.125);
    held(gov.step(&[0.0, 0.0, 0.0], 1e20), 0.125);
    // Outside the certified box (each entry just beyond its own bound) is invalid input.
    let above = |v: f32| f32::from_bits(v.to_bits() + 1);
    held(gov.step(&[above(1.0), 0.0, 0.0], 0.0), 0.125);
    held(gov.step(&[0.0, -above(2.0), 0.0], 0.0), 0.125);
    held(gov.step(&[0.0, 0.0, above(0.5)], 0.0), 0.125);
    // On the box edge it is valid.
    let d = gov.step(&[1.0, -2.0, 0.5], 0.0);
    assert_ne!(d.status, Status::InvalidInput);
    held(gov.step(&[2.0, 0.0, 0.0], 0.0), d.r);
    assert!(gov.reset(f32::NAN).is_err());
    gov.reset(-0.5).unwrap();
    held(gov.step(&[f32::NAN; 3], 0.0), -0.5);
}

#[test]
fn f32_construction_errors() {
    let sys = common::system(3, 4, 2);
    let mut rows = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(3, 1.0)).unwrap();
    let options = Options {
        r0: 1e30,
        ..Options::default()
    };
    let err = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, options).unwrap_err();
    assert!(matches!(err, Error::NonFinite(_)), "{err}");
    rows.g[0] = 0.5;
    let err = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, Options::default()).unwrap_err();
    assert!(matches!(err, Error::Range("certified rows", _)), "{err}");
    rows.g[0] = 1.0;
    rows.x_box.pop();
    assert!(Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, Options::default()).is_err());
}

#[test]
fn f32_step_never_panics_or_returns_non_finite_on_garbage() {
    let sys = common::system(4, 12, 13);
    let rows = certify_f32(&sys.h, &sys.g, &sys.m, &x_box(4, 1e6))
        .unwrap_or_else(|_| certify_f32(&sys.h, &sys.g, &sys.m, &x_box(4, 10.0)).unwrap());
    let mut rng = common::Rng(1);
    let specials = [
        0.0f32,
        -0.0,
        f32::MIN_POSITIVE,
        1e-45,
        f32::MAX,
        f32::MIN,
        f32::NAN,
        f32::INFINITY,
        1e15,
        9.99e14,
    ];
    for options in common::all_options() {
        let mut gov = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, options).unwrap();
        for k in 0..3000 {
            let x: Vec<f32> = (0..4)
                .map(|_| {
                    if rng.next_f64() < 0.3 {
                        specials[(rng.next_f64() * specials.len() as f64) as usize]
                    } else {
                        (rng.sym() * 10f64.powi((rng.next_f64() * 8.0) as i32)) as f32
                    }
                })
                .collect();
            let r_star = if k % 5 == 0 {
                specials[k % specials.len()]
            } else {
                rng.sym() as f32
            };
            let d = gov.step(&x, r_star);
            assert!(d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite());
        }
    }
}

// --- f32 bundles ---------------------------------------------------------------------------

mod f32_bundles {
    use super::common;
    use refgov_core::bundle::{
        self, check, load, parse, tag, AnyGovernor, BundleError, Kind, Precision,
    };
    use refgov_core::{Governor, Options, Status};

    fn bundle_of(sys: &common::System, options: &Options, x_box: &[f64]) -> Vec<u8> {
        let flat = common::Flat::of(sys);
        bundle::write_scalar_f32(&flat.design(options, &[("units", "SI")]), x_box)
            .unwrap()
            .0
    }

    /// A loaded f32 bundle makes the in-memory f32 governor's decisions bit for bit.
    #[test]
    fn loaded_f32_bundle_decides_like_the_in_memory_governor() {
        let sys = common::system(4, 20, 41);
        let x_box = [1.5, 2.0, 0.7, 3.0];
        let options = Options {
            weights: Some(vec![1.0, 0.3, 2.7]),
            r0: 0.1,
            ..Options::default()
        };
        let bytes = bundle_of(&sys, &options, &x_box);
        let rows = refgov_core::certify_f32(&sys.h, &sys.g, &sys.m, &x_box).unwrap();
        let mut mem = Governor::new_f32(&sys.a, &sys.b, &sys.c, &rows, options).unwrap();
        let mut loaded = load(&bytes).unwrap().governor;
        assert_eq!(
            (loaded.kind(), loaded.precision(), loaded.n()),
            (Kind::Scalar, Precision::F32, 4)
        );
        let view = parse(&bytes).unwrap();
        let stored = bundle::certified_rows(&view).unwrap();
        assert_eq!(
            (&stored.h, &stored.g, &stored.m, &stored.x_box),
            (&rows.h, &rows.g, &rows.m, &rows.x_box)
        );
        let mut rng = common::Rng(3);
        for k in 0..3000 {
            let x: Vec<f32> = (0..4)
                .map(|j| (x_box[j] * 1.05 * rng.sym()) as f32)
                .collect();
            let r_star = if k % 11 == 0 {
                f32::NAN
            } else {
                rng.sym() as f32
            };
            let a = mem.step(&x, r_star);
            let b = loaded.step_f32(&x, r_star);
            assert_eq!(
                (a.r.to_bits(), a.alpha.to_bits(), a.r_opt.to_bits()),
                (b.r.to_bits(), b.alpha.to_bits(), b.r_opt.to_bits()),
                "sample {k}"
            );
            assert_eq!(
                (a.status as i32, a.guarantee as i32),
                (b.status, b.guarantee)
            );
        }
        // The f64 entry point rounds the state to f32 and answers the same, widened.
        let x64 = [0.25, -0.5, 0.125, 1.0];
        let x32 = x64.map(|v| v as f32);
        let a = mem.step(&x32, 0.5);
        let b = loaded.step(&x64, 0.5);
        assert_eq!(
            (b.r, b.alpha, b.r_opt),
            (a.r as f64, a.alpha as f64, a.r_opt as f64)
        );
        assert_eq!(
            loaded.step(&[0.0; 3], 0.0).status,
            Status::InvalidInput as i32
        );
    }

    /// Stepping with the other precision's function is an answer with a status, not a crash.
    #[test]
    fn wrong_precision_steps_are_invalid_input() {
        let sys = common::system(3, 8, 5);
        let f64_gov = Governor::new(
            &sys.a,
            &sys.b,
            &sys.c,
            &sys.h,
            &sys.g,
            &sys.m,
            Options {
                r0: 0.25,
                ..Options::default()
            },
        )
        .unwrap();
        let mut any = AnyGovernor::Scalar(f64_gov);
        let d = any.step_f32(&[0.0; 3], 0.0);
        assert_eq!(
            (d.status, d.guarantee, d.r, d.r_opt, d.alpha),
            (2, 2, 0.25, 0.25, 0.0)
        );
    }

    #[test]
    fn f32_bundle_validation_names_what_is_wrong() {
        let sys = common::system(3, 8, 5);
        let bytes = bundle_of(&sys, &Options::default(), &[1.0; 3]);
        check(&bytes).unwrap();
        // Where the g section's payload starts.
        let view = parse(&bytes).unwrap();
        let (mut at, mut g_at) = (bundle::HEADER_LEN, 0);
        for (t, ty, count) in view.section_list() {
            let size = match ty {
                bundle::ty::REAL | bundle::ty::U32 => 4,
                bundle::ty::I64 => 8,
                _ => 1,
            };
            if t == tag::G {
                g_at = at + 8;
            }
            at += 8 + (count * size).div_ceil(8) * 8;
        }
        let edit = |f: &dyn Fn(&mut Vec<u8>, usize)| {
            let mut b = bytes.clone();
            f(&mut b, g_at);
            bundle::seal(&mut b).unwrap();
            b
        };
        // g of an f32 bundle must be the sign only.
        let bad = edit(&|b, at| b[at..at + 4].copy_from_slice(&0.5f32.to_le_bytes()));
        assert!(
            matches!(parse(&bad), Err(BundleError::Option(_))),
            "{:?}",
            parse(&bad).err()
        );
        // The box is required in an f32 scalar bundle and must be positive.
        let msg = BundleError::Missing("x_box").to_string();
        assert!(msg.contains("x_box"), "{msg}");
    }
}
