//! Certified single precision: admissible-set rows tightened so that the f32 step keeps the
//! promise of the f64 design (docs/precision.md has the derivation).
//!
//! The f32 step ([`crate::Governor<f32>`]) computes each row's slack `m' - h' x` in f32 on a
//! state rounded to f32 and on rows rounded to f32. [`certify_f32`] bounds, for every state in a
//! box `|x_j| <= X_j` (the certified operating range, then an input limit of the f32 step),
//! the difference between that computed slack and the exact slack of the f64 design at the
//! true (unrounded) state, and lowers each row's `m'` by it (rounding the result down to f32).
//! A reference the f32 step accepts for a row then keeps that row of the f64 design exactly:
//! the guarantees the step reports (all future samples, current sample) are those of the f64
//! design for the true state. Per row, in the row's normalized units (`h' = h/|g|`,
//! `m' = m/|g|`, `|g|` taken as 1 for a `g = 0` row), with `u = 2^-24`, `gamma_k = k u/(1-k u)`:
//!
//! ```text
//! arithmetic  gamma_{n+1} (|m'| + sum_j |h32_j| X_j) + n 2^-149      (the f32 sum, underflow)
//! rows        sum_j (|h32_j - h'_j| + u64 |h'_j|) X_j                 (h' rounded to f32)
//! state       sum_j |h'_j| (u/(1-u) X_j + 2^-150)                     (x rounded to f32)
//! ```
//!
//! The sum (times `1 + 1e-10` for the f64 evaluation of the bound itself) is the tightening.
//! The certified rows are stored normalized (`g` = +-1 or 0, entries exact f32 values), so
//! building the f32 governor from them rounds nothing further.

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, RowDVector};

use crate::error::{check_finite, Error};
use crate::governor::{Governor, Options};
use crate::real::Real;

/// f32 unit roundoff `2^-24`.
const U32: f64 = <f32 as Real>::UNIT_ROUNDOFF;
/// f64 unit roundoff `2^-53`.
const U64: f64 = <f64 as Real>::UNIT_ROUNDOFF;
/// Smallest positive f32 subnormal, `2^-149`.
const TINY32: f64 = 1.401298464324817e-45;

/// Rows certified for the f32 step, in normalized form, with what the certification cost.
#[derive(Debug, Clone, PartialEq)]
pub struct CertifiedRows {
    /// Number of states n.
    pub n: usize,
    /// Normalized state coefficients `h / |g|` rounded to f32 (rows x n, row-major).
    pub h: Vec<f32>,
    /// Sign of the original g: +1, -1 or 0.
    pub g: Vec<f32>,
    /// Tightened normalized right-hand sides (f32, rounded down).
    pub m: Vec<f32>,
    /// The tightening of each row in the original row's units (`m - |g| m32`, e.g. N), >= 0.
    pub margin: Vec<f64>,
    /// The certified box `|x_j| <= x_box[j]` (f32, rounded up from the request).
    pub x_box: Vec<f32>,
}

impl CertifiedRows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.g.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.g.is_empty()
    }

    /// The rows as f64 blocks `(h, g, m)` for [`crate::ConstraintRows::build`] (exact).
    pub fn blocks(&self) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
        let rows = self.len();
        (
            DMatrix::from_fn(rows, self.n, |i, j| self.h[i * self.n + j] as f64),
            DVector::from_fn(rows, |i, _| self.g[i] as f64),
            DVector::from_fn(rows, |i, _| self.m[i] as f64),
        )
    }
}

/// `gamma_k = k u / (1 - k u)` for the f32 unit roundoff.
fn gamma32(k: usize) -> f64 {
    let ku = k as f64 * U32;
    ku / (1.0 - ku)
}

/// The next f32 after the finite `r` towards +inf (`up`) or -inf (`f32::next_up` needs 1.86).
fn f32_step(r: f32, up: bool) -> f32 {
    if r == 0.0 {
        let tiny = f32::from_bits(1);
        return if up { tiny } else { -tiny };
    }
    let bits = r.to_bits();
    // Away from zero increments the magnitude bits, towards zero decrements them.
    if (r > 0.0) == up {
        f32::from_bits(bits + 1)
    } else {
        f32::from_bits(bits - 1)
    }
}

/// The smallest f32 >= v (v finite, in f32 range).
fn f32_up(v: f64) -> f32 {
    let r = v as f32;
    if (r as f64) < v {
        f32_step(r, true)
    } else {
        r
    }
}

/// The largest f32 <= v (v finite, in f32 range).
fn f32_down(v: f64) -> f32 {
    let r = v as f32;
    if (r as f64) > v {
        f32_step(r, false)
    } else {
        r
    }
}

