"""The 1 ms control loop against the simulated stage, from Python (SI units).

The loop runs in Rust (``refgov._core.run_loop``, ``crates/refgov-rt``): each period it reads
the quantized encoder, estimates the velocity by position difference, steps the governor on the
*estimated* closed-loop state ``x = [y, v_est, x_c]``, updates the discrete PID and writes the
force, in real time (absolute ``clock_nanosleep`` deadlines) or as fast as possible in
simulated time. This module

* builds the four methods of the paper's Table I for it (:func:`method_options`);
* runs one method on a stage (:func:`run`) and evaluates it (:func:`control_summary`);
* provides the baseline a user would write: the same cycle as a plain Python loop at 1 ms
  with ``time.sleep`` to absolute deadlines, timed the same way (:func:`python_loop`);
* the ``refgov rt`` subcommand (:func:`add_parser`).

Disturbances enter as in the paper's experiment: a software force added to the actuator
command (``w``, N per period).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from refgov._core import run_loop
from refgov.admissible import AdmissibleSet, admissible_set
from refgov.design import build_governor
from refgov.models import ClosedLoop, paper_loop
from refgov.stage import StageParams

__all__ = [
    "COMMAND_METHODS",
    "METHODS",
    "RunResult",
    "add_parser",
    "command_on_stages",
    "control_summary",
    "design",
    "impulse_train",
    "method_options",
    "python_loop",
    "run",
    "settling_samples",
    "timing_summary",
]

#: Methods of Table I (plus the anti-windup variant of Conventional 2).
METHODS: tuple[str, ...] = (
    "conventional1",
    "proposed1",
    "conventional2",
    "proposed2",
    "conventional2_backcalc",
    "command_rt",
    "command",
)


#: The planned command governor (``refgov.command``, issue 6): real-time budget
#: (``RT_MAX_ITER`` Newton iterations per sample) and the default 60.
COMMAND_METHODS: tuple[str, ...] = ("command_rt", "command")


def _command_design(cl: ClosedLoop, u_lim: float, rows: AdmissibleSet | None) -> Any:
    """The command governor's matrices for ``cl`` (cached per loop and limit: ~1 s)."""
    key = (id(cl), float(u_lim), id(rows))
    hit = _COMMAND_DESIGNS.get(key)
    if hit is None or hit[0] is not cl:
        from refgov.command import design_command_governor

        hit = (cl, design_command_governor(cl, u_lim, admissible=rows))
        _COMMAND_DESIGNS[key] = hit
    return hit[1]


_COMMAND_DESIGNS: dict[tuple[int, float, int], tuple[ClosedLoop, Any]] = {}


@functools.lru_cache(maxsize=32)
def design(
    mass: float = 14.0,
    pole_hz: float = 10.0,
    ts: float = 1e-3,
    u_lim: float = 6.0,
    kappa: int | str = "auto",
) -> tuple[ClosedLoop, AdmissibleSet]:
    """The controller's model (rigid body of ``mass`` kg, PID) and its admissible-set rows for
    ``|u| <= u_lim`` N (cached: the Gilbert-Tan test takes about a second)."""
    cl = paper_loop(mass, pole_hz, ts)
    _, rows = admissible_set(cl, u_lim, kappa=kappa)
    return cl, rows


def method_options(
    method: str,
    cl: ClosedLoop,
    rows: AdmissibleSet | None,
    *,
    u_lim: float = 6.0,
    horizon: int = 3,
    beta: float = 10.0,
) -> dict[str, Any]:
    """The ``run_loop`` keywords (governor, software saturation, anti-windup) of a method."""
    gov = {"horizon": horizon, "beta": beta}
    k = cl.controller
    if method == "conventional1":
        return {}
    if method == "proposed1":
        return {"governor": build_governor(cl, None, **gov)}
    if method == "conventional2":
        return {"u_sat": u_lim}
    if method == "conventional2_backcalc":
        return {"u_sat": u_lim, "aw_gain": k.bc / k.dc}
    if method == "proposed2":
        if rows is None:
            raise ValueError("rows: proposed2 needs the admissible-set rows")
        return {"governor": build_governor(cl, rows, **gov)}
    if method in COMMAND_METHODS:
        from refgov.command import RT_MAX_ITER, core_governor

        budget = RT_MAX_ITER if method == "command_rt" else 60
        return {"governor": core_governor(_command_design(cl, u_lim, rows), max_iter=budget)}
    raise ValueError(f"method: unknown {method!r}, expected one of {METHODS}")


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


