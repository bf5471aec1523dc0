//! `refgov._core.CommandGovernor`, `CommandDecision` and `simulate_command`.
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use refgov_core as core;
use refgov_core::command::{
    simulate_command as core_simulate, simulate_command_batch as core_batch, CheckDataOwned,
    CommandDataOwned, CommandOptions, CommandSolver, CommandTrace,
};

use crate::convert::{
    controller, finite, flat, initial, plant as plant_block, samples, set_arrays, state_into,
    value_error,
};

/// Status names, indexed by the core's `CommandStatus` code.
pub const STATUS: [&str; 4] = ["converged", "budget", "stalled", "invalid_input"];

/// Guarantee names, indexed by the core's `CommandGuarantee` code.
pub const GUARANTEE: [&str; 3] = ["all_future", "current_sample", "none"];

/// Reads and checks the certification data
/// (`refgov.command.CommandDesign.core_kwargs()["check"]`; shapes are checked by the core).
pub fn check_from_dict(d: &Bound<'_, PyDict>) -> PyResult<CheckDataOwned> {
    let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        d.get_item(k)?
            .ok_or_else(|| PyValueError::new_err(format!("check: missing key {k:?}")))
    };
    let mut check = CheckDataOwned::default();
    for (slot, key) in check.reals_mut().into_iter().zip(CheckDataOwned::REALS) {
        let obj = get(key)?;
        let ndim = if matches!(key, "a" | "cz" | "th") {
            2
        } else {
            1
        };
        *slot = flat(&format!("check[{key:?}]"), &obj, ndim)?.0;
    }
    let (blocks, _) = flat("check[\"block_of\"]", &get("block_of")?, 1)?;
    if blocks
        .iter()
        .any(|b| b.fract() != 0.0 || *b < 0.0 || *b > u32::MAX as f64)
    {
        return Err(PyValueError::new_err(
            "check[\"block_of\"]: must hold indices >= 0",
        ));
    }
    check.block_of = blocks.iter().map(|&b| b as u32).collect();
    check.tol = get("tol")?.extract()?;
    check.terminal_tol = get("terminal_tol")?.extract()?;
    Ok(check)
}

/// The result of one command-governor step.
#[pyclass(frozen, module = "refgov._core")]
pub struct CommandDecision {
    /// Applied reference [m].
    #[pyo3(get)]
    r: f64,
    /// Controller output this reference gives under the model [N].
    #[pyo3(get)]
    u: f64,
    /// The plan's terminal constant reference [m].
    #[pyo3(get)]
    r_c: f64,
    /// Objective of the plan used.
    #[pyo3(get)]
    cost: f64,
    /// Newton iterations used.
    #[pyo3(get)]
    iterations: u32,
    /// "converged", "budget", "stalled" or "invalid_input".
    #[pyo3(get)]
    status: &'static str,
    /// The settling deadline of the plan (predicted samples from now).
    #[pyo3(get)]
    deadline: u32,
    /// Whether the plan meets its deadline.
    #[pyo3(get)]
    meets_deadline: bool,
    /// "all_future" (a certified plan is followed), "current_sample" or "none".
    #[pyo3(get)]
    guarantee: &'static str,
    /// Whether the shifted previous plan was applied (the solver's was not certified).
    #[pyo3(get)]
    shifted: bool,
}

#[pymethods]
impl CommandDecision {
    fn __repr__(&self) -> String {
        format!(
            "CommandDecision(r={:e}, u={}, r_c={:e}, iterations={}, status='{}', guarantee='{}')",
            self.r, self.u, self.r_c, self.iterations, self.status, self.guarantee
        )
    }
}

impl From<core::command::CommandDecision> for CommandDecision {
    fn from(d: core::command::CommandDecision) -> Self {
        Self {
            r: d.r,
            u: d.u,
            r_c: d.r_c,
            cost: d.cost,
            iterations: d.iterations,
            status: STATUS[d.status as usize],
            deadline: d.deadline,
            meets_deadline: d.meets_deadline,
            guarantee: GUARANTEE[d.guarantee as usize],
            shifted: d.shifted,
        }
    }
}

