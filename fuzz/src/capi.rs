//! `capi` and `capi_open`: the C entry points of `refgov-capi`, called as a C program calls
//! them, each answer compared with the core's own (the C API only translates).
//!
//! - `capi`: the paper's scalar design opened with `refgov_open` and a small certified command
//!   design ([`crate::design::SMALL_COMMAND`]: the entry points are the same code for every design,
//!   and the paper's command governor is fuzzed through the core by `step_command`) with
//!   `refgov_workspace_size` + `refgov_open_in` (caller memory), once per session
//!   ([`crate::persist`]); each input then calls `refgov_step` with arbitrary `x`, `n`
//!   (right, 0, +-1, near `SIZE_MAX`), NULL `x`, arbitrary references, `refgov_reset`,
//!   `refgov_step_f32` on these f64 governors, NULL and bad handles and NULL `out`, and
//!   `refgov_status_str` of any code. Every call's status is exactly the one the core's answer
//!   implies, every written decision equals the core twin's bit for bit (so it is finite), and
//!   `*out` is untouched where the API says so.
//! - `capi_open`: arbitrary bytes as a bundle into `refgov_open`, `refgov_workspace_size` and
//!   `refgov_open_in` (exact, short, misaligned and NULL memory): a governor exists exactly
//!   when the core's loader accepts the bytes, a refusal is the status of the loader's error,
//!   the workspace size is 0 exactly for a refused bundle, and an opened governor reports the
//!   loader's n, kind, precision and design ID and steps as the loader's governor does.
//!
//! No status may be `REFGOV_ERR_PANIC`: a panic caught at the boundary is a bug found.

use core::ffi::CStr;
use core::ptr::{null, null_mut};

use refgov_capi::*;
use refgov_core::bundle::{self, AnyGovernor, Kind, Precision, Step};

use crate::bundle::probes;
use crate::design::{paper_scalar, small_command, Design};
use crate::input::Input;
use crate::persist::{self, Slot};

/// Steps and resets of the scalar governor per `capi` input.
pub const CAPI_SCALAR_STEPS: u32 = 4;
/// Steps and resets of the command governor per `capi` input (a Newton solve each, twice:
/// the C call and its core twin).
pub const CAPI_COMMAND_STEPS: u32 = 2;

/// Calls per `capi` input (the ones that do not step count too).
const MAX_OPS: u32 = 16;

/// 64 bytes, 64-byte aligned: `refgov_open_in` memory is a slice of these.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Block([u8; 64]);

fn pool(bytes: usize) -> Vec<Block> {
    vec![Block([0; 64]); bytes.div_ceil(64).max(1)]
}

fn known(s: refgov_status) {
    assert!(ALL_STATUSES.contains(&s), "undefined status {s}");
    assert_ne!(s, REFGOV_ERR_PANIC, "a panic was caught at the C boundary");
}

fn unset() -> refgov_decision {
    refgov_decision {
        r: -7.0,
        alpha: -7.0,
        r_opt: -7.0,
        status: -7,
        guarantee: -7,
    }
}

fn untouched(d: &refgov_decision) -> bool {
    d.status == -7 && d.guarantee == -7 && d.r == -7.0 && d.alpha == -7.0 && d.r_opt == -7.0
}

fn bits(d: &refgov_decision) -> (u64, u64, u64, i32, i32) {
    (
        d.r.to_bits(),
        d.alpha.to_bits(),
        d.r_opt.to_bits(),
        d.status,
        d.guarantee,
    )
}

fn core_bits(s: &Step) -> (u64, u64, u64, i32, i32) {
    (
        s.r.to_bits(),
        s.alpha.to_bits(),
        s.r_opt.to_bits(),
        s.status,
        s.guarantee,
    )
}

/// The status `refgov_step` must give for the core's answer `t` to the same call.
fn step_status(x_null: bool, length_ok: bool, t: &Step) -> refgov_status {
    if x_null {
        REFGOV_ERR_NULL
    } else if !length_ok {
        REFGOV_ERR_LENGTH
    } else if t.status == 2 {
        REFGOV_ERR_INVALID_INPUT
    } else {
        REFGOV_OK
    }
}

