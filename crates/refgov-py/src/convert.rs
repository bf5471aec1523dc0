//! Python objects -> nalgebra blocks, with `ValueError`s that name the argument.
//!
//! Anything numpy can turn into a float64 array is accepted (lists, int arrays, any strides).
use nalgebra::{DMatrix, DVector, RowDVector};
use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A core error as a Python `ValueError`.
pub fn value_error(e: refgov_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn err(msg: String) -> PyErr {
    PyValueError::new_err(msg)
}

fn array<'py>(
    name: &str,
    obj: &Bound<'py, PyAny>,
    ndim: usize,
) -> PyResult<PyArrayLikeDyn<'py, f64, AllowTypeChange>> {
    let arr: PyArrayLikeDyn<'py, f64, AllowTypeChange> = obj
        .extract()
        .map_err(|_| err(format!("{name}: expected an array of floats")))?;
    if arr.ndim() != ndim {
        return Err(err(format!(
            "{name}: expected a {ndim}-D array, got {}-D with shape {:?}",
            arr.ndim(),
            arr.shape()
        )));
    }
    if !arr.as_array().iter().all(|v| v.is_finite()) {
        return Err(err(format!("{name}: contains NaN or infinity")));
    }
    Ok(arr)
}

/// A 2-D array as a matrix.
pub fn matrix(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<DMatrix<f64>> {
    let arr = array(name, obj, 2)?;
    let v = arr.as_array();
    let s = v.shape();
    Ok(DMatrix::from_fn(s[0], s[1], |i, j| v[[i, j]]))
}

/// A nonempty square 2-D array as a matrix.
pub fn square(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<DMatrix<f64>> {
    let m = matrix(name, obj)?;
    if m.nrows() != m.ncols() || m.nrows() == 0 {
        return Err(err(format!(
            "{name}: must be a nonempty square matrix, got shape ({}, {})",
            m.nrows(),
            m.ncols()
        )));
    }
    Ok(m)
}

/// A 1-D array as a column vector.
pub fn vector(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<DVector<f64>> {
    let arr = array(name, obj, 1)?;
    let v = arr.as_array();
    Ok(DVector::from_iterator(v.len(), v.iter().copied()))
}

/// A 1-D array as a `Vec` (a signal, one entry a sample, or a list of gains).
pub fn samples(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let arr = array(name, obj, 1)?;
    Ok(arr.as_array().iter().copied().collect())
}

/// An array of dimension `ndim`, flattened row-major, and its shape.
pub fn flat(name: &str, obj: &Bound<'_, PyAny>, ndim: usize) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let arr = array(name, obj, ndim)?;
    Ok((
        arr.as_array().iter().copied().collect(),
        arr.shape().to_vec(),
    ))
}

/// The original reference r* [m] of a run of `steps` samples: 0 when not given, a float held
/// for every sample, or an array (its length is the caller's check).
pub fn reference(obj: Option<&Bound<'_, PyAny>>, steps: usize) -> PyResult<Vec<f64>> {
    match obj {
        None => Ok(vec![0.0; steps]),
        Some(obj) => match obj.extract::<f64>() {
            Ok(v) => Ok(vec![finite("r_star", v)?; steps]),
            Err(_) => samples("r_star", obj),
        },
    }
}

/// Sets `out["name"] = name` as a numpy array for each listed `Vec` (the key is the variable's
/// name), in the order listed.
macro_rules! set_arrays {
    ($out:expr, $py:expr; $($name:ident),+ $(,)?) => {
        $($out.set_item(stringify!($name), numpy::IntoPyArray::into_pyarray($name, $py))?;)+
    };
}
pub(crate) use set_arrays;

/// A 1-D array as a row vector.
pub fn row(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<RowDVector<f64>> {
    Ok(vector(name, obj)?.transpose())
}

/// A finite float, naming the argument otherwise.
pub fn finite(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(err(format!("{name}: must be finite, got {v}")))
    }
}

/// The discrete plant block `(ap, bp, cp)`; the disturbance column `bw` defaults to `bp`.
pub fn plant(
    ap: &Bound<'_, PyAny>,
    bp: &Bound<'_, PyAny>,
    cp: &Bound<'_, PyAny>,
    bw: Option<&Bound<'_, PyAny>>,
) -> PyResult<refgov_core::Plant> {
    let b = vector("bp", bp)?;
    Ok(refgov_core::Plant {
        a: square("ap", ap)?,
        bw: match bw {
            Some(v) => vector("bw", v)?,
            None => b.clone(),
        },
        b,
        c: row("cp", cp)?,
    })
}

/// The discrete controller block `(ac, bc, cc, dc)`.
pub fn controller(
    ac: &Bound<'_, PyAny>,
    bc: &Bound<'_, PyAny>,
    cc: &Bound<'_, PyAny>,
    dc: f64,
) -> PyResult<refgov_core::Controller> {
    // A controller without states (a static gain) has a (0, 0) ac.
    let a = matrix("ac", ac)?;
    if a.nrows() != a.ncols() {
        return Err(err(format!(
            "ac: must be a square matrix, got shape ({}, {})",
            a.nrows(),
            a.ncols()
        )));
    }
    Ok(refgov_core::Controller {
        a,
        b: vector("bc", bc)?,
        c: row("cc", cc)?,
        d: finite("dc", dc)?,
    })
}

/// An optional initial state of `n` entries, zero when not given.
pub fn initial(name: &str, obj: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<DVector<f64>> {
    match obj {
        Some(v) => vector(name, v),
        None => Ok(DVector::zeros(n)),
    }
}

/// Copies a state array of exactly `scratch.len()` entries into `scratch` (no allocation for a
/// float64 array). Non-finite values are copied as they are: the core step reports them.
pub fn state_into(x: &Bound<'_, PyAny>, scratch: &mut [f64]) -> PyResult<()> {
    let n = scratch.len();
    let arr: numpy::PyArrayLike1<'_, f64, AllowTypeChange> = x
        .extract()
        .map_err(|_| err(format!("x: expected a 1-D array of {n} floats")))?;
    let v = arr.as_array();
    if v.len() != n {
        return Err(err(format!("x: expected shape ({n},), got ({},)", v.len())));
    }
    for (dst, src) in scratch.iter_mut().zip(v.iter()) {
        *dst = *src;
    }
    Ok(())
}