def settling_samples(
    y: np.ndarray, ts: float, tol: float = 1e-6, r_star: float = 0.0
) -> float | None:
    """Settling time [s] at sample resolution: from the start of sample 0 to the sample after
    the last one with ``|r* - y| >= tol`` (what an encoder log shows); 0 if never, None if not
    settled by the end. NaN samples (skipped periods) count as unsettled."""
    e = np.abs(r_star - np.asarray(y, dtype=float))
    bad = np.nonzero(~(e < tol))[0]
    if bad.size == 0:
        return 0.0
    if bad[-1] == e.size - 1:
        return None
    return float((bad[-1] + 1) * ts)


def control_summary(
    trace: dict[str, Any],
    ts: float,
    *,
    u_lim: float = 6.0,
    tol: float = 1e-6,
    every: int | None = None,
    first: int = 0,
) -> dict[str, Any]:
    """Settling (encoder samples and true position), max |u| / u_lim and samples above the
    limit; with an impulse train, per impulse (first, median, max)."""
    y = np.asarray(trace["y"])
    pos = np.asarray(trace["pos_true"])
    u = np.asarray(trace["u"])
    n = y.size
    starts = [first] if every is None else list(range(first, n, every)) or [first]
    ends = starts[1:] + [n]
    settle = [settling_samples(y[a:b], ts, tol) for a, b in zip(starts, ends, strict=True)]
    settle_true = [settling_samples(pos[a:b], ts, tol) for a, b in zip(starts, ends, strict=True)]
    finite_u = u[np.isfinite(u)]
    max_u = float(np.max(np.abs(finite_u))) if finite_u.size else math.nan
    out: dict[str, Any] = {
        "settling_s": settle[0],
        "settling_true_s": settle_true[0],
        "max_abs_u": max_u,
        "max_abs_u_over_limit": max_u / u_lim,
        "samples_above_limit": int(np.sum(np.abs(finite_u) > u_lim * (1.0 + 1e-9))),
        "fallback_samples": int(np.sum(np.asarray(trace["status"]) == 1)),
        "tol_m": tol,
        "u_lim_N": u_lim,
    }
    if len(starts) > 1:
        ok = [s for s in settle if s is not None]
        out["impulses"] = len(starts)
        out["settled_impulses"] = len(ok)
        out["settling_median_s"] = float(np.median(ok)) if ok else None
        out["settling_max_s"] = float(np.max(ok)) if ok else None
        ok_true = [s for s in settle_true if s is not None]
        out["settling_true_median_s"] = float(np.median(ok_true)) if ok_true else None
        out["settling_true_max_s"] = float(np.max(ok_true)) if ok_true else None
    return out


