//! The design bundle: one binary file that carries a designed governor to any runtime.
//!
//! The format is defined here once; Python writes it through the binding and every runtime
//! (the C ABI, the standalone runner, firmware) reads it through [`parse`] / [`load`].
//!
//! Layout (all integers and reals little-endian; docs/deploy.md has the full table):
//!
//! ```text
//! offset size  field
//!      0    8  magic b"RGOVBNDL"
//!      8    2  format version (u16, = FORMAT_VERSION)
//!     10    1  precision (u8: 1 f64, 2 f32) - the type of every real array
//!     11    1  kind (u8: 1 scalar governor, 2 command governor)
//!     12    4  total length in bytes, CRC trailer included (u32)
//!     16    4  n: closed-loop states (u32)
//!     20    4  rows: admissible-set rows (scalar) / hinge rows (command) (u32)
//!     24    4  nz: decision variables (command; 0 for scalar) (u32)
//!     28    4  horizon: prediction horizon (scalar; 0 for command) (u32)
//!     32    4  number of sections (u32)
//!     36    4  reserved, 0
//!     40   16  design ID: SHA-256 (first 16 bytes) of the decision-relevant contents
//!     56    .  sections, each: tag (u16), element type (u8), 0 (u8), count (u32),
//!              count elements, zero padding to a multiple of 8 bytes
//!  len-4    4  CRC-32C (Castagnoli) of bytes [0, len-4)
//! ```
//!
//! The design ID hashes the kind, the precision, the dimensions and every section except the
//! provenance, so two bundles with the same ID make the same decisions whatever refgov version
//! or comment wrote them. The CRC covers every byte.
//!
//! [`parse`] needs neither `std` nor allocation: it checks magic, version, length, CRC, the
//! section layout, every dimension, every option code, finiteness, positive limits and the
//! design ID, and returns a [`View`] that reads the arrays in place (no alignment needed).
//! [`load`] additionally checks that the closed loop is stable and then builds the governor.

mod load;
mod write;

pub use load::{
    certified_rows, check, check_data, command_data, command_options, command_status, load,
    reset_scalar_f32, scalar_options, spectral_radius, step_command, step_scalar, step_scalar_f32,
    AnyGovernor, Loaded, Step, StepF32, MAX_SPECTRAL_RADIUS,
};
pub use write::{
    write_command, write_command_certified, write_scalar, write_scalar_f32, write_scalar_f32_with,
    write_scalar_with, CommandDesign, LoopBlocks, ScalarDesign,
};

use core::fmt;

use crc::{Crc, CRC_32_ISCSI};
use sha2::{Digest, Sha256};

use crate::error::Error;

/// The first eight bytes of every bundle.
pub const MAGIC: [u8; 8] = *b"RGOVBNDL";
/// The format version this code writes and reads.
pub const FORMAT_VERSION: u16 = 1;
/// Size of the fixed header in bytes.
pub const HEADER_LEN: usize = 56;
/// Size of the CRC trailer in bytes.
pub const TRAILER_LEN: usize = 4;

const CRC32C: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// CRC-32C (Castagnoli, the iSCSI polynomial) of `bytes`.
pub fn crc32c(bytes: &[u8]) -> u32 {
    CRC32C.checksum(bytes)
}

/// Which governor a bundle holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// The scalar reference governor of the paper ([`crate::Governor`]).
    Scalar = 1,
    /// The planned command governor ([`crate::command::CommandGovernor`]).
    Command = 2,
}

/// The floating-point type every real array of a bundle is stored in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Precision {
    /// IEEE 754 binary64.
    F64 = 1,
    /// IEEE 754 binary32, for single-precision FPUs.
    F32 = 2,
}

impl Precision {
    /// Bytes per real.
    pub fn size(self) -> usize {
        match self {
            Precision::F64 => 8,
            Precision::F32 => 4,
        }
    }

    /// `"f64"` or `"f32"`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}

impl Kind {
    /// `"scalar"` or `"command"`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Scalar => "scalar",
            Kind::Command => "command",
        }
    }
}

/// The design ID: the first 16 bytes of a SHA-256 of the decision-relevant contents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DesignId(pub [u8; 16]);

impl DesignId {
    /// Lowercase hex, 32 characters, followed by a NUL (ready to hand to C).
    pub fn hex(&self) -> [u8; 33] {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        let mut out = [0u8; 33];
        for (i, b) in self.0.iter().enumerate() {
            out[2 * i] = DIGITS[usize::from(b >> 4)];
            out[2 * i + 1] = DIGITS[usize::from(b & 15)];
        }
        out
    }
}

impl fmt::Display for DesignId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let hex = self.hex();
        // The hex digits are ASCII by construction.
        f.write_str(core::str::from_utf8(&hex[..32]).unwrap_or("?"))
    }
}

