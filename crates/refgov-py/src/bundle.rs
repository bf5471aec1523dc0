//! Design bundles: `write_scalar_bundle`, `write_command_bundle`, `load_bundle`, `read_bundle`
//! and `replay_bundle` (translation only: the format lives in `refgov_core::bundle`).
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use refgov_core::bundle::{self, BundleError, Kind, Precision};
use refgov_core::command::CheckDataOwned;

use crate::command::{check_from_dict, CommandGovernor, CommandParts};
use crate::convert::{finite, vector};
use crate::governor::{Governor, ScalarParts};
use crate::governor_f32::GovernorF32;

fn bundle_error(e: BundleError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn precision(name: &str) -> PyResult<Precision> {
    match name {
        "f64" => Ok(Precision::F64),
        "f32" => Ok(Precision::F32),
        _ => Err(PyValueError::new_err(format!(
            "precision: unknown value {name:?}, expected \"f64\" or \"f32\""
        ))),
    }
}

/// `(key, value)` pairs from a dict of strings, in insertion order.
fn provenance(obj: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, String)>> {
    let mut out = Vec::new();
    if let Some(d) = obj {
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyValueError::new_err("provenance: keys must be strings"))?;
            let v: String = v
                .str()
                .map_err(|_| PyValueError::new_err("provenance: values must convert to str"))?
                .extract()?;
            out.push((k, v));
        }
    }
    Ok(out)
}

/// The loop's blocks from `{"ac", "bc", "cc", "dc", "ap", "bp", "cp"}` (numpy arrays, dc a
/// float), owned; the shapes are checked by the writer.
struct Blocks {
    m: [Vec<f64>; 6],
    dc: f64,
}

impl Blocks {
    fn from_dict(d: &Bound<'_, PyDict>) -> PyResult<Self> {
        let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
            d.get_item(k)?
                .ok_or_else(|| PyValueError::new_err(format!("loop_blocks: missing key {k:?}")))
        };
        let mut m: [Vec<f64>; 6] = Default::default();
        for (slot, key) in m.iter_mut().zip(["ac", "bc", "cc", "ap", "bp", "cp"]) {
            let name = format!("loop_blocks[{key:?}]");
            let obj = get(key)?;
            *slot = if matches!(key, "ac" | "ap") {
                flat_f64(&crate::convert::square(&name, &obj)?)
            } else {
                vector(&name, &obj)?.iter().copied().collect()
            };
        }
        let dc: f64 = get("dc")?.extract()?;
        Ok(Self {
            m,
            dc: finite("loop_blocks[\"dc\"]", dc)?,
        })
    }

    fn view(&self) -> bundle::LoopBlocks<'_> {
        let [ac, bc, cc, ap, bp, cp] = &self.m;
        bundle::LoopBlocks {
            ac,
            bc,
            cc,
            dc: self.dc,
            ap,
            bp,
            cp,
        }
    }
}

fn flat_f64(v: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    // nalgebra is column-major; the bundle is row-major.
    (0..v.nrows())
        .flat_map(|i| (0..v.ncols()).map(move |j| v[(i, j)]))
        .collect()
}

/// Writes a scalar-governor bundle: the arguments of `Governor(...)` plus the limit `u_lim`
/// [N] the rows encode, the sample period `ts` [s], provenance (dict of str), the loop's
/// blocks (`loop_blocks`: dict ac, bc, cc, dc, ap, bp, cp; optional) and the
/// precision ("f64"; "f32": the rows certified for single precision on states with
/// |x_j| <= x_box[j], required then, every other real rounded to binary32;
/// docs/precision.md). Returns the bytes.
#[pyfunction]
#[pyo3(signature = (a, b, c, h, g, m, *, u_lim, ts, horizon=3, weights=None, beta=10.0,
                    rbar="scaled", target="r_opt", alpha_rule="sign_aware",
                    fallback="nearest", current_rows=None, r0=0.0, provenance=None,
                    precision="f64", x_box=None, loop_blocks=None))]
