//! Behaviour of the governor step against direct per-row formulas, and its error handling.
mod common;

use nalgebra::{DMatrix, DVector};
use refgov_core::{
    AlphaRule, Error, Fallback, Governor, Guarantee, Options, RbarRule, Status, Target,
};

fn row_ok(sys: &common::System, x: &[f64], r: f64, rows: usize) -> bool {
    (0..rows).all(|l| {
        let hx: f64 = (0..x.len()).map(|j| sys.h[(l, j)] * x[j]).sum();
        hx + sys.g[l] * r <= sys.m[l] + 1e-9 * (1.0 + hx.abs() + (sys.g[l] * r).abs())
    })
}

/// Brute-force interval: direct division per row.
fn interval(sys: &common::System, x: &[f64]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for l in 0..sys.g.len() {
        let hx: f64 = (0..x.len()).map(|j| sys.h[(l, j)] * x[j]).sum();
        let b = (sys.m[l] - hx) / sys.g[l];
        if sys.g[l] > 0.0 {
            hi = hi.min(b);
        } else {
            lo = lo.max(b);
        }
    }
    (lo, hi)
}

#[test]
fn scan_matches_direct_formula() {
    let sys = common::system(5, 40, 3);
    let gov = common::governor(&sys, Options::default());
    let mut rng = common::Rng(5);
    for k in 0..2000 {
        let scale = [0.01, 0.3, 3.0][k % 3];
        let x: Vec<f64> = (0..5).map(|_| scale * rng.sym()).collect();
        let set = gov.interval(&x).unwrap();
        let (lo, hi) = interval(&sys, &x);
        let tol = 1e-12 * (1.0 + lo.abs().max(hi.abs()));
        assert!(
            (set.lo - lo).abs() <= tol && (set.hi - hi).abs() <= tol,
            "k={k}"
        );
        assert_eq!(set.nonempty(), lo <= hi);
    }
}

#[test]
fn admissible_and_fallback_keep_their_promises() {
    let sys = common::system(5, 40, 11);
    let mut rng = common::Rng(12);
    let mut seen = [0usize; 4];
    for options in common::all_options() {
        let rule = options.alpha_rule;
        let mut gov = common::governor(&sys, options);
        for k in 0..1500 {
            let scale = [0.01, 0.5, 5.0][k % 3];
            let x: Vec<f64> = (0..5).map(|_| scale * rng.sym()).collect();
            let d = gov.step(&x, 0.2 * rng.sym());
            assert!(d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite());
            seen[d.status as usize] += 1;
            match d.guarantee {
                Guarantee::AllFuture => assert!(row_ok(&sys, &x, d.r, sys.g.len())),
                Guarantee::CurrentSample => assert!(row_ok(&sys, &x, d.r, 2)),
                Guarantee::None => {}
            }
            if d.status == Status::Admissible {
                assert_eq!(d.guarantee, Guarantee::AllFuture);
                if rule == AlphaRule::SignAware {
                    assert!((0.0..=1.0).contains(&d.alpha));
                }
            }
        }
    }
    assert!(seen[Status::Admissible as usize] > 0 && seen[Status::Fallback as usize] > 0);
    assert!(seen[Status::Inadmissible as usize] > 0);
}

#[test]
fn nearest_fallback_keeps_current_sample_whenever_possible() {
    let sys = common::system(4, 30, 21);
    let mut gov = common::governor(&sys, Options::default());
    let mut rng = common::Rng(22);
    let mut current_only = 0;
    for _ in 0..3000 {
        let x: Vec<f64> = (0..4).map(|_| 10.0 * rng.sym()).collect();
        let d = gov.step(&x, 0.0);
        // The two current rows (|u| <= 1 with D > 0) always admit some r.
        assert!(row_ok(&sys, &x, d.r, 2), "current sample violated at {x:?}");
        if d.guarantee == Guarantee::CurrentSample {
            current_only += 1;
        }
    }
    assert!(current_only > 0, "the empty-set case was never exercised");
}

#[test]
fn unconstrained_governor_applies_r_opt() {
    let sys = common::system(4, 0, 2);
    let mut gov = Governor::new(
        &sys.a,
        &sys.b,
        &sys.c,
        &DMatrix::zeros(0, 4),
        &DVector::zeros(0),
        &DVector::zeros(0),
        Options {
            current_rows: 0,
            ..Options::default()
        },
    )
    .unwrap();
    let x = [0.1, -0.2, 0.3, 0.05];
    let d = gov.step(&x, 0.5);
    assert_eq!(d.status, Status::Admissible);
    assert_eq!(d.r, d.r_opt);
    assert_eq!(d.r_opt, gov.r_opt(&x, 0.5).unwrap());
}

