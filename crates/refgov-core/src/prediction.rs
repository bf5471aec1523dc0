//! The unconstrained one-step MPC reference of the paper, eq. (3)-(7) and (10).
//!
//! With a constant reference r over the horizon, the predicted error at k + j is
//! `e_j = r* - C A^j x - G_j r` with `G_j = C sum_{m<j} A^m B`. Minimizing
//! `J = sum_j w_j e_j^2` (j = 1..i; the j = 0 term does not depend on r) gives
//! `r_opt = (sum_j w_j G_j (r* - C A^j x)) / (sum_j w_j G_j^2) = a r* - k . x`,
//! so the per-sample cost is one dot product; `a` and `k` are computed here once.

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, RowDVector};

use crate::error::{check_finite, Error};
use crate::real::Real;

/// Precomputed gains of the closed-form MPC reference `r_opt = a r* - k . x`.
#[derive(Debug, Clone)]
pub struct Prediction<T = f64> {
    k: Vec<T>,
    a: T,
    horizon: usize,
}

impl Prediction<f64> {
    /// Builds the gains from the closed loop `x+ = A x + B r`, `y = C x`, horizon `i >= 1` and
    /// weights `w_1..w_i` (nonnegative, `None` = all ones as in eq. (10)).
    pub fn new(
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        c: &RowDVector<f64>,
        horizon: usize,
        weights: Option<&[f64]>,
    ) -> Result<Self, Error> {
        Self::build(a, b, c, horizon, weights)
    }
}

impl<T: Real> Prediction<T> {
    /// [`Prediction::new`] in either precision: the gains are computed in f64 and rounded to
    /// `T` (exact for f64); a gain that does not fit `T` is an error.
    pub fn build(
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        c: &RowDVector<f64>,
        horizon: usize,
        weights: Option<&[f64]>,
    ) -> Result<Self, Error> {
        let n = a.nrows();
        if n == 0 {
            return Err(Error::Range("a", "must have at least one state"));
        }
        if a.ncols() != n {
            return Err(Error::Shape("a (columns)", n, a.ncols()));
        }
        if b.len() != n {
            return Err(Error::Shape("b", n, b.len()));
        }
        if c.len() != n {
            return Err(Error::Shape("c", n, c.len()));
        }
        check_finite("a", a.iter())?;
        check_finite("b", b.iter())?;
        check_finite("c", c.iter())?;
        if horizon == 0 {
            return Err(Error::Range("horizon", "must be at least 1"));
        }
        if let Some(w) = weights {
            if w.len() != horizon {
                return Err(Error::Shape("weights", horizon, w.len()));
            }
            check_finite("weights", w.iter())?;
            if w.iter().any(|&v| v < 0.0) {
                return Err(Error::Range("weights", "must be nonnegative"));
            }
        }
        let mut num_k = RowDVector::<f64>::zeros(n);
        let (mut num_a, mut den) = (0.0, 0.0);
        // ca = C A^j, s = sum_{m<j} A^m B, updated for j = 1..i.
        let mut ca = c.clone();
        let mut s = DVector::<f64>::zeros(n);
        let mut a_pow_b = b.clone();
        for j in 1..=horizon {
            ca = &ca * a;
            s += &a_pow_b;
            a_pow_b = a * &a_pow_b;
            let gj = c.dot(&s.transpose());
            let wj = weights.map_or(1.0, |w| w[j - 1]);
            num_k += &ca * (wj * gj);
            num_a += wj * gj;
            den += wj * gj * gj;
        }
        if den <= 0.0 || !den.is_finite() {
            return Err(Error::Range(
                "horizon",
                "the reference has no effect on the weighted predicted output (sum w_j G_j^2 = 0)",
            ));
        }
        let k: Vec<f64> = num_k.iter().map(|v| v / den).collect();
        let a_gain = num_a / den;
        check_finite(
            "prediction gains (a, b, c badly scaled)",
            k.iter().chain([&a_gain]),
        )?;
        let (k, a_gain): (Vec<T>, T) = (
            k.iter().map(|&v| T::from_f64(v)).collect(),
            T::from_f64(a_gain),
        );
        if !k
            .iter()
            .chain([&a_gain])
            .all(|v| v.is_finite() && v.abs() <= T::INPUT_LIMIT)
        {
            return Err(Error::NonFinite(
                "prediction gains (out of range for the step's precision)",
            ));
        }
        Ok(Self {
            k,
            a: a_gain,
            horizon,
        })
    }

    /// `r_opt = a r* - k . x`; `x.len()` must equal [`Self::n`] (checked by the caller).
    #[inline]
    pub fn r_opt(&self, x: &[T], r_star: T) -> T {
        let kx: T = self.k.iter().zip(x).map(|(&k, &x)| k * x).sum();
        self.a * r_star - kx
    }

    /// Number of closed-loop states.
    pub fn n(&self) -> usize {
        self.k.len()
    }

    /// The prediction horizon i.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The state gain k of `r_opt = a r* - k . x`.
    pub fn state_gain(&self) -> &[T] {
        &self.k
    }

    /// The reference gain a of `r_opt = a r* - k . x`.
    pub fn reference_gain(&self) -> T {
        self.a
    }
}
