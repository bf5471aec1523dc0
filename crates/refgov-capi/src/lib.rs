//! refgov-capi: the C ABI of refgov. Open a design bundle (written by `refgov design`), then
//! step the governor every sample from C; the header is `include/refgov.h` (cbindgen).
//!
//! Every entry point:
//! - checks its pointers and lengths and returns a status (never dereferences NULL);
//! - runs inside `catch_unwind`, so no panic can cross into C (`REFGOV_ERR_PANIC`); the step
//!   itself has no panic path at all, which `--features no-panic` proves at link time
//!   (see `docs/capi.md`);
//! - validates a bundle completely (the core's `bundle::load`) before a governor exists.
//!
//! `refgov_step` does not allocate; `refgov_open_in` builds the governor in caller memory and
//! allocates nothing (see [`arena`] for how, and why that reuses the core's one constructor).
#![allow(non_camel_case_types)]
// Every `unsafe` block is a documented pointer contract of the C API.
#![deny(unsafe_op_in_unsafe_fn)]

pub mod arena;
pub mod status;

use core::ffi::{c_char, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};

use refgov_core::bundle::{self, AnyGovernor, BundleError, Kind, Precision, Step};
use refgov_core::command::CommandGovernor;

pub use status::*;

#[global_allocator]
static ALLOCATOR: arena::Allocator = arena::Allocator;

/// Version of this C ABI: changes whenever a signature, a struct layout or the meaning of a
/// status changes. Compare with `refgov_abi_version()` / `refgov_check_abi(REFGOV_ABI_VERSION)`.
pub const REFGOV_ABI_VERSION: u32 = 1;

/// Required alignment of the memory given to `refgov_open_in` [bytes] (64 is fine too).
pub const REFGOV_WORKSPACE_ALIGN: usize = 16;
const _: () = assert!(REFGOV_WORKSPACE_ALIGN == arena::ALIGN);

/// Governor kind codes (`refgov_kind`).
pub const REFGOV_KIND_SCALAR: i32 = 1;
/// The planned command governor.
pub const REFGOV_KIND_COMMAND: i32 = 2;

/// Precision codes (`refgov_precision`): the step function to use.
pub const REFGOV_PRECISION_F64: i32 = 1;
/// Single precision: use `refgov_step_f32`.
pub const REFGOV_PRECISION_F32: i32 = 2;

/// The decision status both governors use for invalid input (scalar `InvalidInput`,
/// command `INVALID_INPUT`).
const INVALID_INPUT_STATUS: i32 = 2;

/// Marks a live governor handle ("refgov" + ABI version): catches zeroed or foreign memory.
const MAGIC: u64 = 0x7265_6667_6f76_0001;

/// A governor opened from a bundle (opaque to C).
pub struct refgov_governor {
    magic: u64,
    /// Built in caller memory by `refgov_open_in`: `refgov_close` must not free it.
    in_arena: bool,
    /// The design ID as lowercase hex, NUL-terminated.
    id: [u8; 33],
    gov: AnyGovernor,
}

/// One decision of `refgov_step`. Every field is finite.
///
/// Scalar governor: `r` the reference to apply [m], `alpha` the blend factor, `r_opt` the
/// unconstrained MPC reference [m]; `status` admissible 0, fallback 1, invalid input 2,
/// inadmissible 3; `guarantee` all future 0, current sample 1, none 2.
/// Command governor: `r` [m], `alpha = u / u_lim` in [-1, 1] (the share of the controller
/// output limit used), `r_opt` the plan's terminal reference [m]; `status` converged 0,
/// budget 1, invalid input 2, stalled 4; `guarantee` current sample 1, none 2 (invalid state).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct refgov_decision {
    pub r: f64,
    pub alpha: f64,
    pub r_opt: f64,
    pub status: i32,
    pub guarantee: i32,
}

/// One decision of `refgov_step_f32` (single-precision bundles), fields as `refgov_decision`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct refgov_decision_f32 {
    pub r: f32,
    pub alpha: f32,
    pub r_opt: f32,
    pub status: i32,
    pub guarantee: i32,
}

impl From<Step> for refgov_decision {
    fn from(s: Step) -> Self {
        Self {
            r: s.r,
            alpha: s.alpha,
            r_opt: s.r_opt,
            status: s.status,
            guarantee: s.guarantee,
        }
    }
}