/// What is wrong with a bundle. Every variant names the problem.
#[derive(Debug, Clone, PartialEq)]
pub enum BundleError {
    /// Fewer bytes than the fixed header and trailer.
    TooShort {
        /// Bytes given.
        len: usize,
    },
    /// The first eight bytes are not [`MAGIC`]: not a refgov bundle.
    BadMagic,
    /// A format version this code does not read.
    Version {
        /// The version in the file.
        found: u16,
    },
    /// The length in the header differs from the number of bytes given (truncated or padded).
    Length {
        /// Length the header declares.
        declared: usize,
        /// Bytes given.
        actual: usize,
    },
    /// The CRC-32C does not match: the bytes were corrupted.
    Crc {
        /// CRC in the trailer.
        stored: u32,
        /// CRC of the contents.
        computed: u32,
    },
    /// An unknown governor kind code.
    Kind(u8),
    /// An unknown precision code.
    Precision(u8),
    /// The section layout is broken; the text says how.
    Section(&'static str),
    /// A section the kind needs is missing (its name).
    Missing(&'static str),
    /// A dimension is zero, too large, or disagrees with an array (its name).
    Dimension(&'static str),
    /// An array holds NaN, an infinity or a magnitude above [`crate::INPUT_LIMIT`] (its name).
    NonFinite(&'static str),
    /// A limit is not positive (its name).
    Limit(&'static str),
    /// An option code or value is out of range (its name).
    Option(&'static str),
    /// The provenance text is malformed.
    Provenance(&'static str),
    /// The design ID does not match the contents.
    DesignId,
    /// The closed loop is not stable: spectral radius of A (NaN when it could not be
    /// computed) is not below 1.
    Unstable {
        /// The spectral radius of the closed-loop A.
        radius: f64,
    },
    /// Valid, but this build cannot run it (e.g. an f32 bundle before the f32 step exists).
    Unsupported(&'static str),
    /// The governor's own constructor refused the data.
    Design(Error),
}

impl fmt::Display for BundleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BundleError::TooShort { len } => write!(
                f,
                "bundle too short: {len} bytes, a bundle has at least {}",
                HEADER_LEN + TRAILER_LEN
            ),
            BundleError::BadMagic => f.write_str("not a refgov design bundle (bad magic number)"),
            BundleError::Version { found } => write!(
                f,
                "bundle format version {found} is not supported (this build reads {FORMAT_VERSION})"
            ),
            BundleError::Length { declared, actual } => write!(
                f,
                "bundle length: header declares {declared} bytes, got {actual} (truncated or padded)"
            ),
            BundleError::Crc { stored, computed } => write!(
                f,
                "bundle CRC-32C mismatch: stored {stored:08x}, computed {computed:08x} (corrupted)"
            ),
            BundleError::Kind(k) => write!(f, "unknown governor kind code {k}"),
            BundleError::Precision(p) => write!(f, "unknown precision code {p}"),
            BundleError::Section(why) => write!(f, "bundle sections: {why}"),
            BundleError::Missing(name) => write!(f, "bundle lacks the section {name}"),
            BundleError::Dimension(name) => write!(f, "{name}: wrong or inconsistent dimension"),
            BundleError::NonFinite(name) => {
                write!(f, "{name}: contains a non-finite or huge value")
            }
            BundleError::Limit(name) => write!(f, "{name}: must be positive and finite"),
            BundleError::Option(name) => write!(f, "{name}: option out of range"),
            BundleError::Provenance(why) => write!(f, "provenance: {why}"),
            BundleError::DesignId => f.write_str("design ID does not match the contents"),
            BundleError::Unstable { radius } if radius.is_nan() => {
                f.write_str("closed loop: spectral radius of A could not be computed")
            }
            BundleError::Unstable { radius } => write!(
                f,
                "closed loop is not stable: spectral radius of A is {radius}, must be below 1"
            ),
            BundleError::Unsupported(why) => write!(f, "unsupported bundle: {why}"),
            BundleError::Design(err) => write!(f, "design: {err}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for BundleError {}

impl From<Error> for BundleError {
    fn from(err: Error) -> Self {
        BundleError::Design(err)
    }
}

/// Element types of a section.
pub mod ty {
    /// Reals in the bundle's precision (binary64 or binary32).
    pub const REAL: u8 = 1;
    /// Unsigned 32-bit integers.
    pub const U32: u8 = 2;
    /// Signed 64-bit integers.
    pub const I64: u8 = 3;
    /// UTF-8 text (count = bytes).
    pub const TEXT: u8 = 4;
}

/// Section tags. Every tag a kind does not list is refused.
pub mod tag {
    /// Closed-loop A, n x n row-major (both kinds: the stability check needs it).
    pub const A: u16 = 1;
    /// Closed-loop B (n); scalar: required, command: optional.
    pub const B: u16 = 2;
    /// Output row C (n); scalar: required, command: optional.
    pub const C: u16 = 3;
    /// `[u_lim]`: the controller output limit [N].
    pub const LIMITS: u16 = 4;
    /// `[ts]`: the sample period [s].
    pub const SAMPLE: u16 = 5;
    /// `key=value` lines (UTF-8): refgov version, design parameters, units. Not hashed.
    pub const PROVENANCE: u16 = 6;
    /// Scalar: admissible-set rows h (rows x n).
    pub const H: u16 = 10;
    /// Scalar: g (rows).
    pub const G: u16 = 11;
    /// Scalar: m (rows), positive.
    pub const M: u16 = 12;
    /// Scalar: weights on the predicted errors (horizon); absent: all ones.
    pub const WEIGHTS: u16 = 13;
    /// Scalar: `[horizon, rbar rule, alpha rule, fallback, current_rows]` (u32).
    pub const OPTIONS: u16 = 14;
    /// Scalar: `[beta, r0]` (reals).
    pub const OPTIONS_REAL: u16 = 15;
    /// Scalar, f32 bundles (required there, refused in f64 ones): the certified state box
    /// `|x_j| <= X_j` (n), positive. The rows of an f32 bundle are the certified ones
    /// (normalized: g = +-1 or 0, m tightened; docs/precision.md).
    pub const X_BOX: u16 = 16;
    /// Command: cost Hessian (nz x nz).
    pub const CMD_H: u16 = 20;
    /// Command: cost gradient state gain (nz x n).
    pub const FX: u16 = 21;
    /// Command: cost gradient reference gain (nz).
    pub const FR: u16 = 22;
    /// Command: hinge rows (rows x nz).
    pub const CMD_A: u16 = 23;
    /// Command: hinge right-hand side constant (rows).
    pub const B0: u16 = 24;
    /// Command: hinge right-hand side state gain (rows x n).
    pub const BX: u16 = 25;
    /// Command: hinge right-hand side reference gain (rows).
    pub const BR: u16 = 26;
    /// Command: hinge weights (rows).
    pub const MU: u16 = 27;
    /// Command: deadline sample of each row, -1 for none (i64, rows); optional, with MU_LATE.
    pub const STEP_OF: u16 = 28;
    /// Command: late weights of the deadline rows (rows); optional, with STEP_OF.
    pub const MU_LATE: u16 = 29;
    /// Command: constraint output row L (n), `u = L x + d r`.
    pub const L: u16 = 30;
    /// Command: `[d, r0, deadline_tol]` (reals).
    pub const CMD_REAL: u16 = 31;
    /// Command: `[max_iter, line_search, shift, deadline_grow, deadline_hold]` (u32).
    pub const CMD_OPTIONS: u16 = 32;
    /// Command, certification (optional; tags 33 to 45 all or none, see
    /// [`crate::command::CheckData`]): the model's A (n x n).
    pub const CHK_A: u16 = 33;
    /// Certification: the model's B (n).
    pub const CHK_B: u16 = 34;
    /// Certification: constrained outputs' state coefficients cz (p x n).
    pub const CZ: u16 = 35;
    /// Certification: constrained outputs' reference coefficients dz (p); its count is p.
    pub const DZ: u16 = 36;
    /// Certification: constrained outputs' original-reference coefficients ez (p).
    pub const EZ: u16 = 37;
    /// Certification: lower limits (p).
    pub const LO: u16 = 38;
    /// Certification: upper limits (p).
    pub const HI: u16 = 39;
    /// Certification: per horizon sample, the decision variable holding its controller
    /// output (u32, N: the horizon); each below nz.
    pub const BLOCK_OF: u16 = 40;
    /// Certification: terminal rows' state part th (rows_T x n).
    pub const TH: u16 = 41;
    /// Certification: terminal rows' reference part tg (rows_T); its count is rows_T.
    pub const TG: u16 = 42;
    /// Certification: terminal rows' right-hand side tm (rows_T).
    pub const TM: u16 = 43;
    /// Certification: terminal rows' original-reference part te (rows_T).
    pub const TE: u16 = 44;
    /// Certification: `[tol, terminal_tol]` (reals), each in [0, 1e-3).
    pub const CHK_REAL: u16 = 45;
    /// The loop's blocks (either kind, optional; tags 46 to 52 all or none, see
    /// [`LoopBlocks`](super::LoopBlocks)): the controller's A_c (nc x nc).
    pub const CTRL_AC: u16 = 46;
    /// Loop blocks: the controller's B_c (nc, input `r - y`); its count is nc.
    pub const CTRL_BC: u16 = 47;
    /// Loop blocks: the controller's C_c (nc).
    pub const CTRL_CC: u16 = 48;
    /// Loop blocks: `[D_c]`, the controller's feedthrough.
    pub const CTRL_DC: u16 = 49;
    /// Loop blocks: the plant model's A_p (np x np).
    pub const PLANT_A: u16 = 50;
    /// Loop blocks: the plant model's B_p (np, input u); its count is np (np + nc = n).
    pub const PLANT_B: u16 = 51;
    /// Loop blocks: the plant model's measured output row C_p (np).
    pub const PLANT_C: u16 = 52;
    /// Command: the per-sample algorithm's code (u32, 1; optional: absent means 0, the
    /// penalty solver; see [`crate::command::CommandSolver`]).
    pub const CMD_SOLVER: u16 = 53;
    /// Command: the bounds solver's work budget per step in instructions (u32, 1; optional:
    /// absent means none, [`crate::command::NO_WORK_BUDGET`]; see
    /// [`crate::command::CommandOptions::work_budget`]).
    pub const CMD_WORK_BUDGET: u16 = 54;
}

/// The loop-block sections (all present or none).
const LOOP_TAGS: [u16; 7] = [
    tag::CTRL_AC,
    tag::CTRL_BC,
    tag::CTRL_CC,
    tag::CTRL_DC,
    tag::PLANT_A,
    tag::PLANT_B,
    tag::PLANT_C,
];

/// The certification sections of a command bundle (all present or none).
const CHECK_TAGS: [u16; 13] = [
    tag::CHK_A,
    tag::CHK_B,
    tag::CZ,
    tag::DZ,
    tag::EZ,
    tag::LO,
    tag::HI,
    tag::BLOCK_OF,
    tag::TH,
    tag::TG,
    tag::TM,
    tag::TE,
    tag::CHK_REAL,
];

/// Highest tag number + 1 (size of the section table a [`View`] keeps).
const TAGS: usize = 55;

// Every known tag indexes the section table (checked at compile time).
const _: () = {
    let mut i = 0;
    while i < SPECS.len() {
        assert!((SPECS[i].tag as usize) < TAGS);
        i += 1;
    }
};

/// One section's description: name, element type, which kinds use it and whether required.
struct Spec {
    tag: u16,
    name: &'static str,
    ty: u8,
    scalar: Use,
    command: Use,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Use {
    No,
    Optional,
    Required,
}

const SPECS: [Spec; 48] = {
    use Use::{No, Optional as Opt, Required as Req};
    const fn s(tag: u16, name: &'static str, ty: u8, scalar: Use, command: Use) -> Spec {
        Spec {
            tag,
            name,
            ty,
            scalar,
            command,
        }
    }
    [
        s(tag::A, "a", ty::REAL, Req, Req),
        s(tag::B, "b", ty::REAL, Req, Opt),
        s(tag::C, "c", ty::REAL, Req, Opt),
        s(tag::LIMITS, "limits", ty::REAL, Req, Req),
        s(tag::SAMPLE, "sample", ty::REAL, Req, Req),
        s(tag::PROVENANCE, "provenance", ty::TEXT, Opt, Opt),
        s(tag::H, "h", ty::REAL, Req, No),
        s(tag::G, "g", ty::REAL, Req, No),
        s(tag::M, "m", ty::REAL, Req, No),
        s(tag::WEIGHTS, "weights", ty::REAL, Opt, No),
        s(tag::OPTIONS, "options", ty::U32, Req, No),
        s(tag::OPTIONS_REAL, "options_real", ty::REAL, Req, No),
        s(tag::X_BOX, "x_box", ty::REAL, Opt, No),
        s(tag::CMD_H, "cmd_h", ty::REAL, No, Req),
        s(tag::FX, "fx", ty::REAL, No, Req),
        s(tag::FR, "fr", ty::REAL, No, Req),
        s(tag::CMD_A, "cmd_a", ty::REAL, No, Req),
        s(tag::B0, "b0", ty::REAL, No, Req),
        s(tag::BX, "bx", ty::REAL, No, Req),
        s(tag::BR, "br", ty::REAL, No, Req),
        s(tag::MU, "mu", ty::REAL, No, Req),
        s(tag::STEP_OF, "step_of", ty::I64, No, Opt),
        s(tag::MU_LATE, "mu_late", ty::REAL, No, Opt),
        s(tag::L, "l", ty::REAL, No, Req),
        s(tag::CMD_REAL, "cmd_real", ty::REAL, No, Req),
        s(tag::CMD_OPTIONS, "cmd_options", ty::U32, No, Req),
        s(tag::CHK_A, "chk_a", ty::REAL, No, Opt),
        s(tag::CHK_B, "chk_b", ty::REAL, No, Opt),
        s(tag::CZ, "cz", ty::REAL, No, Opt),
        s(tag::DZ, "dz", ty::REAL, No, Opt),
        s(tag::EZ, "ez", ty::REAL, No, Opt),
        s(tag::LO, "lo", ty::REAL, No, Opt),
        s(tag::HI, "hi", ty::REAL, No, Opt),
        s(tag::BLOCK_OF, "block_of", ty::U32, No, Opt),
        s(tag::TH, "th", ty::REAL, No, Opt),
        s(tag::TG, "tg", ty::REAL, No, Opt),
        s(tag::TM, "tm", ty::REAL, No, Opt),
        s(tag::TE, "te", ty::REAL, No, Opt),
        s(tag::CHK_REAL, "chk_real", ty::REAL, No, Opt),
        s(tag::CTRL_AC, "ctrl_ac", ty::REAL, Opt, Opt),
        s(tag::CTRL_BC, "ctrl_bc", ty::REAL, Opt, Opt),
        s(tag::CTRL_CC, "ctrl_cc", ty::REAL, Opt, Opt),
        s(tag::CTRL_DC, "ctrl_dc", ty::REAL, Opt, Opt),
        s(tag::PLANT_A, "plant_a", ty::REAL, Opt, Opt),
        s(tag::PLANT_B, "plant_b", ty::REAL, Opt, Opt),
        s(tag::PLANT_C, "plant_c", ty::REAL, Opt, Opt),
        s(tag::CMD_SOLVER, "cmd_solver", ty::U32, No, Opt),
        s(tag::CMD_WORK_BUDGET, "cmd_work_budget", ty::U32, No, Opt),
    ]
};

fn spec(tag: u16) -> Option<&'static Spec> {
    SPECS.iter().find(|s| s.tag == tag)
}

/// The name of a section tag (`"?"` for an unknown one).
pub fn tag_name(tag: u16) -> &'static str {
    spec(tag).map_or("?", |s| s.name)
}

/// Codes of the scalar governor's options in the [`tag::OPTIONS`] section.
pub mod code {
    /// `rbar = -beta r_opt` (the paper).
    pub const RBAR_SCALED: u32 = 0;
    /// `rbar` = the last applied reference.
    pub const RBAR_PREVIOUS: u32 = 1;
    /// Sign-aware alpha (default).
    pub const ALPHA_SIGN_AWARE: u32 = 0;
    /// Eq. (22) literally.
    pub const ALPHA_LITERAL: u32 = 1;
    /// Positive denominators only.
    pub const ALPHA_POSITIVE_ONLY: u32 = 2;
    /// Nearest admissible reference (default).
    pub const FALLBACK_NEAREST: u32 = 0;
    /// Hold the last reference.
    pub const FALLBACK_HOLD: u32 = 1;
    /// `r = rbar`.
    pub const FALLBACK_RBAR: u32 = 2;
    /// The blend moves toward the one-step MPC reference `r_opt` (the paper, default).
    pub const TARGET_R_OPT: u32 = 0;
    /// The blend moves toward `r*` itself (the classic scalar reference governor).
    pub const TARGET_R_STAR: u32 = 1;
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    let mut w = [0u8; 2];
    if let Some(s) = b.get(at..at + 2) {
        w.copy_from_slice(s);
    }
    u16::from_le_bytes(w)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    if let Some(s) = b.get(at..at + 4) {
        w.copy_from_slice(s);
    }
    u32::from_le_bytes(w)
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    if let Some(s) = b.get(at..at + 8) {
        w.copy_from_slice(s);
    }
    u64::from_le_bytes(w)
}

/// A read-only view of a real array stored in a bundle (either precision, any alignment).
#[derive(Debug, Clone, Copy)]
pub struct Reals<'a> {
    bytes: &'a [u8],
    precision: Precision,
}

impl<'a> Reals<'a> {
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.bytes.len() / self.precision.size()
    }

    /// Whether there are no entries.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The stored precision.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The raw little-endian bytes.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Entry `i` as f64 (f32 entries widen exactly); `None` past the end.
    pub fn get(&self, i: usize) -> Option<f64> {
        let size = self.precision.size();
        let chunk = self.bytes.get(i * size..(i + 1) * size)?;
        Some(match self.precision {
            Precision::F64 => f64::from_bits(u64_at(chunk, 0)),
            Precision::F32 => f64::from(f32::from_bits(u32_at(chunk, 0))),
        })
    }

    /// Entry `i` as f32 (f64 entries round to nearest); `None` past the end.
    pub fn get_f32(&self, i: usize) -> Option<f32> {
        let size = self.precision.size();
        let chunk = self.bytes.get(i * size..(i + 1) * size)?;
        Some(match self.precision {
            // Rounding to the nearest f32 is the intended narrowing here.
            Precision::F64 => f64::from_bits(u64_at(chunk, 0)) as f32,
            Precision::F32 => f32::from_bits(u32_at(chunk, 0)),
        })
    }

    /// Every entry as f64, in order.
    pub fn iter(&self) -> impl Iterator<Item = f64> + 'a {
        let me = *self;
        (0..me.len()).map(move |i| me.get(i).unwrap_or(f64::NAN))
    }

    /// Copies the entries into `out` (which must have exactly [`Reals::len`] entries).
    pub fn copy_into(&self, out: &mut [f64]) -> Result<(), BundleError> {
        if out.len() != self.len() {
            return Err(BundleError::Dimension("output buffer"));
        }
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.get(i).unwrap_or(f64::NAN);
        }
        Ok(())
    }
}

/// A read-only view of an integer array (u32 or i64) stored in a bundle.
#[derive(Debug, Clone, Copy)]
pub struct Ints<'a> {
    bytes: &'a [u8],
    ty: u8,
}

impl<'a> Ints<'a> {
    fn size(&self) -> usize {
        if self.ty == ty::I64 {
            8
        } else {
            4
        }
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.bytes.len() / self.size()
    }

    /// Whether there are no entries.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// Entry `i` (u32 widened); `None` past the end.
    pub fn get(&self, i: usize) -> Option<i64> {
        let size = self.size();
        let chunk = self.bytes.get(i * size..(i + 1) * size)?;
        Some(if self.ty == ty::I64 {
            u64_at(chunk, 0) as i64
        } else {
            i64::from(u32_at(chunk, 0))
        })
    }

    /// Every entry, in order.
    pub fn iter(&self) -> impl Iterator<Item = i64> + 'a {
        let me = *self;
        (0..me.len()).map(move |i| me.get(i).unwrap_or(0))
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    present: bool,
    /// Offset of the payload.
    at: u32,
    /// Payload bytes.
    len: u32,
}

/// A validated bundle, read in place. Obtained from [`parse`]; holds no allocation.
#[derive(Debug, Clone)]
pub struct View<'a> {
    bytes: &'a [u8],
    precision: Precision,
    kind: Kind,
    n: usize,
    rows: usize,
    nz: usize,
    horizon: usize,
    sections: usize,
    slots: [Slot; TAGS],
}

impl<'a> View<'a> {
    /// Which governor the bundle holds.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// The precision of the real arrays.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Closed-loop states (the state length the step expects).
    pub fn n(&self) -> usize {
        self.n
    }

    /// Admissible-set rows (scalar) or hinge rows (command).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Decision variables (command; 0 for scalar).
    pub fn nz(&self) -> usize {
        self.nz
    }

    /// Prediction horizon (scalar; 0 for command).
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of sections.
    pub fn sections(&self) -> usize {
        self.sections
    }

    /// The format version.
    pub fn version(&self) -> u16 {
        u16_at(self.bytes, 8)
    }

    /// Total bytes.
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// Always false (a valid bundle has a header); here for clippy's `len` convention.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The whole bundle.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The stored CRC-32C.
    pub fn crc(&self) -> u32 {
        u32_at(self.bytes, self.bytes.len() - TRAILER_LEN)
    }

    /// The design ID.
    pub fn design_id(&self) -> DesignId {
        let mut id = [0u8; 16];
        id.copy_from_slice(&self.bytes[40..56]);
        DesignId(id)
    }

    fn payload(&self, tag: u16) -> Option<&'a [u8]> {
        let slot = self.slots.get(usize::from(tag))?;
        if !slot.present {
            return None;
        }
        let (at, len) = (slot.at as usize, slot.len as usize);
        self.bytes.get(at..at + len)
    }

    /// Whether the bundle has section `tag`.
    pub fn has(&self, tag: u16) -> bool {
        self.payload(tag).is_some()
    }

    /// A real section (`None` if absent or not a real section).
    pub fn reals(&self, tag: u16) -> Option<Reals<'a>> {
        (spec(tag)?.ty == ty::REAL).then_some(())?;
        Some(Reals {
            bytes: self.payload(tag)?,
            precision: self.precision,
        })
    }

