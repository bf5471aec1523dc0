//! The link-time proof that the C ABI's per-sample entry points cannot panic (docs/capi.md
//! "Panics"), as `scripts/test.sh` runs it:
//!
//! ```text
//! cargo run --release -p refgov-capi --features no-panic --example no_panic
//! ```
//!
//! With `no-panic` every proven body carries `#[no_panic]`; this program calls each proven
//! entry point, so its release link fails (naming the function) if the optimizer left any path
//! that can unwind in one of them. Run, it then walks every status path of those entry points
//! on the paper's two designs (`tests/data/`), so the proven build is also a tested one.

use std::ffi::CStr;
use std::ptr::{null, null_mut};

use refgov_capi::*;

static SCALAR: &[u8] = include_bytes!("../tests/data/scalar.bundle");
static COMMAND: &[u8] = include_bytes!("../tests/data/command.bundle");

fn decision() -> refgov_decision {
    refgov_decision {
        r: f64::NAN,
        alpha: f64::NAN,
        r_opt: f64::NAN,
        status: -1,
        guarantee: -1,
    }
}

fn finite(d: &refgov_decision) -> bool {
    d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite()
}

/// Every status of the proven entry points on one open governor.
///
/// # Safety
/// `g` is an open governor.
unsafe fn walk(g: *mut refgov_governor, kind: i32) {
    unsafe {
        assert_eq!(refgov_kind(g), kind);
        assert_eq!(refgov_precision(g), REFGOV_PRECISION_F64);
        assert_eq!(CStr::from_ptr(refgov_design_id(g)).to_bytes().len(), 32);
        let n = refgov_state_len(g);
        assert!(n > 0);
        let x = vec![1e-4; n];
        let mut d = decision();
        assert_eq!(refgov_step(g, x.as_ptr(), n, 1e-3, &mut d), REFGOV_OK);
        assert!(finite(&d) && d.status != 2);
        let held = d.r;
        let mut nan = x.clone();
        nan[n - 1] = f64::NAN;
        for (xs, r) in [(&nan, 1e-3), (&x, f64::INFINITY)] {
            let mut d = decision();
            let s = refgov_step(g, xs.as_ptr(), n, r, &mut d);
            assert_eq!(s, REFGOV_ERR_INVALID_INPUT);
            assert!(finite(&d) && d.status == 2);
            if kind == REFGOV_KIND_SCALAR {
                assert_eq!(d.r, held);
            }
        }
        for len in [0, n + 1, usize::MAX] {
            let mut d = decision();
            assert_eq!(
                refgov_step(g, x.as_ptr(), len, 1e-3, &mut d),
                REFGOV_ERR_LENGTH
            );
            assert!(finite(&d) && d.status == 2);
        }
        let mut d = decision();
        assert_eq!(refgov_step(g, null(), n, 1e-3, &mut d), REFGOV_ERR_NULL);
        assert!(finite(&d) && d.status == 2);
        assert_eq!(
            refgov_step(g, x.as_ptr(), n, 1e-3, null_mut()),
            REFGOV_ERR_NULL
        );
        let x32 = vec![1e-4f32; n];
        let mut d32 = refgov_decision_f32 {
            r: f32::NAN,
            alpha: f32::NAN,
            r_opt: f32::NAN,
            status: -1,
            guarantee: -1,
        };
        assert_eq!(
            refgov_step_f32(g, x32.as_ptr(), n, 0.0, &mut d32),
            REFGOV_ERR_PRECISION
        );
        assert!(
            d32.r.is_nan(),
            "*out is not written on REFGOV_ERR_PRECISION"
        );
        assert_eq!(refgov_reset(g, f64::NAN), REFGOV_ERR_INVALID_INPUT);
        assert_eq!(refgov_reset(g, 0.0), REFGOV_OK);
    }
}

fn main() {
    for (bundle, kind) in [(SCALAR, REFGOV_KIND_SCALAR), (COMMAND, REFGOV_KIND_COMMAND)] {
        let mut g = null_mut();
        // SAFETY: a valid buffer and out pointer.
        assert_eq!(
            unsafe { refgov_open(bundle.as_ptr(), bundle.len(), &mut g) },
            REFGOV_OK
        );
        // SAFETY: g is open, then closed once.
        unsafe {
            walk(g, kind);
            refgov_close(g);
        }
    }
    // NULL and foreign handles.
    let zeroed = [0u64; 64];
    let foreign = zeroed.as_ptr() as *mut refgov_governor;
    let mut d = decision();
    let x = [0.0; 4];
    // SAFETY: NULL, or readable memory that is not a handle (the magic check rejects it).
    unsafe {
        for (g, want) in [
            (null_mut(), REFGOV_ERR_NULL),
            (foreign, REFGOV_ERR_BAD_HANDLE),
        ] {
            assert_eq!(refgov_step(g, x.as_ptr(), 4, 0.0, &mut d), want);
            assert_eq!(refgov_reset(g, 0.0), want);
            assert_eq!(refgov_state_len(g), 0);
            assert_eq!(refgov_kind(g), 0);
            assert_eq!(refgov_precision(g), 0);
            assert_eq!(*refgov_design_id(g), 0);
        }
        assert!(d.r.is_nan(), "*out is not written for a NULL or bad handle");
        refgov_close(null_mut());
        refgov_close(foreign);
    }
    assert_eq!(refgov_check_abi(refgov_abi_version()), REFGOV_OK);
    assert_eq!(refgov_check_abi(REFGOV_ABI_VERSION + 1), REFGOV_ERR_ABI);
    for s in [REFGOV_OK, REFGOV_ERR_PANIC, -7, i32::MAX] {
        // SAFETY: a static NUL-terminated string, never NULL.
        assert!(!unsafe { CStr::from_ptr(refgov_status_str(s)) }
            .to_bytes()
            .is_empty());
    }
    println!("no_panic: the proven entry points linked without a panic path and gave every status");
}
