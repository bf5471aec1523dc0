//! Thin PyO3 binding of refgov-core, compiled as `refgov._core`.
use pyo3::prelude::*;

#[pymodule]
mod _core {}