    /// An integer section (`None` if absent or not an integer section).
    pub fn ints(&self, tag: u16) -> Option<Ints<'a>> {
        let ty = spec(tag)?.ty;
        (ty == ty::U32 || ty == ty::I64).then_some(())?;
        Some(Ints {
            bytes: self.payload(tag)?,
            ty,
        })
    }

    fn real(&self, tag: u16, i: usize) -> f64 {
        self.reals(tag).and_then(|r| r.get(i)).unwrap_or(f64::NAN)
    }

    /// Command: whether the bundle carries the certification (tags 33 to 45).
    pub fn has_check(&self) -> bool {
        self.has(tag::DZ)
    }

    /// Command: the certification's constrained outputs p (the count of `dz`; 0 without).
    pub fn check_outputs(&self) -> usize {
        self.reals(tag::DZ).map_or(0, |r| r.len())
    }

    /// Whether the bundle carries the loop's blocks (tags 46 to 52).
    pub fn has_loop_blocks(&self) -> bool {
        self.has(tag::CTRL_BC)
    }

    /// The controller's states nc (the count of `ctrl_bc`; 0 without the loop blocks).
    pub fn controller_states(&self) -> usize {
        self.reals(tag::CTRL_BC).map_or(0, |r| r.len())
    }

    /// The plant model's states np (the count of `plant_b`; 0 without the loop blocks).
    pub fn plant_states(&self) -> usize {
        self.reals(tag::PLANT_B).map_or(0, |r| r.len())
    }

    /// Command: the certification's terminal rows (the count of `tg`; 0 without).
    pub fn terminal_rows(&self) -> usize {
        self.reals(tag::TG).map_or(0, |r| r.len())
    }

    fn int(&self, tag: u16, i: usize) -> i64 {
        self.ints(tag).and_then(|r| r.get(i)).unwrap_or(0)
    }

    /// The controller output limit u_lim [N].
    pub fn u_lim(&self) -> f64 {
        self.real(tag::LIMITS, 0)
    }

    /// The sample period [s].
    pub fn ts(&self) -> f64 {
        self.real(tag::SAMPLE, 0)
    }

    /// The provenance text (`key=value` lines; empty if absent).
    pub fn provenance_text(&self) -> &'a str {
        self.payload(tag::PROVENANCE)
            .and_then(|p| core::str::from_utf8(p).ok())
            .unwrap_or("")
    }

    /// The provenance entries `(key, value)`, in file order.
    pub fn provenance(&self) -> impl Iterator<Item = (&'a str, &'a str)> + 'a {
        self.provenance_text()
            .lines()
            .filter_map(|line| line.split_once('='))
    }

    /// One provenance value.
    pub fn provenance_value(&self, key: &str) -> Option<&'a str> {
        self.provenance().find(|(k, _)| *k == key).map(|(_, v)| v)
    }

    /// Sections in file order: `(tag, element type, count)`.
    pub fn section_list(&self) -> impl Iterator<Item = (u16, u8, usize)> + 'a {
        let bytes = self.bytes;
        let mut at = HEADER_LEN;
        let mut left = self.sections;
        core::iter::from_fn(move || {
            if left == 0 {
                return None;
            }
            left -= 1;
            let (tag, ty, count) = (
                u16_at(bytes, at),
                bytes.get(at + 2).copied().unwrap_or(0),
                u32_at(bytes, at + 4) as usize,
            );
            at += 8 + padded(count * elem_size(ty, precision_of(bytes)).unwrap_or(1));
            Some((tag, ty, count))
        })
    }

    // Scalar options.

    /// Scalar: rbar rule code ([`code`]).
    pub fn rbar_rule(&self) -> u32 {
        self.int(tag::OPTIONS, 1) as u32
    }

    /// Scalar: alpha rule code ([`code`]).
    pub fn alpha_rule(&self) -> u32 {
        self.int(tag::OPTIONS, 2) as u32
    }

    /// Scalar: fallback code ([`code`]).
    pub fn fallback(&self) -> u32 {
        self.int(tag::OPTIONS, 3) as u32
    }

    /// Scalar: how many leading rows are the current sample's.
    pub fn current_rows(&self) -> usize {
        self.int(tag::OPTIONS, 4) as usize
    }

    /// Scalar: target code ([`code`]): what the blend moves toward.
    pub fn target(&self) -> u32 {
        self.int(tag::OPTIONS, 5) as u32
    }

    /// Scalar: beta of `rbar = -beta r_opt`.
    pub fn beta(&self) -> f64 {
        self.real(tag::OPTIONS_REAL, 0)
    }

    /// The reference held before the first step [m].
    pub fn r0(&self) -> f64 {
        match self.kind {
            Kind::Scalar => self.real(tag::OPTIONS_REAL, 1),
            Kind::Command => self.real(tag::CMD_REAL, 1),
        }
    }
}