/// The per-sample algorithm from its name ("penalty" or "bounds").
pub fn solver_of(name: &str) -> PyResult<CommandSolver> {
    match name {
        "penalty" => Ok(CommandSolver::Penalty),
        "bounds" => Ok(CommandSolver::Bounds),
        _ => Err(PyValueError::new_err(format!(
            "solver: expected 'penalty' or 'bounds', got {name:?}"
        ))),
    }
}

/// The name of a per-sample algorithm ([`solver_of`]'s inverse).
pub fn solver_name(solver: CommandSolver) -> &'static str {
    match solver {
        CommandSolver::Penalty => "penalty",
        CommandSolver::Bounds => "bounds",
    }
}

/// The command governor (planned reference sequence); matrices from
/// `refgov.command.design_command_governor(...).core_kwargs()`.
#[pyclass(module = "refgov._core")]
pub struct CommandGovernor {
    pub inner: core::command::CommandGovernor,
    scratch: Vec<f64>,
}

/// The validated arguments of `CommandGovernor(...)`, shared with the bundle writer.
pub struct CommandParts {
    pub data: CommandDataOwned,
    pub options: CommandOptions,
}

impl CommandParts {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        h: &Bound<'_, PyAny>,
        fx: &Bound<'_, PyAny>,
        fr: &Bound<'_, PyAny>,
        a: &Bound<'_, PyAny>,
        b0: &Bound<'_, PyAny>,
        bx: &Bound<'_, PyAny>,
        br: &Bound<'_, PyAny>,
        mu: &Bound<'_, PyAny>,
        l_row: &Bound<'_, PyAny>,
        d: f64,
        u_lim: f64,
        step_of: Option<&Bound<'_, PyAny>>,
        mu_late: Option<&Bound<'_, PyAny>>,
        max_iter: i64,
        line_search: i64,
        shift: i64,
        r0: f64,
        deadline_grow: i64,
        deadline_hold: i64,
        deadline_tol: f64,
        solver: &str,
        work_budget: Option<i64>,
    ) -> PyResult<Self> {
        let solver = solver_of(solver)?;
        let work_budget = match work_budget {
            None => core::command::NO_WORK_BUDGET,
            Some(b) => u32::try_from(b).map_err(|_| {
                PyValueError::new_err(format!("work_budget: must be in 0..2^32, got {b}"))
            })?,
        };
        let (h, sh) = flat("h", h, 2)?;
        let (fx, sfx) = flat("fx", fx, 2)?;
        let (fr, _) = flat("fr", fr, 1)?;
        let (a, sa) = flat("a", a, 2)?;
        let (b0, _) = flat("b0", b0, 1)?;
        let (bx, sbx) = flat("bx", bx, 2)?;
        let (br, _) = flat("br", br, 1)?;
        let (mu, _) = flat("mu", mu, 1)?;
        let (l, _) = flat("l_row", l_row, 1)?;
        let step_of: Vec<i64> = match step_of {
            None => Vec::new(),
            Some(obj) => {
                let (v, _) = flat("step_of", obj, 1)?;
                if v.iter().any(|j| j.fract() != 0.0) {
                    return Err(PyValueError::new_err("step_of: must hold integers"));
                }
                v.iter().map(|&j| j as i64).collect()
            }
        };
        let mu_late: Vec<f64> = match mu_late {
            None => Vec::new(),
            Some(obj) => flat("mu_late", obj, 1)?.0,
        };
        let (nz, n, rows) = (fr.len(), l.len(), b0.len());
        for (name, shape, want) in [
            ("h", &sh, [nz, nz]),
            ("fx", &sfx, [nz, n]),
            ("a", &sa, [rows, nz]),
            ("bx", &sbx, [rows, n]),
        ] {
            // An empty (0, k) array is fine for zero rows, whatever k numpy reports.
            if shape[..] != want[..] && !(want[0] == 0 && shape[0] == 0) {
                return Err(PyValueError::new_err(format!(
                    "{name}: expected shape {want:?}, got {shape:?}"
                )));
            }
        }
        let to_u32 = |name: &str, v: i64| -> PyResult<u32> {
            u32::try_from(v)
                .ok()
                .filter(|&v| v >= 1)
                .ok_or_else(|| PyValueError::new_err(format!("{name}: must be >= 1, got {v}")))
        };
        let options = CommandOptions {
            max_iter: to_u32("max_iter", max_iter)?,
            line_search: to_u32("line_search", line_search)?,
            shift: usize::try_from(shift)
                .map_err(|_| PyValueError::new_err(format!("shift: must be >= 0, got {shift}")))?,
            r0: finite("r0", r0)?,
            deadline_grow: u32::try_from(deadline_grow).map_err(|_| {
                PyValueError::new_err(format!("deadline_grow: must be >= 0, got {deadline_grow}"))
            })?,
            deadline_hold: u32::try_from(deadline_hold).map_err(|_| {
                PyValueError::new_err(format!("deadline_hold: must be >= 0, got {deadline_hold}"))
            })?,
            deadline_tol: finite("deadline_tol", deadline_tol)?,
            solver,
            work_budget,
        };
        Ok(Self {
            data: CommandDataOwned {
                h,
                fx,
                fr,
                a: if rows == 0 { Vec::new() } else { a },
                b0,
                bx: if rows == 0 { Vec::new() } else { bx },
                br,
                mu,
                step_of,
                mu_late,
                l,
                d: finite("d", d)?,
                u_lim: finite("u_lim", u_lim)?,
            },
            options,
        })
    }

    /// The core governor.
    pub fn build(&self) -> PyResult<core::command::CommandGovernor> {
        core::command::CommandGovernor::new(self.data.as_data(), self.options).map_err(value_error)
    }
}