/// Runs an entry point's body; a panic becomes `REFGOV_ERR_PANIC`. Around a body proven
/// panic-free (`--features no-panic`) the optimizer removes it: it costs nothing there and
/// only stands guard for builds the proof did not see (debug builds, other profiles).
fn guard(f: impl FnOnce() -> refgov_status) -> refgov_status {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(REFGOV_ERR_PANIC)
}

/// The status for a bundle error (every variant has its own code).
pub fn bundle_status(e: &BundleError) -> refgov_status {
    match e {
        BundleError::TooShort { .. } => REFGOV_ERR_BUNDLE_TOO_SHORT,
        BundleError::BadMagic => REFGOV_ERR_BUNDLE_MAGIC,
        BundleError::Version { .. } => REFGOV_ERR_BUNDLE_VERSION,
        BundleError::Length { .. } => REFGOV_ERR_BUNDLE_LENGTH,
        BundleError::Crc { .. } => REFGOV_ERR_BUNDLE_CRC,
        BundleError::Kind(_) => REFGOV_ERR_BUNDLE_KIND,
        BundleError::Precision(_) => REFGOV_ERR_BUNDLE_PRECISION,
        BundleError::Section(_) => REFGOV_ERR_BUNDLE_SECTION,
        BundleError::Missing(_) => REFGOV_ERR_BUNDLE_MISSING,
        BundleError::Dimension(_) => REFGOV_ERR_BUNDLE_DIMENSION,
        BundleError::NonFinite(_) => REFGOV_ERR_BUNDLE_NON_FINITE,
        BundleError::Limit(_) => REFGOV_ERR_BUNDLE_LIMIT,
        BundleError::Option(_) => REFGOV_ERR_BUNDLE_OPTION,
        BundleError::Provenance(_) => REFGOV_ERR_BUNDLE_PROVENANCE,
        BundleError::DesignId => REFGOV_ERR_BUNDLE_DESIGN_ID,
        BundleError::Unstable { .. } => REFGOV_ERR_BUNDLE_UNSTABLE,
        BundleError::Unsupported(_) => REFGOV_ERR_BUNDLE_UNSUPPORTED,
        BundleError::Design(_) => REFGOV_ERR_BUNDLE_DESIGN,
    }
}

/// The bundle bytes as a slice (NULL or an impossible length: a status).
///
/// # Safety
/// `bundle` points to `len` readable bytes (when not NULL).
unsafe fn bundle_bytes<'a>(bundle: *const u8, len: usize) -> Result<&'a [u8], refgov_status> {
    if bundle.is_null() {
        return Err(REFGOV_ERR_NULL);
    }
    if len > isize::MAX as usize {
        return Err(REFGOV_ERR_BUNDLE_LENGTH);
    }
    // SAFETY: non-null and the caller's contract gives len readable bytes.
    Ok(unsafe { core::slice::from_raw_parts(bundle, len) })
}

/// Loads the bundle into a handle (not yet placed anywhere).
fn load_handle(bytes: &[u8], in_arena: bool) -> Result<refgov_governor, refgov_status> {
    let loaded = bundle::load(bytes).map_err(|e| bundle_status(&e))?;
    Ok(refgov_governor {
        magic: MAGIC,
        in_arena,
        id: loaded.id.hex(),
        gov: loaded.governor,
    })
}

/// A shared reference to a live handle, or the status saying why not.
///
/// # Safety
/// `g` is NULL or points to memory at least as large as a handle.
unsafe fn handle<'a>(g: *const refgov_governor) -> Result<&'a refgov_governor, refgov_status> {
    if g.is_null() {
        return Err(REFGOV_ERR_NULL);
    }
    // SAFETY: the magic is read first (any bit pattern is a valid u64); only a handle that
    // carries it is taken as one.
    let magic = unsafe { core::ptr::addr_of!((*g).magic).read_unaligned() };
    if magic != MAGIC || (g as usize) % core::mem::align_of::<refgov_governor>() != 0 {
        return Err(REFGOV_ERR_BAD_HANDLE);
    }
    // SAFETY: a handle made by refgov_open or refgov_open_in (magic checked).
    Ok(unsafe { &*g })
}