/// Tightens the rows `h x + g r <= m` (h: rows x n) for the f32 step on states with
/// `|x_j| <= x_box[j]`. Errors: bad shapes or values, a box entry that is not positive and
/// finite or beyond the f32 input limit, and a row whose tightening would use up its whole
/// right-hand side (the box is too large for single precision on that row; the message names
/// it, a smaller box or f64 is the way out).
pub fn certify_f32(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    m: &DVector<f64>,
    x_box: &[f64],
) -> Result<CertifiedRows, Error> {
    let (rows, n) = h.shape();
    if g.len() != rows {
        return Err(Error::Shape("g", rows, g.len()));
    }
    if m.len() != rows {
        return Err(Error::Shape("m", rows, m.len()));
    }
    if x_box.len() != n {
        return Err(Error::Shape("x_box", n, x_box.len()));
    }
    check_finite("h", h.iter())?;
    check_finite("g", g.iter())?;
    check_finite("m", m.iter())?;
    let limit = <f32 as Real>::INPUT_LIMIT as f64;
    if !x_box
        .iter()
        .all(|&v| v.is_finite() && v > 0.0 && v <= limit)
    {
        return Err(Error::Range(
            "x_box",
            "every bound must be positive, finite and at most 1e15",
        ));
    }
    let xb: Vec<f32> = x_box.iter().map(|&v| f32_up(v)).collect();
    let xbf: Vec<f64> = xb.iter().map(|&v| v as f64).collect();
    let gam = gamma32(n + 1);
    let (mut hs, mut gs, mut ms, mut margin) = (
        Vec::with_capacity(rows * n),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
    );
    for l in 0..rows {
        let gl = g[l];
        let s = if gl == 0.0 { 1.0 } else { gl.abs() };
        let mh = m[l] / s;
        let (mut sum_hs, mut data, mut state) = (0.0, 0.0, 0.0);
        for j in 0..n {
            let hh = h[(l, j)] / s;
            let h32 = hh as f32;
            if !h32.is_finite() || h32.abs() > <f32 as Real>::INPUT_LIMIT {
                return Err(Error::NonFinite(
                    "h/|g| (out of range for single precision)",
                ));
            }
            let hsf = h32 as f64;
            sum_hs += hsf.abs() * xbf[j];
            // hs - hh is exact in f64 (Sterbenz, or hs = 0 on underflow).
            data += ((hsf - hh).abs() + U64 * hh.abs()) * xbf[j];
            state += hh.abs() * (1.0 + U64) * (U32 / (1.0 - U32) * xbf[j] + TINY32 / 2.0);
            hs.push(h32);
        }
        let arith = gam * (mh.abs() * (1.0 + U64) + sum_hs) + n as f64 * TINY32;
        let bound = (arith + data + state) * (1.0 + 1e-10);
        // Covers the f64 rounding of m/|g| and of this subtraction.
        let target = mh - bound - 4.0 * U64 * (mh.abs() + bound);
        if !(target > 0.0 && target.is_finite() && (sum_hs + mh.abs()) < 1e36) {
            return Err(Error::Range(
                "x_box",
                "too large for single precision: the f32 rounding bound of some row reaches its \
                 limit m (use a smaller box or f64)",
            ));
        }
        let m32 = f32_down(target);
        if m32 <= 0.0 {
            return Err(Error::Range(
                "x_box",
                "too large for single precision: a tightened limit rounds to zero",
            ));
        }
        gs.push(if gl > 0.0 {
            1.0
        } else if gl < 0.0 {
            -1.0
        } else {
            0.0
        });
        ms.push(m32);
        margin.push(m[l] - s * m32 as f64);
    }
    Ok(CertifiedRows {
        n,
        h: hs,
        g: gs,
        m: ms,
        margin,
        x_box: xb,
    })
}

/// Rounds every entry of a matrix to f32 (and back: exact f32 values in f64).
fn round32<R: nalgebra::Dim, C: nalgebra::Dim, S>(
    v: &nalgebra::Matrix<f64, R, C, S>,
) -> nalgebra::OMatrix<f64, R, C>
where
    S: nalgebra::RawStorage<f64, R, C>,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<R, C>,
{
    v.map(|e| e as f32 as f64)
}

impl Governor<f32> {
    /// The single-precision governor of the closed loop `x+ = A x + B r`, `y = C x` on
    /// certified rows ([`certify_f32`]). A, B and C are rounded to f32 first (so a design
    /// stored in f32 rebuilds the same gains); the prediction gains are computed from them in
    /// f64 and rounded to f32 (they do not enter the guarantee); the weights are rounded to f32
    /// the same way. States outside
    /// `rows.x_box` are invalid input for [`Governor::step`].
    pub fn new_f32(
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        c: &RowDVector<f64>,
        rows: &CertifiedRows,
        options: Options,
    ) -> Result<Self, Error> {
        if rows.h.len() != rows.len() * rows.n
            || rows.m.len() != rows.len()
            || rows.x_box.len() != rows.n
        {
            return Err(Error::Shape(
                "certified rows",
                rows.len() * rows.n,
                rows.h.len(),
            ));
        }
        if !rows.g.iter().all(|&v| v == 1.0 || v == -1.0 || v == 0.0) {
            return Err(Error::Range("certified rows", "g must be +1, -1 or 0"));
        }
        let (h, g, m) = rows.blocks();
        // Weights rounded like A, B, C: an f32 bundle stores them in f32.
        let mut options = options;
        if let Some(w) = options.weights.as_mut() {
            w.iter_mut().for_each(|v| *v = *v as f32 as f64);
        }
        Self::build(
            &round32(a),
            &round32(b),
            &round32(c),
            &h,
            &g,
            &m,
            options,
            rows.x_box.clone(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directed_rounding() {
        let v = 0.1f64;
        assert!(f32_up(v) as f64 >= v && f32_down(v) as f64 <= v);
        assert_eq!(f32_up(0.5), 0.5);
        assert_eq!(f32_down(0.5), 0.5);
        assert!((f32_step(f32_up(v), false) as f64) < v);
        assert!((f32_step(f32_down(v), true) as f64) > v);
        assert!((f32_down(-v) as f64) <= -v && (f32_step(f32_down(-v), true) as f64) > -v);
        assert_eq!(f32_step(0.0, true), f32::from_bits(1));
    }
}
