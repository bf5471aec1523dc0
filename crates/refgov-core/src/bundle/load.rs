//! Loading bundles: every check of [`parse`] plus a stable closed loop, then the governor.
//! Allocates once (the governor's buffers); the step of the result does not allocate.

use alloc::vec::Vec;
use nalgebra::{ComplexField, DMatrix, DVector, RowDVector};

use super::{code, parse, tag, BundleError, DesignId, Kind, Precision, Reals, View, CHECK_TAGS};
use crate::command::{
    CheckDataOwned, CommandDataOwned, CommandGovernor, CommandGuarantee, CommandOptions,
    CommandSolver, CommandStatus,
};
use crate::governor::{AlphaRule, Fallback, Governor, Options, RbarRule, Target};
use crate::precision::CertifiedRows;

/// Spectral radius above which a closed loop is refused. Slightly below 1 so that a loop
/// whose stability rests on the last digits of the eigenvalue computation is refused too.
pub const MAX_SPECTRAL_RADIUS: f64 = 1.0 - 1e-9;

/// One step's answer, the same shape for every governor kind (what the C ABI returns).
///
/// Scalar governor: exactly [`crate::Decision`] with `status = Status as i32` (admissible 0,
/// fallback 1, invalid input 2, inadmissible 3) and `guarantee = Guarantee as i32`
/// (all future 0, current sample 1, none 2).
///
/// Command governor (see docs/CONTRACT.md):
/// - `r`: the applied reference [m];
/// - `alpha = u / u_lim`: the share of the limit the controller output uses under the model,
///   in [-1, 1] (0 for invalid input without a usable state);
/// - `r_opt`: the plan's terminal constant reference `r_c` [m] (the held reference for
///   invalid input);
/// - `status`: converged 0, iteration budget exhausted 1, invalid input 2, line search
///   stalled 4 (3 is never used: the command governor has no inadmissible answer);
/// - `guarantee`: the governor's own ([`CommandGuarantee`]): all future 0 when it applies a
///   certified plan (a bundle with the certification sections: every limit of the design at
///   every future sample, on the model), current sample 1 when only this sample's limits hold
///   (always the case without the certification: `u` is clamped into `[-u_lim, u_lim]`, its
///   only limit), none 2 when not even those can be kept or the input is invalid. One
///   exception keeps the contract of uncertified bundles: their invalid-input answer with a
///   usable state (only `r_star` bad) still keeps `|u| <= u_lim`, so it says current sample 1.
///
/// Every field is finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The reference to apply [m].
    pub r: f64,
    /// Scalar: the blend factor; command: `u / u_lim`.
    pub alpha: f64,
    /// Scalar: the unconstrained MPC reference; command: the plan's terminal reference.
    pub r_opt: f64,
    /// Status code (see the type's documentation).
    pub status: i32,
    /// Guarantee code (see the type's documentation).
    pub guarantee: i32,
}

/// One single-precision step's answer ([`AnyGovernor::step_f32`]): the fields of [`Step`] in
/// f32, with the same meanings and codes. Every field is finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepF32 {
    /// The reference to apply [m].
    pub r: f32,
    /// The blend factor.
    pub alpha: f32,
    /// The unconstrained MPC reference.
    pub r_opt: f32,
    /// Status code (scalar governor's).
    pub status: i32,
    /// Guarantee code.
    pub guarantee: i32,
}

/// Command-governor status codes in [`Step::status`].
pub mod command_status {
    /// The plan is optimal (to rounding).
    pub const CONVERGED: i32 = 0;
    /// The iteration budget ran out; the best iterate so far was used.
    pub const BUDGET: i32 = 1;
    /// Non-finite or out-of-range input; the held reference, moved into the current limit.
    pub const INVALID_INPUT: i32 = 2;
    /// The line search found no decrease (rounding level); the current iterate was used.
    pub const STALLED: i32 = 4;
}

/// A governor built from a bundle, either kind.
// Built once and stepped in place, so the size difference costs nothing; unboxed variants
// keep `AnyGovernor::Command(gov)` plain for the C ABI and runtimes.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyGovernor {
    /// The scalar reference governor.
    Scalar(Governor),
    /// The planned command governor.
    Command(CommandGovernor),
    /// The scalar governor in single precision on certified rows (an f32 bundle), with a
    /// buffer for the f32 rounding of an f64 state ([`AnyGovernor::step`]).
    ScalarF32(Governor<f32>, Vec<f32>),
}

