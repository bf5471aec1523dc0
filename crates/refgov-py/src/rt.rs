//! `refgov._core.run_loop`: the 1 ms loop of `refgov-rt` against its simulated stage.
use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use refgov_rt as rt;

use crate::command::CommandGovernor;
use crate::convert::{controller, matrix, reference, samples};
use crate::governor::Governor;

/// The float fields of `SimParams` by their dict key: read with a number check by
/// `stage_params`, written by `stage_preset` (one list, so the two cannot drift apart).
type Field = fn(&mut rt::SimParams) -> &mut f64;
const FLOAT_FIELDS: [(&str, Field); 17] = [
    ("mass", |p| &mut p.mass),
    ("viscous", |p| &mut p.viscous),
    ("coulomb", |p| &mut p.coulomb),
    ("coulomb_velocity", |p| &mut p.coulomb_velocity),
    ("gain", |p| &mut p.gain),
    ("thrust_limit", |p| &mut p.thrust_limit),
    ("ripple", |p| &mut p.ripple),
    ("cogging", |p| &mut p.cogging),
    ("pitch", |p| &mut p.pitch),
    ("ripple_phase", |p| &mut p.ripple_phase),
    ("cogging_phase", |p| &mut p.cogging_phase),
    ("flex_hz", |p| &mut p.flex_hz),
    ("flex_damping", |p| &mut p.flex_damping),
    ("flex_gain", |p| &mut p.flex_gain),
    ("resolution", |p| &mut p.resolution),
    ("noise", |p| &mut p.noise),
    ("glitch_counts", |p| &mut p.glitch_counts),
];

/// The stage parameters from a dict whose keys are the `SimParams` field names.
fn stage_params(d: &Bound<'_, PyDict>, period: f64) -> PyResult<rt::SimParams> {
    let mut p = rt::SimParams::ideal(14.0, period);
    for (key, value) in d.iter() {
        let key: String = key.extract()?;
        if let Some((_, field)) = FLOAT_FIELDS.iter().find(|(k, _)| *k == key) {
            *field(&mut p) = value
                .extract::<f64>()
                .map_err(|_| PyValueError::new_err(format!("stage[{key:?}]: expected a number")))?;
            continue;
        }
        match key.as_str() {
            "seed" => p.seed = value.extract()?,
            "delay" => p.delay = value.extract()?,
            "substeps" => p.substeps = value.extract()?,
            "initial" => p.initial = value.extract()?,
            "lost_frame_every" => p.lost_frame_every = value.extract()?,
            "glitch_every" => p.glitch_every = value.extract()?,
            "nonfinite_every" => p.nonfinite_every = value.extract()?,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "stage: unknown parameter {key:?}"
                )))
            }
        }
    }
    Ok(p)
}

/// The named stage's parameters as a dict of `SimParams` fields (`"ideal"` or `"experiment"`,
/// defined once in `refgov-rt`; `refgov.stage.StageParams` builds from it). mass [kg].
#[pyfunction]
#[pyo3(signature = (name, mass=14.0))]
pub fn stage_preset<'py>(py: Python<'py>, name: &str, mass: f64) -> PyResult<Bound<'py, PyDict>> {
    let mut p = match name {
        "ideal" => rt::SimParams::ideal(mass, 1e-3),
        "experiment" => rt::SimParams::experiment(mass, 1e-3),
        _ => {
            return Err(PyValueError::new_err(format!(
                "name: expected 'ideal' or 'experiment', got {name:?}"
            )))
        }
    };
    let d = PyDict::new(py);
    for (k, field) in FLOAT_FIELDS {
        d.set_item(k, *field(&mut p))?;
    }
    d.set_item("delay", p.delay)?;
    d.set_item("seed", p.seed)?;
    d.set_item("substeps", p.substeps)?;
    d.set_item("initial", p.initial)?;
    d.set_item("lost_frame_every", p.lost_frame_every)?;
    d.set_item("glitch_every", p.glitch_every)?;
    d.set_item("nonfinite_every", p.nonfinite_every)?;
    Ok(d)
}

fn grant<'py>(py: Python<'py>, g: &rt::Grant) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("status", g.name())?;
    d.set_item("detail", g.detail())?;
    Ok(d)
}

fn stats<'py>(py: Python<'py>, s: &rt::Stats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in [
        ("min", s.min),
        ("median", s.median),
        ("p99", s.p99),
        ("p999", s.p999),
        ("max", s.max),
        ("mean", s.mean),
    ] {
        d.set_item(k, v)?;
    }
    d.set_item("count", s.count)?;
    Ok(d)
}