def timing_summary(latency_ns: np.ndarray, compute_ns: np.ndarray) -> dict[str, Any]:
    """min / median / p99 / p99.9 / max (nearest rank, as in Rust) of executed cycles [ns]."""

    def stats(v: np.ndarray) -> dict[str, float]:
        v = np.sort(np.asarray(v, dtype=float))
        if v.size == 0:
            return {k: math.nan for k in ("min", "median", "p99", "p999", "max", "mean")}

        def pct(p: float) -> float:
            rank = int(math.ceil(p / 100.0 * v.size - 1e-9))
            return float(v[min(max(rank, 1), v.size) - 1])

        return {
            "min": float(v[0]),
            "median": pct(50.0),
            "p99": pct(99.0),
            "p999": pct(99.9),
            "max": float(v[-1]),
            "mean": float(np.mean(v)),
            "count": int(v.size),
        }

    return {"wake_latency_ns": stats(latency_ns), "compute_ns": stats(compute_ns)}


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
    """
    stage = stage or StageParams.ideal()
    cl, auto_rows = design(model_mass, pole_hz, ts, u_lim, kappa)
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
    opts = method_options(method, cl, rows, u_lim=u_lim, horizon=horizon, beta=beta)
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
        **opts,
    )
    timing = out.pop("timing")
    grants = out.pop("rt")
    control = control_summary(out, ts, u_lim=u_lim, tol=tol, every=step)
    info = {"kappa": rows.kappa, "rows": rows.rows, "velocity": velocity}
    return RunResult(method, out, timing, grants, control, stage, info)


class _PyStage:
    """The ideal rigid body with a 1 nm encoder, in plain Python (the baseline's plant)."""

    def __init__(self, mass: float, ts: float, resolution: float = 1e-9) -> None:
        self.p = 0.0
        self.v = 0.0
        self.f = 0.0
        self.a1 = ts * ts / (2.0 * mass)
        self.a2 = ts / mass
        self.ts = ts
        self.res = resolution

    def read(self) -> float:
        return round(self.p / self.res) * self.res

    def write(self, f: float) -> None:
        self.f = f

    def elapse(self) -> None:
        self.p += self.ts * self.v + self.a1 * self.f
        self.v += self.a2 * self.f


def python_loop(
    seconds: float = 10.0,
    *,
    period: float = 1e-3,
    impulse: float = 100.0,
    every: float | None = 1.0,
    u_lim: float = 6.0,
    realtime: bool = True,
    keep_trace: bool = False,
) -> dict[str, Any]:
    """The baseline: the same cycle (encoder, position difference, governor step, PID update,
    actuator) as a plain Python loop a user would write, at ``period`` with ``time.sleep`` to
    absolute deadlines; the same skip policy and the same timing (wake-up latency = actual
    minus scheduled start, compute = wake-up to actuator write). The governor step is the Rust
    one through the binding; the rest is Python floats. ``realtime=False`` runs it without
    sleeping (for checking it against the Rust loop); ``keep_trace`` adds the arrays."""
    cl, rows = design(u_lim=u_lim)
    gov = build_governor(cl, rows)
    ac = cl.controller.ac.tolist()
    bc = cl.controller.bc.tolist()
    cc = cl.controller.cc.tolist()
    dc = float(cl.controller.dc)
    n = int(round(seconds / period))
    p_ns = int(round(period * 1e9))
    step = None if every is None else int(round(every / period))
    w = impulse_train(n, impulse, step).tolist()
    stage = _PyStage(cl.plant.mass or 14.0, period)
    lat = np.full(n, -1, dtype=np.int64)
    comp = np.full(n, -1, dtype=np.int64)
    ys = np.full(n, np.nan)
    pos = np.full(n, np.nan)
    us = np.full(n, np.nan)
    executed = np.zeros(n, dtype=np.uint8)
    x = np.zeros(cl.n)
    xc = [0.0, 0.0]
    y_prev: float | None = None
    k_prev = 0
    u_last = 0.0
    misses = overruns = late = 0
    clock = time.monotonic_ns
    t0 = clock() + 10 * p_ns  # lead-in: the first deadline is safely in the future
    k = 0
    while k < n:
        deadline = t0 + k * p_ns
        if realtime:
            delay = deadline - clock()
            if delay > 0:
                time.sleep(delay * 1e-9)
        wake = clock()
        j = (wake - t0) // p_ns if realtime else k
        if j > k:
            late += 1
            upto = min(j, n)
            stage.write(u_last)
            for q in range(k, upto):
                pos[q] = stage.p
                stage.elapse()
            misses += upto - k
            k = upto
            if k >= n:
                break
        y = stage.read()
        v = 0.0 if y_prev is None else (y - y_prev) / ((k - k_prev) * period)
        x[0] = y
        x[1] = v
        x[2] = xc[0]
        x[3] = xc[1]
        r = gov.step(x, 0.0).r
        e = r - y
        u = cc[0] * xc[0] + cc[1] * xc[1] + dc * e
        xc = [
            ac[0][0] * xc[0] + ac[0][1] * xc[1] + bc[0] * e,
            ac[1][0] * xc[0] + ac[1][1] * xc[1] + bc[1] * e,
        ]
        stage.write(u + w[k])
        done = clock()
        u_last = u
        lat[k] = wake - (t0 + k * p_ns)
        comp[k] = done - wake
        ys[k] = y
        pos[k] = stage.p
        us[k] = u
        executed[k] = 1
        y_prev, k_prev = y, k
        stage.elapse()
        k += 1
        now = clock()
        if realtime and k < n and now >= t0 + k * p_ns:
            overruns += 1
            j = min((now - t0) // p_ns + 1, n)
            stage.write(u_last)
            for q in range(k, j):
                pos[q] = stage.p
                stage.elapse()
            misses += j - k
            k = j
    ran = executed == 1
    out = timing_summary(lat[ran], comp[ran])
    out.update(
        {
            "periods": n,
            "cycles": int(np.sum(ran)),
            "misses": misses,
            "overruns": overruns,
            "late_wakeups": late,
            "sleep": "time.sleep to absolute deadlines (time.monotonic_ns)",
        }
    )
    idx = np.nonzero(ran)[0]
    if idx.size > 1:
        t_first = lat[idx[0]] + idx[0] * p_ns
        t_last = lat[idx[-1]] + idx[-1] * p_ns
        out["mean_period_ns"] = float((t_last - t_first) / (idx[-1] - idx[0]))
    trace = {"y": ys, "pos_true": pos, "u": us, "status": np.zeros(n, dtype=np.uint8)}
    out["control"] = control_summary(trace, period, u_lim=u_lim, every=step)
    if keep_trace:
        out["trace"] = trace
    return out


# ---------------------------------------------------------------------------------------------
# refgov rt


def add_parser(subparsers: Any) -> None:
    """``refgov rt``: the loop in real time, its timing, and the plain-Python baseline."""
    p = subparsers.add_parser(
        "rt",
        help="run the 1 ms real-time loop (Proposed 2 on the simulated stage) and time it",
        description=(
            "Runs the paper's Proposed 2 in the Rust 1 ms loop against the simulated "
            "linear-motor stage in real time (an impulse every --every s), then the same cycle "
            "as a plain Python loop, and reports wake-up latency, compute time, misses and the "
            "control summary of both. SI units."
        ),
    )
    p.add_argument("--seconds", type=float, default=10.0, help="real-time run length [s] (10)")
    p.add_argument("--json", type=Path, default=None, help="write the summary as JSON here")
    p.add_argument(
        "--method", choices=METHODS, default="proposed2", help="control method (proposed2)"
    )
    p.add_argument(
        "--stage",
        choices=("experiment", "ideal"),
        default="experiment",
        help="simulated stage: the emulated experiment's non-idealities, or ideal",
    )
    p.add_argument("--impulse", type=float, default=100.0, help="impulse force [N] (100)")
    p.add_argument("--every", type=float, default=1.0, help="impulse interval [s] (1)")
    p.add_argument(
        "--spin-us", type=float, default=200.0, help="busy-wait before each deadline [us] (200)"
    )
    p.add_argument(
        "--dma-latency-us",
        type=int,
        default=0,
        help="PM QoS request on /dev/cpu_dma_latency during the run [us], -1 = none (0)",
    )
    p.add_argument(
        "--fifo", type=int, default=80, help="SCHED_FIFO priority to request, 0 = none (80)"
    )
    p.add_argument("--no-mlock", action="store_true", help="do not request mlockall")
    p.add_argument(
        "--cpu", type=int, default=None, help="CPU to pin the loop to (default: the last one)"
    )
    p.add_argument("--no-pin", action="store_true", help="do not pin the loop thread")
    p.add_argument(
        "--python-seconds",
        type=float,
        default=None,
        help="length of the plain-Python baseline [s] (default: --seconds; 0 = skip)",
    )
    p.add_argument("--fast", action="store_true", help="also time a 60 s run as fast as possible")
    p.set_defaults(func=_rt_command)


def _steal_ticks() -> dict[str, int]:
    """Steal time per CPU from /proc/stat (ticks): time the hypervisor ran something else
    while this virtual CPU wanted to run."""
    out: dict[str, int] = {}
    try:
        with open("/proc/stat") as f:
            for line in f:
                if line.startswith("cpu"):
                    parts = line.split()
                    if len(parts) > 8:
                        out[parts[0]] = int(parts[8])
    except OSError:
        pass
    return out


def _steal_ms(before: dict[str, int], after: dict[str, int]) -> dict[str, float]:
    tick_ms = 1000.0 / os.sysconf("SC_CLK_TCK")
    return {k: (after[k] - before[k]) * tick_ms for k in after if k in before}


def _fmt_ns(d: dict[str, Any]) -> str:
    return "  ".join(
        f"{k} {d[k] / 1e3:8.2f}" for k in ("min", "median", "p99", "p999", "max") if k in d
    )


def _rt_command(args: argparse.Namespace) -> int:
    prog = "refgov rt"
    for name, value, ok in (
        ("--every", args.every, math.isfinite(args.every) and args.every >= 1e-3),
        ("--impulse", args.impulse, math.isfinite(args.impulse)),
        (
            "--python-seconds",
            args.python_seconds,
            args.python_seconds is None
            or (math.isfinite(args.python_seconds) and args.python_seconds >= 0),
        ),
    ):
        if not ok:
            print(f"{prog}: error: {name}: invalid value {value!r}", file=sys.stderr)
            return 2
    try:
        return _rt_run(args, prog)
    except ValueError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2


def _rt_run(args: argparse.Namespace, prog: str) -> int:
    if not (math.isfinite(args.seconds) and args.seconds >= 0.01):
        print(f"{prog}: error: --seconds: must be >= 0.01, got {args.seconds}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.spin_us) and 0 <= args.spin_us < 1000):
        msg = f"--spin-us: must be in [0, 1000), got {args.spin_us}"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    stage = StageParams.experiment() if args.stage == "experiment" else StageParams.ideal()
    cpu = None if args.no_pin else (args.cpu if args.cpu is not None else (os.cpu_count() or 1) - 1)
    steal0 = _steal_ticks()
    res = run(
        args.method,
        stage,
        duration=args.seconds,
        impulse=args.impulse,
        every=args.every,
        realtime=True,
        spin=args.spin_us * 1e-6,
        fifo_priority=args.fifo or None,
        lock_memory=not args.no_mlock,
        cpu=cpu,
        cpu_dma_latency=None if args.dma_latency_us < 0 else args.dma_latency_us,
    )
    steal = _steal_ms(steal0, _steal_ticks())
    t = res.timing
    report: dict[str, Any] = {
        "method": args.method,
        "stage": args.stage,
        "seconds": args.seconds,
        "period_s": 1e-3,
        "spin_us": args.spin_us,
        "wake_latency_ns": t["wake_latency_ns"],
        "compute_ns": t["compute_ns"],
        "cycles": t["cycles"],
        "periods": t["periods"],
        "misses": t["misses"],
        "overruns": t["overruns"],
        "late_wakeups": t["late_wakeups"],
        "mean_period_ns": t["mean_period_ns"],
        "wall_s": t["wall_s"],
        "rt_settings": res.rt,
        "steal_ms": steal,
        "control": res.control,
        "load_average": list(os.getloadavg()),
    }
    print(f"Rust loop, {args.seconds:g} s at 1 ms, {args.method} on the {args.stage} stage")
    for name, g in res.rt.items():
        extra = f" ({g['detail']})" if g["detail"] else ""
        print(f"  {name:13s} {g['status']}{extra}")
    print(f"  wake-up latency [us]  {_fmt_ns(t['wake_latency_ns'])}")
    print(f"  compute time    [us]  {_fmt_ns(t['compute_ns'])}")
    print(
        f"  cycles {t['cycles']} of {t['periods']}, misses {t['misses']}, "
        f"mean period {t['mean_period_ns']:.1f} ns"
    )
    if steal:
        print(f"  hypervisor steal during the run: {steal.get('cpu', 0.0):.0f} ms (all CPUs)")
    c = res.control
    print(_control_line(c))
    py_secs = args.seconds if args.python_seconds is None else args.python_seconds
    if py_secs > 0:
        steal0 = _steal_ticks()
        base = python_loop(py_secs, impulse=args.impulse, every=args.every)
        base["steal_ms"] = _steal_ms(steal0, _steal_ticks())
        report["python_loop"] = base
        print(f"Plain Python loop, {py_secs:g} s at 1 ms (time.sleep to absolute deadlines)")
        print(f"  wake-up latency [us]  {_fmt_ns(base['wake_latency_ns'])}")
        print(f"  compute time    [us]  {_fmt_ns(base['compute_ns'])}")
        print(f"  cycles {base['cycles']} of {base['periods']}, misses {base['misses']}")
        print(_control_line(base["control"]))
    if args.fast:
        t0 = time.perf_counter()
        fast = run(args.method, stage, duration=60.0, impulse=args.impulse, every=args.every)
        wall = time.perf_counter() - t0
        report["fast_60s"] = {"wall_s": wall, "loop_wall_s": fast.timing["wall_s"]}
        print(f"As fast as possible: 60 s simulated in {fast.timing['wall_s']:.3f} s (loop), ")
        print(f"  {wall:.3f} s including the Python side")
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(_jsonable(report), indent=2) + "\n")
        except OSError as err:
            print(f"{prog}: error: --json: {err}", file=sys.stderr)
            return 2
        print(f"wrote {args.json}")
    return 0


def _control_line(c: dict[str, Any]) -> str:
    def ms(v: float | None) -> str:
        return "not settled" if v is None else f"{v * 1e3:.1f} ms"

    return (
        f"  settling of the true position: first impulse {ms(c['settling_true_s'])}, "
        f"median {ms(c.get('settling_true_median_s', c['settling_true_s']))}; encoder samples "
        f"(skipped periods unsettled): median {ms(c.get('settling_median_s', c['settling_s']))}"
        f"; max |u| {c['max_abs_u']:.3f} N, samples above limit {c['samples_above_limit']}"
    )


def _ms(v: float | None) -> str:
    return "not settled" if v is None else f"{v * 1e3:.1f}"


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj


# ---------------------------------------------------------------------------------------------
# The paper's experiment, emulated (docs/realtime.md)

#: The paper's experimental settling times [s] (Table I methods, section IV-B).
PAPER_EXPERIMENT: dict[str, float] = {
    "conventional1": 0.198,
    "proposed1": 0.0171,
    "conventional2": 0.167,
    "proposed2": 0.112,
}

TABLE_METHODS: tuple[str, ...] = ("conventional1", "proposed1", "conventional2", "proposed2")

#: Extra columns of the experiment table (not in the paper): the planned command governor with
#: the real-time budget.
TABLE_EXTRA: tuple[str, ...] = ("command_rt",)


def _command_sim_settling(cl: ClosedLoop, rows: AdmissibleSet, u_lim: float, n: int) -> dict:
    """The command governor (real-time budget) in ``refgov.command.simulate_rust`` (true
    state, no loop): encoder-style settling [s] and max |u| [N]."""
    from refgov.command import RT_MAX_ITER, simulate_rust

    w = impulse_train(n, 100.0)
    tr = simulate_rust(cl, _command_design(cl, u_lim, rows), w, max_iter=RT_MAX_ITER)
    return {
        "settling_s": settling_samples(tr["y"], cl.plant.ts),
        "max_abs_u": float(np.max(np.abs(tr["u"]))),
    }


def command_on_stages(duration: float = 1.0, u_lim: float = 6.0) -> dict[str, Any]:
    """The planned command governor (issue 6) in the 1 ms loop, as fast as possible, after a
    100 N, 1 ms impulse, on the ideal stage (lag-compensated and position-difference
    velocity), the ideal stage with the 1 nm encoder, and the emulated experiment's stage
    (:meth:`StageParams.experiment`), for the real-time budget (``command_rt``) and the
    default 60 iterations (``command``); Proposed 2 alongside.

    Returns ``{"time_optimal_s": bound [s], "stages": {label: {method: control summary +
    ratio_to_bound, budget_samples, max_iterations}}}``; settling as in the experiment table
    (encoder samples, 1 um band), the bound from :func:`refgov.optimal.time_optimal_settling`
    on the nominal plant.
    """
    from refgov.optimal import time_optimal_settling

    cl, _ = design(u_lim=u_lim)
    p = cl.plant
    bound = time_optimal_settling(p.ap, p.bp, p.cp, 100.0, u_lim, ts=p.ts)
    exp = StageParams.experiment()
    stages = [
        ("ideal stage, lag-compensated velocity", StageParams.ideal(), "compensated"),
        ("ideal stage, position-difference velocity", StageParams.ideal(), "difference"),
        ("ideal stage + 1 nm encoder", exp.only("quantization"), "difference"),
        ("emulated experiment (all)", exp, "difference"),
    ]
    out: dict[str, Any] = {}
    for label, st, vel in stages:
        row: dict[str, Any] = {}
        for m in (*COMMAND_METHODS, "proposed2"):
            res = run(m, st, duration=duration, velocity=vel, u_lim=u_lim)
            c = dict(res.control)
            s = c["settling_s"]
            c["ratio_to_bound"] = None if s is None else s / bound
            if m in COMMAND_METHODS:
                c.pop("fallback_samples")
                c["budget_samples"] = int(np.sum(res.trace["status"] == 1))
                c["max_iterations"] = int(np.nanmax(res.trace["alpha"]))
            row[m] = c
        out[label] = row
    return {"time_optimal_s": bound, "stages": out}


def experiment_table(duration: float = 3.0) -> list[dict[str, Any]]:
    """Settling times [s] (encoder samples) of the four methods, one row per stage variant:
    the simulation with the true state (what the paper's simulation assumes), the loop on the
    ideal stage with a lag-compensated velocity, the loop with the position-difference
    velocity (what the controller can see), each non-ideality of
    :meth:`StageParams.experiment` alone on top of that, and all of them together."""
    from refgov.stage import NONIDEALITIES
    from refgov.study import run_study

    study = run_study(variants=False, beyond=False)
    cl, aset = design()
    cg = _command_sim_settling(cl, aset, 6.0, int(round(duration / 1e-3)))
    rows = [
        {
            "stage": "simulation: true state, no loop (refgov.study)",
            **{m: study.methods[m].extra["settling_sample_resolution_s"] for m in TABLE_METHODS},
            **{f"{m}_max_abs_u": study.methods[m].metrics.max_abs_u for m in TABLE_METHODS},
            "command_rt": cg["settling_s"],
            "command_rt_max_abs_u": cg["max_abs_u"],
        }
    ]
    exp = StageParams.experiment()
    variants: list[tuple[str, StageParams, str]] = [
        ("ideal stage, lag-compensated velocity", StageParams.ideal(), "compensated"),
        ("ideal stage, position-difference velocity", StageParams.ideal(), "difference"),
    ]
    for name in NONIDEALITIES:
        variants.append((f"+ {name} only", exp.only(name), "difference"))
    variants.append(("emulated experiment (all)", exp, "difference"))
    for label, st, vel in variants:
        row: dict[str, Any] = {"stage": label}
        for m in TABLE_METHODS + TABLE_EXTRA:
            c = run(m, st, duration=duration, velocity=vel).control
            row[m] = c["settling_s"]
            row[f"{m}_max_abs_u"] = c["max_abs_u"]
        rows.append(row)
    return rows


def experiment_figures(outdir: Path, duration: float = 0.3) -> list[Path]:
    """Fig. 7 / Fig. 8 style figures of the emulated experiment: reference, position, error
    and controller output of Conventional 1 vs Proposed 1, and Conventional 2 vs Proposed 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    exp = StageParams.experiment()
    paths = []
    for fig_no, pair in ((7, ("conventional1", "proposed1")), (8, ("conventional2", "proposed2"))):
        fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
        for method, col in zip(pair, ("C1", "C0"), strict=True):
            res = run(method, exp, duration=duration)
            tr = res.trace
            t = np.arange(tr["y"].size) * 1e-3 * 1e3
            s = res.control["settling_s"]
            lab = f"{method} (settling {_ms(s)} ms)"
            axes[0, 0].plot(t, tr["r"] * 1e6, color=col, label=lab)
            axes[0, 1].plot(t, tr["y"] * 1e6, color=col, label=lab)
            axes[1, 0].plot(t, -tr["y"] * 1e6, color=col, label=lab)
            axes[1, 1].plot(t, tr["u"], color=col, label=lab)
        axes[0, 0].set_ylabel("(a) reference r [um]")
        axes[0, 1].set_ylabel("(b) encoder position y [um]")
        axes[1, 0].set_ylabel("(c) error r* - y [um] (band +-1 um)")
        axes[1, 0].set_ylim(-5, 5)
        for v in (-1, 1):
            axes[1, 0].axhline(v, color="k", lw=0.6, ls=":")
        axes[1, 1].set_ylabel("(d) controller output u [N]")
        if fig_no == 8:
            for v in (-6, 6):
                axes[1, 1].axhline(v, color="k", lw=0.6, ls=":")
        else:
            axes[1, 1].set_yscale("symlog", linthresh=10)
        for ax in axes.ravel():
            ax.set_xlabel("time [ms]")
            ax.grid(True, alpha=0.3)
        axes[0, 1].legend(fontsize=8)
        fig.suptitle(
            f"Emulated experiment, Fig. {fig_no} style: 100 N for 1 ms, 1 ms loop in Rust, "
            "non-ideal stage"
        )
        fig.tight_layout()
        p = outdir / f"rt_fig{fig_no}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths


def _experiment_main(argv: list[str]) -> int:
    outdir = Path(argv[0]) if argv else Path("rt_experiment")
    outdir.mkdir(parents=True, exist_ok=True)
    table = experiment_table()
    cols = TABLE_METHODS + TABLE_EXTRA
    head = "| stage | " + " | ".join(cols) + " |"
    print(head)
    print("|" + "---|" * (len(cols) + 1))
    for row in table:
        cells = [_ms(row[m]) for m in cols]
        print(f"| {row['stage']} | " + " | ".join(cells) + " |")
    paper = [f"{PAPER_EXPERIMENT[m] * 1e3:.1f}" for m in TABLE_METHODS] + ["-"] * len(TABLE_EXTRA)
    print("| paper, experiment | " + " | ".join(paper) + " |")
    (outdir / "rt_experiment.json").write_text(json.dumps(_jsonable(table), indent=1) + "\n")
    for p in experiment_figures(outdir):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(_experiment_main(sys.argv[1:]))