fn elem_size(ty: u8, precision: Precision) -> Option<usize> {
    match ty {
        ty::REAL => Some(precision.size()),
        ty::U32 => Some(4),
        ty::I64 => Some(8),
        ty::TEXT => Some(1),
        _ => None,
    }
}

/// The precision code at byte 10 (f64 unless it says f32).
fn precision_of(bytes: &[u8]) -> Precision {
    if bytes.get(10) == Some(&2) {
        Precision::F32
    } else {
        Precision::F64
    }
}

fn padded(len: usize) -> usize {
    len.div_ceil(8) * 8
}

/// Largest dimension accepted (keeps every size product far from overflow).
const MAX_DIM: usize = 1 << 20;

/// Validates a bundle and returns a view of it. Needs neither `std` nor allocation.
///
/// Checks, in order: length, magic, version, declared length, CRC-32C, kind and precision
/// codes, the section layout (known tags, types, no duplicates, zero padding, nothing left
/// over), required sections and every array's size, option codes, finiteness (and
/// magnitude at most [`crate::INPUT_LIMIT`]) of every real, positive limits, the
/// provenance text, and the design ID.
pub fn parse(bytes: &[u8]) -> Result<View<'_>, BundleError> {
    if bytes.len() < HEADER_LEN + TRAILER_LEN {
        if bytes.len() >= 8 && bytes[..8] != MAGIC {
            return Err(BundleError::BadMagic);
        }
        return Err(BundleError::TooShort { len: bytes.len() });
    }
    if bytes[..8] != MAGIC {
        return Err(BundleError::BadMagic);
    }
    let version = u16_at(bytes, 8);
    if version != FORMAT_VERSION {
        return Err(BundleError::Version { found: version });
    }
    let declared = u32_at(bytes, 12) as usize;
    if declared != bytes.len() {
        return Err(BundleError::Length {
            declared,
            actual: bytes.len(),
        });
    }
    let body = &bytes[..bytes.len() - TRAILER_LEN];
    let stored = u32_at(bytes, bytes.len() - TRAILER_LEN);
    let computed = crc32c(body);
    if stored != computed {
        return Err(BundleError::Crc { stored, computed });
    }
    let precision = match bytes[10] {
        1 => Precision::F64,
        2 => Precision::F32,
        p => return Err(BundleError::Precision(p)),
    };
    let kind = match bytes[11] {
        1 => Kind::Scalar,
        2 => Kind::Command,
        k => return Err(BundleError::Kind(k)),
    };
    let dim = |at: usize| u32_at(bytes, at) as usize;
    let (n, rows, nz, horizon) = (dim(16), dim(20), dim(24), dim(28));
    let sections = dim(32);
    if u32_at(bytes, 36) != 0 {
        return Err(BundleError::Section("reserved header field is not zero"));
    }
    if n == 0 || n > MAX_DIM {
        return Err(BundleError::Dimension("n"));
    }
    if rows > MAX_DIM {
        return Err(BundleError::Dimension("rows"));
    }
    match kind {
        Kind::Scalar if horizon == 0 || horizon > MAX_DIM => {
            return Err(BundleError::Dimension("horizon"))
        }
        Kind::Scalar if nz != 0 => return Err(BundleError::Dimension("nz")),
        Kind::Command if nz == 0 || nz > MAX_DIM => return Err(BundleError::Dimension("nz")),
        Kind::Command if horizon != 0 => return Err(BundleError::Dimension("horizon")),
        _ => {}
    }

    let mut slots = [Slot::default(); TAGS];
    let mut at = HEADER_LEN;
    for _ in 0..sections {
        if at + 8 > body.len() {
            return Err(BundleError::Section("a section header runs past the end"));
        }
        let t = u16_at(bytes, at);
        let ty = bytes[at + 2];
        if bytes[at + 3] != 0 {
            return Err(BundleError::Section("reserved section byte is not zero"));
        }
        let count = u32_at(bytes, at + 4) as usize;
        let spec = spec(t).ok_or(BundleError::Section("unknown section tag"))?;
        let usage = match kind {
            Kind::Scalar => spec.scalar,
            Kind::Command => spec.command,
        };
        if usage == Use::No {
            return Err(BundleError::Section(
                "a section this governor kind does not use",
            ));
        }
        if ty != spec.ty {
            return Err(BundleError::Section("a section has the wrong element type"));
        }
        let size = elem_size(ty, precision).ok_or(BundleError::Section("bad element type"))?;
        let len = count
            .checked_mul(size)
            .ok_or(BundleError::Section("a section is too large"))?;
        let start = at + 8;
        let end = start
            .checked_add(padded(len))
            .filter(|&e| e <= body.len())
            .ok_or(BundleError::Section("a section runs past the end"))?;
        if bytes[start + len..end].iter().any(|&b| b != 0) {
            return Err(BundleError::Section("section padding is not zero"));
        }
        let slot = &mut slots[usize::from(t)];
        if slot.present {
            return Err(BundleError::Section("a section appears twice"));
        }
        *slot = Slot {
            present: true,
            at: start as u32,
            len: len as u32,
        };
        at = end;
    }
    if at != body.len() {
        return Err(BundleError::Section(
            "bytes between the last section and the CRC",
        ));
    }
    let view = View {
        bytes,
        precision,
        kind,
        n,
        rows,
        nz,
        horizon,
        sections,
        slots,
    };
    validate(&view)?;
    if compute_id(&view) != view.design_id() {
        return Err(BundleError::DesignId);
    }
    Ok(view)
}

