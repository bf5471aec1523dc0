//! Writing bundles (allocates; offline). The only writer of the format: Python calls it
//! through the binding. A written bundle is checked by [`super::load`] (or [`super::check`]
//! for a precision this build cannot step yet) before it is returned, so a bundle this code
//! hands out always loads.

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};

use super::{code, crc32c, id_of, tag, ty, valid_key, BundleError, Kind, Precision};
use super::{FORMAT_VERSION, HEADER_LEN, MAGIC};
use crate::command::{CheckData, CommandData, CommandOptions};
use crate::governor::{AlphaRule, Fallback, Options, RbarRule, Target};
use crate::precision::{certify_f32, CertifiedRows};

/// Everything a scalar-governor bundle holds (f64, as designed; the writer rounds to the
/// bundle's precision).
#[derive(Debug, Clone, Copy)]
pub struct ScalarDesign<'a> {
    /// Closed-loop A, n x n row-major.
    pub a: &'a [f64],
    /// Closed-loop B (n).
    pub b: &'a [f64],
    /// Output row C (n).
    pub c: &'a [f64],
    /// Admissible-set rows h, rows x n row-major; the first `options.current_rows` rows are
    /// the current sample's.
    pub h: &'a [f64],
    /// g (rows).
    pub g: &'a [f64],
    /// m (rows), positive.
    pub m: &'a [f64],
    /// Governor settings.
    pub options: &'a Options,
    /// The controller output limit the rows encode [N].
    pub u_lim: f64,
    /// Sample period [s].
    pub ts: f64,
    /// Provenance `(key, value)` pairs: keys `[a-z0-9_]+`, values without newlines.
    pub provenance: &'a [(&'a str, &'a str)],
}

/// Everything a command-governor bundle holds.
#[derive(Debug, Clone, Copy)]
pub struct CommandDesign<'a> {
    /// The per-sample matrices (`data.u_lim` is the bundle's limit).
    pub data: CommandData<'a>,
    /// Solver settings.
    pub options: CommandOptions,
    /// Closed-loop A, n x n row-major (for the stability check).
    pub a: &'a [f64],
    /// Closed-loop B (n), optional (empty slice: not stored).
    pub b: &'a [f64],
    /// Output row C (n), optional (empty slice: not stored).
    pub c: &'a [f64],
    /// Sample period [s].
    pub ts: f64,
    /// Provenance `(key, value)` pairs.
    pub provenance: &'a [(&'a str, &'a str)],
}

/// The loop the governor was designed for, as blocks (optional in a bundle, tags 46-52): the
/// controller `x_c+ = Ac x_c + Bc (r - y)`, `u = Cc x_c + Dc (r - y)` and the plant model
/// `x_p+ = Ap x_p + Bp u`, `y = Cp x_p`, so a runtime (the standalone runner, a C user) runs the
/// designed controller itself. Row-major; the closed loop's A (and B) must be formed by them.
#[derive(Debug, Clone, Copy)]
pub struct LoopBlocks<'a> {
    /// Controller A_c (nc x nc).
    pub ac: &'a [f64],
    /// Controller B_c (nc).
    pub bc: &'a [f64],
    /// Controller C_c (nc).
    pub cc: &'a [f64],
    /// Controller D_c.
    pub dc: f64,
    /// Plant model A_p (np x np).
    pub ap: &'a [f64],
    /// Plant model B_p (np).
    pub bp: &'a [f64],
    /// Plant model C_p (np).
    pub cp: &'a [f64],
}

struct Writer {
    out: Vec<u8>,
    precision: Precision,
    sections: u32,
}