/// What the C API reports about an open governor agrees with the core's load of the bundle.
///
/// # Safety
/// `g` is an open governor.
unsafe fn check_reported(g: *mut refgov_governor, loaded: &bundle::Loaded) {
    // SAFETY: g is open (caller); the design ID string lives as long as g.
    unsafe {
        assert_eq!(refgov_state_len(g), loaded.governor.n());
        let kind = match loaded.governor.kind() {
            Kind::Scalar => REFGOV_KIND_SCALAR,
            Kind::Command => REFGOV_KIND_COMMAND,
        };
        assert_eq!(refgov_kind(g), kind);
        let precision = match loaded.governor.precision() {
            Precision::F64 => REFGOV_PRECISION_F64,
            Precision::F32 => REFGOV_PRECISION_F32,
        };
        assert_eq!(refgov_precision(g), precision);
        let id = CStr::from_ptr(refgov_design_id(g)).to_bytes();
        assert_eq!(id, &loaded.id.hex()[..32], "design ID");
    }
}

/// An open governor of the `capi` session and its core twin (the same bundle, loaded by the
/// core, stepped with the same calls).
struct Handle {
    g: *mut refgov_governor,
    twin: AnyGovernor,
    d: &'static Design,
}

/// The `capi` session: the paper's scalar governor on the heap, the small command governor in
/// `pool`.
pub struct CapiSession {
    gov: [Handle; 2],
    /// The command governor's memory (must outlive it: released after the handles).
    _pool: Vec<Block>,
}

// SAFETY: the session owns its governors; the slot's mutex gives one thread at a time.
unsafe impl Send for CapiSession {}

impl Drop for CapiSession {
    fn drop(&mut self) {
        // SAFETY: gov[0] is from refgov_open, gov[1] from refgov_open_in (refgov_close leaves
        // it alone; its memory is released with the pool).
        unsafe {
            refgov_close(self.gov[0].g);
            refgov_close(self.gov[1].g);
        }
    }
}

impl CapiSession {
    fn fresh() -> Self {
        let (scalar, command) = (paper_scalar(), small_command());
        // SAFETY: every pointer points to live memory of the stated length.
        unsafe {
            let mut g = null_mut();
            let s = refgov_open(scalar.bytes.as_ptr(), scalar.bytes.len(), &mut g);
            assert_eq!(s, REFGOV_OK, "refgov_open of the paper's scalar design");
            check_reported(g, &scalar.loaded);
            let heap = Handle {
                g,
                twin: scalar.loaded.governor.clone(),
                d: scalar,
            };
            let size = refgov_workspace_size(command.bytes.as_ptr(), command.bytes.len());
            assert!(size > 0, "workspace size of the small command design");
            let mut mem = pool(size);
            let mut g = null_mut();
            let s = refgov_open_in(
                mem.as_mut_ptr().cast(),
                size,
                command.bytes.as_ptr(),
                command.bytes.len(),
                &mut g,
            );
            assert_eq!(s, REFGOV_OK, "refgov_open_in of the small command design");
            check_reported(g, &command.loaded);
            let arena = Handle {
                g,
                twin: command.loaded.governor.clone(),
                d: command,
            };
            Self {
                gov: [heap, arena],
                _pool: mem,
            }
        }
    }
}

/// A real from the input: raw bits (any NaN, infinity, subnormal) or on the design's scale.
fn real(inp: &mut Input<'_>, scale: f64) -> f64 {
    inp.real(scale)
}

/// `n` as a caller might pass it: mostly right, else 0, n +- 1 or near `SIZE_MAX`.
fn c_len(inp: &mut Input<'_>, n: usize) -> usize {
    match inp.u8() {
        0..=199 => n,
        200..=219 => n + 1,
        220..=234 => n - 1,
        235..=244 => 0,
        b => usize::MAX - usize::from(b),
    }
}