/// Expected entry count of each section for this view's dimensions.
fn expected_count(view: &View<'_>, t: u16) -> usize {
    let (n, rows, nz) = (view.n, view.rows, view.nz);
    match t {
        tag::A => n * n,
        tag::B | tag::C | tag::L | tag::X_BOX => n,
        tag::LIMITS | tag::SAMPLE => 1,
        tag::H => rows * n,
        tag::G | tag::M => rows,
        tag::WEIGHTS => view.horizon,
        tag::OPTIONS => 6,
        tag::CMD_OPTIONS => 5,
        tag::CMD_SOLVER | tag::CMD_WORK_BUDGET => 1,
        tag::OPTIONS_REAL => 2,
        tag::CMD_H => nz * nz,
        tag::FX => nz * n,
        tag::FR => nz,
        tag::CMD_A => rows * nz,
        tag::B0 | tag::BR | tag::MU | tag::STEP_OF | tag::MU_LATE => rows,
        tag::BX => rows * n,
        tag::CMD_REAL => 3,
        // The certification's own dimensions are the counts of dz (p), tg (rows_T) and
        // block_of (N); saturating, so a forged count cannot wrap on a 32-bit target.
        tag::CHK_A => n * n,
        tag::CHK_B => n,
        tag::CZ => view.check_outputs().saturating_mul(n),
        tag::DZ | tag::EZ | tag::LO | tag::HI => view.check_outputs(),
        tag::BLOCK_OF => view.ints(tag::BLOCK_OF).map_or(0, |s| s.len()),
        tag::TH => view.terminal_rows().saturating_mul(n),
        tag::TG | tag::TM | tag::TE => view.terminal_rows(),
        tag::CHK_REAL => 2,
        tag::CTRL_AC => view
            .controller_states()
            .saturating_mul(view.controller_states()),
        tag::CTRL_BC | tag::CTRL_CC => view.controller_states(),
        tag::CTRL_DC => 1,
        tag::PLANT_A => view.plant_states().saturating_mul(view.plant_states()),
        tag::PLANT_B | tag::PLANT_C => view.plant_states(),
        _ => 0,
    }
}

