//! Closed-loop simulation with the plant and the controller as separate discrete blocks.
//!
//! This is the batched form the Python studies call: one call runs a whole impulse response
//! (thousands of samples) in Rust. The loop per sample is the one a real controller runs:
//! measure y, let the governor (if any) choose r, controller output u = C_c x_c + D_c (r - y),
//! optional saturation of the plant input (with optional anti-windup), then both blocks advance.
//! The closed-loop state handed to the governor is `x = [x_p, x_c]`.

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, RowDVector};

use crate::error::{check_finite, Error};
use crate::governor::Governor;
use crate::real::Real;

/// Discrete plant `x_p+ = A_p x_p + B_p u + B_w w`, `y = C_p x_p`.
#[derive(Debug, Clone)]
pub struct Plant {
    /// State matrix A_p (np x np).
    pub a: DMatrix<f64>,
    /// Control input column B_p (np).
    pub b: DVector<f64>,
    /// Output row C_p (np).
    pub c: RowDVector<f64>,
    /// Disturbance input column B_w (np); the usual choice is B_p (force at the plant input).
    pub bw: DVector<f64>,
}

/// Discrete controller `x_c+ = A_c x_c + B_c e`, `u = C_c x_c + D_c e`, `e = r - y`.
#[derive(Debug, Clone)]
pub struct Controller {
    /// State matrix A_c (nc x nc).
    pub a: DMatrix<f64>,
    /// Error input column B_c (nc).
    pub b: DVector<f64>,
    /// Output row C_c (nc).
    pub c: RowDVector<f64>,
    /// Feedthrough D_c.
    pub d: f64,
}

/// Saturation and anti-windup of the plant input.
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Plain clipping of the plant input at +-u_sat; `None` = no saturation in the loop.
    pub u_sat: Option<f64>,
    /// Back-calculation gain (nc): `x_c+ += aw_gain (u - u_cmd)`.
    pub aw_gain: Option<DVector<f64>>,
    /// Conditional integration: hold x_c while saturated and the error pushes further.
    pub conditional: bool,
}

/// Output buffers, one entry per sample (`x`: N x n row-major, state before the step).
pub struct Trace<'a> {
    /// Applied reference.
    pub r: &'a mut [f64],
    /// Governor alpha (1 without a governor).
    pub alpha: &'a mut [f64],
    /// Unconstrained MPC reference (r* without a governor).
    pub r_opt: &'a mut [f64],
    /// [`crate::Status`] code.
    pub status: &'a mut [u8],
    /// [`crate::Guarantee`] code.
    pub guarantee: &'a mut [u8],
    /// Plant input after saturation.
    pub u: &'a mut [f64],
    /// Controller output before saturation.
    pub u_cmd: &'a mut [f64],
    /// Measured output y.
    pub y: &'a mut [f64],
    /// Closed-loop state `[x_p, x_c]` at the start of each sample.
    pub x: &'a mut [f64],
}