fn capi_input(session: &mut CapiSession, data: &[u8]) {
    let mut inp = Input::new(data);
    let mut budgets = [CAPI_SCALAR_STEPS, CAPI_COMMAND_STEPS];
    let mut ops = 0;
    while !inp.is_empty() && budgets.iter().any(|&b| b > 0) && ops < MAX_OPS {
        ops += 1;
        let op = inp.u8();
        let which = usize::from(op & 1);
        if budgets[which] == 0 {
            continue;
        }
        let budget = &mut budgets[which];
        let h = &mut session.gov[which];
        let n = h.twin.n();
        let d = h.d;
        // SAFETY: every pointer points to live memory of the stated length, or is NULL where
        // the API allows it; x is read only when the length equals the state length.
        unsafe {
            match (op >> 1) % 8 {
                0 => {
                    *budget -= 1;
                    let r0 = real(&mut inp, d.r_scale);
                    let s = refgov_reset(h.g, r0);
                    known(s);
                    let t = h.twin.reset(r0);
                    let want = if t.is_ok() {
                        REFGOV_OK
                    } else {
                        REFGOV_ERR_INVALID_INPUT
                    };
                    assert_eq!(s, want, "refgov_reset({r0:?})");
                }
                1 => {
                    // The f32 step on an f64 governor: a status, *out untouched.
                    let x: Vec<f32> = (0..n).map(|j| real(&mut inp, d.scale[j]) as f32).collect();
                    let r_star = real(&mut inp, d.r_scale) as f32;
                    let mut out = refgov_decision_f32 {
                        r: -7.0,
                        alpha: -7.0,
                        r_opt: -7.0,
                        status: -7,
                        guarantee: -7,
                    };
                    let s = refgov_step_f32(h.g, x.as_ptr(), n, r_star, &mut out);
                    assert_eq!(s, REFGOV_ERR_PRECISION);
                    assert_eq!((out.status, out.guarantee, out.r), (-7, -7, -7.0));
                }
                2 => null_calls(h, &mut inp),
                _ => {
                    *budget -= 1;
                    let x: Vec<f64> = (0..n).map(|j| real(&mut inp, d.scale[j])).collect();
                    let len = c_len(&mut inp, n);
                    let r_star = real(&mut inp, d.r_scale);
                    let x_null = inp.u8() >= 240;
                    let xp = if x_null { null() } else { x.as_ptr() };
                    let mut out = unset();
                    let s = refgov_step(h.g, xp, len, r_star, &mut out);
                    known(s);
                    let length_ok = len == n;
                    let xs: &[f64] = if x_null || !length_ok { &[] } else { &x };
                    let t = h.twin.step(xs, r_star);
                    let ctx = || format!("x = {x:?}, n = {len}, null {x_null}, r* = {r_star:?}");
                    assert_eq!(s, step_status(x_null, length_ok, &t), "{}", ctx());
                    assert_eq!(
                        bits(&out),
                        core_bits(&t),
                        "C and core decide differently: {}",
                        ctx()
                    );
                    assert!(out.r.is_finite() && out.alpha.is_finite() && out.r_opt.is_finite());
                }
            }
        }
    }
}