/// # Safety
/// As [`handle`].
unsafe fn handle_mut<'a>(
    g: *mut refgov_governor,
) -> Result<&'a mut refgov_governor, refgov_status> {
    // SAFETY: as handle(); the C contract gives exclusive access during the call.
    unsafe { handle(g) }?;
    Ok(unsafe { &mut *g })
}

/// Bytes the handle takes at the start of an `refgov_open_in` buffer.
const fn handle_size() -> usize {
    let s = core::mem::size_of::<refgov_governor>();
    s.div_ceil(arena::ALIGN) * arena::ALIGN
}

/// The ABI version this library implements (`REFGOV_ABI_VERSION` of its header).
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub extern "C" fn refgov_abi_version() -> u32 {
    REFGOV_ABI_VERSION
}

/// `REFGOV_OK` if the library implements ABI `expected` (pass `REFGOV_ABI_VERSION`), else
/// `REFGOV_ERR_ABI`: a program built against another header must not call in.
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub extern "C" fn refgov_check_abi(expected: u32) -> refgov_status {
    if expected == REFGOV_ABI_VERSION {
        REFGOV_OK
    } else {
        REFGOV_ERR_ABI
    }
}

/// Validates the bundle and builds its governor on the heap (all allocation happens here,
/// none in later steps). On success `*out` is the governor (free it with `refgov_close`);
/// on any error `*out` is NULL and the status says what is wrong with the bundle.
///
/// # Safety
/// `bundle` points to `len` readable bytes; `out` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn refgov_open(
    bundle: *const u8,
    len: usize,
    out: *mut *mut refgov_governor,
) -> refgov_status {
    if out.is_null() {
        return REFGOV_ERR_NULL;
    }
    // SAFETY: out is non-null and writable.
    unsafe { out.write(core::ptr::null_mut()) };
    guard(|| {
        // SAFETY: the caller's contract.
        let h = unsafe { bundle_bytes(bundle, len) }.and_then(|b| load_handle(b, false));
        match h {
            Ok(h) => {
                // SAFETY: out is non-null and writable.
                unsafe { out.write(Box::into_raw(Box::new(h))) };
                REFGOV_OK
            }
            Err(s) => s,
        }
    })
}

/// Releases a governor from `refgov_open`. NULL is fine; a governor from `refgov_open_in`
/// is left alone (release its memory instead).
///
/// # Safety
/// `g` is NULL or a governor from `refgov_open` not yet closed.
#[no_mangle]
pub unsafe extern "C" fn refgov_close(g: *mut refgov_governor) {
    // SAFETY: the caller's contract is close_entry's.
    let _ = guard(|| unsafe { close_entry(g) });
}

/// The body of `refgov_close` (dropping the governor's buffers), proven panic-free as
/// [`step_entry`].
///
/// # Safety
/// As `refgov_close`.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
unsafe fn close_entry(g: *mut refgov_governor) -> refgov_status {
    // SAFETY: the caller's contract.
    let Ok(h) = (unsafe { handle_mut(g) }) else {
        return REFGOV_OK;
    };
    if h.in_arena {
        return REFGOV_OK;
    }
    h.magic = 0;
    // SAFETY: made by Box::into_raw in refgov_open, not closed before (magic was set).
    drop(unsafe { Box::from_raw(g) });
    REFGOV_OK
}

/// Bytes of memory `refgov_open_in` needs for this bundle (aligned to
/// `REFGOV_WORKSPACE_ALIGN`), 0 for a NULL or bad bundle. Deterministic: the same bundle gives
/// the same size with the same library build. (Measuring allocates and frees on the heap;
/// call it on a host, or once at start-up.)
///
/// # Safety
/// `bundle` points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn refgov_workspace_size(bundle: *const u8, len: usize) -> usize {
    catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the caller's contract.
        let Ok(bytes) = (unsafe { bundle_bytes(bundle, len) }) else {
            return 0;
        };
        let (result, tally) = arena::measure(|| load_handle(bytes, true).is_ok());
        if result {
            handle_size().saturating_add(tally)
        } else {
            0
        }
    }))
    .unwrap_or(0)
}

