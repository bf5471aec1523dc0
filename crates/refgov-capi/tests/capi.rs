//! The C entry points called from Rust: decisions identical to the core's, every status path,
//! no allocation in the step, none at all in `refgov_open_in`.
mod common;

#[path = "../examples/bad_bundles.rs"]
mod bad_bundles;

use core::ffi::CStr;
use core::ptr::{null, null_mut};

use refgov_capi::arena::system_calls;
use refgov_capi::*;
use refgov_core::bundle::{load, Precision};

fn decision() -> refgov_decision {
    refgov_decision {
        r: -7.0,
        alpha: -7.0,
        r_opt: -7.0,
        status: -7,
        guarantee: -7,
    }
}

fn open(bytes: &[u8]) -> *mut refgov_governor {
    let mut g = null_mut();
    let s = unsafe { refgov_open(bytes.as_ptr(), bytes.len(), &mut g) };
    assert_eq!(s, REFGOV_OK, "{}", status_text(s));
    assert!(!g.is_null());
    g
}

fn status_text(s: refgov_status) -> String {
    unsafe { CStr::from_ptr(refgov_status_str(s)) }
        .to_string_lossy()
        .into_owned()
}

fn step(g: *mut refgov_governor, x: &[f64], r: f64) -> (refgov_status, refgov_decision) {
    let mut d = decision();
    let s = unsafe { refgov_step(g, x.as_ptr(), x.len(), r, &mut d) };
    (s, d)
}

/// A 64-byte aligned heap buffer with `extra` canary bytes after `len`.
struct Buffer {
    words: Vec<[u8; 64]>,
    offset: usize,
    len: usize,
}

impl Buffer {
    fn new(len: usize, offset: usize) -> Self {
        // Vec<[u8; 64]> is only 1-aligned: one line more, aligned by hand in base().
        let lines = (len + offset + 256).div_ceil(64);
        let words = vec![[0xa5u8; 64]; lines + 1];
        Self { words, offset, len }
    }
    fn base(&mut self) -> *mut u8 {
        let p = self.words.as_mut_ptr().cast::<u8>();
        let aligned = (p as usize).div_ceil(64) * 64;
        (aligned + self.offset) as *mut u8
    }
    fn canary_intact(&mut self) -> bool {
        let base = self.base();
        (0..128).all(|k| unsafe { *base.add(self.len + k) } == 0xa5)
    }
}

fn bundles() -> Vec<Vec<u8>> {
    vec![
        common::scalar_bundle(4, 12, 3),
        common::scalar_bundle(6, 40, 7),
        common::command_bundle(11),
    ]
}

#[test]
fn abi_check() {
    assert_eq!(refgov_abi_version(), REFGOV_ABI_VERSION);
    assert_eq!(refgov_check_abi(REFGOV_ABI_VERSION), REFGOV_OK);
    assert_eq!(refgov_check_abi(REFGOV_ABI_VERSION + 1), REFGOV_ERR_ABI);
}

#[test]
fn every_status_has_its_own_text() {
    assert_eq!(REFGOV_OK, 0);
    let mut seen = std::collections::HashSet::new();
    for s in ALL_STATUSES {
        assert!(s == REFGOV_OK || s != 0);
        let t = status_text(s);
        assert!(!t.is_empty() && t != "unknown refgov status", "{s}: {t}");
        assert!(seen.insert(t), "status {s} shares its text");
    }
    assert_eq!(status_text(12345), "unknown refgov status");
    assert_eq!(status_text(-1), "unknown refgov status");
}

#[test]
fn decisions_equal_the_core_bit_for_bit() {
    for bytes in bundles() {
        let mut core = load(&bytes).unwrap().governor;
        let g = open(&bytes);
        let n = unsafe { refgov_state_len(g) };
        assert_eq!(n, core.n());
        for (k, x) in common::states(n, 400, 5).iter().enumerate() {
            let r = [0.0, 0.3, -2.0][k % 3];
            let want = core.step(x, r);
            let (s, d) = step(g, x, r);
            assert_eq!(s, REFGOV_OK);
            assert_eq!(d.r.to_bits(), want.r.to_bits());
            assert_eq!(d.alpha.to_bits(), want.alpha.to_bits());
            assert_eq!(d.r_opt.to_bits(), want.r_opt.to_bits());
            assert_eq!((d.status, d.guarantee), (want.status, want.guarantee));
        }
        let id = unsafe { CStr::from_ptr(refgov_design_id(g)) }
            .to_str()
            .unwrap();
        assert_eq!(id, load(&bytes).unwrap().id.to_string());
        assert_eq!(id.len(), 32);
        unsafe { refgov_close(g) };
    }
}

