//! `refgov._core.simulate`: a whole closed-loop run inside Rust.
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use refgov_core as core;

use crate::convert::{
    controller, initial, plant as plant_block, reference, samples, set_arrays, value_error, vector,
};
use crate::governor::Governor;
use crate::governor_f32::GovernorF32;

/// Simulate `len(w)` samples of plant + controller (+ governor) and return a dict of arrays:
/// r, alpha, r_opt [m or 1], status, guarantee (uint8 codes), u, u_cmd [N], y [m], x (N, n).
///
/// w: disturbance force [N] per sample on the plant input (zero-order hold); r_star: scalar or
/// (N,) original reference [m]; governor: a Governor or a GovernorF32 (a copy is stepped from
/// its r0, the object itself is not changed; a GovernorF32 gets the state and r* rounded to f32
/// and its reference is applied exactly, the loop stays f64) or None for r = r_star; u_sat: plain clipping at +-u_sat [N];
/// aw_gain: back-calculation gain (n_c,); conditional: conditional integration.
#[pyfunction]
#[pyo3(signature = (ap, bp, cp, ac, bc, cc, dc, w, *, r_star=None, governor=None, u_sat=None,
                    aw_gain=None, conditional=false, bw=None, xp0=None, xc0=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    ap: &Bound<'py, PyAny>,
    bp: &Bound<'py, PyAny>,
    cp: &Bound<'py, PyAny>,
    ac: &Bound<'py, PyAny>,
    bc: &Bound<'py, PyAny>,
    cc: &Bound<'py, PyAny>,
    dc: f64,
    w: &Bound<'py, PyAny>,
    r_star: Option<&Bound<'py, PyAny>>,
    governor: Option<&Bound<'py, PyAny>>,
    u_sat: Option<f64>,
    aw_gain: Option<&Bound<'py, PyAny>>,
    conditional: bool,
    bw: Option<&Bound<'py, PyAny>>,
    xp0: Option<&Bound<'py, PyAny>>,
    xc0: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let plant = plant_block(ap, bp, cp, bw)?;
    let ctrl = controller(ac, bc, cc, dc)?;
    let (np, nc) = (plant.a.nrows(), ctrl.a.nrows());
    let w = samples("w", w)?;
    let steps = w.len();
    let r_star = reference(r_star, steps)?;
    if r_star.len() != steps {
        return Err(PyValueError::new_err(format!(
            "r_star: expected {steps} entries (one per sample of w), got {}",
            r_star.len()
        )));
    }
    let opts = core::SimOptions {
        u_sat,
        aw_gain: aw_gain.map(|k| vector("aw_gain", k)).transpose()?,
        conditional,
    };
    let xp0 = initial("xp0", xp0, np)?;
    let xc0 = initial("xc0", xc0, nc)?;
    // A fresh copy of either governor, held at its r0 (validated at construction, so the
    // reset cannot fail).
    let (mut gov64, mut gov32) = (None, None);
    if let Some(obj) = governor {
        if let Ok(g) = obj.cast::<Governor>() {
            let mut inner = g.borrow().inner.clone();
            let _ = inner.reset(inner.options().r0);
            gov64 = Some(inner);
        } else if let Ok(g) = obj.cast::<GovernorF32>() {
            let mut inner = g.borrow().inner.clone();
            let _ = inner.reset(inner.options().r0 as f32);
            gov32 = Some(inner);
        } else {
            return Err(PyValueError::new_err(
                "governor: expected a Governor, a GovernorF32 or None",
            ));
        }
    }
    let n = np + nc;
    let (mut r, mut alpha, mut r_opt) = (vec![0.0; steps], vec![0.0; steps], vec![0.0; steps]);
    let (mut status, mut guarantee) = (vec![0u8; steps], vec![0u8; steps]);
    let (mut u, mut u_cmd, mut y) = (vec![0.0; steps], vec![0.0; steps], vec![0.0; steps]);
    let mut x = vec![0.0; steps * n];
    py.detach(|| {
        let trace = core::Trace {
            r: &mut r,
            alpha: &mut alpha,
            r_opt: &mut r_opt,
            status: &mut status,
            guarantee: &mut guarantee,
            u: &mut u,
            u_cmd: &mut u_cmd,
            y: &mut y,
            x: &mut x,
        };
        match gov32.as_mut() {
            Some(g) => core::simulate_in(
                &plant,
                &ctrl,
                &w,
                &r_star,
                Some(g),
                &opts,
                &xp0,
                &xc0,
                trace,
            ),
            None => core::simulate(
                &plant,
                &ctrl,
                &w,
                &r_star,
                gov64.as_mut(),
                &opts,
                &xp0,
                &xc0,
                trace,
            ),
        }
    })
    .map_err(value_error)?;
    let out = PyDict::new(py);
    set_arrays!(out, py; r, alpha, r_opt, status, guarantee, u, u_cmd, y);
    let x: Bound<'py, PyArray1<f64>> = x.into_pyarray(py);
    out.set_item("x", x.reshape([steps, n])?)?;
    Ok(out)
}