#[test]
fn invalid_input_holds_last_reference() {
    let sys = common::system(4, 20, 8);
    for fallback in [Fallback::Nearest, Fallback::Hold, Fallback::Rbar] {
        let mut gov = common::governor(
            &sys,
            Options {
                fallback,
                ..Options::default()
            },
        );
        let good = gov.step(&[0.01, 0.0, -0.01, 0.0], 0.1);
        assert_ne!(good.status, Status::InvalidInput);
        for (x, r_star) in [
            (vec![f64::NAN, 0.0, 0.0, 0.0], 0.0),
            (vec![0.0, f64::INFINITY, 0.0, 0.0], 0.0),
            (vec![0.0, 0.0, f64::NEG_INFINITY, 0.0], 0.0),
            (vec![0.0; 4], f64::NAN),
            (vec![0.0; 4], f64::INFINITY),
            (vec![1e200, 0.0, 0.0, 0.0], 0.0),
            (vec![0.0; 3], 0.0),
            (vec![0.0; 5], 0.0),
        ] {
            let d = gov.step(&x, r_star);
            assert_eq!(d.status, Status::InvalidInput, "{x:?} {r_star}");
            assert_eq!(d.r, good.r, "the last applied reference must be held");
            assert!(d.alpha.is_finite() && d.r_opt.is_finite());
            assert_eq!(d.guarantee, Guarantee::None);
        }
        assert_eq!(gov.last_reference(), good.r);
    }
}

#[test]
fn construction_errors_name_the_argument() {
    let sys = common::system(4, 5, 1);
    let opts = Options::default;
    let bad_b = DVector::zeros(3);
    let e = Governor::new(&sys.a, &bad_b, &sys.c, &sys.h, &sys.g, &sys.m, opts()).unwrap_err();
    assert_eq!(e, Error::Shape("b", 4, 3));
    let mut a = sys.a.clone();
    a[(1, 1)] = f64::NAN;
    let e = Governor::new(&a, &sys.b, &sys.c, &sys.h, &sys.g, &sys.m, opts()).unwrap_err();
    assert_eq!(e, Error::NonFinite("a"));
    let e = Governor::new(
        &sys.a,
        &sys.b,
        &sys.c,
        &sys.h,
        &sys.g.rows(0, 3).into(),
        &sys.m,
        opts(),
    )
    .unwrap_err();
    assert!(matches!(e, Error::Shape("g", _, 3)));
    // Options out of range: each case names the option, in the error and its message.
    for (what, options, name) in [
        (
            "horizon 0",
            Options {
                horizon: 0,
                ..opts()
            },
            "horizon",
        ),
        (
            "beta -1",
            Options {
                rbar: refgov_core::RbarRule::Scaled(-1.0),
                ..opts()
            },
            "beta",
        ),
        (
            "current_rows 99 of 12",
            Options {
                current_rows: 99,
                ..opts()
            },
            "current_rows",
        ),
    ] {
        let e = Governor::new(&sys.a, &sys.b, &sys.c, &sys.h, &sys.g, &sys.m, options).unwrap_err();
        assert!(
            matches!(e, Error::Range(arg, _) if arg == name),
            "{what}: {e}"
        );
        assert!(e.to_string().starts_with(name), "{what}: {e}");
    }
}

#[test]
fn step_never_panics_or_returns_non_finite_on_garbage() {
    // Arbitrary bit patterns: NaN payloads, infinities, subnormals, huge and tiny values.
    let sys = common::system(4, 25, 77);
    let mut rng = common::Rng(78);
    let mut bits = move || f64::from_bits(((rng.next_f64() * 2f64.powi(53)) as u64) << 11 ^ 0x5bd1);
    for options in common::all_options() {
        let mut gov = common::governor(&sys, options);
        for _ in 0..2000 {
            let x = [bits(), bits(), bits(), bits()];
            let d = gov.step(&x, bits());
            assert!(d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite());
        }
    }
}