impl AnyGovernor {
    /// Which kind it is.
    pub fn kind(&self) -> Kind {
        match self {
            AnyGovernor::Scalar(_) | AnyGovernor::ScalarF32(..) => Kind::Scalar,
            AnyGovernor::Command(_) => Kind::Command,
        }
    }

    /// The precision its step computes in.
    pub fn precision(&self) -> Precision {
        match self {
            AnyGovernor::Scalar(_) | AnyGovernor::Command(_) => Precision::F64,
            AnyGovernor::ScalarF32(..) => Precision::F32,
        }
    }

    /// The state length the step expects.
    pub fn n(&self) -> usize {
        match self {
            AnyGovernor::Scalar(g) => g.n(),
            AnyGovernor::Command(g) => g.n(),
            AnyGovernor::ScalarF32(g, _) => g.n(),
        }
    }

    /// One f64 step. Never panics, never allocates, never returns a non-finite value. A
    /// wrong `x` length or non-finite input gives the held reference with status invalid
    /// input (2). An f32 governor ([`AnyGovernor::ScalarF32`]) is stepped on `x` and `r_star`
    /// rounded to f32 (the rounding its certification covers) and answers in f64 (exact
    /// widening); a C caller that must not mix precisions checks [`AnyGovernor::precision`].
    pub fn step(&mut self, x: &[f64], r_star: f64) -> Step {
        match self {
            AnyGovernor::ScalarF32(g, buf) => step_scalar_f32(g, buf, x, r_star),
            AnyGovernor::Scalar(g) => step_scalar(g, x, r_star),
            AnyGovernor::Command(g) => step_command(g, x, r_star),
        }
    }

    /// One f32 step of an f32 governor. Never panics, never allocates, never returns a
    /// non-finite value; a state outside the certified box is invalid input (2). A governor of
    /// another precision is not stepped: the answer is its held reference (rounded) with status
    /// invalid input (2) and guarantee none (2); check [`AnyGovernor::precision`] first.
    // Inlined into the C ABI's step with the governor's step, like the f64 scalar step (the
    // link-time no-panic proof sees the code in one place).
    #[inline(always)]
    pub fn step_f32(&mut self, x: &[f32], r_star: f32) -> StepF32 {
        match self {
            AnyGovernor::ScalarF32(g, _) => step_f32_of(g.step(x, r_star)),
            AnyGovernor::Scalar(g) => held_f32(g.last_reference()),
            AnyGovernor::Command(g) => held_f32(g.last_reference()),
        }
    }

    /// Forgets the past: the held reference becomes `r0` (must be finite; rounded to f32 for
    /// an f32 governor).
    pub fn reset(&mut self, r0: f64) -> Result<(), crate::Error> {
        match self {
            AnyGovernor::Scalar(g) => g.reset(r0),
            AnyGovernor::Command(g) => g.reset(r0),
            AnyGovernor::ScalarF32(g, _) => reset_scalar_f32(g, r0),
        }
    }
}

// The step of each kind on its own (what [`AnyGovernor::step`] dispatches to), so that a
// runtime can check each kind's step separately: the C ABI proves at link time that each
// cannot panic (refgov-capi's `no-panic` features, docs/capi.md).

/// [`AnyGovernor::step`] of a scalar governor: its [`crate::Decision`] as a [`Step`].
// Inlined, with the governor's step, into each caller (AnyGovernor::step, the C ABI's step),
// so that the scalar step is one function around the row scan, as before the split.
#[inline(always)]
pub fn step_scalar(g: &mut Governor, x: &[f64], r_star: f64) -> Step {
    let d = g.step(x, r_star);
    Step {
        r: d.r,
        alpha: d.alpha,
        r_opt: d.r_opt,
        status: d.status as i32,
        guarantee: d.guarantee as i32,
    }
}