/// Run the control loop for `len(w)` periods against the simulated stage and return a dict:
/// numpy arrays y, v_est, r, alpha, r_opt, u_cmd, u, w, pos_true, vel_true [SI], status,
/// executed (uint8), latency_ns, compute_ns (int64); "timing" (wake_latency_ns, compute_ns
/// statistics, cycles, periods, misses, overruns, late_wakeups, wall_s, mean_period_ns) and
/// "rt" (what the OS granted).
///
/// stage: dict of SimParams fields (mass [kg], viscous [N s/m], coulomb [N], ... see
/// refgov.stage). ac, bc, cc, dc: the discrete controller. w: software disturbance [N] per
/// period, added to the actuator command. r_star: scalar or (N,) [m]. governor: a Governor
/// or a CommandGovernor (a copy reset to its r0 is stepped) or None (r = r_star); with a
/// CommandGovernor, alpha logs the Newton iterations, r_opt the plan's r_c and status its
/// code (0 converged, 1 budget, 2 stalled, 3 invalid input). period [s]; realtime: wall-clock
/// periods or as fast as possible; spin [s] busy-wait before each deadline; u_sat [N],
/// aw_gain (n_c,), conditional: software saturation and anti-windup; velocity_comp [s/kg]:
/// v = dy/dt + velocity_comp * u_prev; est_map (n_p, 2): x_p = est_map @ [y, v];
/// fifo_priority, lock_memory, cpu, cpu_dma_latency [us] (PM QoS): optional real-time settings.
/// max_jump [m]: reject a measurement further from the constant-velocity prediction;
/// overrun_every, overrun [s]: inject a computation overrun every that many cycles; floor:
/// measure the machine's floor interleaved at t_k + T/2 (real time). The arrays also hold
/// fault (uint8 flags) and floor_latency_ns (int64, -1 when not measured); "timing" also
/// "floor" (wake_latency_ns, misses, late_wakeups, samples, skipped) and "faults" (counts).
#[pyfunction]
#[pyo3(signature = (stage, ac, bc, cc, dc, w, *, r_star=None, governor=None, period=1e-3,
                    realtime=false, spin=0.0, u_sat=None, aw_gain=None, conditional=false,
                    velocity_comp=0.0, est_map=None, fifo_priority=None, lock_memory=false,
                    cpu=None, cpu_dma_latency=None, max_jump=None, overrun_every=0,
                    overrun=0.0, floor=false))]
