//! The fuzz body of the C entry points, shared by a cargo-fuzz target (the `fuzz/` package,
//! nightly, libFuzzer) and the stable smoke test (`tests/fuzz_smoke.rs`, in the test command).
//! It asserts the promises at the C boundary: no panic, no crash, every status a defined code,
//! no non-finite decision written, no bundle accepted that the core's loader refuses. (The
//! loader and the steps themselves are fuzzed through the core by the `fuzz/` package.) Not
//! part of the C API: behind the `fuzzing` feature.

use core::ptr::null_mut;

use refgov_core::bundle;

use crate::*;

/// The paper's scalar design (`refgov design`, defaults), committed in `tests/data/`.
pub static SCALAR: &[u8] = include_bytes!("../tests/data/scalar.bundle");
/// The paper's command design (`refgov design --governor command`).
pub static COMMAND: &[u8] = include_bytes!("../tests/data/command.bundle");

fn finite(d: &refgov_decision) -> bool {
    d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite()
}

/// Reads f64s from raw bits (every NaN, infinity and subnormal reachable); with `scale`, as
/// a small finite number times a state-like scale so that most states are valid ones.
fn reals(bytes: &[u8], out: &mut [f64], scaled: bool) {
    for (k, v) in out.iter_mut().enumerate() {
        let mut w = [0u8; 8];
        for (j, b) in w.iter_mut().enumerate() {
            *b = bytes.get(8 * k + j).copied().unwrap_or(0);
        }
        *v = if scaled {
            let i = i64::from_le_bytes(w);
            (i as f64 / i64::MAX as f64) * [1e-6, 1e-4, 1e-2, 1.0][(w[0] & 3) as usize]
        } else {
            f64::from_le_bytes(w)
        };
    }
}

/// 64-byte aligned scratch memory for `refgov_open_in`.
#[repr(C, align(64))]
struct Pool([u8; 1 << 18]);

/// The C entry points on arbitrary input: bytes to `refgov_open` / `refgov_open_in` /
/// `refgov_workspace_size`, and arbitrary `x`, `n` and references to the step of a valid
/// design. Every status is a defined code; every written decision is finite.
pub fn c_entry_points(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let known = |s: refgov_status| ALL_STATUSES.contains(&s);
    let mut g: *mut refgov_governor = null_mut();
    let mut pool = Box::new(Pool([0; 1 << 18]));
    let (bytes, steps): (&[u8], &[u8]) = match mode % 4 {
        // Arbitrary bytes as a bundle.
        0 | 1 => (rest, &[]),
        // A valid design, arbitrary steps.
        2 => (SCALAR, rest),
        _ => (COMMAND, rest),
    };
    // SAFETY: every pointer below points to live memory of the stated length.
    unsafe {
        let size = refgov_workspace_size(bytes.as_ptr(), bytes.len());
        let s = if mode & 4 == 0 {
            refgov_open(bytes.as_ptr(), bytes.len(), &mut g)
        } else {
            // Sometimes exactly the size, sometimes less, sometimes misaligned.
            let cut = if mode & 8 != 0 {
                (rest.len() % 64) * 16
            } else {
                0
            };
            let len = if size == 0 {
                pool.0.len() - 64
            } else {
                size.saturating_sub(cut)
            };
            let off = if mode & 16 != 0 { 8 } else { 0 };
            refgov_open_in(
                pool.0.as_mut_ptr().add(off).cast(),
                len,
                bytes.as_ptr(),
                bytes.len(),
                &mut g,
            )
        };
        assert!(known(s), "unknown status {s}");
        assert_eq!(s == REFGOV_OK, !g.is_null());
        if s == REFGOV_OK {
            assert!(
                bundle::load(bytes).is_ok(),
                "the C API accepted a bundle the loader refuses"
            );
            assert!(size > 0);
        } else if (REFGOV_ERR_BUNDLE_TOO_SHORT..=REFGOV_ERR_BUNDLE_DESIGN).contains(&s) {
            assert_eq!(size, 0);
        }
        if g.is_null() {
            return;
        }
        let n = refgov_state_len(g);
        let mut x = vec![0.0; n + 8];
        let rec = 8 * (n + 1) + 2;
        for chunk in steps.chunks(rec) {
            reals(&chunk[2.min(chunk.len())..], &mut x[..n], chunk[0] & 1 == 0);
            let mut r = [0.0];
            reals(
                chunk.get(2 + 8 * n..).unwrap_or(&[]),
                &mut r,
                chunk[0] & 2 == 0,
            );
            // Any n: the step reads x only when n equals the state length.
            let len = match chunk.get(1).copied().unwrap_or(0) {
                0..=200 => n,
                201..=250 => n + 1,
                251..=253 => 0,
                _ => usize::MAX - chunk.len(),
            };
            let mut d = refgov_decision {
                r: 0.0,
                alpha: 0.0,
                r_opt: 0.0,
                status: -1,
                guarantee: -1,
            };
            let xp = if chunk[0] & 4 != 0 {
                core::ptr::null()
            } else {
                x.as_ptr()
            };
            let s = refgov_step(g, xp, len, r[0], &mut d);
            assert!(known(s), "unknown status {s}");
            assert!(finite(&d), "non-finite decision {d:?}");
            if chunk[0] & 8 != 0 {
                let s = refgov_reset(g, r[0]);
                assert!(s == REFGOV_OK || s == REFGOV_ERR_INVALID_INPUT);
            }
        }
        refgov_close(g);
    }
}