/// [`AnyGovernor::step`] of an f32 scalar governor on an f64 state: `x` and `r_star` rounded
/// into `buf` (the governor's state length), the decision widened exactly.
// Not inlined into AnyGovernor::step, whose f64 scalar arm is the hot one.
#[inline(never)]
pub fn step_scalar_f32(g: &mut Governor<f32>, buf: &mut [f32], x: &[f64], r_star: f64) -> Step {
    // One call of the (inlined) step for both answers.
    let (x32, r32): (&[f32], f32) = if x.len() == buf.len() {
        for (dst, &v) in buf.iter_mut().zip(x) {
            *dst = v as f32;
        }
        (buf, r_star as f32)
    } else {
        (&[], 0.0)
    };
    widen(step_f32_of(g.step(x32, r32)))
}

/// [`AnyGovernor::step`] of a command governor (the codes of [`command_status`]).
pub fn step_command(g: &mut CommandGovernor, x: &[f64], r_star: f64) -> Step {
    let d = g.step(x, r_star);
    let state_ok = x.len() == g.n()
        && x.iter()
            .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT);
    let status = match d.status {
        CommandStatus::Converged => command_status::CONVERGED,
        CommandStatus::Budget => command_status::BUDGET,
        CommandStatus::InvalidInput => command_status::INVALID_INPUT,
        CommandStatus::Stalled => command_status::STALLED,
    };
    let alpha = d.u / g.u_lim();
    let guarantee = match d.guarantee {
        CommandGuarantee::AllFuture => 0,
        CommandGuarantee::CurrentSample => 1,
        // Uncertified: the invalid-input answer on a usable state keeps |u|, the
        // governor's only limit.
        CommandGuarantee::None if state_ok && !g.certifies() => 1,
        CommandGuarantee::None => 2,
    };
    Step {
        r: d.r,
        alpha: if alpha.is_finite() { alpha } else { 0.0 },
        r_opt: if d.r_c.is_finite() { d.r_c } else { d.r },
        status,
        guarantee,
    }
}

/// [`AnyGovernor::reset`] of an f32 scalar governor: `r0` rounded to f32.
pub fn reset_scalar_f32(g: &mut Governor<f32>, r0: f64) -> Result<(), crate::Error> {
    g.reset(r0 as f32)
}

fn step_f32_of(d: crate::Decision<f32>) -> StepF32 {
    StepF32 {
        r: d.r,
        alpha: d.alpha,
        r_opt: d.r_opt,
        status: d.status as i32,
        guarantee: d.guarantee as i32,
    }
}

fn widen(d: StepF32) -> Step {
    Step {
        r: f64::from(d.r),
        alpha: f64::from(d.alpha),
        r_opt: f64::from(d.r_opt),
        status: d.status,
        guarantee: d.guarantee,
    }
}

/// The answer to a step of the wrong precision: the held reference, invalid input.
fn held_f32(r: f64) -> StepF32 {
    let r = r as f32;
    let r = if r.is_finite() { r } else { 0.0 };
    StepF32 {
        r,
        alpha: 0.0,
        r_opt: r,
        status: crate::Status::InvalidInput as i32,
        guarantee: crate::Guarantee::None as i32,
    }
}

/// The certified rows of an f32 scalar bundle, as stored (`margin` is not stored: empty);
/// `None` for any other bundle.
pub fn certified_rows(view: &View<'_>) -> Option<CertifiedRows> {
    if view.precision() != Precision::F32 || view.kind() != Kind::Scalar {
        return None;
    }
    let f32s = |t: u16| -> Vec<f32> {
        view.reals(t)
            .map(|r| (0..r.len()).filter_map(|i| r.get_f32(i)).collect())
            .unwrap_or_default()
    };
    Some(CertifiedRows {
        n: view.n(),
        h: f32s(tag::H),
        g: f32s(tag::G),
        m: f32s(tag::M),
        margin: Vec::new(),
        x_box: f32s(tag::X_BOX),
    })
}

/// A governor built from a valid bundle and the bundle's design ID.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The design ID of the bundle.
    pub id: DesignId,
    /// The governor.
    pub governor: AnyGovernor,
}

fn vec_of(r: Option<Reals<'_>>) -> Vec<f64> {
    r.map(|r| r.iter().collect()).unwrap_or_default()
}

