//! `refgov._core.Governor` and `refgov._core.Decision`.
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use refgov_core as core;

use crate::convert::{finite, matrix, row, samples, square, state_into, value_error, vector};

/// Status names, indexed by the core's `Status` code.
pub const STATUS: [&str; 4] = ["admissible", "fallback", "invalid_input", "inadmissible"];
/// Guarantee names, indexed by the core's `Guarantee` code.
pub const GUARANTEE: [&str; 3] = ["all_future", "current_sample", "none"];

/// The result of one governor step.
#[pyclass(frozen, module = "refgov._core")]
pub struct Decision {
    /// Applied reference [m].
    #[pyo3(get)]
    r: f64,
    /// Blend factor of r(alpha) = (1 - alpha) rbar + alpha r_opt.
    #[pyo3(get)]
    alpha: f64,
    /// Unconstrained MPC reference [m].
    #[pyo3(get)]
    r_opt: f64,
    /// "admissible", "fallback", "invalid_input" or "inadmissible".
    #[pyo3(get)]
    status: &'static str,
    /// "all_future", "current_sample" or "none".
    #[pyo3(get)]
    guarantee: &'static str,
}

#[pymethods]
impl Decision {
    fn __repr__(&self) -> String {
        format!(
            "Decision(r={:e}, alpha={}, r_opt={:e}, status='{}', guarantee='{}')",
            self.r, self.alpha, self.r_opt, self.status, self.guarantee
        )
    }
}

impl From<core::Decision> for Decision {
    fn from(d: core::Decision) -> Self {
        Self {
            r: d.r,
            alpha: d.alpha,
            r_opt: d.r_opt,
            status: STATUS[d.status as usize],
            guarantee: GUARANTEE[d.guarantee as usize],
        }
    }
}

/// The reference governor: built once from the closed loop and the admissible-set rows,
/// then stepped every sample.
#[pyclass(module = "refgov._core")]
pub struct Governor {
    pub inner: core::Governor,
    /// Scratch for non-contiguous state arrays (allocated once here, not per step).
    scratch: Vec<f64>,
}

fn parse<T: Copy>(name: &str, value: &str, table: &[(&str, T)]) -> PyResult<T> {
    table
        .iter()
        .find(|(k, _)| *k == value)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<&str> = table.iter().map(|(k, _)| *k).collect();
            PyValueError::new_err(format!(
                "{name}: unknown value {value:?}, expected one of {names:?}"
            ))
        })
}

/// The validated arguments of `Governor(...)`, shared with the bundle writer so that a
/// bundle and an in-memory governor come from the same conversion.
pub struct ScalarParts {
    pub a: nalgebra::DMatrix<f64>,
    pub b: nalgebra::DVector<f64>,
    pub c: nalgebra::RowDVector<f64>,
    pub h: nalgebra::DMatrix<f64>,
    pub g: nalgebra::DVector<f64>,
    pub m: nalgebra::DVector<f64>,
    pub options: core::Options,
}

impl ScalarParts {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        c: &Bound<'_, PyAny>,
        h: &Bound<'_, PyAny>,
        g: &Bound<'_, PyAny>,
        m: &Bound<'_, PyAny>,
        horizon: i64,
        weights: Option<&Bound<'_, PyAny>>,
        beta: f64,
        rbar: &str,
        target: &str,
        alpha_rule: &str,
        fallback: &str,
        current_rows: Option<i64>,
        r0: f64,
    ) -> PyResult<Self> {
        if horizon < 1 {
            return Err(PyValueError::new_err(format!(
                "horizon: must be at least 1, got {horizon}"
            )));
        }
        let a = square("a", a)?;
        let n = a.nrows();
        let h = matrix("h", h)?;
        let h = if h.nrows() == 0 {
            nalgebra::DMatrix::zeros(0, n)
        } else if h.ncols() != n {
            return Err(PyValueError::new_err(format!(
                "h: expected {n} columns (one per closed-loop state), got {}",
                h.ncols()
            )));
        } else {
            h
        };
        let beta = finite("beta", beta)?;
        let r0 = finite("r0", r0)?;
        let rows = h.nrows();
        let current_rows = match current_rows {
            None => rows.min(2),
            Some(q) if q >= 0 && (q as usize) <= rows => q as usize,
            Some(q) => {
                return Err(PyValueError::new_err(format!(
                    "current_rows: must be in [0, {rows}], got {q}"
                )))
            }
        };
        let weights = match weights {
            Some(w) => Some(samples("weights", w)?),
            None => None,
        };
        let options = core::Options {
            horizon: horizon as usize,
            weights,
            rbar: match parse("rbar", rbar, &[("scaled", 0), ("previous", 1)])? {
                0 => core::RbarRule::Scaled(beta),
                _ => core::RbarRule::Previous,
            },
            target: parse(
                "target",
                target,
                &[
                    ("r_opt", core::Target::ROpt),
                    ("r_star", core::Target::RStar),
                ],
            )?,
            alpha_rule: parse(
                "alpha_rule",
                alpha_rule,
                &[
                    ("sign_aware", core::AlphaRule::SignAware),
                    ("literal", core::AlphaRule::Literal),
                    ("positive_only", core::AlphaRule::PositiveOnly),
                ],
            )?,
            fallback: parse(
                "fallback",
                fallback,
                &[
                    ("nearest", core::Fallback::Nearest),
                    ("hold", core::Fallback::Hold),
                    ("rbar", core::Fallback::Rbar),
                ],
            )?,
            current_rows,
            r0,
        };
        Ok(Self {
            a,
            b: vector("b", b)?,
            c: row("c", c)?,
            h,
            g: vector("g", g)?,
            m: vector("m", m)?,
            options,
        })
    }

    /// The core governor (its constructor checks what the conversion does not).
    pub fn build(&self) -> PyResult<core::Governor> {
        core::Governor::new(
            &self.a,
            &self.b,
            &self.c,
            &self.h,
            &self.g,
            &self.m,
            self.options.clone(),
        )
        .map_err(value_error)
    }
}