impl Writer {
    fn new(kind: Kind, precision: Precision, dims: [usize; 4]) -> Result<Self, BundleError> {
        let mut out = Vec::with_capacity(1024);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.push(precision as u8);
        out.push(kind as u8);
        out.extend_from_slice(&0u32.to_le_bytes()); // total length, set at the end
        for (d, name) in dims.iter().zip(["n", "rows", "nz", "horizon"]) {
            out.extend_from_slice(&u32_of(*d, name)?.to_le_bytes());
        }
        out.extend_from_slice(&0u32.to_le_bytes()); // section count, set at the end
        out.extend_from_slice(&0u32.to_le_bytes()); // reserved
        out.extend_from_slice(&[0u8; 16]); // design ID, set at the end
        debug_assert_eq!(out.len(), HEADER_LEN);
        Ok(Self {
            out,
            precision,
            sections: 0,
        })
    }

    fn header(&mut self, t: u16, ty: u8, count: usize) -> Result<(), BundleError> {
        self.out.extend_from_slice(&t.to_le_bytes());
        self.out.push(ty);
        self.out.push(0);
        self.out
            .extend_from_slice(&u32_of(count, super::tag_name(t))?.to_le_bytes());
        self.sections += 1;
        Ok(())
    }

    fn pad(&mut self) {
        while self.out.len() % 8 != 0 {
            self.out.push(0);
        }
    }

    fn reals(&mut self, t: u16, values: &[f64]) -> Result<(), BundleError> {
        self.header(t, ty::REAL, values.len())?;
        for &v in values {
            match self.precision {
                Precision::F64 => self.out.extend_from_slice(&v.to_le_bytes()),
                // Round to nearest: the f32 design's tightening accounts for this rounding.
                Precision::F32 => self.out.extend_from_slice(&(v as f32).to_le_bytes()),
            }
        }
        self.pad();
        Ok(())
    }

    fn u32s(&mut self, t: u16, values: &[u32]) -> Result<(), BundleError> {
        self.header(t, ty::U32, values.len())?;
        for v in values {
            self.out.extend_from_slice(&v.to_le_bytes());
        }
        self.pad();
        Ok(())
    }

    fn i64s(&mut self, t: u16, values: &[i64]) -> Result<(), BundleError> {
        self.header(t, ty::I64, values.len())?;
        for v in values {
            self.out.extend_from_slice(&v.to_le_bytes());
        }
        self.pad();
        Ok(())
    }

    fn provenance(&mut self, entries: &[(&str, &str)]) -> Result<(), BundleError> {
        if entries.is_empty() {
            return Ok(());
        }
        let mut text = Vec::new();
        for (k, v) in entries {
            if !valid_key(k) {
                return Err(BundleError::Provenance(
                    "a key that is not [a-z0-9_]+ (lowercase)",
                ));
            }
            if v.contains(['\n', '\r']) {
                return Err(BundleError::Provenance("a value with a line break"));
            }
            text.extend_from_slice(k.as_bytes());
            text.push(b'=');
            text.extend_from_slice(v.as_bytes());
            text.push(b'\n');
        }
        self.header(tag::PROVENANCE, ty::TEXT, text.len())?;
        self.out.extend_from_slice(&text);
        self.pad();
        Ok(())
    }

    fn loop_blocks(&mut self, blocks: Option<&LoopBlocks<'_>>) -> Result<(), BundleError> {
        let Some(k) = blocks else {
            return Ok(());
        };
        let (nc, np) = (k.bc.len(), k.bp.len());
        need("ctrl_ac", k.ac, nc * nc)?;
        need("ctrl_cc", k.cc, nc)?;
        need("plant_a", k.ap, np * np)?;
        need("plant_c", k.cp, np)?;
        self.reals(tag::CTRL_AC, k.ac)?;
        self.reals(tag::CTRL_BC, k.bc)?;
        self.reals(tag::CTRL_CC, k.cc)?;
        self.reals(tag::CTRL_DC, &[k.dc])?;
        self.reals(tag::PLANT_A, k.ap)?;
        self.reals(tag::PLANT_B, k.bp)?;
        self.reals(tag::PLANT_C, k.cp)
    }