#[allow(clippy::too_many_arguments)]
pub fn write_scalar_bundle<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    c: &Bound<'py, PyAny>,
    h: &Bound<'py, PyAny>,
    g: &Bound<'py, PyAny>,
    m: &Bound<'py, PyAny>,
    u_lim: f64,
    ts: f64,
    horizon: i64,
    weights: Option<&Bound<'py, PyAny>>,
    beta: f64,
    rbar: &str,
    target: &str,
    alpha_rule: &str,
    fallback: &str,
    current_rows: Option<i64>,
    r0: f64,
    provenance: Option<&Bound<'py, PyDict>>,
    precision: &str,
    x_box: Option<&Bound<'py, PyAny>>,
    loop_blocks: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyBytes>> {
    let precision = self::precision(precision)?;
    let blocks = loop_blocks.map(Blocks::from_dict).transpose()?;
    let blocks = blocks.as_ref().map(Blocks::view);
    let x_box = match (precision, x_box) {
        (Precision::F32, Some(v)) => Some(vector("x_box", v)?),
        (Precision::F32, None) => {
            return Err(PyValueError::new_err(
                "x_box: an f32 bundle needs the state box its rows are certified for",
            ))
        }
        (Precision::F64, Some(_)) => {
            return Err(PyValueError::new_err("x_box: only for precision=\"f32\""))
        }
        (Precision::F64, None) => None,
    };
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
    let prov = self::provenance(provenance)?;
    let prov: Vec<(&str, &str)> = prov.iter().map(|(k, v)| (&k[..], &v[..])).collect();
    let (af, hf) = (flat_f64(&parts.a), flat_f64(&parts.h));
    let (bv, cv): (Vec<f64>, Vec<f64>) = (
        parts.b.iter().copied().collect(),
        parts.c.iter().copied().collect(),
    );
    let (gv, mv): (Vec<f64>, Vec<f64>) = (
        parts.g.iter().copied().collect(),
        parts.m.iter().copied().collect(),
    );
    let design = bundle::ScalarDesign {
        a: &af,
        b: &bv,
        c: &cv,
        h: &hf,
        g: &gv,
        m: &mv,
        options: &parts.options,
        u_lim,
        ts,
        provenance: &prov,
    };
    let bytes = match x_box {
        Some(b) => bundle::write_scalar_f32_with(&design, b.as_slice(), blocks.as_ref())
            .map(|(bytes, _)| bytes),
        None => bundle::write_scalar_with(&design, precision, blocks.as_ref()),
    }
    .map_err(bundle_error)?;
    Ok(PyBytes::new(py, &bytes))
}

/// Writes a command-governor bundle: the arguments of `CommandGovernor(...)` (`check`, the
/// certification data, included: the bundle then holds every limit of the design and the
/// loaded governor certifies) plus the closed loop's `a_loop` (n, n) (checked for stability;
/// `b_loop`, `c_loop` optional), the sample period `ts` [s], provenance, the loop's blocks
/// (`loop_blocks`, as for `write_scalar_bundle`) and precision.
/// Returns the bytes.
#[pyfunction]
#[pyo3(signature = (h, fx, fr, a, b0, bx, br, mu, l_row, d, u_lim, *, a_loop, ts,
                    b_loop=None, c_loop=None, step_of=None, mu_late=None, max_iter=60,
                    line_search=30, shift=0, r0=0.0, deadline_grow=0, deadline_hold=4,
                    deadline_tol=0.2, provenance=None, precision="f64", check=None,
                    loop_blocks=None, solver="penalty", work_budget=None))]
#[allow(clippy::too_many_arguments)]
pub fn write_command_bundle<'py>(
    py: Python<'py>,
    h: &Bound<'py, PyAny>,
    fx: &Bound<'py, PyAny>,
    fr: &Bound<'py, PyAny>,
    a: &Bound<'py, PyAny>,
    b0: &Bound<'py, PyAny>,
    bx: &Bound<'py, PyAny>,
    br: &Bound<'py, PyAny>,
    mu: &Bound<'py, PyAny>,
    l_row: &Bound<'py, PyAny>,
    d: f64,
    u_lim: f64,
    a_loop: &Bound<'py, PyAny>,
    ts: f64,
    b_loop: Option<&Bound<'py, PyAny>>,
    c_loop: Option<&Bound<'py, PyAny>>,
    step_of: Option<&Bound<'py, PyAny>>,
    mu_late: Option<&Bound<'py, PyAny>>,
    max_iter: i64,
    line_search: i64,
    shift: i64,
    r0: f64,
    deadline_grow: i64,
    deadline_hold: i64,
    deadline_tol: f64,
    provenance: Option<&Bound<'py, PyDict>>,
    precision: &str,
    check: Option<&Bound<'py, PyDict>>,
    loop_blocks: Option<&Bound<'py, PyDict>>,
    solver: &str,
    work_budget: Option<i64>,
) -> PyResult<Bound<'py, PyBytes>> {
    let check = check.map(check_from_dict).transpose()?;
    let blocks = loop_blocks.map(Blocks::from_dict).transpose()?;
    let blocks = blocks.as_ref().map(Blocks::view);
    let parts = CommandParts::new(
        h,
        fx,
        fr,
        a,
        b0,
        bx,
        br,
        mu,
        l_row,
        d,
        u_lim,
        step_of,
        mu_late,
        max_iter,
        line_search,
        shift,
        r0,
        deadline_grow,
        deadline_hold,
        deadline_tol,
        solver,
        work_budget,
    )?;
    let a_loop = flat_f64(&crate::convert::square("a_loop", a_loop)?);
    let opt_vec = |name: &str, v: Option<&Bound<'py, PyAny>>| -> PyResult<Vec<f64>> {
        v.map_or(Ok(Vec::new()), |v| {
            Ok(vector(name, v)?.iter().copied().collect())
        })
    };
    let (b_loop, c_loop) = (opt_vec("b_loop", b_loop)?, opt_vec("c_loop", c_loop)?);
    let prov = self::provenance(provenance)?;
    let prov: Vec<(&str, &str)> = prov.iter().map(|(k, v)| (&k[..], &v[..])).collect();
    let check = check.as_ref().map(CheckDataOwned::as_data);
    let bytes = bundle::write_command_certified(
        &bundle::CommandDesign {
            data: parts.data.as_data(),
            options: parts.options,
            a: &a_loop,
            b: &b_loop,
            c: &c_loop,
            ts: finite("ts", ts)?,
            provenance: &prov,
        },
        check.as_ref(),
        blocks.as_ref(),
        self::precision(precision)?,
    )
    .map_err(bundle_error)?;
    Ok(PyBytes::new(py, &bytes))
}