fn validate(view: &View<'_>) -> Result<(), BundleError> {
    // The certification and the loop blocks are all or nothing (before the counts, which
    // depend on dz, tg, ctrl_bc and plant_b).
    for group in [&CHECK_TAGS[..], &LOOP_TAGS[..]] {
        if group.iter().any(|&t| view.has(t)) {
            if let Some(&t) = group.iter().find(|&&t| !view.has(t)) {
                return Err(BundleError::Missing(tag_name(t)));
            }
        }
    }
    if view.has_loop_blocks() && view.plant_states() + view.controller_states() != view.n {
        return Err(BundleError::Dimension(
            "plant_b/ctrl_bc (plant and controller states must add up to n)",
        ));
    }
    for spec in SPECS.iter() {
        let usage = match view.kind {
            Kind::Scalar => spec.scalar,
            Kind::Command => spec.command,
        };
        let present = view.has(spec.tag);
        if usage == Use::Required && !present {
            return Err(BundleError::Missing(spec.name));
        }
        if !present || spec.ty == ty::TEXT {
            continue;
        }
        let count = match spec.ty {
            ty::REAL => view.reals(spec.tag).map_or(0, |r| r.len()),
            _ => view.ints(spec.tag).map_or(0, |r| r.len()),
        };
        if count != expected_count(view, spec.tag) {
            return Err(BundleError::Dimension(spec.name));
        }
        if spec.ty == ty::REAL {
            let finite = view.reals(spec.tag).is_some_and(|r| {
                r.iter()
                    .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT)
            });
            if !finite {
                return Err(BundleError::NonFinite(spec.name));
            }
        }
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(view.u_lim()) {
        return Err(BundleError::Limit("u_lim"));
    }
    if !positive(view.ts()) {
        return Err(BundleError::Limit("ts"));
    }
    match view.kind {
        Kind::Scalar => {
            if !view.reals(tag::M).is_some_and(|m| m.iter().all(positive)) {
                return Err(BundleError::Limit("m"));
            }
            // An f32 bundle carries certified rows and the box they are certified for.
            match (view.precision, view.reals(tag::X_BOX)) {
                (Precision::F32, None) => return Err(BundleError::Missing("x_box")),
                (Precision::F64, Some(_)) => {
                    return Err(BundleError::Section("x_box in an f64 bundle"))
                }
                (Precision::F32, Some(b)) if !b.iter().all(positive) => {
                    return Err(BundleError::Limit("x_box"))
                }
                (Precision::F32, Some(_)) => {
                    let unit = |v: f64| v == 1.0 || v == -1.0 || v == 0.0;
                    if !view.reals(tag::G).is_some_and(|g| g.iter().all(unit)) {
                        return Err(BundleError::Option(
                            "g (an f32 bundle's rows are normalized: +-1 or 0)",
                        ));
                    }
                }
                _ => {}
            }
            if view.int(tag::OPTIONS, 0) as usize != view.horizon {
                return Err(BundleError::Dimension("options horizon"));
            }
            if view.rbar_rule() > code::RBAR_PREVIOUS {
                return Err(BundleError::Option("rbar rule"));
            }
            if view.alpha_rule() > code::ALPHA_POSITIVE_ONLY {
                return Err(BundleError::Option("alpha rule"));
            }
            if view.fallback() > code::FALLBACK_RBAR {
                return Err(BundleError::Option("fallback"));
            }
            if view.target() > code::TARGET_R_STAR {
                return Err(BundleError::Option("target"));
            }
            if view.current_rows() > view.rows {
                return Err(BundleError::Option("current_rows"));
            }
            let beta = view.beta();
            if view.rbar_rule() == code::RBAR_SCALED && !(beta > 0.0 && beta <= 1e12) {
                return Err(BundleError::Option("beta"));
            }
            if let Some(w) = view.reals(tag::WEIGHTS) {
                if w.iter().any(|v| v < 0.0) {
                    return Err(BundleError::Option("weights"));
                }
            }
        }
        Kind::Command => {
            if view.has(tag::STEP_OF) != view.has(tag::MU_LATE) {
                return Err(BundleError::Missing("step_of/mu_late (both or neither)"));
            }
            if let Some(s) = view.ints(tag::STEP_OF) {
                if s.iter().any(|j| !(-1..=1 << 30).contains(&j)) {
                    return Err(BundleError::Option("step_of"));
                }
            }
            for (t, name) in [(tag::MU, "mu"), (tag::MU_LATE, "mu_late")] {
                if let Some(w) = view.reals(t) {
                    if w.iter().any(|v| v < 0.0) {
                        return Err(BundleError::Option(name));
                    }
                }
            }
            if view.real(tag::CMD_REAL, 0) == 0.0 {
                return Err(BundleError::Option("d"));
            }
            if view.real(tag::CMD_REAL, 2) < 0.0 {
                return Err(BundleError::Option("deadline_tol"));
            }
            if view.int(tag::CMD_OPTIONS, 0) == 0 {
                return Err(BundleError::Option("max_iter"));
            }
            if view.int(tag::CMD_OPTIONS, 1) == 0 {
                return Err(BundleError::Option("line_search"));
            }
            if view.int(tag::CMD_OPTIONS, 2) as usize > view.nz {
                return Err(BundleError::Option("shift"));
            }
            if view.ints(tag::CMD_SOLVER).is_some()
                && crate::command::CommandSolver::from_code(view.int(tag::CMD_SOLVER, 0) as u32)
                    .is_none()
            {
                return Err(BundleError::Option("solver"));
            }
            validate_check(view)?;
        }
    }
    if let Some(p) = view.payload(tag::PROVENANCE) {
        let text =
            core::str::from_utf8(p).map_err(|_| BundleError::Provenance("not valid UTF-8"))?;
        for line in text.lines() {
            let (key, _) = line
                .split_once('=')
                .ok_or(BundleError::Provenance("a line without '='"))?;
            if !valid_key(key) {
                return Err(BundleError::Provenance(
                    "a key that is not [a-z0-9_]+ (lowercase)",
                ));
            }
        }
    }
    Ok(())
}