    fn finish(mut self) -> Result<Vec<u8>, BundleError> {
        let total = self.out.len() + super::TRAILER_LEN;
        let total32 = u32_of(total, "bundle length")?;
        self.out[12..16].copy_from_slice(&total32.to_le_bytes());
        self.out[32..36].copy_from_slice(&self.sections.to_le_bytes());
        let id = id_of(&self.out, self.sections as usize);
        self.out[40..56].copy_from_slice(&id.0);
        let crc = crc32c(&self.out);
        self.out.extend_from_slice(&crc.to_le_bytes());
        Ok(self.out)
    }
}

fn u32_of(v: usize, name: &'static str) -> Result<u32, BundleError> {
    u32::try_from(v).map_err(|_| BundleError::Dimension(name))
}

fn need(name: &'static str, v: &[f64], want: usize) -> Result<(), BundleError> {
    if v.len() == want {
        Ok(())
    } else {
        Err(BundleError::Dimension(name))
    }
}

/// Checks a freshly written bundle the way a runtime will (so a written bundle always loads).
fn verified(bytes: Vec<u8>) -> Result<Vec<u8>, BundleError> {
    match super::load(&bytes) {
        Ok(_) => Ok(bytes),
        // A precision this build cannot step: still everything but building is checked.
        Err(BundleError::Unsupported(_)) => super::check(&bytes).map(|_| ()).map(|()| bytes),
        Err(err) => Err(err),
    }
}

/// Writes a scalar-governor bundle in `precision`. Validates the result with
/// [`super::load`] before returning it. An f32 scalar bundle carries certified rows and needs
/// the state box they are certified for: [`write_scalar_f32`].
pub fn write_scalar(
    design: &ScalarDesign<'_>,
    precision: Precision,
) -> Result<Vec<u8>, BundleError> {
    if precision == Precision::F32 {
        return Err(BundleError::Unsupported(
            "an f32 scalar bundle needs certified rows and their state box (write_scalar_f32)",
        ));
    }
    write_scalar_with(design, precision, None)
}

/// [`write_scalar`] with the loop's blocks (`None`: not stored).
pub fn write_scalar_with(
    design: &ScalarDesign<'_>,
    precision: Precision,
    blocks: Option<&LoopBlocks<'_>>,
) -> Result<Vec<u8>, BundleError> {
    if precision == Precision::F32 {
        return Err(BundleError::Unsupported(
            "an f32 scalar bundle needs certified rows and their state box (write_scalar_f32)",
        ));
    }
    write_scalar_rows(
        design, precision, design.h, design.g, design.m, None, blocks,
    )
}

/// Writes an f32 scalar-governor bundle: the design's rows certified for single precision on
/// states with `|x_j| <= x_box[j]` ([`crate::precision::certify_f32`], docs/precision.md),
/// every other real rounded to binary32. Returns the bundle and the certified rows (with each
/// row's tightening). Validated with [`super::load`] before it is returned.
pub fn write_scalar_f32(
    design: &ScalarDesign<'_>,
    x_box: &[f64],
) -> Result<(Vec<u8>, CertifiedRows), BundleError> {
    write_scalar_f32_with(design, x_box, None)
}

/// [`write_scalar_f32`] with the loop's blocks (`None`: not stored).
pub fn write_scalar_f32_with(
    design: &ScalarDesign<'_>,
    x_box: &[f64],
    blocks: Option<&LoopBlocks<'_>>,
) -> Result<(Vec<u8>, CertifiedRows), BundleError> {
    let n = design.b.len();
    let rows = design.m.len();
    need("h", design.h, rows * n)?;
    need("g", design.g, rows)?;
    let certified = certify_f32(
        &DMatrix::from_fn(rows, n, |i, j| design.h[i * n + j]),
        &DVector::from_column_slice(design.g),
        &DVector::from_column_slice(design.m),
        x_box,
    )?;
    let wide = |v: &[f32]| v.iter().map(|&e| f64::from(e)).collect::<Vec<f64>>();
    let (h, g, m, xb) = (
        wide(&certified.h),
        wide(&certified.g),
        wide(&certified.m),
        wide(&certified.x_box),
    );
    let bytes = write_scalar_rows(design, Precision::F32, &h, &g, &m, Some(&xb), blocks)?;
    Ok((bytes, certified))
}