#[test]
fn open_in_builds_the_same_governor_and_allocates_nothing() {
    for bytes in bundles() {
        let need = unsafe { refgov_workspace_size(bytes.as_ptr(), bytes.len()) };
        assert!(need > 0);
        // Deterministic: measured again, the same figure.
        assert_eq!(need, unsafe {
            refgov_workspace_size(bytes.as_ptr(), bytes.len())
        });
        let reference = open(&bytes);
        for offset in [0, 16, 32, 48] {
            let mut buf = Buffer::new(need, offset);
            let mut g = null_mut();
            let before = system_calls();
            let s = unsafe {
                refgov_open_in(buf.base().cast(), need, bytes.as_ptr(), bytes.len(), &mut g)
            };
            let after = system_calls();
            assert_eq!(s, REFGOV_OK, "{}", status_text(s));
            assert_eq!(
                after - before,
                0,
                "refgov_open_in called the system allocator"
            );
            assert_eq!(g.cast::<u8>(), buf.base());
            assert!(buf.canary_intact(), "refgov_open_in wrote past mem_len");
            let n = unsafe { refgov_state_len(g) };
            for (k, x) in common::states(n, 200, 9).iter().enumerate() {
                let r = [0.1, -0.2][k % 2];
                let (s1, d1) = step(g, x, r);
                let (s2, d2) = step(reference, x, r);
                assert_eq!(
                    (s1, d1.r.to_bits(), d1.alpha.to_bits()),
                    (s2, d2.r.to_bits(), d2.alpha.to_bits())
                );
            }
            // Closing an open_in governor is ignored (the caller owns the memory).
            unsafe { refgov_close(g) };
            assert_eq!(unsafe { refgov_state_len(g) }, n);
            assert!(buf.canary_intact());
            unsafe { refgov_reset(reference, 0.0) };
        }
        unsafe { refgov_close(reference) };
    }
}

#[test]
fn open_in_refuses_small_or_misaligned_memory_with_a_status() {
    let bytes = common::scalar_bundle(4, 12, 3);
    let need = unsafe { refgov_workspace_size(bytes.as_ptr(), bytes.len()) };
    let mut buf = Buffer::new(need, 0);
    let mut g = null_mut();
    for len in [0, 8, 64, need / 2, need - 16, need - 1] {
        let s =
            unsafe { refgov_open_in(buf.base().cast(), len, bytes.as_ptr(), bytes.len(), &mut g) };
        assert_eq!(s, REFGOV_ERR_WORKSPACE_TOO_SMALL, "len {len}");
        assert!(g.is_null());
    }
    let mut buf = Buffer::new(need, 8);
    let s = unsafe { refgov_open_in(buf.base().cast(), need, bytes.as_ptr(), bytes.len(), &mut g) };
    assert_eq!(s, REFGOV_ERR_MISALIGNED);
    let s = unsafe { refgov_open_in(null_mut(), need, bytes.as_ptr(), bytes.len(), &mut g) };
    assert_eq!(s, REFGOV_ERR_NULL);
    let mut buf = Buffer::new(need, 0);
    let s = unsafe { refgov_open_in(buf.base().cast(), need, null(), bytes.len(), &mut g) };
    assert_eq!(s, REFGOV_ERR_NULL);
    let s = unsafe {
        refgov_open_in(
            buf.base().cast(),
            need,
            bytes.as_ptr(),
            bytes.len(),
            null_mut(),
        )
    };
    assert_eq!(s, REFGOV_ERR_NULL);
    // The spills of the too-small attempts were freed and the memory still works.
    let s = unsafe { refgov_open_in(buf.base().cast(), need, bytes.as_ptr(), bytes.len(), &mut g) };
    assert_eq!(s, REFGOV_OK);
    assert!(buf.canary_intact());
}