impl CommandGovernor {
    /// Wraps a core command governor (built here or loaded from a bundle).
    pub fn from_core(inner: core::command::CommandGovernor) -> Self {
        let n = inner.n();
        Self {
            inner,
            scratch: vec![0.0; n],
        }
    }
}

#[pymethods]
impl CommandGovernor {
    #[new]
    #[pyo3(signature = (h, fx, fr, a, b0, bx, br, mu, l_row, d, u_lim, *, step_of=None,
                        mu_late=None, max_iter=60, line_search=30, shift=0, r0=0.0,
                        deadline_grow=0, deadline_hold=4, deadline_tol=0.2, check=None,
                        solver="penalty", work_budget=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        h: &Bound<'_, PyAny>,
        fx: &Bound<'_, PyAny>,
        fr: &Bound<'_, PyAny>,
        a: &Bound<'_, PyAny>,
        b0: &Bound<'_, PyAny>,
        bx: &Bound<'_, PyAny>,
        br: &Bound<'_, PyAny>,
        mu: &Bound<'_, PyAny>,
        l_row: &Bound<'_, PyAny>,
        d: f64,
        u_lim: f64,
        step_of: Option<&Bound<'_, PyAny>>,
        mu_late: Option<&Bound<'_, PyAny>>,
        max_iter: i64,
        line_search: i64,
        shift: i64,
        r0: f64,
        deadline_grow: i64,
        deadline_hold: i64,
        deadline_tol: f64,
        check: Option<&Bound<'_, PyDict>>,
        solver: &str,
        work_budget: Option<i64>,
    ) -> PyResult<Self> {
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
        let Some(check) = check else {
            return Ok(Self::from_core(parts.build()?));
        };
        let check = check_from_dict(check)?;
        let inner = core::command::CommandGovernor::with_check(
            parts.data.as_data(),
            Some(check.as_data()),
            parts.options,
        )
        .map_err(value_error)?;
        Ok(Self::from_core(inner))
    }

    /// One step for the closed-loop state x (n,) and the original reference r_star [m].
    /// Bad values give status "invalid_input"; a wrong shape raises ValueError.
    fn step(&mut self, x: &Bound<'_, PyAny>, r_star: f64) -> PyResult<CommandDecision> {
        state_into(x, &mut self.scratch)?;
        Ok(self.inner.step(&self.scratch, r_star).into())
    }

    /// The certified plan for the coming sample, ``(u (N,) [N], r_c [m])``, or None.
    fn certified_plan<'py>(&self, py: Python<'py>) -> Option<(Bound<'py, PyArray1<f64>>, f64)> {
        self.inner
            .certified_plan()
            .map(|(u, rc)| (u.to_vec().into_pyarray(py), rc))
    }

    /// The work the last step's bounds solve charged against its work budget
    /// [instructions], by kind: ``(iteration, gradient, sync, factor, solve, path)``.
    fn work_charged(&self) -> [u32; 6] {
        self.inner.work_charged()
    }

    /// Whether the governor certifies its plans (built with ``check``).
    #[getter]
    fn certifies(&self) -> bool {
        self.inner.certifies()
    }

    /// The current plan (decision variables: u blocks [N], then r_c [m]).
    fn plan<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.plan().to_vec().into_pyarray(py)
    }

    /// Forget the past: plan zeroed, held reference r0 [m].
    #[pyo3(signature = (r0=0.0))]
    fn reset(&mut self, r0: f64) -> PyResult<()> {
        self.inner.reset(r0).map_err(value_error)
    }

    /// Number of closed-loop states.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }

    /// Number of decision variables.
    #[getter]
    fn nz(&self) -> usize {
        self.inner.nz()
    }

    /// Number of penalized rows.
    #[getter]
    fn rows(&self) -> usize {
        self.inner.rows()
    }

    fn __repr__(&self) -> String {
        format!(
            "CommandGovernor(n={}, nz={}, rows={})",
            self.inner.n(),
            self.inner.nz(),
            self.inner.rows()
        )
    }
}

