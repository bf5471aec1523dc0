//! The per-sample problem data (`CommandData`, built offline by
//! `refgov.command.design_command_governor`), its owned form (`CommandDataOwned`) and its
//! validation.

use alloc::vec::Vec;

use crate::error::{check_finite, Error};

/// The per-sample matrices (row-major), as built by `refgov.command.design_command_governor`.
#[derive(Debug, Clone, Copy)]
pub struct CommandData<'a> {
    /// Cost Hessian, nz x nz, symmetric positive definite.
    pub h: &'a [f64],
    /// Cost gradient state gain, nz x n.
    pub fx: &'a [f64],
    /// Cost gradient reference gain, nz.
    pub fr: &'a [f64],
    /// Hinge rows, rows x nz.
    pub a: &'a [f64],
    /// Hinge right-hand side constant, rows.
    pub b0: &'a [f64],
    /// Hinge right-hand side state gain, rows x n.
    pub bx: &'a [f64],
    /// Hinge right-hand side reference gain, rows.
    pub br: &'a [f64],
    /// Hinge weights, rows (>= 0).
    pub mu: &'a [f64],
    /// Deadline rows: the predicted sample (>= 1) each row belongs to, -1 for rows that are
    /// not deadline rows; empty slice: no deadline.
    pub step_of: &'a [i64],
    /// Weights of the deadline rows at and after the deadline (rows; empty with `step_of`).
    pub mu_late: &'a [f64],
    /// The controller output limit of the current sample: `u_0` is clamped to `[-u_lim, u_lim]`.
    pub u_lim: f64,
    /// `u = l x + d r`: the loop's constraint output row, n.
    pub l: &'a [f64],
    /// `u = l x + d r`: the loop's feedthrough (nonzero).
    pub d: f64,
}

/// [`CommandData`]'s arrays, owned: what a reader of the design (bundle, Python arguments, an
/// exported file) or a test fixture fills in, and [`as_data`](Self::as_data) lends to the
/// governor's constructor or the bundle writer. Fields as in [`CommandData`]; nothing is
/// checked until a governor is built from it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CommandDataOwned {
    /// Cost Hessian, nz x nz.
    pub h: Vec<f64>,
    /// Cost gradient state gain, nz x n.
    pub fx: Vec<f64>,
    /// Cost gradient reference gain, nz.
    pub fr: Vec<f64>,
    /// Hinge rows, rows x nz.
    pub a: Vec<f64>,
    /// Hinge right-hand side constant, rows.
    pub b0: Vec<f64>,
    /// Hinge right-hand side state gain, rows x n.
    pub bx: Vec<f64>,
    /// Hinge right-hand side reference gain, rows.
    pub br: Vec<f64>,
    /// Hinge weights, rows.
    pub mu: Vec<f64>,
    /// Deadline rows' predicted sample, -1 for other rows (rows; empty: no deadline).
    pub step_of: Vec<i64>,
    /// Weights of the deadline rows at and after the deadline (rows; empty with `step_of`).
    pub mu_late: Vec<f64>,
    /// The controller output limit of the current sample.
    pub u_lim: f64,
    /// `u = l x + d r`: the constraint output row, n.
    pub l: Vec<f64>,
    /// `u = l x + d r`: the feedthrough.
    pub d: f64,
}

impl CommandDataOwned {
    /// The borrowed view the governor and the bundle writer take.
    pub fn as_data(&self) -> CommandData<'_> {
        CommandData {
            h: &self.h,
            fx: &self.fx,
            fr: &self.fr,
            a: &self.a,
            b0: &self.b0,
            bx: &self.bx,
            br: &self.br,
            mu: &self.mu,
            step_of: &self.step_of,
            mu_late: &self.mu_late,
            u_lim: self.u_lim,
            l: &self.l,
            d: self.d,
        }
    }
}

pub(crate) fn check_len(name: &'static str, v: &[f64], want: usize) -> Result<(), Error> {
    if v.len() != want {
        return Err(Error::Shape(name, want, v.len()));
    }
    Ok(())
}

impl CommandData<'_> {
    /// Checks sizes (`nz = fr.len()`, `n = l.len()`, `rows = b0.len()`), finiteness, signs
    /// and symmetry; returns `(n, nz, rows)`. Positive definiteness of `h` is checked by the
    /// solver's factorization.
    pub(crate) fn validate(&self) -> Result<(usize, usize, usize), Error> {
        let nz = self.fr.len();
        let n = self.l.len();
        let rows = self.b0.len();
        if nz == 0 {
            return Err(Error::Range("fr", "needs at least one decision variable"));
        }
        if n == 0 {
            return Err(Error::Range("l", "needs at least one state"));
        }
        check_len("h", self.h, nz * nz)?;
        check_len("fx", self.fx, nz * n)?;
        check_len("a", self.a, rows * nz)?;
        check_len("bx", self.bx, rows * n)?;
        check_len("br", self.br, rows)?;
        check_len("mu", self.mu, rows)?;
        if !self.step_of.is_empty() || !self.mu_late.is_empty() {
            if self.step_of.len() != rows {
                return Err(Error::Shape("step_of", rows, self.step_of.len()));
            }
            check_len("mu_late", self.mu_late, rows)?;
            check_finite("mu_late", self.mu_late.iter())?;
            if self.mu_late.iter().any(|&v| v < 0.0) {
                return Err(Error::Range("mu_late", "must be nonnegative"));
            }
            if self.step_of.iter().any(|j| !(-1..=1 << 30).contains(j)) {
                return Err(Error::Range("step_of", "must be -1 or a sample index >= 0"));
            }
        }
        for (name, v) in [
            ("h", self.h),
            ("fx", self.fx),
            ("fr", self.fr),
            ("a", self.a),
            ("b0", self.b0),
            ("bx", self.bx),
            ("br", self.br),
            ("mu", self.mu),
            ("l", self.l),
        ] {
            check_finite(name, v.iter())?;
        }
        check_finite("d", [&self.d])?;
        if self.d == 0.0 {
            return Err(Error::Range("d", "must be nonzero (u is set through r)"));
        }
        if self.mu.iter().any(|&v| v < 0.0) {
            return Err(Error::Range("mu", "must be nonnegative"));
        }
        if !(self.u_lim.is_finite() && self.u_lim > 0.0) {
            return Err(Error::Range("u_lim", "must be finite and positive"));
        }
        for i in 0..nz {
            for j in 0..i {
                let (p, q) = (self.h[i * nz + j], self.h[j * nz + i]);
                if (p - q).abs() > 1e-9 * (p.abs() + q.abs()) + 1e-300 {
                    return Err(Error::Range("h", "must be symmetric"));
                }
            }
        }
        Ok((n, nz, rows))
    }
}
