//! Status codes of the C API: `REFGOV_OK` (0) or a nonzero code naming what is wrong.
//!
//! A plain `int32_t` with named constants rather than a C enum: a C caller can pass any
//! integer to `refgov_status_str`, and an out-of-range value of a Rust enum would be undefined
//! behaviour. Codes never change meaning within an ABI version; bundle problems (one code per
//! kind of `BundleError`) start at 20.

use core::ffi::c_char;

/// What an entry point did: `REFGOV_OK` (0) or a nonzero error code.
pub type refgov_status = i32;

/// Ok.
pub const REFGOV_OK: refgov_status = 0;

/// A required pointer argument is NULL.
pub const REFGOV_ERR_NULL: refgov_status = 1;

/// The governor handle is not an open governor.
pub const REFGOV_ERR_BAD_HANDLE: refgov_status = 2;

/// The state length n differs from refgov_state_len.
pub const REFGOV_ERR_LENGTH: refgov_status = 3;

/// A state entry, r_star or r0 is non-finite or huge; the held reference was kept.
pub const REFGOV_ERR_INVALID_INPUT: refgov_status = 4;

/// Wrong precision: use refgov_step for f64 bundles, refgov_step_f32 for f32 bundles.
pub const REFGOV_ERR_PRECISION: refgov_status = 5;

/// The memory given to refgov_open_in is smaller than refgov_workspace_size.
pub const REFGOV_ERR_WORKSPACE_TOO_SMALL: refgov_status = 6;

/// The memory given to refgov_open_in is not aligned to REFGOV_WORKSPACE_ALIGN.
pub const REFGOV_ERR_MISALIGNED: refgov_status = 7;

/// The program was built against another ABI version of refgov.h.
pub const REFGOV_ERR_ABI: refgov_status = 8;

/// Internal error: a panic was caught at the C boundary.
pub const REFGOV_ERR_PANIC: refgov_status = 9;

/// Bundle too short: fewer bytes than the header and trailer.
pub const REFGOV_ERR_BUNDLE_TOO_SHORT: refgov_status = 20;

/// Not a refgov design bundle (bad magic number).
pub const REFGOV_ERR_BUNDLE_MAGIC: refgov_status = 21;

/// Bundle format version not supported by this library.
pub const REFGOV_ERR_BUNDLE_VERSION: refgov_status = 22;

/// Bundle length differs from the length in its header (truncated or padded).
pub const REFGOV_ERR_BUNDLE_LENGTH: refgov_status = 23;

/// Bundle CRC-32C mismatch (corrupted).
pub const REFGOV_ERR_BUNDLE_CRC: refgov_status = 24;

/// Bundle: unknown governor kind.
pub const REFGOV_ERR_BUNDLE_KIND: refgov_status = 25;

/// Bundle: unknown precision code.
pub const REFGOV_ERR_BUNDLE_PRECISION: refgov_status = 26;

/// Bundle: broken section layout.
pub const REFGOV_ERR_BUNDLE_SECTION: refgov_status = 27;

/// Bundle: a section the governor needs is missing.
pub const REFGOV_ERR_BUNDLE_MISSING: refgov_status = 28;

/// Bundle: a dimension is zero, too large or inconsistent.
pub const REFGOV_ERR_BUNDLE_DIMENSION: refgov_status = 29;

/// Bundle: an array holds a non-finite or huge value.
pub const REFGOV_ERR_BUNDLE_NON_FINITE: refgov_status = 30;

/// Bundle: a limit is not positive and finite.
pub const REFGOV_ERR_BUNDLE_LIMIT: refgov_status = 31;

/// Bundle: an option is out of range.
pub const REFGOV_ERR_BUNDLE_OPTION: refgov_status = 32;

/// Bundle: malformed provenance text.
pub const REFGOV_ERR_BUNDLE_PROVENANCE: refgov_status = 33;

/// Bundle: the design ID does not match the contents.
pub const REFGOV_ERR_BUNDLE_DESIGN_ID: refgov_status = 34;

/// Bundle: the closed loop is not stable.
pub const REFGOV_ERR_BUNDLE_UNSTABLE: refgov_status = 35;

/// Bundle: valid, but this library cannot run it.
pub const REFGOV_ERR_BUNDLE_UNSUPPORTED: refgov_status = 36;

/// Bundle: the governor's constructor refused the design data.
pub const REFGOV_ERR_BUNDLE_DESIGN: refgov_status = 37;