impl Governor {
    /// Wraps a core governor (built here or loaded from a bundle).
    pub fn from_core(inner: core::Governor) -> Self {
        let n = inner.n();
        Self {
            inner,
            scratch: vec![0.0; n],
        }
    }

    /// Copies x into the scratch buffer; non-finite values are kept (the step reports them).
    fn load(&mut self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        state_into(x, &mut self.scratch)
    }

    fn load_finite(&mut self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        self.load(x)?;
        if self.scratch.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(PyValueError::new_err("x: contains NaN or infinity"))
        }
    }
}

#[pymethods]
impl Governor {
    #[new]
    #[pyo3(signature = (a, b, c, h, g, m, *, horizon=3, weights=None, beta=10.0,
                        rbar="scaled", target="r_opt", alpha_rule="sign_aware",
                        fallback="nearest", current_rows=None, r0=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        c: &Bound<'_, PyAny>,
        h: &Bound<'_, PyAny>,
        g: &Bound<'_, PyAny>,
        m: &Bound<'_, PyAny>,
        horizon: i64,
        weights: Option<&Bound<'_, PyAny>>,
        beta: f64,
        rbar: &str,
        target: &str,
        alpha_rule: &str,
        fallback: &str,
        current_rows: Option<i64>,
        r0: f64,
    ) -> PyResult<Self> {
        let parts = ScalarParts::new(
            a,
            b,
            c,
            h,
            g,
            m,
            horizon,
            weights,
            beta,
            rbar,
            target,
            alpha_rule,
            fallback,
            current_rows,
            r0,
        )?;
        Ok(Self::from_core(parts.build()?))
    }

    /// One governor step for the closed-loop state x (shape (n,)) and original reference
    /// r_star [m]. Never raises for bad values: a non-finite x or r_star gives status
    /// "invalid_input" and the last applied reference. A wrong shape raises ValueError.
    fn step(&mut self, x: &Bound<'_, PyAny>, r_star: f64) -> PyResult<Decision> {
        let n = self.inner.n();
        // Fast path: a contiguous float64 array is read in place.
        if let Ok(arr) = x.cast::<PyArray1<f64>>() {
            let ro = arr.readonly();
            if ro.len() == n {
                if let Ok(s) = ro.as_slice() {
                    return Ok(self.inner.step(s, r_star).into());
                }
            }
        }
        self.load(x)?;
        Ok(self.inner.step(&self.scratch, r_star).into())
    }

    /// The unconstrained MPC reference r_opt [m] at state x.
    fn r_opt(&mut self, x: &Bound<'_, PyAny>, r_star: f64) -> PyResult<f64> {
        self.load_finite(x)?;
        self.inner
            .r_opt(&self.scratch, finite("r_star", r_star)?)
            .ok_or_else(|| PyValueError::new_err("x: out of range"))
    }

    /// The interval (lo, hi) [m] of constant references admissible at x; lo > hi if empty.
    fn interval(&mut self, x: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        self.load_finite(x)?;
        let set = self
            .inner
            .interval(&self.scratch)
            .ok_or_else(|| PyValueError::new_err("x: out of range"))?;
        Ok(if set.nonempty() {
            (set.lo, set.hi)
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        })
    }

    /// Forget the past: the held reference becomes r0 [m].
    #[pyo3(signature = (r0=0.0))]
    fn reset(&mut self, r0: f64) -> PyResult<()> {
        self.inner.reset(r0).map_err(value_error)
    }

    /// Number of closed-loop states.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }

    /// Number of admissible-set rows.
    #[getter]
    fn rows(&self) -> usize {
        self.inner.rows().len()
    }

    /// Prediction horizon i.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.prediction().horizon()
    }

    /// The last applied reference [m].
    #[getter]
    fn last_reference(&self) -> f64 {
        self.inner.last_reference()
    }

    fn __repr__(&self) -> String {
        format!(
            "Governor(n={}, rows={}, horizon={})",
            self.inner.n(),
            self.inner.rows().len(),
            self.inner.prediction().horizon()
        )
    }
}