/// Spectral radius of the n x n row-major matrix (NaN if the Schur iteration fails).
pub fn spectral_radius(a: &[f64], n: usize) -> f64 {
    if a.len() != n * n || n == 0 {
        return f64::NAN;
    }
    let m = DMatrix::from_fn(n, n, |i, j| a[i * n + j]);
    // A bounded iteration count: a pathological matrix gives "could not be computed".
    match nalgebra::linalg::Schur::try_new(m, 1e-14, 10_000) {
        Some(schur) => schur
            .complex_eigenvalues()
            .iter()
            .map(|z| ComplexField::sqrt(z.re * z.re + z.im * z.im))
            .fold(0.0, f64::max),
        None => f64::NAN,
    }
}

/// Everything [`parse`] checks plus a stable closed loop (spectral radius of A below
/// [`MAX_SPECTRAL_RADIUS`]) and, when the bundle has them, loop blocks that form that closed
/// loop. Allocates (the eigenvalue computation); builds nothing.
pub fn check(bytes: &[u8]) -> Result<View<'_>, BundleError> {
    let view = parse(bytes)?;
    let a = vec_of(view.reals(tag::A));
    let radius = spectral_radius(&a, view.n());
    // NaN (not computed) is refused too.
    if radius.is_nan() || radius >= MAX_SPECTRAL_RADIUS {
        return Err(BundleError::Unstable { radius });
    }
    super::validate_loop_blocks(&view)?;
    Ok(view)
}

/// Validates everything [`check`] does, then builds the governor. A governor is never built
/// from a bad bundle.
pub fn load(bytes: &[u8]) -> Result<Loaded, BundleError> {
    let view = check(bytes)?;
    let governor = match (view.kind(), view.precision()) {
        (Kind::Scalar, Precision::F64) => AnyGovernor::Scalar(build_scalar(&view)?),
        (Kind::Command, Precision::F64) => AnyGovernor::Command(build_command(&view)?),
        (Kind::Scalar, Precision::F32) => {
            let gov = build_scalar_f32(&view)?;
            let buf = alloc::vec![0.0f32; gov.n()];
            AnyGovernor::ScalarF32(gov, buf)
        }
        (Kind::Command, Precision::F32) => {
            return Err(BundleError::Unsupported(
                "the command governor has no single-precision step (docs/precision.md)",
            ))
        }
    };
    Ok(Loaded {
        id: view.design_id(),
        governor,
    })
}

/// The scalar governor's [`Options`] stored in a (parsed) bundle.
pub fn scalar_options(view: &View<'_>) -> Options {
    Options {
        horizon: view.horizon(),
        weights: view.reals(tag::WEIGHTS).map(|w| w.iter().collect()),
        rbar: if view.rbar_rule() == code::RBAR_PREVIOUS {
            RbarRule::Previous
        } else {
            RbarRule::Scaled(view.beta())
        },
        target: if view.target() == code::TARGET_R_STAR {
            Target::RStar
        } else {
            Target::ROpt
        },
        alpha_rule: match view.alpha_rule() {
            code::ALPHA_LITERAL => AlphaRule::Literal,
            code::ALPHA_POSITIVE_ONLY => AlphaRule::PositiveOnly,
            _ => AlphaRule::SignAware,
        },
        fallback: match view.fallback() {
            code::FALLBACK_HOLD => Fallback::Hold,
            code::FALLBACK_RBAR => Fallback::Rbar,
            _ => Fallback::Nearest,
        },
        current_rows: view.current_rows(),
        r0: view.r0(),
    }
}

fn build_scalar(view: &View<'_>) -> Result<Governor, BundleError> {
    let (n, rows) = (view.n(), view.rows());
    let a = vec_of(view.reals(tag::A));
    let h = vec_of(view.reals(tag::H));
    let gov = Governor::new(
        &DMatrix::from_fn(n, n, |i, j| a[i * n + j]),
        &DVector::from_vec(vec_of(view.reals(tag::B))),
        &RowDVector::from_vec(vec_of(view.reals(tag::C))),
        &DMatrix::from_fn(rows, n, |i, j| h[i * n + j]),
        &DVector::from_vec(vec_of(view.reals(tag::G))),
        &DVector::from_vec(vec_of(view.reals(tag::M))),
        scalar_options(view),
    )?;
    Ok(gov)
}