#[test]
fn step_never_allocates() {
    for bytes in bundles() {
        let g = open(&bytes);
        let n = unsafe { refgov_state_len(g) };
        let mut states = common::states(n, 300, 21);
        states.push(vec![f64::NAN; n]);
        states.push(vec![f64::INFINITY; n]);
        states.push(vec![1e300; n]);
        states.push(vec![0.0; n + 1]);
        let mut sink = 0.0;
        let before = system_calls();
        for (k, x) in states.iter().enumerate() {
            let (_, d) = step(g, x, if k % 7 == 0 { f64::NAN } else { 0.3 });
            sink += d.r + d.alpha + d.r_opt;
            unsafe { refgov_reset(g, if k % 50 == 0 { 0.0 } else { f64::NAN }) };
        }
        let after = system_calls();
        assert!(sink.is_finite());
        assert_eq!(after - before, 0, "step allocated {} times", after - before);
        unsafe { refgov_close(g) };
    }
}

#[test]
fn counter_sees_allocations() {
    let before = system_calls();
    let v: Vec<f64> = std::hint::black_box(vec![1.0; 16]);
    assert!(system_calls() > before);
    drop(v);
}

#[test]
fn bad_inputs_give_their_status_and_the_held_reference() {
    for bytes in bundles() {
        let g = open(&bytes);
        let n = unsafe { refgov_state_len(g) };
        let x = vec![0.001; n];
        let (s, good) = step(g, &x, 0.2);
        assert_eq!(s, REFGOV_OK);
        let held = good.r;
        let mut nan = x.clone();
        nan[n - 1] = f64::NAN;
        let mut huge = x.clone();
        huge[0] = 1e200;
        for (xs, r, want) in [
            (&nan, 0.2, REFGOV_ERR_INVALID_INPUT),
            (&huge, 0.2, REFGOV_ERR_INVALID_INPUT),
            (&x, f64::INFINITY, REFGOV_ERR_INVALID_INPUT),
            (&x, f64::NAN, REFGOV_ERR_INVALID_INPUT),
        ] {
            let (s, d) = step(g, xs, r);
            assert_eq!(s, want);
            assert_eq!(d.status, 2);
            assert!(d.r.is_finite() && d.alpha.is_finite() && d.r_opt.is_finite());
            if unsafe { refgov_kind(g) } == REFGOV_KIND_SCALAR {
                assert_eq!(d.r, held);
            }
        }
        // Wrong lengths: the caller's n is never trusted for reading.
        for len in [0, n - 1, n + 1, usize::MAX] {
            let mut d = decision();
            let s = unsafe { refgov_step(g, x.as_ptr(), len, 0.2, &mut d) };
            assert_eq!(s, REFGOV_ERR_LENGTH, "n = {len}");
            assert_eq!(d.status, 2);
            assert!(d.r.is_finite());
        }
        let mut d = decision();
        assert_eq!(
            unsafe { refgov_step(g, null(), n, 0.2, &mut d) },
            REFGOV_ERR_NULL
        );
        assert_eq!(d.status, 2);
        assert_eq!(
            unsafe { refgov_step(g, x.as_ptr(), n, 0.2, null_mut()) },
            REFGOV_ERR_NULL
        );
        assert_eq!(
            unsafe { refgov_step(null_mut(), x.as_ptr(), n, 0.2, &mut d) },
            REFGOV_ERR_NULL
        );
        // Precision: an f64 governor stepped with the f32 function.
        let xf = vec![0.001f32; n];
        let mut df = refgov_decision_f32 {
            r: 0.0,
            alpha: 0.0,
            r_opt: 0.0,
            status: -7,
            guarantee: -7,
        };
        let s = unsafe { refgov_step_f32(g, xf.as_ptr(), n, 0.2, &mut df) };
        assert_eq!(s, REFGOV_ERR_PRECISION);
        assert_eq!(df.status, -7, "out is untouched");
        assert_eq!(
            unsafe { refgov_step_f32(null_mut(), xf.as_ptr(), n, 0.2, &mut df) },
            REFGOV_ERR_NULL
        );
        assert_eq!(
            unsafe { refgov_step_f32(g, xf.as_ptr(), n, 0.2, null_mut()) },
            REFGOV_ERR_NULL
        );
        assert_eq!(unsafe { refgov_precision(g) }, REFGOV_PRECISION_F64);
        // Reset.
        assert_eq!(
            unsafe { refgov_reset(g, f64::NAN) },
            REFGOV_ERR_INVALID_INPUT
        );
        assert_eq!(
            unsafe { refgov_reset(g, f64::INFINITY) },
            REFGOV_ERR_INVALID_INPUT
        );
        assert_eq!(unsafe { refgov_reset(g, 0.5) }, REFGOV_OK);
        assert_eq!(unsafe { refgov_reset(null_mut(), 0.5) }, REFGOV_ERR_NULL);
        unsafe { refgov_close(g) };
    }
}