/// Validates the bundle and builds its governor inside `mem` (`mem_len` bytes, aligned to
/// `REFGOV_WORKSPACE_ALIGN`, at least `refgov_workspace_size(bundle, len)`). Nothing is
/// allocated: the governor, its buffers and every temporary of the construction live in
/// `mem`, which the caller owns; release the governor by releasing `mem` (do not call
/// `refgov_close`; it ignores such a governor). `mem` must stay valid and unmoved while the
/// governor is used. `*out` is the governor (at the start of `mem`), NULL on any error.
///
/// # Safety
/// `mem` is NULL or `mem_len` writable bytes not used otherwise while the governor lives;
/// `bundle` points to `len` readable bytes; `out` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn refgov_open_in(
    mem: *mut c_void,
    mem_len: usize,
    bundle: *const u8,
    len: usize,
    out: *mut *mut refgov_governor,
) -> refgov_status {
    if out.is_null() {
        return REFGOV_ERR_NULL;
    }
    // SAFETY: out is non-null and writable.
    unsafe { out.write(core::ptr::null_mut()) };
    if mem.is_null() {
        return REFGOV_ERR_NULL;
    }
    if (mem as usize) % arena::ALIGN != 0 {
        return REFGOV_ERR_MISALIGNED;
    }
    if mem_len <= handle_size() || mem_len > isize::MAX as usize {
        return REFGOV_ERR_WORKSPACE_TOO_SMALL;
    }
    guard(|| {
        // SAFETY: the caller's contract.
        let bytes = match unsafe { bundle_bytes(bundle, len) } {
            Ok(b) => b,
            Err(s) => return s,
        };
        let start = mem as usize + handle_size();
        let (built, _) = arena::within(start, mem_len - handle_size(), || {
            match load_handle(bytes, true) {
                // A spill means the buffer was too small: drop what was built while the
                // arena is still active, so arena blocks are ignored and spilled ones freed.
                Ok(h) if arena::spilled() => {
                    drop(h);
                    Err(REFGOV_ERR_WORKSPACE_TOO_SMALL)
                }
                // A bad bundle is reported as such, spill or not (its temporaries were
                // dropped inside load, with the arena active).
                other => other,
            }
        });
        let h = match built {
            Ok(h) => h,
            Err(s) => return s,
        };
        let g = mem.cast::<refgov_governor>();
        // SAFETY: mem is aligned (checked above, ALIGN >= the handle's alignment) and holds
        // handle_size() bytes before the arena.
        unsafe { g.write(h) };
        // SAFETY: out is non-null and writable.
        unsafe { out.write(g) };
        REFGOV_OK
    })
}

/// The state length `n` that `refgov_step` expects (0 for NULL or a bad handle).
///
/// # Safety
/// `g` is NULL or a governor.
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn refgov_state_len(g: *const refgov_governor) -> usize {
    // SAFETY: the caller's contract.
    match unsafe { handle(g) } {
        Ok(h) => h.gov.n(),
        Err(_) => 0,
    }
}

/// The governor kind (`REFGOV_KIND_SCALAR` or `REFGOV_KIND_COMMAND`; 0 for NULL).
///
/// # Safety
/// `g` is NULL or a governor.
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn refgov_kind(g: *const refgov_governor) -> i32 {
    // SAFETY: the caller's contract.
    match unsafe { handle(g) } {
        Ok(h) => match h.gov.kind() {
            Kind::Scalar => REFGOV_KIND_SCALAR,
            Kind::Command => REFGOV_KIND_COMMAND,
        },
        Err(_) => 0,
    }
}

/// The precision the step computes in (`REFGOV_PRECISION_F64`: `refgov_step`;
/// `REFGOV_PRECISION_F32`: `refgov_step_f32`; 0 for NULL).
///
/// # Safety
/// `g` is NULL or a governor.
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn refgov_precision(g: *const refgov_governor) -> i32 {
    // SAFETY: the caller's contract.
    match unsafe { handle(g) } {
        Ok(h) => match h.gov.precision() {
            Precision::F64 => REFGOV_PRECISION_F64,
            Precision::F32 => REFGOV_PRECISION_F32,
        },
        Err(_) => 0,
    }
}