/// NULL and bad handles, NULL `out`, and `refgov_status_str` of any code: statuses, and
/// nothing written or stepped.
///
/// # Safety
/// `h.g` is an open governor.
unsafe fn null_calls(h: &mut Handle, inp: &mut Input<'_>) {
    let n = h.twin.n();
    let x = vec![0.0; n];
    let mut out = unset();
    // SAFETY: as the caller's.
    unsafe {
        match inp.u8() % 6 {
            0 => {
                assert_eq!(
                    refgov_step(null_mut(), x.as_ptr(), n, 0.0, &mut out),
                    REFGOV_ERR_NULL
                );
                assert_eq!(refgov_reset(null_mut(), 0.0), REFGOV_ERR_NULL);
                assert_eq!(refgov_state_len(null()), 0);
                assert_eq!(refgov_kind(null()), 0);
                assert_eq!(refgov_precision(null()), 0);
                assert!(CStr::from_ptr(refgov_design_id(null())).is_empty());
                refgov_close(null_mut());
            }
            1 => {
                // NULL out: nothing stepped (the twin is not stepped either, and later
                // decisions must still agree).
                let s = refgov_step(h.g, x.as_ptr(), n, 0.0, null_mut());
                assert_eq!(s, REFGOV_ERR_NULL);
            }
            2 => {
                // A fake handle: the input's bytes, 64-byte aligned, larger than any handle
                // (the API reads a handle's magic number there and refuses it).
                let mut fake = pool(4096);
                let rest = inp.rest();
                let k = rest.len().min(64);
                fake[0].0[..k].copy_from_slice(&rest[..k]);
                let fake_g: *mut refgov_governor = fake.as_mut_ptr().cast();
                assert_eq!(
                    refgov_step(fake_g, x.as_ptr(), n, 0.0, &mut out),
                    REFGOV_ERR_BAD_HANDLE
                );
                assert_eq!(refgov_reset(fake_g, 0.0), REFGOV_ERR_BAD_HANDLE);
                assert_eq!(refgov_state_len(fake_g), 0);
                assert!(CStr::from_ptr(refgov_design_id(fake_g)).is_empty());
            }
            3 => {
                // A pointer into the governor, off by a byte: not a handle.
                let off = h.g.cast::<u8>().add(1).cast::<refgov_governor>();
                assert_eq!(
                    refgov_step(off, x.as_ptr(), n, 0.0, &mut out),
                    REFGOV_ERR_BAD_HANDLE
                );
                assert_eq!(refgov_state_len(off), 0);
            }
            4 => {
                let code = inp.u32() as i32;
                let text = CStr::from_ptr(refgov_status_str(code)).to_bytes();
                assert!(!text.is_empty());
                let unknown = text == b"unknown refgov status";
                assert_eq!(unknown, !ALL_STATUSES.contains(&code), "status_str({code})");
            }
            _ => {
                assert_eq!(refgov_check_abi(refgov_abi_version()), REFGOV_OK);
                let other = inp.u32();
                if other != refgov_abi_version() {
                    assert_eq!(refgov_check_abi(other), REFGOV_ERR_ABI);
                }
            }
        }
    }
    assert!(untouched(&out), "*out written by a refused call: {out:?}");
}

/// Fuzz body: the C entry points on the paper's scalar design and a small command design,
/// opened once per session.
pub fn capi(data: &[u8]) {
    static SLOT: Slot<CapiSession> = Slot::new("capi");
    persist::run(&SLOT, data, CapiSession::fresh, capi_input);
}

/// Steps an opened governor on probe states through the C API and its core twin: the same
/// statuses and the same decisions bit for bit.
///
/// # Safety
/// `g` is an open governor.
unsafe fn step_probes(g: *mut refgov_governor, twin: &mut AnyGovernor, seed: u32) {
    let n = twin.n();
    for (x, r_star) in probes(n, seed).into_iter().take(4) {
        // SAFETY: x holds x.len() doubles; x is read only when its length is n.
        unsafe {
            match twin.precision() {
                Precision::F64 => {
                    let mut out = unset();
                    let s = refgov_step(g, x.as_ptr(), x.len(), r_star, &mut out);
                    known(s);
                    let xs: &[f64] = if x.len() == n { &x } else { &[] };
                    let t = twin.step(xs, r_star);
                    assert_eq!(s, step_status(false, x.len() == n, &t));
                    assert_eq!(bits(&out), core_bits(&t), "x = {x:?}, r* = {r_star:?}");
                }
                Precision::F32 => {
                    let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
                    let mut out = unset();
                    let s = refgov_step(g, x.as_ptr(), x.len(), r_star, &mut out);
                    assert_eq!(s, REFGOV_ERR_PRECISION);
                    assert!(untouched(&out));
                    let mut out = refgov_decision_f32 {
                        r: 0.0,
                        alpha: 0.0,
                        r_opt: 0.0,
                        status: -7,
                        guarantee: -7,
                    };
                    let s = refgov_step_f32(g, x32.as_ptr(), x32.len(), r_star as f32, &mut out);
                    known(s);
                    let xs: &[f32] = if x.len() == n { &x32 } else { &[] };
                    let t = twin.step_f32(xs, r_star as f32);
                    let want = if x.len() != n {
                        REFGOV_ERR_LENGTH
                    } else if t.status == 2 {
                        REFGOV_ERR_INVALID_INPUT
                    } else {
                        REFGOV_OK
                    };
                    assert_eq!(s, want);
                    assert_eq!(
                        (out.r.to_bits(), out.alpha.to_bits(), out.r_opt.to_bits()),
                        (t.r.to_bits(), t.alpha.to_bits(), t.r_opt.to_bits())
                    );
                    assert_eq!((out.status, out.guarantee), (t.status, t.guarantee));
                    assert!(out.r.is_finite() && out.alpha.is_finite() && out.r_opt.is_finite());
                }
            }
        }
    }
}

