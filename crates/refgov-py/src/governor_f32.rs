//! `refgov._core.GovernorF32`: the scalar governor stepped in single precision on rows certified
//! for f32 (refgov-core `precision`, docs/precision.md).
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use refgov_core as core;

use crate::convert::{state_into, value_error, vector};
use crate::governor::{Decision, ScalarParts};

/// `(h, g, m)` of the certified rows as float32 arrays.
type Rows32<'py> = (
    Bound<'py, numpy::PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
);

/// The scalar governor in single precision: built from the same design as `Governor` plus the
/// state box the rows are certified for, then stepped with f32 arithmetic.
#[pyclass(module = "refgov._core")]
pub struct GovernorF32 {
    pub inner: core::Governor<f32>,
    rows: core::CertifiedRows,
    /// The f64 state as given (scratch for non-contiguous arrays).
    scratch: Vec<f64>,
    /// The state rounded to f32 for the step (allocated once).
    x32: Vec<f32>,
}

impl GovernorF32 {
    /// Wraps a core f32 governor and the certified rows it was built from (a loaded bundle's
    /// rows carry no per-row margin: `margin` is then empty).
    pub fn from_core(inner: core::Governor<f32>, rows: core::CertifiedRows) -> Self {
        let n = inner.n();
        Self {
            inner,
            rows,
            scratch: vec![0.0; n],
            x32: Vec::with_capacity(n),
        }
    }

    fn step_slice(&mut self, x: &[f64], r_star: f64) -> Decision {
        self.x32.clear();
        self.x32.extend(x.iter().map(|&v| v as f32));
        let d = self.inner.step(&self.x32, r_star as f32);
        core::Decision {
            r: d.r as f64,
            alpha: d.alpha as f64,
            r_opt: d.r_opt as f64,
            status: d.status,
            guarantee: d.guarantee,
        }
        .into()
    }
}

#[pymethods]
impl GovernorF32 {
    #[new]
    #[pyo3(signature = (a, b, c, h, g, m, x_box, *, horizon=3, weights=None, beta=10.0,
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
        x_box: &Bound<'_, PyAny>,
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
        let d = ScalarParts::new(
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
        let x_box = vector("x_box", x_box)?;
        let rows = core::certify_f32(&d.h, &d.g, &d.m, x_box.as_slice()).map_err(value_error)?;
        let inner =
            core::Governor::new_f32(&d.a, &d.b, &d.c, &rows, d.options).map_err(value_error)?;
        Ok(Self::from_core(inner, rows))
    }

    /// One step for the closed-loop state x (shape (n,), float64: rounded to f32 here, as a
    /// target would on input) and the original reference r_star [m]. The decision's values are
    /// the f32 results widened exactly. A state outside the certified box, or non-finite, gives
    /// "invalid_input" and the last reference. A wrong shape raises ValueError.
    fn step(&mut self, x: &Bound<'_, PyAny>, r_star: f64) -> PyResult<Decision> {
        let n = self.inner.n();
        if let Ok(arr) = x.cast::<PyArray1<f64>>() {
            let ro = arr.readonly();
            if ro.len() == n {
                if let Ok(s) = ro.as_slice() {
                    return Ok(self.step_slice(s, r_star));
                }
            }
        }
        state_into(x, &mut self.scratch)?;
        let x = std::mem::take(&mut self.scratch);
        let d = self.step_slice(&x, r_star);
        self.scratch = x;
        Ok(d)
    }

    /// The interval (lo, hi) [m] the f32 rows admit at x (rounded to f32); lo > hi if empty.
    fn interval(&mut self, x: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        state_into(x, &mut self.scratch)?;
        let x32: Vec<f32> = self.scratch.iter().map(|&v| v as f32).collect();
        let set = self
            .inner
            .interval(&x32)
            .ok_or_else(|| PyValueError::new_err("x: non-finite or out of range"))?;
        Ok(if set.nonempty() {
            (set.lo as f64, set.hi as f64)
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        })
    }

    /// Forget the past: the held reference becomes r0 [m] (rounded to f32).
    #[pyo3(signature = (r0=0.0))]
    fn reset(&mut self, r0: f64) -> PyResult<()> {
        self.inner.reset(r0 as f32).map_err(value_error)
    }

    /// The tightening of each row in the row's own units (N for a force limit): m - |g| m32.
    #[getter]
    fn margin<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.rows.margin)
    }

    /// The certified box: |x_j| <= x_box[j] (float32, rounded up from the request).
    #[getter]
    fn x_box<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.rows.x_box)
    }

    /// The certified rows (h, g, m) as float32 arrays: h / |g| rounded, the sign of g, and the
    /// tightened m / |g| rounded down (what the step scans).
    fn rows_f32<'py>(&self, py: Python<'py>) -> PyResult<Rows32<'py>> {
        let h = PyArray1::from_slice(py, &self.rows.h).reshape([self.rows.len(), self.rows.n])?;
        Ok((
            h,
            PyArray1::from_slice(py, &self.rows.g),
            PyArray1::from_slice(py, &self.rows.m),
        ))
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
        self.inner.last_reference() as f64
    }

    fn __repr__(&self) -> String {
        format!(
            "GovernorF32(n={}, rows={}, horizon={})",
            self.inner.n(),
            self.inner.rows().len(),
            self.inner.prediction().horizon()
        )
    }
}