#[allow(clippy::too_many_arguments)]
pub fn run_loop<'py>(
    py: Python<'py>,
    stage: &Bound<'py, PyDict>,
    ac: &Bound<'py, PyAny>,
    bc: &Bound<'py, PyAny>,
    cc: &Bound<'py, PyAny>,
    dc: f64,
    w: &Bound<'py, PyAny>,
    r_star: Option<&Bound<'py, PyAny>>,
    governor: Option<&Bound<'py, PyAny>>,
    period: f64,
    realtime: bool,
    spin: f64,
    u_sat: Option<f64>,
    aw_gain: Option<&Bound<'py, PyAny>>,
    conditional: bool,
    velocity_comp: f64,
    est_map: Option<&Bound<'py, PyAny>>,
    fifo_priority: Option<i32>,
    lock_memory: bool,
    cpu: Option<usize>,
    cpu_dma_latency: Option<i32>,
    max_jump: Option<f64>,
    overrun_every: usize,
    overrun: f64,
    floor: bool,
) -> PyResult<Bound<'py, PyDict>> {
    if !(overrun.is_finite() && (0.0..=10.0).contains(&overrun)) {
        return Err(PyValueError::new_err(format!(
            "overrun: must be in [0, 10] s, got {overrun}"
        )));
    }
    if !(period.is_finite() && period > 0.0 && period <= 10.0) {
        return Err(PyValueError::new_err(format!(
            "period: must be in (0, 10] s, got {period}"
        )));
    }
    if !(spin.is_finite() && spin >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "spin: must be finite and >= 0, got {spin}"
        )));
    }
    let params = stage_params(stage, period)?;
    let sim = rt::SimStage::new(params).map_err(PyValueError::new_err)?;
    let ctrl = controller(ac, bc, cc, dc)?;
    let w = samples("w", w)?;
    let r_star = reference(r_star, w.len())?;
    let est_map = match est_map {
        None => None,
        Some(e) => {
            let m = matrix("est_map", e)?;
            if m.ncols() != 2 {
                return Err(PyValueError::new_err(format!(
                    "est_map: expected shape (n_p, 2), got ({}, {})",
                    m.nrows(),
                    m.ncols()
                )));
            }
            Some((0..m.nrows() * 2).map(|k| m[(k / 2, k % 2)]).collect())
        }
    };
    let cfg = rt::LoopConfig {
        period_ns: (period * 1e9).round() as i64,
        realtime,
        spin_ns: (spin * 1e9).round() as i64,
        u_sat,
        aw_gain: aw_gain.map(|k| samples("aw_gain", k)).transpose()?,
        conditional,
        velocity_comp,
        est_map,
        max_jump,
        overrun_every,
        overrun_ns: (overrun * 1e9).round() as i64,
        floor,
    };
    // r0 was validated at construction, so the resets cannot fail.
    let gov = match governor {
        None => None,
        Some(obj) => {
            if let Ok(g) = obj.extract::<PyRef<'py, Governor>>() {
                let mut inner = g.inner.clone();
                let r0 = inner.options().r0;
                let _ = inner.reset(r0);
                Some(rt::Shaper::Scalar(inner))
            } else if let Ok(g) = obj.extract::<PyRef<'py, CommandGovernor>>() {
                let mut inner = g.inner.clone();
                let r0 = inner.options().r0;
                let _ = inner.reset(r0);
                Some(rt::Shaper::from(inner))
            } else {
                return Err(PyTypeError::new_err(
                    "governor: expected a Governor, a CommandGovernor or None",
                ));
            }
        }
    };
    let lp = rt::Loop::with_shaper(cfg, &ctrl, gov, w, r_star).map_err(PyValueError::new_err)?;
    let req = rt::RtRequest {
        fifo_priority,
        lock_memory,
        cpu,
        cpu_dma_latency_us: cpu_dma_latency,
    };
    let (mut lp, _stage, report) = py
        .detach(|| rt::run_on_thread(lp, sim, req))
        .map_err(PyRuntimeError::new_err)?;
    let summary = lp.summary();
    let log = lp.take_log();
    let out = PyDict::new(py);
    out.set_item("y", log.y.into_pyarray(py))?;
    out.set_item("v_est", log.v_est.into_pyarray(py))?;
    out.set_item("r", log.r.into_pyarray(py))?;
    out.set_item("alpha", log.alpha.into_pyarray(py))?;
    out.set_item("r_opt", log.r_opt.into_pyarray(py))?;
    out.set_item("status", log.status.into_pyarray(py))?;
    out.set_item("u_cmd", log.u_cmd.into_pyarray(py))?;
    out.set_item("u", log.u.into_pyarray(py))?;
    out.set_item("w", log.w.into_pyarray(py))?;
    out.set_item("pos_true", log.pos_true.into_pyarray(py))?;
    out.set_item("vel_true", log.vel_true.into_pyarray(py))?;
    out.set_item("latency_ns", log.latency_ns.into_pyarray(py))?;
    out.set_item("compute_ns", log.compute_ns.into_pyarray(py))?;
    out.set_item("executed", log.executed.into_pyarray(py))?;
    let faults = fault_counts(py, &log.fault, &summary.counters)?;
    out.set_item("fault", log.fault.into_pyarray(py))?;
    out.set_item("floor_latency_ns", log.floor_latency_ns.into_pyarray(py))?;
    let c = summary.counters;
    let timing = PyDict::new(py);
    timing.set_item("wake_latency_ns", stats(py, &summary.wake_latency_ns)?)?;
    timing.set_item("compute_ns", stats(py, &summary.compute_ns)?)?;
    timing.set_item("periods", c.periods)?;
    timing.set_item("cycles", c.cycles)?;
    timing.set_item("misses", c.misses)?;
    timing.set_item("overruns", c.overruns)?;
    timing.set_item("late_wakeups", c.late_wakeups)?;
    timing.set_item("wall_s", c.wall_ns as f64 * 1e-9)?;
    timing.set_item("mean_period_ns", summary.mean_period_ns)?;
    timing.set_item("realtime", realtime)?;
    timing.set_item("period_s", period)?;
    timing.set_item("spin_s", spin)?;
    let fl = PyDict::new(py);
    fl.set_item("wake_latency_ns", stats(py, &summary.floor_latency_ns)?)?;
    fl.set_item("misses", c.floor_misses)?;
    fl.set_item("late_wakeups", c.floor_late_wakeups)?;
    fl.set_item("samples", c.floor_samples)?;
    fl.set_item("skipped", c.floor_skipped)?;
    timing.set_item("floor", fl)?;
    timing.set_item("faults", faults)?;
    out.set_item("timing", timing)?;
    let grants = PyDict::new(py);
    grants.set_item("sched_fifo", grant(py, &report.fifo)?)?;
    grants.set_item("mlockall", grant(py, &report.lock_memory)?)?;
    grants.set_item("cpu_affinity", grant(py, &report.cpu)?)?;
    grants.set_item("timer_slack", grant(py, &report.timer_slack)?)?;
    grants.set_item("cpu_dma_latency", grant(py, &report.cpu_dma_latency)?)?;
    out.set_item("rt", grants)?;
    Ok(out)
}