/// `empty_ok`: a block without states (a static gain, e.g. a P controller) is allowed.
fn check_block(
    name: [&'static str; 3],
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &RowDVector<f64>,
    empty_ok: bool,
) -> Result<usize, Error> {
    let n = a.nrows();
    if (n == 0 && !empty_ok) || a.ncols() != n {
        return Err(Error::Range(
            name[0],
            if empty_ok {
                "must be a square matrix"
            } else {
                "must be a nonempty square matrix"
            },
        ));
    }
    if b.len() != n {
        return Err(Error::Shape(name[1], n, b.len()));
    }
    if c.len() != n {
        return Err(Error::Shape(name[2], n, c.len()));
    }
    check_finite(name[0], a.iter())?;
    check_finite(name[1], b.iter())?;
    check_finite(name[2], c.iter())?;
    Ok(n)
}

fn row_major(a: &DMatrix<f64>) -> Vec<f64> {
    let (rows, cols) = a.shape();
    (0..rows * cols).map(|k| a[(k / cols, k % cols)]).collect()
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// Checks what every batched run needs: the two blocks, the options, `w`, `r_star` (one entry
/// per sample) and the initial states. Returns `(np, nc)`.
pub(crate) fn check_loop(
    plant: &Plant,
    ctrl: &Controller,
    w: &[f64],
    r_star: &[f64],
    opts: &SimOptions,
    xp0: &[f64],
    xc0: &[f64],
) -> Result<(usize, usize), Error> {
    let np = check_block(["ap", "bp", "cp"], &plant.a, &plant.b, &plant.c, false)?;
    let nc = check_block(["ac", "bc", "cc"], &ctrl.a, &ctrl.b, &ctrl.c, true)?;
    if plant.bw.len() != np {
        return Err(Error::Shape("bw", np, plant.bw.len()));
    }
    check_finite("bw", plant.bw.iter())?;
    check_finite("dc", [&ctrl.d])?;
    check_finite("w", w.iter())?;
    check_finite("r_star", r_star.iter())?;
    if r_star.len() != w.len() {
        return Err(Error::Shape("r_star", w.len(), r_star.len()));
    }
    if xp0.len() != np {
        return Err(Error::Shape("xp0", np, xp0.len()));
    }
    if xc0.len() != nc {
        return Err(Error::Shape("xc0", nc, xc0.len()));
    }
    check_finite("xp0", xp0.iter())?;
    check_finite("xc0", xc0.iter())?;
    if let Some(u_sat) = opts.u_sat {
        if !(u_sat.is_finite() && u_sat > 0.0) {
            return Err(Error::Range("u_sat", "must be finite and positive"));
        }
    }
    if let Some(k) = &opts.aw_gain {
        if k.len() != nc {
            return Err(Error::Shape("aw_gain", nc, k.len()));
        }
        check_finite("aw_gain", k.iter())?;
    }
    Ok((np, nc))
}

/// The per-sample closed loop every batched run shares (arguments checked by [`check_loop`];
/// `x_out` holds `w.len() * n` entries). Each sample: y, then `choose(k, x)` gives the
/// reference for the state `x = [x_p, x_c]` (and records what the reference shaper reports),
/// then the controller output, the optional saturation and anti-windup, both blocks advance,
/// and `record(k, y, u_cmd, u)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_loop(
    plant: &Plant,
    ctrl: &Controller,
    w: &[f64],
    opts: &SimOptions,
    xp0: &[f64],
    xc0: &[f64],
    x_out: &mut [f64],
    mut choose: impl FnMut(usize, &[f64]) -> f64,
    mut record: impl FnMut(usize, f64, f64, f64),
) {
    let (np, nc) = (xp0.len(), xc0.len());
    let n = np + nc;
    // Row-major copies of the blocks: the per-sample loop is then plain slice arithmetic on a
    // few numbers (general matrix-vector calls cost more than the 2x2 products themselves).
    let ap = row_major(&plant.a);
    let ac = row_major(&ctrl.a);
    let zeros = DVector::zeros(nc);
    let kaw = opts.aw_gain.as_ref().unwrap_or(&zeros);
    let (bp, bw, cp) = (plant.b.as_slice(), plant.bw.as_slice(), plant.c.as_slice());
    let (bc, cc, dc) = (ctrl.b.as_slice(), ctrl.c.as_slice(), ctrl.d);
    let kaw = kaw.as_slice();
    let mut x: Vec<f64> = xp0.iter().chain(xc0.iter()).copied().collect();
    let mut next = x.clone();
    for (k, &wk) in w.iter().enumerate() {
        x_out[k * n..(k + 1) * n].copy_from_slice(&x);
        let (xp, xc) = x.split_at(np);
        let y = dot(cp, xp);
        let r = choose(k, &x);
        let e = r - y;
        let u_cmd = dot(cc, xc) + dc * e;
        let u = match opts.u_sat {
            Some(lim) => u_cmd.clamp(-lim, lim),
            None => u_cmd,
        };
        let freeze = opts.conditional && u != u_cmd && e * u_cmd > 0.0;
        // Without anti-windup the term is exactly zero, whatever u - u_cmd is.
        let windup = if opts.aw_gain.is_some() {
            u - u_cmd
        } else {
            0.0
        };
        let (xp_next, xc_next) = next.split_at_mut(np);
        for (i, v) in xp_next.iter_mut().enumerate() {
            *v = dot(&ap[i * np..(i + 1) * np], xp) + bp[i] * u + bw[i] * wk;
        }
        for (i, v) in xc_next.iter_mut().enumerate() {
            *v = if freeze {
                xc[i]
            } else {
                dot(&ac[i * nc..(i + 1) * nc], xc) + bc[i] * e + kaw[i] * windup
            };
        }
        core::mem::swap(&mut x, &mut next);
        record(k, y, u_cmd, u);
    }
}

/// Runs `w.len()` samples from `x_p0`, `x_c0`. `r_star` has one entry per sample.
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    plant: &Plant,
    ctrl: &Controller,
    w: &[f64],
    r_star: &[f64],
    governor: Option<&mut Governor>,
    opts: &SimOptions,
    xp0: &DVector<f64>,
    xc0: &DVector<f64>,
    out: Trace<'_>,
) -> Result<(), Error> {
    simulate_in(plant, ctrl, w, r_star, governor, opts, xp0, xc0, out)
}