/// Every status code, in order (for tests and tools).
pub const ALL_STATUSES: [refgov_status; 28] = [
    REFGOV_OK,
    REFGOV_ERR_NULL,
    REFGOV_ERR_BAD_HANDLE,
    REFGOV_ERR_LENGTH,
    REFGOV_ERR_INVALID_INPUT,
    REFGOV_ERR_PRECISION,
    REFGOV_ERR_WORKSPACE_TOO_SMALL,
    REFGOV_ERR_MISALIGNED,
    REFGOV_ERR_ABI,
    REFGOV_ERR_PANIC,
    REFGOV_ERR_BUNDLE_TOO_SHORT,
    REFGOV_ERR_BUNDLE_MAGIC,
    REFGOV_ERR_BUNDLE_VERSION,
    REFGOV_ERR_BUNDLE_LENGTH,
    REFGOV_ERR_BUNDLE_CRC,
    REFGOV_ERR_BUNDLE_KIND,
    REFGOV_ERR_BUNDLE_PRECISION,
    REFGOV_ERR_BUNDLE_SECTION,
    REFGOV_ERR_BUNDLE_MISSING,
    REFGOV_ERR_BUNDLE_DIMENSION,
    REFGOV_ERR_BUNDLE_NON_FINITE,
    REFGOV_ERR_BUNDLE_LIMIT,
    REFGOV_ERR_BUNDLE_OPTION,
    REFGOV_ERR_BUNDLE_PROVENANCE,
    REFGOV_ERR_BUNDLE_DESIGN_ID,
    REFGOV_ERR_BUNDLE_UNSTABLE,
    REFGOV_ERR_BUNDLE_UNSUPPORTED,
    REFGOV_ERR_BUNDLE_DESIGN,
];

/// A static, NUL-terminated description of a status ("unknown refgov status" for a code this
/// library does not define). Never NULL; the string must not be freed.
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub extern "C" fn refgov_status_str(s: refgov_status) -> *const c_char {
    let text: &'static core::ffi::CStr = match s {
        REFGOV_OK => c"ok",
        REFGOV_ERR_NULL => c"a required pointer argument is NULL",
        REFGOV_ERR_BAD_HANDLE => c"the governor handle is not an open governor",
        REFGOV_ERR_LENGTH => c"the state length n differs from refgov_state_len",
        REFGOV_ERR_INVALID_INPUT => {
            c"a state entry, r_star or r0 is non-finite or huge; the held reference was kept"
        }
        REFGOV_ERR_PRECISION => {
            c"wrong precision: use refgov_step for f64 bundles, refgov_step_f32 for f32 bundles"
        }
        REFGOV_ERR_WORKSPACE_TOO_SMALL => {
            c"the memory given to refgov_open_in is smaller than refgov_workspace_size"
        }
        REFGOV_ERR_MISALIGNED => {
            c"the memory given to refgov_open_in is not aligned to REFGOV_WORKSPACE_ALIGN"
        }
        REFGOV_ERR_ABI => c"the program was built against another ABI version of refgov.h",
        REFGOV_ERR_PANIC => c"internal error: a panic was caught at the C boundary",
        REFGOV_ERR_BUNDLE_TOO_SHORT => c"bundle too short: fewer bytes than the header and trailer",
        REFGOV_ERR_BUNDLE_MAGIC => c"not a refgov design bundle (bad magic number)",
        REFGOV_ERR_BUNDLE_VERSION => c"bundle format version not supported by this library",
        REFGOV_ERR_BUNDLE_LENGTH => {
            c"bundle length differs from the length in its header (truncated or padded)"
        }
        REFGOV_ERR_BUNDLE_CRC => c"bundle CRC-32C mismatch (corrupted)",
        REFGOV_ERR_BUNDLE_KIND => c"bundle: unknown governor kind",
        REFGOV_ERR_BUNDLE_PRECISION => c"bundle: unknown precision code",
        REFGOV_ERR_BUNDLE_SECTION => c"bundle: broken section layout",
        REFGOV_ERR_BUNDLE_MISSING => c"bundle: a section the governor needs is missing",
        REFGOV_ERR_BUNDLE_DIMENSION => c"bundle: a dimension is zero, too large or inconsistent",
        REFGOV_ERR_BUNDLE_NON_FINITE => c"bundle: an array holds a non-finite or huge value",
        REFGOV_ERR_BUNDLE_LIMIT => c"bundle: a limit is not positive and finite",
        REFGOV_ERR_BUNDLE_OPTION => c"bundle: an option is out of range",
        REFGOV_ERR_BUNDLE_PROVENANCE => c"bundle: malformed provenance text",
        REFGOV_ERR_BUNDLE_DESIGN_ID => c"bundle: the design ID does not match the contents",
        REFGOV_ERR_BUNDLE_UNSTABLE => c"bundle: the closed loop is not stable",
        REFGOV_ERR_BUNDLE_UNSUPPORTED => c"bundle: valid, but this library cannot run it",
        REFGOV_ERR_BUNDLE_DESIGN => c"bundle: the governor's constructor refused the design data",
        _ => c"unknown refgov status",
    };
    text.as_ptr()
}