/// Validates a bundle (everything, stability included) and builds its governor: a
/// `Governor`, a `GovernorF32` (an f32 bundle) or a `CommandGovernor`. A bad bundle raises
/// ValueError naming what is wrong.
#[pyfunction]
pub fn load_bundle<'py>(py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyAny>> {
    let loaded = bundle::load(data).map_err(bundle_error)?;
    Ok(match loaded.governor {
        bundle::AnyGovernor::ScalarF32(g, _) => {
            // load() accepted it, so the view parses and holds the certified rows.
            let view = bundle::parse(data).map_err(bundle_error)?;
            let rows = bundle::certified_rows(&view)
                .ok_or_else(|| PyValueError::new_err("not an f32 scalar bundle"))?;
            Bound::new(py, GovernorF32::from_core(g, rows))?.into_any()
        }
        bundle::AnyGovernor::Scalar(g) => Bound::new(py, Governor::from_core(g))?.into_any(),
        bundle::AnyGovernor::Command(g) => {
            Bound::new(py, CommandGovernor::from_core(g))?.into_any()
        }
    })
}

/// Validates a bundle (stability included) and returns what it holds: kind, precision,
/// version, length, crc32c, design_id, spectral_radius, dims, u_lim, ts, options,
/// provenance, sections [(name, type, count)] and arrays {name: numpy array}.
#[pyfunction]
pub fn read_bundle<'py>(py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyDict>> {
    let view = bundle::check(data).map_err(bundle_error)?;
    let out = PyDict::new(py);
    out.set_item("kind", view.kind().name())?;
    out.set_item("precision", view.precision().name())?;
    out.set_item("version", view.version())?;
    out.set_item("length", view.len())?;
    out.set_item("crc32c", view.crc())?;
    out.set_item("design_id", view.design_id().to_string())?;
    let a: Vec<f64> = view
        .reals(bundle::tag::A)
        .map(|r| r.iter().collect())
        .unwrap_or_default();
    out.set_item("spectral_radius", bundle::spectral_radius(&a, view.n()))?;
    out.set_item("n", view.n())?;
    out.set_item("rows", view.rows())?;
    out.set_item("nz", view.nz())?;
    out.set_item("horizon", view.horizon())?;
    out.set_item("u_lim", view.u_lim())?;
    out.set_item("ts", view.ts())?;
    let options = PyDict::new(py);
    match view.kind() {
        Kind::Scalar => {
            let o = bundle::scalar_options(&view);
            options.set_item("horizon", o.horizon)?;
            let (rbar, beta) = match o.rbar {
                refgov_core::RbarRule::Scaled(b) => ("scaled", Some(b)),
                refgov_core::RbarRule::Previous => ("previous", None),
            };
            options.set_item("rbar", rbar)?;
            options.set_item("beta", beta)?;
            options.set_item(
                "alpha_rule",
                match o.alpha_rule {
                    refgov_core::AlphaRule::SignAware => "sign_aware",
                    refgov_core::AlphaRule::Literal => "literal",
                    refgov_core::AlphaRule::PositiveOnly => "positive_only",
                },
            )?;
            options.set_item(
                "fallback",
                match o.fallback {
                    refgov_core::Fallback::Nearest => "nearest",
                    refgov_core::Fallback::Hold => "hold",
                    refgov_core::Fallback::Rbar => "rbar",
                },
            )?;
            options.set_item("current_rows", o.current_rows)?;
            options.set_item("weights", o.weights)?;
            options.set_item("r0", o.r0)?;
        }
        Kind::Command => {
            let o = bundle::command_options(&view);
            options.set_item("max_iter", o.max_iter)?;
            options.set_item("line_search", o.line_search)?;
            options.set_item("shift", o.shift)?;
            options.set_item("r0", o.r0)?;
            options.set_item("deadline_grow", o.deadline_grow)?;
            options.set_item("deadline_hold", o.deadline_hold)?;
            options.set_item("deadline_tol", o.deadline_tol)?;
            options.set_item("solver", crate::command::solver_name(o.solver))?;
            if o.work_budget != refgov_core::command::NO_WORK_BUDGET {
                options.set_item("work_budget", o.work_budget)?;
            }
        }
    }
    out.set_item("options", options)?;
    let prov = PyDict::new(py);
    for (k, v) in view.provenance() {
        prov.set_item(k, v)?;
    }
    out.set_item("provenance", prov)?;
    let sections = PyList::empty(py);
    let arrays = PyDict::new(py);
    for (t, ty, count) in view.section_list() {
        let name = bundle::tag_name(t);
        let ty_name = match ty {
            bundle::ty::REAL => view.precision().name(),
            bundle::ty::U32 => "u32",
            bundle::ty::I64 => "i64",
            _ => "text",
        };
        sections.append((name, ty_name, count))?;
        if let Some(r) = view.reals(t) {
            let v: Vec<f64> = r.iter().collect();
            arrays.set_item(name, v.into_pyarray(py))?;
        } else if let Some(ints) = view.ints(t) {
            let v: Vec<i64> = ints.iter().collect();
            arrays.set_item(name, v.into_pyarray(py))?;
        }
    }
    out.set_item("sections", sections)?;
    out.set_item("arrays", arrays)?;
    Ok(out)
}

