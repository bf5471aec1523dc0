"""The baseline a user would write: the same 1 ms cycle as a plain Python loop with
``time.sleep`` to absolute deadlines, timed like the Rust loop (SI units)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from refgov.design import build_governor
from refgov.rt.methods import design
from refgov.rt.runner import impulse_train
from refgov.rt.summary import control_summary, timing_summary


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