fn build_scalar_f32(view: &View<'_>) -> Result<Governor<f32>, BundleError> {
    let n = view.n();
    let a = vec_of(view.reals(tag::A));
    let rows = certified_rows(view).ok_or(BundleError::Unsupported("not an f32 scalar bundle"))?;
    let gov = Governor::new_f32(
        &DMatrix::from_fn(n, n, |i, j| a[i * n + j]),
        &DVector::from_vec(vec_of(view.reals(tag::B))),
        &RowDVector::from_vec(vec_of(view.reals(tag::C))),
        &rows,
        scalar_options(view),
    )?;
    Ok(gov)
}

/// The command governor's [`CommandOptions`] stored in a (parsed) bundle.
pub fn command_options(view: &View<'_>) -> CommandOptions {
    let int = |i: usize| {
        view.ints(tag::CMD_OPTIONS)
            .and_then(|s| s.get(i))
            .unwrap_or(0)
    };
    let real = |i: usize| {
        view.reals(tag::CMD_REAL)
            .and_then(|s| s.get(i))
            .unwrap_or(f64::NAN)
    };
    CommandOptions {
        max_iter: int(0) as u32,
        line_search: int(1) as u32,
        shift: int(2) as usize,
        r0: real(1),
        deadline_grow: int(3) as u32,
        deadline_hold: int(4) as u32,
        deadline_tol: real(2),
        solver: view
            .ints(tag::CMD_SOLVER)
            .and_then(|s| s.get(0))
            .and_then(|c| CommandSolver::from_code(c as u32))
            .unwrap_or_default(),
        work_budget: view
            .ints(tag::CMD_WORK_BUDGET)
            .and_then(|s| s.get(0))
            .map_or(crate::command::NO_WORK_BUDGET, |b| b as u32),
    }
}

fn build_command(view: &View<'_>) -> Result<CommandGovernor, BundleError> {
    let data = command_data(view);
    let check = check_data(view);
    Ok(CommandGovernor::with_check(
        data.as_data(),
        check.as_ref().map(CheckDataOwned::as_data),
        command_options(view),
    )?)
}

/// The command governor's matrices stored in a (parsed) bundle, decoded (missing sections
/// are empty, a missing `d` NaN: the governor's constructor refuses them).
pub fn command_data(view: &View<'_>) -> CommandDataOwned {
    let reals = |t: u16| vec_of(view.reals(t));
    CommandDataOwned {
        h: reals(tag::CMD_H),
        fx: reals(tag::FX),
        fr: reals(tag::FR),
        a: reals(tag::CMD_A),
        b0: reals(tag::B0),
        bx: reals(tag::BX),
        br: reals(tag::BR),
        mu: reals(tag::MU),
        step_of: view
            .ints(tag::STEP_OF)
            .map(|s| s.iter().collect())
            .unwrap_or_default(),
        mu_late: reals(tag::MU_LATE),
        u_lim: view.u_lim(),
        l: reals(tag::L),
        d: view
            .reals(tag::CMD_REAL)
            .and_then(|s| s.get(0))
            .unwrap_or(f64::NAN),
    }
}

/// The certification data stored in a (parsed) command bundle, decoded; `None` for a bundle
/// without it.
pub fn check_data(view: &View<'_>) -> Option<CheckDataOwned> {
    if !view.has_check() {
        return None;
    }
    let real = |i: usize| {
        view.reals(tag::CHK_REAL)
            .and_then(|s| s.get(i))
            .unwrap_or(f64::NAN)
    };
    let mut check = CheckDataOwned {
        block_of: view
            .ints(tag::BLOCK_OF)
            .map(|s| s.iter().map(|k| k as u32).collect())
            .unwrap_or_default(),
        tol: real(0),
        terminal_tol: real(1),
        ..Default::default()
    };
    // CHECK_TAGS is in CheckData's field order: without the two non-real sections it is the
    // order of `reals_mut` (tests/bundle.rs compares every decoded array with the written one).
    let real_tags = CHECK_TAGS
        .into_iter()
        .filter(|&t| t != tag::BLOCK_OF && t != tag::CHK_REAL);
    for (slot, t) in check.reals_mut().into_iter().zip(real_tags) {
        *slot = vec_of(view.reals(t));
    }
    Some(check)
}