/// The design ID (32 lowercase hex digits, as `refgov design` prints it); "" for NULL or a bad
/// handle. The string lives as long as the governor.
///
/// # Safety
/// `g` is NULL or a governor.
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn refgov_design_id(g: *const refgov_governor) -> *const c_char {
    // SAFETY: the caller's contract.
    match unsafe { handle(g) } {
        Ok(h) => h.id.as_ptr().cast(),
        Err(_) => c"".as_ptr(),
    }
}

/// What `refgov_step` and `refgov_step_f32` differ in: the state's scalar type, the decision
/// struct, which governors the function steps, and the core's step for them.
trait StepReal: Copy {
    /// The decision the C caller gets.
    type Decision: Copy;
    /// The precision of the governors this step function runs (else `REFGOV_ERR_PRECISION`).
    const PRECISION: Precision;
    /// The core's step; `x` empty (NULL or a wrong length) gives its invalid-input answer.
    fn step(gov: &mut AnyGovernor, x: &[Self], r_star: Self) -> Self::Decision;
    /// The decision's status code.
    fn status(d: &Self::Decision) -> i32;
}

impl StepReal for f64 {
    type Decision = refgov_decision;
    const PRECISION: Precision = Precision::F64;
    #[inline(always)]
    fn step(gov: &mut AnyGovernor, x: &[f64], r_star: f64) -> refgov_decision {
        // AnyGovernor::step's dispatch, so that the scalar path's proof does not depend on
        // the command governor's (each kind's step is the core's, see bundle::step_scalar).
        match gov {
            AnyGovernor::Scalar(g) => bundle::step_scalar(g, x, r_star).into(),
            AnyGovernor::ScalarF32(g, buf) => bundle::step_scalar_f32(g, buf, x, r_star).into(),
            AnyGovernor::Command(g) => step_command(g, x, r_star),
        }
    }
    fn status(d: &refgov_decision) -> i32 {
        d.status
    }
}

impl StepReal for f32 {
    type Decision = refgov_decision_f32;
    const PRECISION: Precision = Precision::F32;
    #[inline(always)]
    fn step(gov: &mut AnyGovernor, x: &[f32], r_star: f32) -> refgov_decision_f32 {
        let s = gov.step_f32(x, r_star);
        refgov_decision_f32 {
            r: s.r,
            alpha: s.alpha,
            r_opt: s.r_opt,
            status: s.status,
            guarantee: s.guarantee,
        }
    }
    fn status(d: &refgov_decision_f32) -> i32 {
        d.status
    }
}

/// The command governor's step (the core's [`bundle::step_command`]): proven panic-free by
/// `--features no-panic` (docs/capi.md "Panics"), so the step bodies call it directly.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
fn step_command(g: &mut CommandGovernor, x: &[f64], r_star: f64) -> refgov_decision {
    bundle::step_command(g, x, r_star).into()
}

/// The command governor's reset, proven as [`step_command`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
fn reset_command(g: &mut CommandGovernor, r0: f64) -> bool {
    g.reset(r0).is_ok()
}

/// The one body of `refgov_step` and `refgov_step_f32` (their documentation says what it
/// does with every input). `--features no-panic` proves at link time that it cannot panic.
///
/// # Safety
/// As `refgov_step`, with `x` pointing to `n` values of `T`.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
unsafe fn step_entry<T: StepReal>(
    g: *mut refgov_governor,
    x: *const T,
    n: usize,
    r_star: T,
    out: *mut T::Decision,
) -> refgov_status {
    // SAFETY: the caller's contract.
    let h = match unsafe { handle_mut(g) } {
        Ok(h) => h,
        Err(s) => return s,
    };
    if out.is_null() {
        return REFGOV_ERR_NULL;
    }
    if h.gov.precision() != T::PRECISION {
        return REFGOV_ERR_PRECISION;
    }
    let length_ok = n == h.gov.n();
    let x_null = x.is_null();
    let x: &[T] = if x_null || !length_ok {
        // The core's own invalid-input answer: the held reference.
        &[]
    } else {
        // SAFETY: non-null, n values readable by the caller's contract; n equals the
        // governor's state length, far below isize::MAX / size_of::<T>().
        unsafe { core::slice::from_raw_parts(x, n) }
    };
    let d = T::step(&mut h.gov, x, r_star);
    // SAFETY: out is non-null and writable.
    unsafe { out.write(d) };
    if x_null {
        REFGOV_ERR_NULL
    } else if !length_ok {
        REFGOV_ERR_LENGTH
    } else if T::status(&d) == INVALID_INPUT_STATUS {
        REFGOV_ERR_INVALID_INPUT
    } else {
        REFGOV_OK
    }
}