/// Loads a bundle and steps its governor, fresh, through the states `x` (N, n) with the
/// references `r_star` (N,), in order, exactly as a runtime does (`AnyGovernor::step`, the
/// step behind the C ABI). Non-finite entries are allowed (they give status invalid input).
/// Returns r, alpha, r_opt (float64) and status, guarantee (int32), each (N,).
#[pyfunction]
pub fn replay_bundle<'py>(
    py: Python<'py>,
    data: &[u8],
    x: &Bound<'py, PyAny>,
    r_star: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut gov = bundle::load(data).map_err(bundle_error)?.governor;
    let xs: PyArrayLikeDyn<'py, f64, AllowTypeChange> = x
        .extract()
        .map_err(|_| PyValueError::new_err("x: expected an array of floats"))?;
    let rs: PyArrayLikeDyn<'py, f64, AllowTypeChange> = r_star
        .extract()
        .map_err(|_| PyValueError::new_err("r_star: expected an array of floats"))?;
    let (xs, rs) = (xs.as_array(), rs.as_array());
    let shape = xs.shape().to_vec();
    if shape.len() != 2 || shape[1] != gov.n() {
        return Err(PyValueError::new_err(format!(
            "x: expected shape (N, {}), got {shape:?}",
            gov.n()
        )));
    }
    if rs.ndim() != 1 || rs.len() != shape[0] {
        return Err(PyValueError::new_err(format!(
            "r_star: expected shape ({},), got {:?}",
            shape[0],
            rs.shape()
        )));
    }
    let steps = shape[0];
    let (mut r, mut alpha, mut r_opt) = (vec![0.0; steps], vec![0.0; steps], vec![0.0; steps]);
    let (mut status, mut guarantee) = (vec![0i32; steps], vec![0i32; steps]);
    let mut state = vec![0.0; gov.n()];
    for k in 0..steps {
        for (j, s) in state.iter_mut().enumerate() {
            *s = xs[[k, j]];
        }
        let d = gov.step(&state, rs[[k]]);
        (r[k], alpha[k], r_opt[k], status[k], guarantee[k]) =
            (d.r, d.alpha, d.r_opt, d.status, d.guarantee);
    }
    let out = PyDict::new(py);
    out.set_item("r", r.into_pyarray(py))?;
    out.set_item("alpha", alpha.into_pyarray(py))?;
    out.set_item("r_opt", r_opt.into_pyarray(py))?;
    out.set_item("status", status.into_pyarray(py))?;
    out.set_item("guarantee", guarantee.into_pyarray(py))?;
    Ok(out)
}