/// Fuzz body: arbitrary bytes as a bundle into the C open path. First byte: how it is opened
/// (bits 0-1: `refgov_open`, `refgov_open_in` with exactly the workspace size, with less, or
/// with misaligned or NULL memory); the rest is the bundle.
pub fn capi_open(data: &[u8]) {
    let Some((&mode, bytes)) = data.split_first() else {
        return;
    };
    let core = bundle::load(bytes);
    let want = match &core {
        Ok(_) => REFGOV_OK,
        Err(e) => bundle_status(e),
    };
    // SAFETY: every pointer points to live memory of the stated length, or is NULL where the
    // API allows it.
    unsafe {
        let size = refgov_workspace_size(bytes.as_ptr(), bytes.len());
        assert_eq!(
            size > 0,
            core.is_ok(),
            "workspace size {size}, load {:?}",
            core.as_ref().err()
        );
        // A refused bundle has no size: give enough memory for the check to reach the bundle.
        let room = if size > 0 { size } else { 1 << 16 };
        let mut mem = pool(room + 64);
        let base = mem.as_mut_ptr().cast::<u8>();
        let mut g = null_mut();
        let s = match mode % 4 {
            0 => refgov_open(bytes.as_ptr(), bytes.len(), &mut g),
            1 => refgov_open_in(base.cast(), room, bytes.as_ptr(), bytes.len(), &mut g),
            2 => {
                // Less than the workspace size (a valid bundle must be refused as such).
                let cut = 1 + usize::from(mode >> 2) * 16;
                let len = room.saturating_sub(cut);
                let s = refgov_open_in(base.cast(), len, bytes.as_ptr(), bytes.len(), &mut g);
                known(s);
                if core.is_ok() {
                    assert_eq!(s, REFGOV_ERR_WORKSPACE_TOO_SMALL, "{len} of {size} bytes");
                } else {
                    assert!(
                        s == want || s == REFGOV_ERR_WORKSPACE_TOO_SMALL,
                        "status {s}"
                    );
                }
                assert!(g.is_null());
                return;
            }
            _ => {
                let null_mem = mode & 4 != 0;
                let mem = if null_mem {
                    null_mut()
                } else {
                    base.add(8).cast()
                };
                let s = refgov_open_in(mem, room, bytes.as_ptr(), bytes.len(), &mut g);
                let expect = if null_mem {
                    REFGOV_ERR_NULL
                } else {
                    REFGOV_ERR_MISALIGNED
                };
                assert_eq!(s, expect);
                assert!(g.is_null());
                return;
            }
        };
        known(s);
        assert_eq!(
            s,
            want,
            "open (mode {}): load gives {:?}",
            mode % 4,
            core.as_ref().err()
        );
        assert_eq!(s == REFGOV_OK, !g.is_null());
        let Ok(loaded) = core else {
            return;
        };
        check_reported(g, &loaded);
        let seed = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().unwrap());
        let mut twin = loaded.governor;
        step_probes(g, &mut twin, seed);
        refgov_close(g);
    }
}