/// One governor step for the closed-loop state `x` (`n` entries, `n == refgov_state_len(g)`)
/// and the original reference `r_star` [m]. Never allocates.
///
/// Whenever `g` and `out` are valid, `*out` is written with a finite decision: with
/// `REFGOV_OK` the governor's answer; with `REFGOV_ERR_NULL` (x NULL), `REFGOV_ERR_LENGTH`
/// (wrong n) or `REFGOV_ERR_INVALID_INPUT` (a non-finite or huge entry or r_star) the held
/// safe reference with decision status 2 (invalid input), exactly as the Rust and Python step
/// answer a bad state. With `REFGOV_ERR_PRECISION` (an f32 bundle: use `refgov_step_f32`),
/// a NULL `g` or `out`, or a bad handle, `*out` is not touched.
///
/// # Safety
/// `g` is NULL or a governor used by no other thread during the call; `x` is NULL or points
/// to `n` readable doubles; `out` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn refgov_step(
    g: *mut refgov_governor,
    x: *const f64,
    n: usize,
    r_star: f64,
    out: *mut refgov_decision,
) -> refgov_status {
    // SAFETY: the caller's contract is step_entry's.
    guard(|| unsafe { step_entry(g, x, n, r_star, out) })
}

/// One single-precision step (bundles written with `refgov design --precision f32`), fields
/// and statuses as `refgov_step`. The state must lie in the box the bundle's rows are
/// certified for (docs/precision.md): an entry outside it is invalid input like a NaN
/// (`REFGOV_ERR_INVALID_INPUT`, the held reference, decision status 2). A governor of the
/// other precision gives `REFGOV_ERR_PRECISION` and `*out` is not touched. Never allocates.
///
/// # Safety
/// As `refgov_step`, with `x` pointing to `n` floats.
#[no_mangle]
pub unsafe extern "C" fn refgov_step_f32(
    g: *mut refgov_governor,
    x: *const f32,
    n: usize,
    r_star: f32,
    out: *mut refgov_decision_f32,
) -> refgov_status {
    // SAFETY: the caller's contract is step_entry's.
    guard(|| unsafe { step_entry(g, x, n, r_star, out) })
}

/// Forgets the past: the held reference becomes `r0` [m] (finite, else
/// `REFGOV_ERR_INVALID_INPUT` and nothing changes). Never allocates.
///
/// # Safety
/// `g` is NULL or a governor used by no other thread during the call.
#[no_mangle]
pub unsafe extern "C" fn refgov_reset(g: *mut refgov_governor, r0: f64) -> refgov_status {
    // SAFETY: the caller's contract is reset_entry's.
    guard(|| unsafe { reset_entry(g, r0) })
}

/// The body of `refgov_reset`, proven panic-free as [`step_entry`].
///
/// # Safety
/// As `refgov_reset`.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
unsafe fn reset_entry(g: *mut refgov_governor, r0: f64) -> refgov_status {
    // SAFETY: the caller's contract.
    let h = match unsafe { handle_mut(g) } {
        Ok(h) => h,
        Err(s) => return s,
    };
    // AnyGovernor::reset's dispatch, split by kind as in the step.
    let ok = match &mut h.gov {
        AnyGovernor::Scalar(g) => g.reset(r0).is_ok(),
        AnyGovernor::ScalarF32(g, _) => bundle::reset_scalar_f32(g, r0).is_ok(),
        AnyGovernor::Command(g) => reset_command(g, r0),
    };
    if ok {
        REFGOV_OK
    } else {
        REFGOV_ERR_INVALID_INPUT
    }
}

/// Runs a deliberate panic through the guard every entry point uses and returns what the
/// guard made of it: `REFGOV_ERR_PANIC` on a build whose panics unwind (a panic=abort build
/// of the library would abort here instead: use it to check a target's toolchain).
#[no_mangle]
pub extern "C" fn refgov_selftest_panic() -> refgov_status {
    // Silence the default hook's message for this deliberate panic only.
    guard(|| std::panic::resume_unwind(Box::new("refgov_selftest_panic")))
}