/// The certification sections (all or none, checked first by [`validate`]): at least one constrained output (the first is
/// the controller output) and one horizon sample, `block_of < nz`, `lo <= hi`, tolerances in
/// [0, 1e-3) (the counts were checked against p, rows_T and N already).
fn validate_check(view: &View<'_>) -> Result<(), BundleError> {
    if !view.has_check() {
        return Ok(());
    }
    if view.check_outputs() == 0 {
        return Err(BundleError::Dimension("dz (no constrained output)"));
    }
    let blocks = view
        .ints(tag::BLOCK_OF)
        .ok_or(BundleError::Missing("block_of"))?;
    if blocks.is_empty() {
        return Err(BundleError::Dimension("block_of (no horizon sample)"));
    }
    if blocks.iter().any(|k| k < 0 || k as usize >= view.nz) {
        return Err(BundleError::Option("block_of (a variable index >= nz)"));
    }
    let (lo, hi) = (view.reals(tag::LO), view.reals(tag::HI));
    if let (Some(lo), Some(hi)) = (lo, hi) {
        // Finiteness was checked already, so `>` is the whole test.
        if lo.iter().zip(hi.iter()).any(|(l, h)| l > h) {
            return Err(BundleError::Limit("lo/hi (lo must not exceed hi)"));
        }
    }
    for i in 0..2 {
        let t = view.real(tag::CHK_REAL, i);
        if !(0.0..1e-3).contains(&t) {
            return Err(BundleError::Option(if i == 0 {
                "chk_real tol"
            } else {
                "chk_real terminal_tol"
            }));
        }
    }
    Ok(())
}