/// [`simulate`] with a governor of either precision: the loop itself runs in f64 (the true
/// loop), the governor is given the state and r* rounded to its precision, and its reference
/// is applied exactly (widened). With `Governor<f32>` this is the forward simulation that checks
/// the certified single-precision step (docs/precision.md).
#[allow(clippy::too_many_arguments)]
pub fn simulate_in<T: Real>(
    plant: &Plant,
    ctrl: &Controller,
    w: &[f64],
    r_star: &[f64],
    mut governor: Option<&mut Governor<T>>,
    opts: &SimOptions,
    xp0: &DVector<f64>,
    xc0: &DVector<f64>,
    out: Trace<'_>,
) -> Result<(), Error> {
    let (xp0, xc0) = (xp0.as_slice(), xc0.as_slice());
    let (np, nc) = check_loop(plant, ctrl, w, r_star, opts, xp0, xc0)?;
    let n = np + nc;
    let steps = w.len();
    if let Some(gov) = governor.as_deref() {
        if gov.n() != n {
            return Err(Error::Shape("governor (states)", n, gov.n()));
        }
    }
    for (len, name) in [
        (out.r.len(), "trace r"),
        (out.alpha.len(), "trace alpha"),
        (out.r_opt.len(), "trace r_opt"),
        (out.status.len(), "trace status"),
        (out.guarantee.len(), "trace guarantee"),
        (out.u.len(), "trace u"),
        (out.u_cmd.len(), "trace u_cmd"),
        (out.y.len(), "trace y"),
    ] {
        if len != steps {
            return Err(Error::Shape(name, steps, len));
        }
    }
    if out.x.len() != steps * n {
        return Err(Error::Shape("trace x", steps * n, out.x.len()));
    }
    let Trace {
        r: r_out,
        alpha: alpha_out,
        r_opt: r_opt_out,
        status: status_out,
        guarantee: guarantee_out,
        u: u_out,
        u_cmd: u_cmd_out,
        y: y_out,
        x: x_out,
    } = out;
    // The state in the governor's precision (a copy, exact for f64).
    let mut xt: Vec<T> = Vec::with_capacity(n);
    let choose = |k: usize, x: &[f64]| {
        let (r, alpha, r_opt, status, guarantee) = match governor.as_deref_mut() {
            Some(gov) => {
                xt.clear();
                xt.extend(x.iter().map(|&v| T::from_f64(v)));
                let d = gov.step(&xt, T::from_f64(r_star[k]));
                (
                    d.r.to_f64(),
                    d.alpha.to_f64(),
                    d.r_opt.to_f64(),
                    d.status as u8,
                    d.guarantee as u8,
                )
            }
            None => (r_star[k], 1.0, r_star[k], 0, 0),
        };
        r_out[k] = r;
        alpha_out[k] = alpha;
        r_opt_out[k] = r_opt;
        status_out[k] = status;
        guarantee_out[k] = guarantee;
        r
    };
    let record = |k: usize, y: f64, u_cmd: f64, u: f64| {
        y_out[k] = y;
        u_cmd_out[k] = u_cmd;
        u_out[k] = u;
    };
    run_loop(plant, ctrl, w, opts, xp0, xc0, x_out, choose, record);
    Ok(())
}
