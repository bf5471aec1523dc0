//! numpy -> nalgebra conversions with errors that name the argument.
use nalgebra::{DMatrix, DVector, RowDVector};
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A core error as a Python `ValueError`.
pub fn value_error(e: refgov_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn check_finite(name: &str, mut it: impl Iterator<Item = f64>) -> PyResult<()> {
    if it.all(f64::is_finite) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: contains NaN or infinity"
        )))
    }
}

/// A 2-D float64 array (any strides) as a matrix.
pub fn matrix(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<DMatrix<f64>> {
    let v = a.as_array();
    let m = DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[[i, j]]);
    check_finite(name, m.iter().copied())?;
    Ok(m)
}

/// A 1-D float64 array (any strides) as a column vector.
pub fn vector(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<DVector<f64>> {
    let v = a.as_array();
    let out = DVector::from_iterator(v.len(), v.iter().copied());
    check_finite(name, out.iter().copied())?;
    Ok(out)
}

/// A 1-D float64 array as a row vector.
pub fn row(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<RowDVector<f64>> {
    Ok(vector(name, a)?.transpose())
}

/// Requires `a` to be square with `n` rows, naming the argument otherwise.
pub fn square(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<DMatrix<f64>> {
    let shape = a.shape();
    if shape[0] != shape[1] || shape[0] == 0 {
        return Err(PyValueError::new_err(format!(
            "{name}: must be a nonempty square matrix, got shape ({}, {})",
            shape[0], shape[1]
        )));
    }
    matrix(name, a)
}