#[test]
fn null_and_bad_handles_give_a_status() {
    let bytes = common::scalar_bundle(4, 12, 3);
    let mut g = null_mut();
    assert_eq!(unsafe { refgov_open(null(), 10, &mut g) }, REFGOV_ERR_NULL);
    assert!(g.is_null());
    assert_eq!(
        unsafe { refgov_open(bytes.as_ptr(), bytes.len(), null_mut()) },
        REFGOV_ERR_NULL
    );
    assert_eq!(unsafe { refgov_workspace_size(null(), 10) }, 0);
    unsafe { refgov_close(null_mut()) };
    assert_eq!(unsafe { refgov_state_len(null()) }, 0);
    assert_eq!(unsafe { refgov_kind(null()) }, 0);
    assert_eq!(unsafe { refgov_precision(null()) }, 0);
    assert_eq!(
        unsafe { CStr::from_ptr(refgov_design_id(null())) }.to_bytes(),
        b""
    );
    // Zeroed memory is not a governor.
    let mut zero = Buffer::new(4096, 0);
    for k in 0..4096 {
        unsafe { *zero.base().add(k) = 0 };
    }
    let z = zero.base().cast::<refgov_governor>();
    let mut d = decision();
    let x = [0.0; 4];
    assert_eq!(
        unsafe { refgov_step(z, x.as_ptr(), 4, 0.0, &mut d) },
        REFGOV_ERR_BAD_HANDLE
    );
    assert_eq!(d.status, -7);
    assert_eq!(unsafe { refgov_reset(z, 0.0) }, REFGOV_ERR_BAD_HANDLE);
    assert_eq!(unsafe { refgov_state_len(z) }, 0);
    unsafe { refgov_close(z) };
}

#[test]
fn panics_become_a_status() {
    assert_eq!(refgov_selftest_panic(), REFGOV_ERR_PANIC);
}

#[test]
fn every_broken_bundle_gives_its_own_status_and_no_governor() {
    let scalar = common::scalar_bundle(4, 12, 3);
    let command = common::command_bundle(11);
    let cases = bad_bundles::cases(&scalar, &command);
    let mut covered = std::collections::HashSet::new();
    for (want, name, bytes) in &cases {
        let mut g = null_mut();
        let s = unsafe { refgov_open(bytes.as_ptr(), bytes.len(), &mut g) };
        let why = load(bytes).err().map(|e| e.to_string()).unwrap_or_default();
        assert_eq!(s, *want, "{name}: got {} ({why})", status_text(s));
        assert!(g.is_null(), "{name}");
        assert_eq!(
            unsafe { refgov_workspace_size(bytes.as_ptr(), bytes.len()) },
            0,
            "{name}"
        );
        let mut buf = Buffer::new(1 << 16, 0);
        let before = system_calls();
        let s = unsafe {
            refgov_open_in(
                buf.base().cast(),
                1 << 16,
                bytes.as_ptr(),
                bytes.len(),
                &mut g,
            )
        };
        assert_eq!(s, *want, "{name} (open_in)");
        assert_eq!(system_calls(), before, "{name}: open_in allocated");
        assert!(g.is_null());
        covered.insert(*want);
    }
    // An f32 command bundle is valid but has no single-precision step: unsupported.
    let f32_command = common::command_bundle_in(1, Precision::F32);
    let mut g = null_mut();
    let s = unsafe { refgov_open(f32_command.as_ptr(), f32_command.len(), &mut g) };
    assert_eq!(s, REFGOV_ERR_BUNDLE_UNSUPPORTED);
    assert!(g.is_null());
    covered.insert(s);
    // An f32 scalar bundle opens, steps with refgov_step_f32 only.
    let f32_bundle = common::scalar_bundle_in(4, 12, 3, Precision::F32).unwrap();
    let s = unsafe { refgov_open(f32_bundle.as_ptr(), f32_bundle.len(), &mut g) };
    assert_eq!(s, REFGOV_OK);
    assert_eq!(unsafe { refgov_precision(g) }, REFGOV_PRECISION_F32);
    let x = [0.0; 4];
    let mut d = decision();
    assert_eq!(
        unsafe { refgov_step(g, x.as_ptr(), 4, 0.0, &mut d) },
        REFGOV_ERR_PRECISION
    );
    assert_eq!(d.status, -7, "out is untouched");
    unsafe { refgov_close(g) };
    for s in ALL_STATUSES.iter().filter(|&&s| (20..40).contains(&s)) {
        assert!(covered.contains(s), "no case for {}", status_text(*s));
    }
}

