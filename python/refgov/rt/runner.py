"""One run of the Rust 1 ms loop (``refgov._core.run_loop``) against the simulated stage:
the disturbance, the method's governor, and the evaluated result (SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from refgov._core import run_loop
from refgov.admissible import AdmissibleSet
from refgov.rt.methods import design, limits, method_options
from refgov.rt.summary import control_summary
from refgov.stage import StageParams


def impulse_train(
    periods: int, amplitude: float = 100.0, every: int | None = None, first: int = 0
) -> np.ndarray:
    """Software disturbance [N]: ``amplitude`` during period ``first`` and then every
    ``every`` periods (None: once)."""
    w = np.zeros(int(periods))
    if every is None:
        if 0 <= first < periods:
            w[first] = amplitude
    else:
        w[first::every] = amplitude
    return w


@dataclass
class RunResult:
    """One loop run: the trace (numpy arrays), timing, what the OS granted, control summary."""

    method: str
    trace: dict[str, np.ndarray]
    timing: dict[str, Any]
    rt: dict[str, Any]
    control: dict[str, Any]
    stage: StageParams
    info: dict[str, Any] = field(default_factory=dict)


def run(
    method: str = "proposed2",
    stage: StageParams | None = None,
    *,
    duration: float = 3.0,
    impulse: float = 100.0,
    every: float | None = None,
    u_lim: float = 6.0,
    horizon: int = 3,
    beta: float = 10.0,
    kappa: int | str = "auto",
    model_mass: float = 14.0,
    pole_hz: float = 10.0,
    ts: float = 1e-3,
    tol: float = 1e-6,
    velocity: str = "difference",
    realtime: bool = False,
    spin: float = 0.0,
    fifo_priority: int | None = None,
    lock_memory: bool = False,
    cpu: int | None = None,
    cpu_dma_latency: int | None = None,
    rows: AdmissibleSet | None = None,
    floor: bool = False,
    max_jump: float | None = None,
    overrun_every: int = 0,
    overrun: float = 2.5e-3,
    stroke: float | None = None,
    v_max: float | None = None,
    du_max: float | None = None,
    u_min: float | None = None,
) -> RunResult:
    """Runs ``method`` on the simulated ``stage`` (default: ideal) for ``duration`` s.

    Args:
        impulse: software disturbance [N] during the first period (and every ``every`` s).
        model_mass, pole_hz, ts: the controller's model and PID design (the paper's).
        kappa: admissible-set depth (``"auto"``: Gilbert-Tan); ``rows`` overrides the rows.
        velocity: ``"difference"`` (the paper: position difference) or ``"compensated"``
            (adds ``Ts u_prev / (2 M)``, exact for the ideal rigid body).
        realtime: 1 ms wall-clock periods (else as fast as possible, simulated time).
        spin: busy-wait before each deadline [s]; fifo_priority, lock_memory, cpu,
            cpu_dma_latency [us] (PM QoS request): optional real-time settings, each reported
            as granted or refused in :attr:`RunResult.rt`.
        floor: measure the machine's floor interleaved with the loop (real time; timing
            ``"floor"``: the wake-up latency at ``t_k + T/2`` of the same thread, no work).
        max_jump: reject a measurement further than this from the constant-velocity
            prediction [m] (an encoder glitch); non-finite measurements are always rejected.
        overrun_every, overrun: make every ``overrun_every``-th cycle's computation take
            ``overrun`` s (0 = never). Stage faults are :class:`StageParams` fields; every
            fault is counted in timing ``"faults"`` and flagged in the trace's ``fault``.
        stroke, v_max, du_max, u_min: the other limits (:func:`refgov.rt.methods.limits`; off
            when None): the governor's rows keep them (with ``du_max`` the controller carries
            ``u_{k-1}`` as its last state), and ``info["limits"]`` reports the run's constrained
            quantities from the logged true positions, velocities and forces
            (:func:`refgov.study.limit_report`: the stroke between samples too).
    """
    from refgov.study import limit_report

    stage = stage or StageParams.ideal()
    cons = limits(u_lim, stroke, v_max, du_max, u_min)
    cl, auto_rows = design(model_mass, pole_hz, ts, u_lim, kappa, stroke, v_max, du_max, u_min)
    rows = rows if rows is not None else auto_rows
    periods = int(round(duration / ts))
    step = None if every is None else int(round(every / ts))
    w = impulse_train(periods, impulse, step)
    if velocity == "difference":
        comp = 0.0
    elif velocity == "compensated":
        comp = ts / (2.0 * model_mass)
    else:
        raise ValueError(f"velocity: expected 'difference' or 'compensated', got {velocity!r}")
    opts = method_options(method, cl, rows, u_lim=cons, horizon=horizon, beta=beta)
    k = cl.controller
    out = run_loop(
        stage.as_dict(),
        k.ac,
        k.bc,
        k.cc,
        k.dc,
        w,
        r_star=0.0,
        period=ts,
        realtime=realtime,
        spin=spin,
        velocity_comp=comp,
        fifo_priority=fifo_priority,
        lock_memory=lock_memory,
        cpu=cpu,
        cpu_dma_latency=cpu_dma_latency,
        floor=floor,
        max_jump=max_jump,
        overrun_every=overrun_every,
        overrun=overrun,
        **opts,
    )
    # run_loop's "timing" and "rt" are dicts, every other entry an array.
    timing = cast(dict[str, Any], out.pop("timing"))
    grants = cast(dict[str, Any], out.pop("rt"))
    arrays = cast(dict[str, np.ndarray], out)
    control = control_summary(arrays, ts, u_lim=u_lim, tol=tol, every=step)
    info: dict[str, Any] = {"kappa": rows.kappa, "rows": rows.rows, "velocity": velocity}
    info["constraints"] = cons.as_dict()
    xp = np.column_stack([arrays["pos_true"], arrays["vel_true"]])
    info["limits"] = limit_report(cl, xp, arrays["u"], arrays["w"], cons)
    return RunResult(method, arrays, timing, grants, control, stage, info)
