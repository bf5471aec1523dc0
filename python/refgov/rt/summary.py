"""What a loop run achieved: settling at sample resolution, the control summary (max |u|,
samples above the limit) and the timing percentiles (SI units: s, N, ns)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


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