fn decision_f32() -> refgov_decision_f32 {
    refgov_decision_f32 {
        r: -7.0,
        alpha: -7.0,
        r_opt: -7.0,
        status: -7,
        guarantee: -7,
    }
}

/// `refgov_step_f32` on an f32 bundle (rows certified for |x_j| <= 2): the core's f32
/// decisions bit for bit, through `refgov_open` and through `refgov_open_in` (no allocation
/// there and none in the step), every status path.
#[test]
fn f32_step_equals_the_core_and_gives_its_statuses() {
    let bytes = common::scalar_bundle_in(4, 12, 3, Precision::F32).unwrap();
    let mut core = load(&bytes).unwrap().governor;
    let heap = open(&bytes);
    let need = unsafe { refgov_workspace_size(bytes.as_ptr(), bytes.len()) };
    assert!(need > 0);
    let mut buf = Buffer::new(need, 0);
    let mut placed = null_mut();
    let before = system_calls();
    let s = unsafe {
        refgov_open_in(
            buf.base().cast(),
            need,
            bytes.as_ptr(),
            bytes.len(),
            &mut placed,
        )
    };
    assert_eq!((s, system_calls() - before), (REFGOV_OK, 0));
    let mut rng = common::Rng(17);
    let states: Vec<Vec<f32>> = (0..600)
        .map(|k| {
            let scale = [1e-3, 0.5, 1.9, 2.5][k % 4]; // the last one leaves the box
            (0..4).map(|_| (scale * rng.sym()) as f32).collect()
        })
        .collect();
    let (mut oks, mut invalids) = (0, 0);
    let before = system_calls();
    for (k, x) in states.iter().enumerate() {
        let r_star = if k % 13 == 0 { f32::NAN } else { 0.2 };
        let want = core.step_f32(x, r_star);
        for g in [heap, placed] {
            let mut d = decision_f32();
            let s = unsafe { refgov_step_f32(g, x.as_ptr(), 4, r_star, &mut d) };
            assert_eq!(
                (
                    d.r.to_bits(),
                    d.alpha.to_bits(),
                    d.r_opt.to_bits(),
                    d.status,
                    d.guarantee
                ),
                (
                    want.r.to_bits(),
                    want.alpha.to_bits(),
                    want.r_opt.to_bits(),
                    want.status,
                    want.guarantee
                ),
                "sample {k}"
            );
            let expect = if want.status == 2 {
                REFGOV_ERR_INVALID_INPUT
            } else {
                REFGOV_OK
            };
            assert_eq!(s, expect, "sample {k}");
            if s == REFGOV_OK {
                oks += 1;
            } else {
                invalids += 1;
            }
        }
    }
    assert_eq!(system_calls() - before, 0, "refgov_step_f32 allocated");
    assert!(oks > 100 && invalids > 100, "{oks} {invalids}");
    // Wrong length and NULL x: the held reference with decision status 2.
    let x = [0.0f32; 5];
    let mut d = decision_f32();
    assert_eq!(
        unsafe { refgov_step_f32(heap, x.as_ptr(), 5, 0.0, &mut d) },
        REFGOV_ERR_LENGTH
    );
    assert_eq!(d.status, 2);
    let mut d = decision_f32();
    assert_eq!(
        unsafe { refgov_step_f32(heap, null(), 4, 0.0, &mut d) },
        REFGOV_ERR_NULL
    );
    assert_eq!(d.status, 2);
    assert!(d.r.is_finite());
    unsafe { refgov_close(heap) };
    assert!(buf.canary_intact());
}