/// Simulate `len(w)` samples of plant + controller + command governor (a copy, reset to its
/// r0) and return a dict of arrays: r [m], u [N], y [m], r_c [m], iterations, status (uint8,
/// index into "converged", "budget", "stalled", "invalid_input"), deadline, x (N, n). No
/// clipping.
#[pyfunction]
#[pyo3(signature = (ap, bp, cp, ac, bc, cc, dc, w, governor, *, r_star=0.0, bw=None,
                    xp0=None, xc0=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_command<'py>(
    py: Python<'py>,
    ap: &Bound<'py, PyAny>,
    bp: &Bound<'py, PyAny>,
    cp: &Bound<'py, PyAny>,
    ac: &Bound<'py, PyAny>,
    bc: &Bound<'py, PyAny>,
    cc: &Bound<'py, PyAny>,
    dc: f64,
    w: &Bound<'py, PyAny>,
    governor: PyRef<'py, CommandGovernor>,
    r_star: f64,
    bw: Option<&Bound<'py, PyAny>>,
    xp0: Option<&Bound<'py, PyAny>>,
    xc0: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let plant = plant_block(ap, bp, cp, bw)?;
    let ctrl = controller(ac, bc, cc, dc)?;
    let (np, nc) = (plant.a.nrows(), ctrl.a.nrows());
    let w = samples("w", w)?;
    let steps = w.len();
    let r_star = vec![finite("r_star", r_star)?; steps];
    let xp0: Vec<f64> = initial("xp0", xp0, np)?.as_slice().to_vec();
    let xc0: Vec<f64> = initial("xc0", xc0, nc)?.as_slice().to_vec();
    let mut gov = governor.inner.clone();
    let r0 = gov.options().r0;
    gov.reset(r0).map_err(value_error)?;
    let n = np + nc;
    let (mut r, mut u, mut y, mut r_c) = (
        vec![0.0; steps],
        vec![0.0; steps],
        vec![0.0; steps],
        vec![0.0; steps],
    );
    let (mut iterations, mut status) = (vec![0u32; steps], vec![0u8; steps]);
    let mut deadline = vec![0u32; steps];
    let mut guarantee = vec![0u8; steps];
    let mut x = vec![0.0; steps * n];
    py.detach(|| {
        core_simulate(
            &plant,
            &ctrl,
            &w,
            &r_star,
            &mut gov,
            &xp0,
            &xc0,
            CommandTrace {
                r: &mut r,
                u: &mut u,
                y: &mut y,
                r_c: &mut r_c,
                iterations: &mut iterations,
                status: &mut status,
                deadline: &mut deadline,
                guarantee: &mut guarantee,
                x: &mut x,
            },
        )
    })
    .map_err(value_error)?;
    let out = PyDict::new(py);
    set_arrays!(out, py; r, u, y, r_c, iterations, status, deadline, guarantee);
    let x: Bound<'py, PyArray1<f64>> = x.into_pyarray(py);
    out.set_item("x", x.reshape([steps, n])?)?;
    Ok(out)
}