fn write_scalar_rows(
    design: &ScalarDesign<'_>,
    precision: Precision,
    h: &[f64],
    g: &[f64],
    m: &[f64],
    x_box: Option<&[f64]>,
    blocks: Option<&LoopBlocks<'_>>,
) -> Result<Vec<u8>, BundleError> {
    let n = design.b.len();
    let rows = m.len();
    let o = design.options;
    need("a", design.a, n * n)?;
    need("c", design.c, n)?;
    need("h", h, rows * n)?;
    need("g", g, rows)?;
    let mut w = Writer::new(Kind::Scalar, precision, [n, rows, 0, o.horizon])?;
    w.reals(tag::A, design.a)?;
    w.reals(tag::B, design.b)?;
    w.reals(tag::C, design.c)?;
    w.reals(tag::LIMITS, &[design.u_lim])?;
    w.reals(tag::SAMPLE, &[design.ts])?;
    w.reals(tag::H, h)?;
    w.reals(tag::G, g)?;
    w.reals(tag::M, m)?;
    if let Some(b) = x_box {
        w.reals(tag::X_BOX, b)?;
    }
    if let Some(weights) = &o.weights {
        w.reals(tag::WEIGHTS, weights)?;
    }
    let target = match o.target {
        Target::ROpt => code::TARGET_R_OPT,
        Target::RStar => code::TARGET_R_STAR,
    };
    let (rbar, beta) = match o.rbar {
        RbarRule::Scaled(beta) => (code::RBAR_SCALED, beta),
        RbarRule::Previous => (code::RBAR_PREVIOUS, 0.0),
    };
    let alpha = match o.alpha_rule {
        AlphaRule::SignAware => code::ALPHA_SIGN_AWARE,
        AlphaRule::Literal => code::ALPHA_LITERAL,
        AlphaRule::PositiveOnly => code::ALPHA_POSITIVE_ONLY,
    };
    let fallback = match o.fallback {
        Fallback::Nearest => code::FALLBACK_NEAREST,
        Fallback::Hold => code::FALLBACK_HOLD,
        Fallback::Rbar => code::FALLBACK_RBAR,
    };
    w.u32s(
        tag::OPTIONS,
        &[
            u32_of(o.horizon, "horizon")?,
            rbar,
            alpha,
            fallback,
            u32_of(o.current_rows, "current_rows")?,
            target,
        ],
    )?;
    w.reals(tag::OPTIONS_REAL, &[beta, o.r0])?;
    w.loop_blocks(blocks)?;
    w.provenance(design.provenance)?;
    verified(w.finish()?)
}

/// Writes a command-governor bundle in `precision` without the certification (the governor
/// keeps the current sample's `|u|` limit only). Validates the result with [`super::load`]
/// before returning it. [`write_command_certified`] writes one that certifies.
pub fn write_command(
    design: &CommandDesign<'_>,
    precision: Precision,
) -> Result<Vec<u8>, BundleError> {
    write_command_certified(design, None, None, precision)
}