/// The loop blocks must be the closed loop's: `A = [[Ap - Bp Dc Cp, Bp Cc], [-Bc Cp, Ac]]`
/// and (when stored) `B = [Bp Dc; Bc]` entry by entry, to 1e-9 of each entry's terms (the
/// design formed A from the same blocks in a different order of operations; 1e-6 in an f32
/// bundle, whose reals are all rounded to binary32). No allocation.
/// Called by [`check`] after the stability test (an unstable A is named as such first).
pub(crate) fn validate_loop_blocks(view: &View<'_>) -> Result<(), BundleError> {
    if !view.has_loop_blocks() {
        return Ok(());
    }
    let (n, np) = (view.n, view.plant_states());
    let r = |t: u16, i: usize| view.real(t, i);
    let dc = r(tag::CTRL_DC, 0);
    // An f32 bundle rounds A and every block to binary32 (2^-24 each): a product of up to
    // three rounded factors against a rounded entry is off by at most ~4 * 2^-24 = 2.4e-7.
    let tol = match view.precision {
        Precision::F64 => 1e-9,
        Precision::F32 => 1e-6,
    };
    let near = |got: f64, want: f64, scale: f64| (got - want).abs() <= tol * scale + 1e-300;
    for i in 0..n {
        for j in 0..n {
            let (want, scale) = match (i < np, j < np) {
                (true, true) => {
                    let ap = r(tag::PLANT_A, i * np + j);
                    let fb = r(tag::PLANT_B, i) * dc * r(tag::PLANT_C, j);
                    (ap - fb, ap.abs() + fb.abs())
                }
                (true, false) => {
                    let v = r(tag::PLANT_B, i) * r(tag::CTRL_CC, j - np);
                    (v, v.abs())
                }
                (false, true) => {
                    let v = -r(tag::CTRL_BC, i - np) * r(tag::PLANT_C, j);
                    (v, v.abs())
                }
                (false, false) => {
                    let v = r(tag::CTRL_AC, (i - np) * (n - np) + j - np);
                    (v, v.abs())
                }
            };
            if !near(r(tag::A, i * n + j), want, scale) {
                return Err(BundleError::Design(crate::Error::Range(
                    "ctrl_ac/plant_a",
                    "the plant and controller blocks do not form the closed loop A",
                )));
            }
        }
    }
    if view.has(tag::B) {
        for i in 0..n {
            let want = if i < np {
                r(tag::PLANT_B, i) * dc
            } else {
                r(tag::CTRL_BC, i - np)
            };
            if !near(r(tag::B, i), want, want.abs()) {
                return Err(BundleError::Design(crate::Error::Range(
                    "ctrl_bc/plant_b",
                    "the plant and controller blocks do not form the closed loop B",
                )));
            }
        }
    }
    Ok(())
}

/// Recomputes the design ID and the CRC of `bytes` in place after an edit (for tests and
/// tools that build deliberately odd bundles; the writer does this itself). The section
/// headers must be sound for the ID to mean anything; nothing here panics either way.
pub fn seal(bytes: &mut [u8]) -> Result<(), BundleError> {
    if bytes.len() < HEADER_LEN + TRAILER_LEN {
        return Err(BundleError::TooShort { len: bytes.len() });
    }
    let sections = u32_at(bytes, 32) as usize;
    let body = bytes.len() - TRAILER_LEN;
    let id = id_of(&bytes[..body], sections);
    bytes[40..56].copy_from_slice(&id.0);
    let crc = crc32c(&bytes[..body]);
    bytes[body..].copy_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Provenance keys: nonempty `[a-z0-9_]`.
pub(crate) fn valid_key(key: &str) -> bool {
    !key.is_empty()
        && key
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
}

/// SHA-256 (first 16 bytes) of: the header from the version to the section count (bytes
/// 8..36, which holds precision, kind and dimensions but not the total length), then every
/// section except the provenance (header and payload), in file order.
fn compute_id(view: &View<'_>) -> DesignId {
    id_of(view.bytes, view.sections)
}

/// The design ID of well-formed `bytes` (sections already checked to lie inside).
pub(crate) fn id_of(bytes: &[u8], sections: usize) -> DesignId {
    let mut hash = Sha256::new();
    hash.update(bytes.get(8..12).unwrap_or(&[]));
    hash.update(bytes.get(16..36).unwrap_or(&[]));
    let precision = precision_of(bytes);
    let mut at = HEADER_LEN;
    for _ in 0..sections {
        // A forged section count (up to 2^32) must not spin: past the end nothing is hashed.
        if at >= bytes.len() {
            break;
        }
        let t = u16_at(bytes, at);
        let ty = bytes.get(at + 2).copied().unwrap_or(0);
        let count = u32_at(bytes, at + 4) as usize;
        let size = elem_size(ty, precision).unwrap_or(1);
        let end = (at + 8).saturating_add(padded(count.saturating_mul(size)));
        if t != tag::PROVENANCE {
            hash.update(bytes.get(at..end.min(bytes.len())).unwrap_or(&[]));
        }
        at = end;
    }
    let digest = hash.finalize();
    let mut id = [0u8; 16];
    id.copy_from_slice(&digest[..16]);
    DesignId(id)
}