/// The fault counts of a run: injected by the stage (from the log's flags) and handled by the
/// loop (its counters).
fn fault_counts<'py>(
    py: Python<'py>,
    flags: &[u8],
    c: &rt::Counters,
) -> PyResult<Bound<'py, PyDict>> {
    use rt::control::fault;
    let count = |bit: u8| flags.iter().filter(|&&f| f & bit != 0).count();
    let d = PyDict::new(py);
    d.set_item("lost_frames", count(fault::LOST_FRAME))?;
    d.set_item("glitches", count(fault::GLITCH))?;
    d.set_item("nonfinite", count(fault::STAGE_NONFINITE))?;
    d.set_item("injected_overruns", c.injected_overruns)?;
    d.set_item("rejected_nonfinite", c.rejected_nonfinite)?;
    d.set_item("rejected_jumps", c.rejected_jumps)?;
    d.set_item("resyncs", c.resyncs)?;
    Ok(d)
}

/// Settling time [s] at sample resolution of y [m] to r_star [m] within tol [m]: from the
/// start of sample 0 to the sample after the last one outside the band; 0.0 if never, None if
/// not settled by the end; NaN samples count as unsettled (refgov_rt::report::settling).
#[pyfunction]
#[pyo3(signature = (y, ts, tol=1e-6, r_star=0.0))]
pub fn settling_samples(
    y: PyReadonlyArray1<'_, f64>,
    ts: f64,
    tol: f64,
    r_star: f64,
) -> PyResult<Option<f64>> {
    let y: Vec<f64> = y.as_array().iter().copied().collect();
    Ok(rt::report::settling(&y, ts, tol, r_star))
}

/// The control summary of a run (refgov_rt::report::control): y (encoder) and pos_true [m],
/// u [N] (float64), status (uint8), each (N,); ts [s], u_lim [N], tol [m]; impulses at
/// first, first + every, ... periods (every None: one). Keys as refgov.rt.control_summary.
#[pyfunction]
#[pyo3(signature = (y, pos_true, u, status, ts, *, u_lim=6.0, tol=1e-6, every=None, first=0))]
#[allow(clippy::too_many_arguments)]
pub fn control_summary<'py>(
    py: Python<'py>,
    y: PyReadonlyArray1<'py, f64>,
    pos_true: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray1<'py, f64>,
    status: PyReadonlyArray1<'py, u8>,
    ts: f64,
    u_lim: f64,
    tol: f64,
    every: Option<usize>,
    first: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let vec = |a: &PyReadonlyArray1<'py, f64>| a.as_array().iter().copied().collect::<Vec<f64>>();
    let (y, pos, u) = (vec(&y), vec(&pos_true), vec(&u));
    let status: Vec<u8> = status.as_array().iter().copied().collect();
    if pos.len() != y.len() || u.len() != y.len() || status.len() != y.len() {
        return Err(PyValueError::new_err(
            "y, pos_true, u, status: must have the same length",
        ));
    }
    if every == Some(0) {
        return Err(PyValueError::new_err("every: must be >= 1 period"));
    }
    let c = rt::report::control(&y, &pos, &u, &status, ts, u_lim, tol, every, first);
    let d = PyDict::new(py);
    d.set_item("settling_s", c.settling_s)?;
    d.set_item("settling_true_s", c.settling_true_s)?;
    d.set_item("max_abs_u", c.max_abs_u)?;
    d.set_item("max_abs_u_over_limit", c.max_abs_u_over_limit)?;
    d.set_item("samples_above_limit", c.samples_above_limit)?;
    d.set_item("fallback_samples", c.fallback_samples)?;
    d.set_item("tol_m", c.tol_m)?;
    d.set_item("u_lim_N", c.u_lim_n)?;
    if let Some(i) = c.impulses {
        d.set_item("impulses", i.impulses)?;
        d.set_item("settled_impulses", i.settled)?;
        d.set_item("settling_median_s", i.settling_median_s)?;
        d.set_item("settling_max_s", i.settling_max_s)?;
        d.set_item("settling_true_median_s", i.settling_true_median_s)?;
        d.set_item("settling_true_max_s", i.settling_true_max_s)?;
    }
    Ok(d)
}