/// Writes a command-governor bundle in `precision` with the certification data `check` (the
/// terminal set, the constrained outputs and their limits: every limit of the design; tags 33
/// to 45), so the loaded governor is the one `CommandGovernor::with_check` builds, and the
/// loop's blocks (`None`: not stored). Validates the result with [`super::load`] before
/// returning it.
pub fn write_command_certified(
    design: &CommandDesign<'_>,
    check: Option<&CheckData<'_>>,
    blocks: Option<&LoopBlocks<'_>>,
    precision: Precision,
) -> Result<Vec<u8>, BundleError> {
    let d = &design.data;
    let (n, nz, rows) = (d.l.len(), d.fr.len(), d.b0.len());
    need("a", design.a, n * n)?;
    if !design.b.is_empty() {
        need("b", design.b, n)?;
    }
    if !design.c.is_empty() {
        need("c", design.c, n)?;
    }
    need("cmd_h", d.h, nz * nz)?;
    need("fx", d.fx, nz * n)?;
    need("cmd_a", d.a, rows * nz)?;
    need("bx", d.bx, rows * n)?;
    need("br", d.br, rows)?;
    need("mu", d.mu, rows)?;
    let deadline = !d.step_of.is_empty() || !d.mu_late.is_empty();
    if deadline {
        if d.step_of.len() != rows {
            return Err(BundleError::Dimension("step_of"));
        }
        need("mu_late", d.mu_late, rows)?;
    }
    let o = &design.options;
    let mut w = Writer::new(Kind::Command, precision, [n, rows, nz, 0])?;
    w.reals(tag::A, design.a)?;
    if !design.b.is_empty() {
        w.reals(tag::B, design.b)?;
    }
    if !design.c.is_empty() {
        w.reals(tag::C, design.c)?;
    }
    w.reals(tag::LIMITS, &[d.u_lim])?;
    w.reals(tag::SAMPLE, &[design.ts])?;
    w.reals(tag::CMD_H, d.h)?;
    w.reals(tag::FX, d.fx)?;
    w.reals(tag::FR, d.fr)?;
    w.reals(tag::CMD_A, d.a)?;
    w.reals(tag::B0, d.b0)?;
    w.reals(tag::BX, d.bx)?;
    w.reals(tag::BR, d.br)?;
    w.reals(tag::MU, d.mu)?;
    if deadline {
        w.i64s(tag::STEP_OF, d.step_of)?;
        w.reals(tag::MU_LATE, d.mu_late)?;
    }
    w.reals(tag::L, d.l)?;
    w.reals(tag::CMD_REAL, &[d.d, o.r0, o.deadline_tol])?;
    w.u32s(
        tag::CMD_OPTIONS,
        &[
            o.max_iter,
            o.line_search,
            u32_of(o.shift, "shift")?,
            o.deadline_grow,
            o.deadline_hold,
        ],
    )?;
    if let Some(c) = check {
        let (p, nt) = (c.dz.len(), c.tg.len());
        need("chk_a", c.a, n * n)?;
        need("chk_b", c.b, n)?;
        need("cz", c.cz, p * n)?;
        for (name, v) in [("ez", c.ez), ("lo", c.lo), ("hi", c.hi)] {
            need(name, v, p)?;
        }
        need("th", c.th, nt * n)?;
        for (name, v) in [("tm", c.tm), ("te", c.te)] {
            need(name, v, nt)?;
        }
        w.reals(tag::CHK_A, c.a)?;
        w.reals(tag::CHK_B, c.b)?;
        w.reals(tag::CZ, c.cz)?;
        w.reals(tag::DZ, c.dz)?;
        w.reals(tag::EZ, c.ez)?;
        w.reals(tag::LO, c.lo)?;
        w.reals(tag::HI, c.hi)?;
        w.u32s(tag::BLOCK_OF, c.block_of)?;
        w.reals(tag::TH, c.th)?;
        w.reals(tag::TG, c.tg)?;
        w.reals(tag::TM, c.tm)?;
        w.reals(tag::TE, c.te)?;
        w.reals(tag::CHK_REAL, &[c.tol, c.terminal_tol])?;
    }
    w.loop_blocks(blocks)?;
    // Only a non-default solver is written: bundles of the default stay as they were.
    if o.solver != crate::command::CommandSolver::Penalty {
        w.u32s(tag::CMD_SOLVER, &[o.solver as u32])?;
    }
    // Likewise only a work budget: bundles without one stay as they were.
    if o.work_budget != crate::command::NO_WORK_BUDGET {
        w.u32s(tag::CMD_WORK_BUDGET, &[o.work_budget])?;
    }
    w.provenance(design.provenance)?;
    verified(w.finish()?)
}