/// Runs the governor (a copy) from each row of x0 (runs, n) with no disturbance for `steps`
/// samples, the first step with `first_iter` Newton iterations, the rest with the governor's
/// budget. Returns a dict: r (runs, steps) [m], guarantee (runs, steps) uint8 (index into
/// "all_future", "current_sample", "none"), x (runs, steps, n).
#[pyfunction]
#[pyo3(signature = (ap, bp, cp, ac, bc, cc, dc, governor, x0, steps, *, first_iter=60))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_command_batch<'py>(
    py: Python<'py>,
    ap: &Bound<'py, PyAny>,
    bp: &Bound<'py, PyAny>,
    cp: &Bound<'py, PyAny>,
    ac: &Bound<'py, PyAny>,
    bc: &Bound<'py, PyAny>,
    cc: &Bound<'py, PyAny>,
    dc: f64,
    governor: PyRef<'py, CommandGovernor>,
    x0: &Bound<'py, PyAny>,
    steps: usize,
    first_iter: u32,
) -> PyResult<Bound<'py, PyDict>> {
    let plant = plant_block(ap, bp, cp, None)?;
    let ctrl = controller(ac, bc, cc, dc)?;
    let (x0, shape) = flat("x0", x0, 2)?;
    let n = governor.inner.n();
    if shape[1] != n {
        return Err(PyValueError::new_err(format!(
            "x0: expected shape (runs, {n}), got {shape:?}"
        )));
    }
    if first_iter == 0 {
        return Err(PyValueError::new_err("first_iter: must be >= 1"));
    }
    let runs = shape[0];
    let mut gov = governor.inner.clone();
    let mut r = vec![0.0; runs * steps];
    let mut g = vec![0u8; runs * steps];
    let mut x = vec![0.0; runs * steps * n];
    py.detach(|| {
        core_batch(
            &plant, &ctrl, &mut gov, &x0, steps, first_iter, &mut r, &mut g, &mut x,
        )
    })
    .map_err(value_error)?;
    let out = PyDict::new(py);
    let r: Bound<'py, PyArray1<f64>> = r.into_pyarray(py);
    out.set_item("r", r.reshape([runs, steps])?)?;
    let g: Bound<'py, PyArray1<u8>> = g.into_pyarray(py);
    out.set_item("guarantee", g.reshape([runs, steps])?)?;
    let x: Bound<'py, PyArray1<f64>> = x.into_pyarray(py);
    out.set_item("x", x.reshape([runs, steps, n])?)?;
    Ok(out)
}