/// The classic scalar reference governor (Gilbert and Kolmanovsky) on a one-state loop worked
/// out by hand.
///
/// Plant `x+ = 0.8 x + 0.2 u`, `y = x`; P controller `u = 1.5 (r - y)`. Closed loop
/// `x+ = 0.5 x + 0.3 r`, steady state `x_ss = 0.6 r`, `u_ss = 0.6 r`. Constraint `|u| <= 1`.
/// Holding r constant, `u_i = 0.6 r - 1.5 0.5^i (x - 0.6 r) = 0.5^i u_0 + (1 - 0.5^i) u_ss`, a
/// convex combination of the i = 0 row and the steady-state row: with the steady-state row
/// tightened to `|0.6 r| <= 1 - eps` every i >= 1 row is implied (Gilbert-Tan kappa = 0) and the
/// rows are `|1.5 (r - x)| <= 1`, `|0.6 r| <= 1 - eps`.
///
/// From `x_0 = 0`, `v_{-1} = 0`, `r* = 2` (not admissible: `u_ss = 1.2`), the largest kappa puts
/// `u` on its limit, `v_k = x_k + 2/3`, so `x_{k+1} = 0.5 x_k + 0.3 (x_k + 2/3) = 0.8 x_k + 0.2`:
/// `x_k = 1 - 0.8^k`, `v_k = 5/3 - 0.8^k`, `kappa_0 = (2/3) / 2 = 1/3`,
/// `kappa_k = (v_k - v_{k-1}) / (r* - v_{k-1}) = 0.2 0.8^(k-1) / (1/3 + 0.8^(k-1))` for k >= 1,
/// until `5/3 - 0.8^k` exceeds `(1 - eps) / 0.6` (eps = 1e-3: 0.8^k < 1/600, k >= 29). From
/// k = 29 the steady-state row binds: `v = 0.999 / 0.6 = 1.665` and kappa = 0 after it.
#[test]
fn classic_governor_reproduces_the_worked_example() {
    let eps = 1e-3;
    let a = DMatrix::from_element(1, 1, 0.5);
    let b = DVector::from_element(1, 0.3);
    let c = nalgebra::RowDVector::from_element(1, 1.0);
    let h = DMatrix::from_row_slice(4, 1, &[-1.5, 1.5, 0.0, 0.0]);
    let g = DVector::from_row_slice(&[1.5, -1.5, 0.6, -0.6]);
    let m = DVector::from_row_slice(&[1.0, 1.0, 1.0 - eps, 1.0 - eps]);
    let options = Options {
        rbar: RbarRule::Previous,
        target: Target::RStar,
        ..Options::default()
    };
    let mut gov = Governor::new(&a, &b, &c, &h, &g, &m, options).unwrap();
    let (r_star, v_ss) = (2.0, (1.0 - eps) / 0.6);
    let (mut x, mut v_prev) = (0.0_f64, 0.0_f64);
    for k in 0..60 {
        let d = gov.step(&[x], r_star);
        assert_eq!(d.status, Status::Admissible, "k={k}");
        let p = 0.8_f64.powi(k);
        let (v, kappa) = if k < 29 {
            let kappa = if k == 0 {
                1.0 / 3.0
            } else {
                0.2 * 0.8_f64.powi(k - 1) / (1.0 / 3.0 + 0.8_f64.powi(k - 1))
            };
            assert!((x - (1.0 - p)).abs() <= 1e-14, "x_{k} = {x}");
            (5.0 / 3.0 - p, kappa)
        } else {
            (
                v_ss,
                if k == 29 {
                    (v_ss - v_prev) / (r_star - v_prev)
                } else {
                    0.0
                },
            )
        };
        assert!((d.r - v).abs() <= 1e-14, "v_{k} = {} vs {v}", d.r);
        assert!(
            (d.alpha - kappa).abs() <= 1e-12,
            "kappa_{k} = {} vs {kappa}",
            d.alpha
        );
        // The applied reference is the previous one moved toward r* by kappa.
        assert!((d.r - (v_prev + d.alpha * (r_star - v_prev))).abs() <= 1e-14);
        assert!((1.5 * (d.r - x)).abs() <= 1.0 + 1e-15, "|u_{k}| > 1");
        v_prev = d.r;
        x = 0.5 * x + 0.3 * d.r;
    }
    // The loop settles at the tightened steady state: x = u = 0.6 v = 1 - eps.
    assert!((x - (1.0 - eps)).abs() <= 1e-9);
}

#[test]
fn target_r_star_with_nothing_binding_applies_r_star() {
    // Inside the admissible set the classic governor applies r* itself (kappa = 1).
    let sys = common::system(4, 20, 31);
    let mut gov = common::governor(
        &sys,
        Options {
            rbar: RbarRule::Previous,
            target: Target::RStar,
            ..Options::default()
        },
    );
    let d = gov.step(&[0.0; 4], 0.01);
    assert_eq!(d.status, Status::Admissible);
    assert_eq!((d.r, d.alpha), (0.01, 1.0));
    assert_eq!(d.r_opt, gov.r_opt(&[0.0; 4], 0.01).unwrap());
}
